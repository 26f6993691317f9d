//! How precisely can the demo's HSI camera pose be recovered from N 2D-3D correspondences with
//! keypoint noise of a given rms? Points are true surface points seen by the true HSI camera
//! (rays through random object pixels onto the true mesh); pixels get Gaussian noise; the pose
//! is estimated by LO-RANSAC P3P + refinement, as the mapper registers an image.
//!
//! ```text
//! cargo run --release --example hsi_pose_noise -- [TRIALS]
//! ```
//! Prints the rms / median / p90 rotation error (deg) and centre error (of object size) for
//! N in {222, 444, 888} and noise in {0.3, 0.61} px (rms of the 2-D error).

use nalgebra::{Point3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd::demo::{demo_artefact_spec, DemoOptions};
use sherd::raster::raycast::RayCaster;
use sherd::sfm::ba::{estimate_and_refine_absolute_pose, PoseRefinementOptions};
use sherd::sfm::estimators::absolute_pose::AbsolutePoseOptions;

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn main() -> anyhow::Result<()> {
    let trials: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let spec = demo_artefact_spec(&DemoOptions::new("/tmp/unused"));
    let (mesh, _) = spec.scene.textured_mesh()?;
    let size = mesh
        .bounds()
        .map(|(lo, hi)| (hi - lo).map(|v| v as f64).max())
        .unwrap_or(1.0);
    let view = spec.hsi.view("hsi")?;
    let caster = RayCaster::new(&mesh)?;
    let centre = view.centre_in_world();
    let world_from_cam = view.cam_from_world.inverse();
    // Every object pixel's surface point.
    let (w, h) = (view.camera.width, view.camera.height);
    let mut surface: Vec<(Vector2<f64>, Vector3<f64>)> = Vec::new();
    for r in (0..h).step_by(2) {
        for c in (0..w).step_by(2) {
            let px = nalgebra::Point2::new(c as f64 + 0.5, r as f64 + 0.5);
            let ray_in_cam = view.camera.cam_from_img(px).coords.push(1.0);
            let dir = world_from_cam.rotation * ray_in_cam;
            if let Some(hit) = caster.closest_hit(&centre, &dir, 0.0, f64::INFINITY) {
                let x: Point3<f64> = centre + dir * hit.t;
                surface.push((px.coords, x.coords));
            }
        }
    }
    let depths: Vec<f64> = surface
        .iter()
        .map(|(_, x)| view.cam_from_world.transform_point(&Point3::from(*x)).z)
        .collect();
    let (dmin, dmax) = depths
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &d| (a.min(d), b.max(d)));
    println!(
        "HSI {}x{} f {:.1} px; {} object pixels (of {}), depth {:.4}..{:.4} (object size {:.4})",
        w,
        h,
        view.camera.params[0],
        surface.len() * 4,
        w * h,
        dmin,
        dmax,
        size
    );
    println!(
        "{:>5} {:>8} {:>10} {:>10} {:>10} {:>12}",
        "N", "noise", "rot rms", "rot med", "rot p90", "centre rms"
    );
    let options = AbsolutePoseOptions::default();
    for &noise in &[0.3, 0.61] {
        for &n in &[222usize, 444, 888] {
            let mut rng = ChaCha8Rng::seed_from_u64(7);
            let mut rot = Vec::new();
            let mut cen = Vec::new();
            for _ in 0..trials {
                let mut pixels = Vec::with_capacity(n);
                let mut points = Vec::with_capacity(n);
                for _ in 0..n {
                    let (px, x) = surface[rng.random_range(0..surface.len())];
                    // Per-axis sigma so that the rms of the 2-D error is `noise`.
                    let s = noise / 2f64.sqrt();
                    let true_px = view
                        .camera
                        .project(&view.cam_from_world.transform_point(&Point3::from(x)).coords)
                        .map(|p| p.coords)
                        .unwrap_or(px);
                    pixels.push(true_px + Vector2::new(normal(&mut rng), normal(&mut rng)) * s);
                    points.push(x);
                }
                let Some(est) = estimate_and_refine_absolute_pose(
                    &view.camera,
                    &pixels,
                    &points,
                    &options,
                    &PoseRefinementOptions::default(),
                )?
                else {
                    continue;
                };
                rot.push(
                    sherd::raster::pose::rotation_angle(
                        &est.cam_from_world.rotation,
                        &view.cam_from_world.rotation,
                    )
                    .to_degrees(),
                );
                let c = Point3::from(est.cam_from_world.inverse().translation);
                cen.push((c - centre).norm() / size);
            }
            let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
            let mut sorted = rot.clone();
            sorted.sort_by(f64::total_cmp);
            let q = |f: f64| sorted[((sorted.len() - 1) as f64 * f) as usize];
            println!(
                "{:>5} {:>8.2} {:>10.4} {:>10.4} {:>10.4} {:>11.3}%",
                n,
                noise,
                rms(&rot),
                q(0.5),
                q(0.9),
                100.0 * rms(&cen)
            );
        }
    }
    Ok(())
}
