//! Densifies Middlebury templeSparseRing with its ground-truth cameras and reports the share
//! of fused points inside the published bounding box expanded by 5 % per side; then meshes
//! the cloud (screened Poisson: the defaults and variants, see TEMPLE_MESH below) and measures
//! how the mesh covers the temple: in
//! every view, the mesh's ray-cast silhouette against the temple's pixels (the white plaster
//! on a dark cloth: grey level >= 70), as coverage (temple pixels the mesh covers), precision
//! (mesh pixels on the temple) and IoU; and the share of mesh area inside the box + 5 %.
//!
//! `cargo run --release -p sherd-mvs --example temple_eval [-- THREADS [OUT.ply]]`
//! (TEMPLE_CLOUD=OUT.ply meshes a cloud written before instead of densifying)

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
    // TEMPLE_CLOUD=cloud.ply: mesh a cloud this example wrote before (OUT.ply) instead of
    // densifying again (the meshing comparisons take seconds, densification minutes).
    let (cloud, views) = match std::env::var("TEMPLE_CLOUD") {
        Ok(path) => {
            println!("cloud read from {path}");
            (
                sherd_raster::io::ply::read_point_cloud(&path)?,
                scene.views.len(),
            )
        }
        Err(_) => {
            let dense = sherd_mvs::densify(&scene, dir, None, &options)?;
            (dense.cloud, dense.views.len())
        }
    };
    let seconds = t0.elapsed().as_secs_f64();
    if let Some(out) = args.get(2) {
        sherd_raster::io::ply::write_point_cloud_ply(
            Path::new(out),
            &cloud,
            sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
        )?;
    }
    let margin = (hi - lo) * 0.05;
    let (elo, ehi) = (lo - margin, hi + margin);
    let inside = cloud
        .positions
        .iter()
        .filter(|p| (0..3).all(|k| (p[k] as f64) >= elo[k] && (p[k] as f64) <= ehi[k]))
        .count();
    println!(
        "{views} views, {} points in {seconds:.1} s; inside the box + 5 %: {inside} ({:.2} %)",
        cloud.len(),
        100.0 * inside as f64 / cloud.len().max(1) as f64
    );

    // The defaults, the former ones (fixed 2-cell trim, all components), the adaptive trim
    // with all components, a coarser grid and a looser fixed trim (all components).
    // TEMPLE_MESH=DEPTH:CELLS:SPACINGS[:KEEP[:MIN_FACES[:SHARE]]],... replaces the list (a
    // missing field is 0).
    let list = std::env::var("TEMPLE_MESH")
        .unwrap_or_else(|_| "8:2:2:0:0:0.05,8:2:0,8:2:2,7:2:0,8:4:0".into());
    let mut configs = Vec::new();
    for item in list.split(',') {
        let v: Vec<f64> = item
            .split(':')
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("TEMPLE_MESH item {item}: {e}"))?;
        // Optional: keep only KEEP of the largest components (0: all), drop those of fewer than
        // MIN_FACES faces or SHARE of the largest's.
        let (depth, max_cells, trim_spacings, keep, min_faces, share) = match v[..] {
            [d, c, s] => (d, c, s, 0.0, 0.0, 0.0),
            [d, c, s, k] => (d, c, s, k, 0.0, 0.0),
            [d, c, s, k, m] => (d, c, s, k, m, 0.0),
            [d, c, s, k, m, r] => (d, c, s, k, m, r),
            _ => {
                return Err(format!(
                "TEMPLE_MESH item {item}: expected DEPTH:CELLS:SPACINGS[:KEEP[:MIN_FACES[:SHARE]]]"
            )
                .into())
            }
        };
        let keep = (keep >= 1.0).then_some(keep as usize);
        configs.push(sherd_mvs::mesh::MeshOptions {
            depth: depth as u32,
            trim: sherd_mvs::mesh::Trim::Distance { max_cells },
            trim_spacings,
            keep_largest_components: keep,
            min_component_faces: min_faces as usize,
            min_component_share: share,
            ..Default::default()
        });
    }
    for mesh_options in &configs {
        mesh_coverage(&rec, dir, &cloud, mesh_options, (elo, ehi))?;
    }
    Ok(())
}

/// Meshes `cloud` and prints how the mesh covers the temple (see the module's comment).
fn mesh_coverage(
    rec: &sherd_sfm::model::Reconstruction,
    dir: &Path,
    cloud: &sherd_raster::io::ply::PointCloud,
    mesh_options: &sherd_mvs::mesh::MeshOptions,
    (elo, ehi): (Vector3<f64>, Vector3<f64>),
) -> Result<(), Box<dyn std::error::Error>> {
    let t0 = Instant::now();
    let mesh = sherd_mvs::mesh::reconstruct_surface(cloud, mesh_options)?;
    let mesh_seconds = t0.elapsed().as_secs_f64();
    let inside_point = |p: &Vector3<f64>| (0..3).all(|k| p[k] >= elo[k] && p[k] <= ehi[k]);
    let (mut area, mut area_inside) = (0.0, 0.0);
    for f in &mesh.faces {
        let v = |i: u32| mesh.positions[i as usize].coords.cast::<f64>();
        let (a, b, c) = (v(f[0]), v(f[1]), v(f[2]));
        let da = 0.5 * (b - a).cross(&(c - a)).norm();
        area += da;
        if inside_point(&((a + b + c) / 3.0)) {
            area_inside += da;
        }
    }
    let caster = sherd_raster::raycast::RayCaster::new(&mesh)?;
    let (mut covered, mut temple, mut silhouette) = (0usize, 0usize, 0usize);
    let mut per_view_iou = Vec::new();
    for image in rec.images.values() {
        let camera = &rec.cameras[&image.camera_id].camera;
        let view = sherd_raster::raycast::PerspectiveView::new(camera, image.cam_from_world)?;
        let mask = caster.mask(&view, 0);
        let grey = image::open(dir.join(&image.name))?.to_luma8();
        let (mut c, mut t, mut s) = (0usize, 0usize, 0usize);
        for (m, g) in mask.data.iter().zip(grey.as_raw()) {
            let on_temple = *g >= 70;
            let on_mesh = *m > 0;
            c += (on_temple && on_mesh) as usize;
            t += on_temple as usize;
            s += on_mesh as usize;
        }
        per_view_iou.push(c as f64 / (t + s - c).max(1) as f64);
        // TEMPLE_OVERLAY_DIR: red = temple only, green = mesh only, white = both.
        if let Ok(dir) = std::env::var("TEMPLE_OVERLAY_DIR") {
            let overlay = image::RgbImage::from_fn(grey.width(), grey.height(), |x, y| {
                let i = (y * grey.width() + x) as usize;
                let (t, m) = (grey.as_raw()[i] >= 70, mask.data[i] > 0);
                let g = grey.as_raw()[i] / 3;
                image::Rgb(match (t, m) {
                    (true, true) => [255, 255, 255],
                    (true, false) => [255, g, g],
                    (false, true) => [g, 255, g],
                    (false, false) => [g, g, g],
                })
            });
            overlay.save(Path::new(&dir).join(&image.name))?;
        }
        covered += c;
        temple += t;
        silhouette += s;
    }
    let min_iou = per_view_iou.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "mesh (depth {}, trim {:?}, spacings {}, components {:?}, min faces {}, share {}): {} faces in {mesh_seconds:.1} s; area inside the box + 5 %: {:.2} %; silhouettes over {} views: coverage {:.2} %, precision {:.2} %, IoU {:.3} (worst view {min_iou:.3})",
        mesh_options.depth,
        mesh_options.trim,
        mesh_options.trim_spacings,
        mesh_options.keep_largest_components,
        mesh_options.min_component_faces,
        mesh_options.min_component_share,
        mesh.faces.len(),
        100.0 * area_inside / area.max(f64::MIN_POSITIVE),
        per_view_iou.len(),
        100.0 * covered as f64 / temple.max(1) as f64,
        100.0 * covered as f64 / silhouette.max(1) as f64,
        covered as f64 / (temple + silhouette - covered).max(1) as f64,
    );
    Ok(())
}
