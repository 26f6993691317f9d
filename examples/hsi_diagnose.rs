//! Where does the demo's HSI camera error come from? Reads a finished `sherd demo -o DIR` and
//! compares, in the truth's frame (the photos' similarity alignment, as the demo's check):
//! the HSI pose of the SfM model and of stage 09, and PnP + refinement of the HSI image's
//! observations against three sets of 3D points: the model's (aligned), the tracks
//! re-triangulated from our photo poses without the HSI observation, and the tracks
//! re-triangulated with the TRUE photo cameras (what the HSI keypoints alone allow).
//!
//! ```text
//! DEMO="8 27 2064" cargo run --release --example hsi_diagnose -- DEMO_DIR [PEAK_FACTORS]
//! ```

use std::collections::HashMap;
use std::path::PathBuf;

use nalgebra::{Point2, Point3, Vector2, Vector3};
use sherd::demo::{demo_artefact_spec, CapturePreset, DemoOptions};
use sherd::pipeline::run::hsi_register::{refine_in_model, GuidedOptions};
use sherd::raster::{Camera, Rigid3, Sim3};
use sherd::sfm::ba::{estimate_and_refine_absolute_pose, PoseRefinementOptions};
use sherd::sfm::estimators::AbsolutePoseOptions;
use sherd::sfm::geometry::triangulation::{refine_point, triangulate_multi_view};
use sherd::sfm::model::read_model;
use sherd::synthetic::turntable_views;

fn main() -> anyhow::Result<()> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/hsi/demo".into()),
    );
    // The demo's scene options when it was not run at its defaults: DEMO="8 27 2064" (rings,
    // views per ring, photo width).
    let mut demo = DemoOptions::new(&dir);
    if let Ok(v) = std::env::var("DEMO") {
        let n: Vec<u32> = v
            .split_whitespace()
            .filter_map(|x| x.parse().ok())
            .collect();
        if let [e, a, w] = n[..] {
            (demo.elevations, demo.azimuths, demo.width) = (Some(e), Some(a), Some(w));
        }
    }
    // A capture preset instead: CAPTURE=d53 or CAPTURE=12mp (DIR/run a `sherd run` output,
    // DIR/artefact the capture).
    demo.capture = match std::env::var("CAPTURE").as_deref() {
        Ok("d53") => Some(CapturePreset::D53),
        Ok("12mp") => Some(CapturePreset::Turntable12Mp),
        _ => None,
    };
    let spec = demo_artefact_spec(&demo);
    let views = turntable_views(&spec.scene.turntable)?;
    let hsi_truth = spec.hsi.view("hsi")?;
    let true_pose: HashMap<String, (Rigid3, Camera)> = views
        .iter()
        .map(|v| (stem(&v.name), (v.cam_from_world, v.camera.clone())))
        .collect();
    let ours = read_model(&dir.join("run/02_sparse/model"))?;
    // Similarity: our photo centres onto the true ones (least squares, as `compare`).
    let (mut src, mut dst) = (Vec::new(), Vec::new());
    for im in ours.images.values().filter(|i| i.registered) {
        if let Some((p, _)) = true_pose.get(&stem(&im.name)) {
            src.push(im.cam_from_world.centre());
            dst.push(p.centre());
        }
    }
    let a = Sim3::umeyama(&src, &dst, true).expect("alignment");
    println!("photos aligned: {}, scale {:.5}", src.len(), a.scale);
    let rot_err = |pose_in_model: &Rigid3| {
        let aligned = a.transform_rigid(pose_in_model);
        sherd::raster::pose::rotation_angle(&aligned.rotation, &hsi_truth.cam_from_world.rotation)
            .to_degrees()
    };
    let size = spec
        .scene
        .textured_mesh()?
        .0
        .bounds()
        .map(|(lo, hi)| (hi - lo).map(|v| v as f64).max())
        .unwrap_or(1.0);
    let centre_err = |pose_in_model: &Rigid3| {
        let aligned = a.transform_rigid(pose_in_model);
        (aligned.centre() - hsi_truth.centre_in_world()).norm() / size
    };
    let hsi = ours
        .images
        .values()
        .find(|i| i.name == "hsi_rgb.png" && i.registered)
        .expect("HSI image registered");
    let hsi_cam = &ours.cameras[&hsi.camera_id].camera;
    println!(
        "HSI camera in model: {} {:?} (truth {:?})",
        hsi_cam.model.name(),
        hsi_cam.params,
        hsi_truth.camera.params
    );
    println!(
        "SfM HSI pose: rotation error {:.4} deg, centre error {:.3} % of size",
        rot_err(&hsi.cam_from_world),
        100.0 * centre_err(&hsi.cam_from_world)
    );
    // Guided registration on this model and mesh, with options from the arguments:
    // peak threshold factors (comma-separated; the other options at their defaults).
    let factors: Vec<f64> = std::env::args()
        .nth(2)
        .map(|s| s.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_default();
    let mesh_path = dir.join("run/06_mesh/mesh.ply");
    if !factors.is_empty() && mesh_path.is_file() {
        let mesh = sherd::raster::io::read_mesh(&mesh_path)?;
        let mut photos: Vec<PathBuf> = std::fs::read_dir(dir.join("artefact/images"))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        photos.sort();
        for f in factors {
            let mut opts = GuidedOptions {
                hsi_peak_threshold_factor: f,
                ..GuidedOptions::default()
            };
            // Overrides for experiments: GUIDED="photos=12 ratio=0.95 radius=6 views=2".
            for kv in std::env::var("GUIDED")
                .unwrap_or_default()
                .split_whitespace()
            {
                let Some((k, v)) = kv.split_once('=') else {
                    continue;
                };
                let x: f64 = v.parse()?;
                match k {
                    "photos" => opts.photos = x as usize,
                    "ratio" => opts.max_ratio = x as f32,
                    "distance" => opts.max_distance = x as f32,
                    "radius" => opts.radius_hsi_px = x,
                    "views" => opts.min_views = x as usize,
                    "photo_error" => opts.max_photo_error_px = x,
                    "angle" => opts.max_view_angle_deg = x,
                    "gate" => opts.gates_px = vec![4.0, 2.0, x],
                    "weight" => opts.scale_weighting = x != 0.0,
                    "patches" if x == 0.0 => opts.patches = None,
                    "ncc" => opts.patches.iter_mut().for_each(|p| p.min_ncc = x),
                    "half" => opts
                        .patches
                        .iter_mut()
                        .for_each(|p| p.half_size = x as usize),
                    "cell" => opts.patches.iter_mut().for_each(|p| p.cell_px = x),
                    "contrast" => opts.patches.iter_mut().for_each(|p| p.min_contrast = x),
                    _ => anyhow::bail!("unknown GUIDED key {k}"),
                }
            }
            let start = std::time::Instant::now();
            let r = refine_in_model(
                &ours,
                "hsi_rgb.png",
                &dir.join("run/01_pseudo_rgb/hsi_rgb.png"),
                &photos,
                &mesh,
                &opts,
            )?;
            match &r {
                Some((r, _)) => println!(
                    "guided, peak factor {f}: keypoints {} on mesh {} triangulated {} inliers {} \
                     rms {:.3} px; rotation error {:.4} deg, centre error {:.3} % ({:.1} s)",
                    r.keypoints,
                    r.on_mesh,
                    r.triangulated,
                    r.inliers,
                    r.rms_px_after,
                    rot_err(&r.cam_from_world),
                    100.0 * centre_err(&r.cam_from_world),
                    start.elapsed().as_secs_f64()
                ),
                None => println!("guided, peak factor {f}: too few correspondences"),
            }
            if let Some(p) = r.as_ref().and_then(|(r, _)| r.patches.as_ref()) {
                let err: Vec<f64> = p
                    .correspondences
                    .iter()
                    .filter_map(|(px, x)| {
                        let xt = a.transform_point(&Point3::from(*x));
                        let in_cam = hsi_truth.cam_from_world.transform_point(&xt);
                        hsi_truth
                            .camera
                            .project(&in_cam.coords)
                            .map(|q| (q.coords - px).norm_squared())
                    })
                    .collect();
                println!(
                    "  patches: candidates {} matched {} inliers {} rms {:.3} px (at the true pose {:.3} px)",
                    p.candidates,
                    p.matched,
                    p.inliers,
                    p.rms_px,
                    (err.iter().sum::<f64>() / err.len().max(1) as f64).sqrt()
                );
            }
            // Residuals of the inliers at the TRUE pose, by keypoint scale.
            if let Some((r, _)) = &r {
                let mut bins = [(0.0, 0usize); 5];
                for (px, x, scale) in &r.correspondences {
                    let xt = a.transform_point(&Point3::from(*x));
                    let in_cam = hsi_truth.cam_from_world.transform_point(&xt);
                    if let Some(q) = hsi_truth.camera.project(&in_cam.coords) {
                        let b = match *scale {
                            s if s < 2.0 => 0,
                            s if s < 3.0 => 1,
                            s if s < 5.0 => 2,
                            s if s < 8.0 => 3,
                            _ => 4,
                        };
                        bins[b].0 += (q.coords - px).norm_squared();
                        bins[b].1 += 1;
                    }
                }
                let text: Vec<String> = ["<2", "2-3", "3-5", "5-8", ">8"]
                    .iter()
                    .zip(&bins)
                    .map(|(l, (s, n))| {
                        format!("{l}: {n} at {:.2}", (s / (*n).max(1) as f64).sqrt())
                    })
                    .collect();
                println!("  rms px at the true pose by scale: {}", text.join(", "));
            }
        }
    }
    if let Ok(m) = read_model(&dir.join("run/08_hsi_camera/colmap")) {
        if let Some(i) = m.images.values().next() {
            println!(
                "stage 09 HSI pose: rotation error {:.4} deg, centre error {:.3} % of size",
                rot_err(&i.cam_from_world),
                100.0 * centre_err(&i.cam_from_world)
            );
        }
    }
    // The HSI image's tracks.
    let mut obs = Vec::new(); // (hsi pixel, model point, ours-retriangulated, true-retriangulated)
    let mut shift = Vector3::zeros();
    for p2 in &hsi.points2d {
        let Some(pid) = p2.point3d_id else { continue };
        let point = &ours.points3d[&pid];
        let mut mine = (Vec::new(), Vec::new());
        let mut truth = (Vec::new(), Vec::new());
        for e in &point.track {
            let im = &ours.images[&e.image_id];
            if im.id == hsi.id {
                continue;
            }
            let xy = im.points2d[e.point2d_idx as usize].xy;
            let cam = &ours.cameras[&im.camera_id].camera;
            mine.0.push(im.cam_from_world.to_matrix3x4());
            mine.1.push(cam.cam_from_img(xy).coords);
            if let Some((tp, tc)) = true_pose.get(&stem(&im.name)) {
                truth.0.push(tp.to_matrix3x4());
                truth.1.push(tc.cam_from_img(xy).coords);
            }
        }
        let tri = |(p, x): &(Vec<_>, Vec<Vector2<f64>>)| {
            triangulate_multi_view(p, x).map(|v| refine_point(p, x, &v, 10))
        };
        let (Some(m), Some(t)) = (tri(&mine), tri(&truth)) else {
            continue;
        };
        shift += a.transform_point(&point.xyz).coords - t;
        obs.push((p2.xy.coords, point.xyz.coords, m, t));
    }
    let n = obs.len();
    println!(
        "HSI tracks: {n}; mean (aligned model point - true-triangulated) {:?} ({:.3} % of size)",
        (shift / n as f64).as_slice(),
        100.0 * (shift / n as f64).norm() / size
    );
    // HSI observations against the true camera and true-triangulated points.
    let mut signed = Vector2::zeros();
    let mut sq = 0.0;
    for (px, _, _, t) in &obs {
        let q = hsi_truth
            .camera
            .project(
                &hsi_truth
                    .cam_from_world
                    .transform_point(&Point3::from(*t))
                    .coords,
            )
            .unwrap_or(Point2::origin());
        let d = px - q.coords;
        signed += d;
        sq += d.norm_squared();
    }
    println!(
        "HSI obs vs true camera, true-triangulated points: rms {:.3} px, mean signed {:?}",
        (sq / n as f64).sqrt(),
        (signed / n as f64).as_slice()
    );
    let pixels: Vec<Vector2<f64>> = obs.iter().map(|o| o.0).collect();
    let pnp = |points: &[Vector3<f64>], camera: &Camera| {
        estimate_and_refine_absolute_pose(
            camera,
            &pixels,
            points,
            &AbsolutePoseOptions::default(),
            &PoseRefinementOptions::default(),
        )
        .ok()
        .flatten()
    };
    // In the truth frame directly.
    let true_pts: Vec<Vector3<f64>> = obs.iter().map(|o| o.3).collect();
    if let Some(r) = pnp(&true_pts, &hsi_truth.camera) {
        let e = sherd::raster::pose::rotation_angle(
            &r.cam_from_world.rotation,
            &hsi_truth.cam_from_world.rotation,
        )
        .to_degrees();
        let c = (r.cam_from_world.centre() - hsi_truth.centre_in_world()).norm() / size;
        println!(
            "PnP on true-triangulated points (truth frame): rotation {e:.4} deg, centre {:.3} %, inliers {}",
            100.0 * c,
            r.num_inliers
        );
    }
    for (what, pts) in [
        ("model points", obs.iter().map(|o| o.1).collect::<Vec<_>>()),
        (
            "points re-triangulated from our photos",
            obs.iter().map(|o| o.2).collect(),
        ),
    ] {
        if let Some(r) = pnp(&pts, hsi_cam) {
            println!(
                "PnP on {what} (model frame): rotation {:.4} deg, centre {:.3} %, inliers {}",
                rot_err(&r.cam_from_world),
                100.0 * centre_err(&r.cam_from_world),
                r.num_inliers
            );
        }
    }
    Ok(())
}

/// A photo's name without its extension (the captures write JPEG, the scene names PNG).
fn stem(name: &str) -> String {
    name.rsplit_once('.').map_or(name, |(s, _)| s).to_string()
}
