//! Densifies Sceaux castle (OpenMVS's inputs, half-size depth maps) without and with
//! coarse-mesh masks and prints the time saved and the points outside the object removed.
//! The object is the crop box of the masks (estimated robustly from the sparse points, or
//! MASK_BBOX=x0,y0,z0,x1,y1,z1); "outside" counts fused points outside that box.
//!
//! `cargo run --release -p sherd-mvs --example masks_sceaux [-- THREADS [DILATE_PX]]`

use std::path::Path;
use std::time::Instant;

use sherd_mvs::masks::{coarse_masks_of_model, write_masks, MaskOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared"));
    let base = shared.join("oracles/sceaux_castle/colmap-3.8-undistorted");
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let dilate: u32 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(20);
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;
    let rec = sherd_sfm::model::read_model(&base.join("sparse"))?;
    let scene = sherd_mvs::Scene::from_reconstruction(&rec)?;
    let mut options = MaskOptions {
        dilate_px: dilate,
        ..Default::default()
    };
    if let Ok(spec) = std::env::var("MASK_BBOX") {
        let v: Vec<f64> = spec.split(',').filter_map(|s| s.parse().ok()).collect();
        if let [a, b, c, d, e, f] = v.as_slice() {
            options.bbox = Some(([*a, *b, *c], [*d, *e, *f]));
        }
    }
    let t0 = Instant::now();
    let masks = coarse_masks_of_model(&rec, &options)?;
    let tmp = tempfile::tempdir()?;
    write_masks(tmp.path(), &masks.masks)?;
    let mask_s = t0.elapsed().as_secs_f64();
    let coverage: f64 = masks
        .masks
        .iter()
        .map(|(_, m)| m.count() as f64 / (m.width * m.height) as f64)
        .sum::<f64>()
        / masks.masks.len() as f64;
    println!(
        "masks: box {:?}, {} of {} sparse points kept, {:.0} % of the pixels on average, {mask_s:.1} s",
        masks.bbox, masks.points_kept, masks.points_total, 100.0 * coverage
    );
    let (lo, hi) = masks.bbox;
    let outside = |cloud: &sherd_mvs::PointCloud| {
        cloud
            .positions
            .iter()
            .filter(|p| !(0..3).all(|k| (p[k] as f64) >= lo[k] && (p[k] as f64) <= hi[k]))
            .count()
    };
    let densify_options = sherd_mvs::DensifyOptions::default();
    let images = base.join("images");
    let t1 = Instant::now();
    let plain = sherd_mvs::densify(&scene, &images, None, &densify_options)?;
    let plain_s = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let masked = sherd_mvs::densify(&scene, &images, Some(tmp.path()), &densify_options)?;
    let masked_s = t2.elapsed().as_secs_f64();
    let (po, mo) = (outside(&plain.cloud), outside(&masked.cloud));
    println!(
        "no masks:   {:>8} points, {po:>7} outside the box, {plain_s:.1} s",
        plain.cloud.len()
    );
    println!(
        "with masks: {:>8} points, {mo:>7} outside the box, {masked_s:.1} s (+ {mask_s:.1} s for the masks)",
        masked.cloud.len()
    );
    println!(
        "time saved {:.1} % (densify only), {:.1} % with mask making; outside points removed {:.1} %; inside points kept {:.1} %",
        100.0 * (1.0 - masked_s / plain_s),
        100.0 * (1.0 - (masked_s + mask_s) / plain_s),
        100.0 * (1.0 - mo as f64 / po.max(1) as f64),
        100.0 * (masked.cloud.len() - mo) as f64 / (plain.cloud.len() - po).max(1) as f64
    );
    Ok(())
}
