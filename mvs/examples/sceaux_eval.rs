//! Densifies Sceaux castle from exactly OpenMVS's inputs (the undistorted COLMAP 3.8 model)
//! and compares the fused cloud with OpenMVS 2.3.0's `scene_dense.ply`.
//!
//! `cargo run --release -p sherd-mvs --example sceaux_eval [-- THREADS [OUT.ply]]`

use std::path::Path;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared"));
    let base = shared.join("oracles/sceaux_castle");
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;
    let t0 = Instant::now();
    let scene = sherd_mvs::read_scene(&base.join("colmap-3.8-undistorted/sparse"))?;
    let mut options = sherd_mvs::DensifyOptions::default();
    // Experiment knobs: SCEAUX_PM="coarse_iterations,iterations,geometric_iterations,num_sources".
    if let Ok(spec) = std::env::var("SCEAUX_PM") {
        let v: Vec<u32> = spec.split(',').filter_map(|s| s.parse().ok()).collect();
        if let [c, i, g, n] = v.as_slice() {
            options.coarse_iterations = *c;
            options.patch_match.iterations = *i;
            options.patch_match.geometric_iterations = *g;
            options.view_selection.num_sources = *n as usize;
        }
    }
    // SCEAUX_WINDOW=grid|sparse: the matching window (default: densify's).
    if let Some(w) = std::env::var("SCEAUX_WINDOW")
        .ok()
        .and_then(|s| sherd_mvs::WindowPattern::from_name(&s))
    {
        options.patch_match.window_pattern = w;
    }
    if let Some(r) = std::env::var("SCEAUX_RADIUS")
        .ok()
        .and_then(|s| s.parse::<u32>().ok())
    {
        options.patch_match.window_radius = r;
    }
    let mut scene = scene;
    // SCEAUX_MAX_VIEWS=k densifies only the first k views (for timing experiments).
    if let Some(k) = std::env::var("SCEAUX_MAX_VIEWS")
        .ok()
        .and_then(|s| s.parse::<usize>().ok())
    {
        scene.views.truncate(k);
        for p in &mut scene.points {
            p.views.retain(|&v| (v as usize) < k);
        }
    }
    println!("options: {options:?}");
    let dense = sherd_mvs::densify(
        &scene,
        &base.join("colmap-3.8-undistorted/images"),
        None,
        &options,
    )?;
    let densify_s = t0.elapsed().as_secs_f64();
    if let Some(out) = args.get(2) {
        sherd_raster::io::ply::write_point_cloud_ply(
            Path::new(out),
            &dense.cloud,
            sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
        )?;
    }
    let reference =
        sherd_raster::io::ply::read_point_cloud(base.join("openmvs-2.3.0/scene_dense.ply"))?;
    let scores =
        sherd_mvs::evaluate_clouds(&dense.cloud.positions, &reference.positions, &[0.02, 0.05])?;
    println!("threads {threads}: densify {densify_s:.1} s (OpenMVS DensifyPointCloud 245.8 s: ratio {:.3})", densify_s / 245.8);
    println!(
        "our points {}, OpenMVS points {}",
        dense.cloud.len(),
        reference.len()
    );
    for s in scores {
        println!(
            "tau {:.2}: accuracy {:.4} completeness {:.4} F {:.4}",
            s.tau, s.accuracy, s.completeness, s.f_score
        );
    }
    Ok(())
}
