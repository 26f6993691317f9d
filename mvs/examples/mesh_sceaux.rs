//! Meshes OpenMVS's fused Sceaux cloud with our screened Poisson and compares the surface with
//! OpenMVS ReconstructMesh's (both surfaces sampled uniformly by area, accuracy / completeness /
//! F at 0.02 and 0.05 scene units). Prints our time beside OpenMVS's stored 12.6 s.
//!
//! `cargo run --release -p sherd-mvs --example mesh_sceaux -- [DEPTH] [TRIM_CELLS|none] [TOLERANCE] [OUT.ply|-]`
//! (environment: MESH_SPACINGS, MESH_KEEP, MESH_MIN_FACES, MESH_SHARE override those mesh options)

use std::time::Instant;

use sherd_mvs::mesh::{reconstruct_surface_with_report, MeshOptions, Trim};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let depth: u32 = args.get(1).map(|s| s.parse()).transpose()?.unwrap_or(9);
    let trim = match args.get(2).map(String::as_str) {
        Some("none") => Trim::None,
        Some(t) => Trim::Distance {
            max_cells: t.parse()?,
        },
        None => MeshOptions::default().trim,
    };
    let shared = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/oracles/sceaux_castle/openmvs-2.3.0"
    );
    let cloud = sherd_raster::io::ply::read_point_cloud(format!("{shared}/scene_dense.ply"))?;
    let reference = sherd_raster::io::read_mesh(format!("{shared}/scene_dense_mesh.ply"))?;
    println!(
        "threads {}, cloud {} points (normals: {})",
        rayon::current_num_threads(),
        cloud.len(),
        cloud.normals.len() == cloud.len()
    );
    let tolerance: f64 = args
        .get(3)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(MeshOptions::default().tolerance);
    // MESH_SPACINGS, MESH_KEEP (largest components), MESH_MIN_FACES, MESH_SHARE override those
    // options.
    let env = |name: &str| std::env::var(name).ok().and_then(|s| s.parse::<f64>().ok());
    let defaults = MeshOptions::default();
    let options = MeshOptions {
        tolerance,
        depth,
        trim,
        trim_spacings: env("MESH_SPACINGS").unwrap_or(defaults.trim_spacings),
        keep_largest_components: env("MESH_KEEP")
            .map(|k| k as usize)
            .or(defaults.keep_largest_components),
        min_component_faces: env("MESH_MIN_FACES")
            .map(|k| k as usize)
            .unwrap_or(defaults.min_component_faces),
        min_component_share: env("MESH_SHARE").unwrap_or(defaults.min_component_share),
        ..defaults
    };
    println!(
        "options: trim {:?}, spacings {}, keep {:?}, min faces {}, share {}",
        options.trim,
        options.trim_spacings,
        options.keep_largest_components,
        options.min_component_faces,
        options.min_component_share
    );
    let start = Instant::now();
    let (mesh, report) = reconstruct_surface_with_report(&cloud, &options)?;
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "ours: depth {depth}, grid {:?} (cell {:.4}), {} cycles (residual {:.1e}), {} vertices, {} faces ({} before trim)",
        report.grid_dims, report.cell_size, report.cycles, report.relative_residual,
        mesh.num_vertices(), mesh.num_faces(), report.faces_extracted
    );
    println!(
        "time {seconds:.2} s (assemble {:.2}, solve {:.2}, extract {:.2}, clean {:.2}); OpenMVS ReconstructMesh 12.57 s (stored, 2 threads): ratio {:.3}",
        report.seconds[0], report.seconds[1], report.seconds[2], report.seconds[3], seconds / 12.57
    );
    println!(
        "OpenMVS mesh: {} vertices, {} faces",
        reference.num_vertices(),
        reference.num_faces()
    );
    let density = 2000.0;
    let ours = sherd_mvs::area_samples(&mesh, density);
    let theirs = sherd_mvs::area_samples(&reference, density);
    let scores = sherd_mvs::evaluate_clouds(&ours, &theirs, &[0.02, 0.05])?;
    for s in &scores {
        println!(
            "surface vs OpenMVS mesh tau {:.2}: accuracy {:.3} completeness {:.3} F {:.3}",
            s.tau, s.accuracy, s.completeness, s.f_score
        );
    }
    let to_cloud = sherd_mvs::evaluate_clouds(&ours, &cloud.positions, &[0.02, 0.05])?;
    for s in &to_cloud {
        println!(
            "surface vs input cloud  tau {:.2}: accuracy {:.3} completeness {:.3} F {:.3}",
            s.tau, s.accuracy, s.completeness, s.f_score
        );
    }
    if let Some(out) = args.get(4).filter(|o| o.as_str() != "-") {
        sherd_raster::io::write_mesh(out, &mesh)?;
        println!("wrote {out}");
    }
    Ok(())
}
