//! Densifies Strecha fountain-P11 with its ground-truth cameras, depth maps at 1/4 of the
//! 3072x2048 images (768x512), and saves a picture: the fused cloud splatted into view 5.
//!
//! The ground-truth cameras come without points, so COLMAP 3.8's sparse points (oracle model)
//! are brought into the ground-truth frame by the similarity of the camera centres (Umeyama)
//! and drive view selection and depth ranges, as SfM points would.
//!
//! `cargo run --release -p sherd-mvs --example fountain_quarter [-- THREADS OUT_DIR]`

use std::collections::HashMap;
use std::path::Path;
use std::time::Instant;

use nalgebra::Point3;
use sherd_mvs::{Scene, SparsePoint};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let shared = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared"));
    let data = shared.join("data/fountain_p11");
    let args: Vec<String> = std::env::args().collect();
    let threads: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let out_dir =
        Path::new(args.get(2).map(String::as_str).unwrap_or("fountain_out")).to_path_buf();
    std::fs::create_dir_all(&out_dir)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()?;

    let gt = sherd_sfm::model::read_strecha(&data.join("gt_dense_cameras"))?;
    let sfm = sherd_sfm::model::read_model(&shared.join("oracles/fountain_p11/colmap-3.8"))?;
    let mut scene = Scene::from_reconstruction(&gt)?;
    let view_of_name: HashMap<&str, u32> = scene
        .views
        .iter()
        .enumerate()
        .map(|(i, v)| (v.name.as_str(), i as u32))
        .collect();
    let (mut src, mut dst) = (Vec::new(), Vec::new());
    for image in sfm.registered_images() {
        if let Some(&v) = view_of_name.get(image.name.as_str()) {
            src.push(image.centre());
            dst.push(Point3::from(scene.views[v as usize].centre_in_world()));
        }
    }
    let gt_from_sfm = sherd_raster::Sim3::umeyama(&src, &dst, true).ok_or("alignment failed")?;
    scene.points = sfm
        .points3d
        .values()
        .map(|p| {
            let mut views: Vec<u32> = p
                .track
                .iter()
                .filter_map(|t| {
                    view_of_name
                        .get(sfm.images[&t.image_id].name.as_str())
                        .copied()
                })
                .collect();
            views.sort_unstable();
            views.dedup();
            SparsePoint {
                position_in_world: gt_from_sfm.transform_point(&p.xyz).coords,
                views,
            }
        })
        .collect();
    let options = sherd_mvs::DensifyOptions {
        resolution_level: 2,
        ..Default::default()
    };
    let t0 = Instant::now();
    let dense = sherd_mvs::densify(&scene, &data.join("images"), None, &options)?;
    let seconds = t0.elapsed().as_secs_f64();
    let (w, h) = (dense.views[0].camera.width, dense.views[0].camera.height);
    println!(
        "fountain_p11, ground-truth cameras, {} views, depth maps {w}x{h}: {} points in {seconds:.1} s ({threads} threads)",
        dense.views.len(),
        dense.cloud.len()
    );
    sherd_raster::io::ply::write_point_cloud_ply(
        out_dir.join("fountain_dense.ply"),
        &dense.cloud,
        sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
    )?;
    // Splat: every point with its colour into view 5 at full size, nearest depth wins.
    let view = &scene.views[5.min(scene.views.len() - 1)];
    let (vw, vh) = (
        view.camera.width as usize / 2,
        view.camera.height as usize / 2,
    );
    let view = view.resized(vw as u32, vh as u32);
    let mut depth = vec![f64::INFINITY; vw * vh];
    let mut picture = image::RgbImage::new(vw as u32, vh as u32);
    for (p, c) in dense.cloud.positions.iter().zip(&dense.cloud.colors) {
        let Some((u, v, z)) = view.project(&p.cast::<f64>().coords) else {
            continue;
        };
        for (du, dv) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            let (x, y) = ((u - 0.5 + du) as i64, (v - 0.5 + dv) as i64);
            if x < 0 || y < 0 || x >= vw as i64 || y >= vh as i64 {
                continue;
            }
            let i = y as usize * vw + x as usize;
            if z < depth[i] {
                depth[i] = z;
                picture.put_pixel(x as u32, y as u32, image::Rgb([c[0], c[1], c[2]]));
            }
        }
    }
    let covered = depth.iter().filter(|d| d.is_finite()).count();
    let png = out_dir.join(format!("fountain_splat_{}.png", view.name));
    picture.save(&png)?;
    println!(
        "splat of the cloud into {} ({vw}x{vh}): {:.1} % of the pixels covered -> {}",
        view.name,
        100.0 * covered as f64 / (vw * vh) as f64,
        png.display()
    );
    Ok(())
}
