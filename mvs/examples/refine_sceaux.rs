//! Refines OpenMVS ReconstructMesh's Sceaux mesh (`scene_dense_mesh.ply`) from the undistorted
//! COLMAP images and compares the surface, before and after, with OpenMVS's refined mesh
//! (`scene_dense_mesh_refine_texture.ply`, RefineMesh + TextureMesh): both sampled uniformly by
//! area, accuracy / completeness / F at 0.01, 0.02 and 0.05 scene units. Prints the time beside
//! OpenMVS RefineMesh's stored 266 s (2 threads).
//!
//! `RAYON_NUM_THREADS=2 cargo run --release -p sherd-mvs --example refine_sceaux -- [MESH.ply] [OUT.ply]`
//! (environment: REFINE_SCALES, REFINE_ITERATIONS, REFINE_SMOOTHNESS, REFINE_DAMPING,
//! REFINE_SEARCH_PIXELS, REFINE_MAX_MOVE_EDGES, REFINE_MIN_SCORE, REFINE_PATCH_RADIUS,
//! REFINE_MAX_VIEWS override those options)

use std::time::Instant;

use sherd_mvs::refine::{refine_mesh_controlled, RefineOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let oracles = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/oracles/sceaux_castle"
    );
    let openmvs = format!("{oracles}/openmvs-2.3.0");
    let undistorted = format!("{oracles}/colmap-3.8-undistorted");
    let mesh_path = args
        .get(1)
        .cloned()
        .unwrap_or(format!("{openmvs}/scene_dense_mesh.ply"));
    let mesh = sherd_raster::io::read_mesh(&mesh_path)?;
    let reference =
        sherd_raster::io::read_mesh(format!("{openmvs}/scene_dense_mesh_refine_texture.ply"))?;
    let scene = sherd_mvs::read_scene(std::path::Path::new(&format!("{undistorted}/sparse")))?;
    let env = |name: &str| std::env::var(name).ok().and_then(|s| s.parse::<f64>().ok());
    let d = RefineOptions::default();
    let options = RefineOptions {
        scales: env("REFINE_SCALES").map_or(d.scales, |v| v as u32),
        iterations: env("REFINE_ITERATIONS").map_or(d.iterations, |v| v as u32),
        smoothness: env("REFINE_SMOOTHNESS").unwrap_or(d.smoothness),
        damping: env("REFINE_DAMPING").unwrap_or(d.damping),
        search_pixels: env("REFINE_SEARCH_PIXELS").unwrap_or(d.search_pixels),
        max_move_edges: env("REFINE_MAX_MOVE_EDGES").unwrap_or(d.max_move_edges),
        min_score: env("REFINE_MIN_SCORE").unwrap_or(d.min_score),
        patch_radius: env("REFINE_PATCH_RADIUS").map_or(d.patch_radius, |v| v as u32),
        max_views: env("REFINE_MAX_VIEWS").map_or(d.max_views, |v| v as u32),
        ..d
    };
    println!(
        "threads {}, {} views, mesh {} ({} vertices, {} faces), options {options:?}",
        rayon::current_num_threads(),
        scene.views.len(),
        mesh_path,
        mesh.num_vertices(),
        mesh.num_faces()
    );
    let image_dir = std::path::PathBuf::from(format!("{undistorted}/images"));
    let source = sherd_mvs::FolderImages::for_refine(&scene, &image_dir, None, &options);
    let start = Instant::now();
    let (refined, report) = refine_mesh_controlled(
        &mesh,
        &scene,
        &source,
        &options,
        &sherd_io::Control::default(),
    )?;
    let seconds = start.elapsed().as_secs_f64();
    for it in &report.iterations {
        println!(
            "level {}: scored {} confident {} mean NCC {:.4} mean move {:.2e}",
            it.level, it.scored_vertices, it.confident_vertices, it.mean_score, it.mean_move
        );
    }
    println!(
        "refine {seconds:.1} s (load {:.1}, visibility {:.1}, search {:.1}), images {:.0} MB; \
         OpenMVS RefineMesh 266 s (stored, 2 threads): ratio {:.3}",
        report.load_time.as_secs_f64(),
        report.visibility_time.as_secs_f64(),
        report.search_time.as_secs_f64(),
        report.image_bytes as f64 / 1e6,
        seconds / 266.0
    );
    if let Some(out) = args.get(2) {
        sherd_raster::io::write_mesh(out, &refined)?;
    }
    let density = 2000.0;
    let theirs = sherd_mvs::area_samples(&reference, density);
    for (name, m) in [("before", &mesh), ("after", &refined)] {
        let ours = sherd_mvs::area_samples(m, density);
        let scores = sherd_mvs::evaluate_clouds(&ours, &theirs, &[0.01, 0.02, 0.05])?;
        for s in &scores {
            println!(
                "{name}: vs OpenMVS refined mesh tau {:.2}: accuracy {:.4} completeness {:.4} F {:.4}",
                s.tau, s.accuracy, s.completeness, s.f_score
            );
        }
    }
    Ok(())
}
