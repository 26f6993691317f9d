//! Times one PatchMatch run (one Sceaux reference view, its 5 sources, half-size images,
//! random start) on the calling thread: `cargo run --release -p sherd-mvs --example pm_bench -- [ITERATIONS]`.
//! Use with `perf stat` to read CPU time on a shared machine.

use std::path::Path;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let base = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/oracles/sceaux_castle/colmap-3.8-undistorted"
    ));
    let iterations: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let scene = sherd_mvs::read_scene(&base.join("sparse"))?;
    let options = sherd_mvs::DensifyOptions::default();
    let images = sherd_mvs::load_images(&scene, &base.join("images"), None, &options)?;
    let views: Vec<_> = scene
        .views
        .iter()
        .zip(&images)
        .map(|(v, i)| v.resized(i.width, i.height))
        .collect();
    let r = 5;
    let sources = sherd_mvs::select_sources(&scene, r, &options.view_selection);
    let range = sherd_mvs::depth_range_from_points(&scene, r).ok_or("no depth range")?;
    let input = sherd_mvs::StereoInput {
        reference: &views[r],
        reference_image: &images[r],
        sources: sources
            .iter()
            .map(|&s| (&views[s], &images[s], None))
            .collect(),
        depth_range: range,
        init: None,
    };
    let t = Instant::now();
    let map = sherd_mvs::patch_match(&input, &options.patch_match, iterations, false, 0);
    let s = t.elapsed().as_secs_f64();
    let good = map.cost.iter().filter(|c| **c < 0.5).count();
    println!(
        "{}x{} px, {} sources, {iterations} iterations: {s:.2} s wall, {} px with cost < 0.5",
        map.width,
        map.height,
        sources.len(),
        good
    );
    Ok(())
}
