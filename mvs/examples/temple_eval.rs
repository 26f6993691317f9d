//! Densifies Middlebury templeSparseRing with its ground-truth cameras and reports the share
//! of fused points inside the published bounding box expanded by 5 % per side.
//!
//! `cargo run --release -p sherd-mvs --example temple_eval [-- THREADS [OUT.ply]]`

use std::path::Path;
use std::time::Instant;

use nalgebra::Vector3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/temple_sparse_ring"
    ));
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;
    let rec = sherd_sfm::model::ground_truth::read_middlebury(&dir.join("templeSR_par.txt"))?;
    let scene = sherd_mvs::Scene::from_reconstruction(&rec)?;
    // README.txt: the tight bounding box of the model.
    let lo = Vector3::new(-0.073568, 0.021728, -0.012445);
    let hi = Vector3::new(0.028855, 0.181892, 0.062736);
    // No sparse points: one depth range covering the box from every camera, with a margin.
    let (mut dmin, mut dmax) = (f64::INFINITY, 0.0f64);
    for view in &scene.views {
        for i in 0..8 {
            let corner = Vector3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            );
            let z = view.point_in_cam(&corner).z;
            dmin = dmin.min(z);
            dmax = dmax.max(z);
        }
    }
    let mut options = sherd_mvs::DensifyOptions {
        depth_range: Some((dmin * 0.8, dmax * 1.2)),
        ..Default::default()
    };
    // The temple stands on a dark, faintly textured cloth outside the published box; a
    // stricter texture floor than the default (1) keeps PatchMatch off it. Measured: 4 -> 96.7 %
    // inside, 6 -> 98.95 %, 8 -> 99.8 % (fewer points). TEMPLE_MIN_TEXTURE overrides.
    options.patch_match.min_texture_std = std::env::var("TEMPLE_MIN_TEXTURE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(7.0);
    println!("min texture std {}", options.patch_match.min_texture_std);
    let t0 = Instant::now();
    let dense = sherd_mvs::densify(&scene, dir, None, &options)?;
    let seconds = t0.elapsed().as_secs_f64();
    if let Some(out) = args.get(2) {
        sherd_raster::io::ply::write_point_cloud_ply(
            Path::new(out),
            &dense.cloud,
            sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
        )?;
    }
    let margin = (hi - lo) * 0.05;
    let (elo, ehi) = (lo - margin, hi + margin);
    let inside = dense
        .cloud
        .positions
        .iter()
        .filter(|p| (0..3).all(|k| (p[k] as f64) >= elo[k] && (p[k] as f64) <= ehi[k]))
        .count();
    println!(
        "{} views, {} points in {seconds:.1} s; inside the box + 5 %: {inside} ({:.2} %)",
        dense.views.len(),
        dense.cloud.len(),
        100.0 * inside as f64 / dense.cloud.len().max(1) as f64
    );
    Ok(())
}
