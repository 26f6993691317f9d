//! Bundle adjustment scaling on synthetic grid scenes of 50, 500 and 2,000 cameras: time per
//! LM iteration, per-phase times and convergence, for the automatic solver choice (dense /
//! sparse Cholesky / PCG). Also writes the 50-camera problem as BAL and reads it back.
//!
//! `cargo bench -p sherd-sfm --bench ba_scaling` (set `SHERD_BA_SIZES=50,500` to choose sizes,
//! `SHERD_BA_SOLVER=dense|sparse|pcg` to force a solver).

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_sfm::ba::bal::{read_bal, write_bal};
use sherd_sfm::ba::{
    solve_bundle, BundleObservation, BundleOptions, BundleProblem, LinearSolverKind,
};
use sherd_synth::correspondences::{bundle_scene, BundleSceneOptions};
use std::time::Instant;

fn problem(num_images: usize) -> (BundleProblem, BundleProblem) {
    let scene = bundle_scene(&BundleSceneOptions {
        num_images,
        points_per_image: 100,
        noise_px: 0.5,
        seed: num_images as u64,
        ..Default::default()
    });
    let truth = BundleProblem {
        cameras: scene.cameras.clone(),
        poses: scene.cam_from_world.clone(),
        points: scene.points_in_world.clone(),
        observations: scene
            .observations
            .iter()
            .map(|o| BundleObservation {
                camera: scene.image_camera[o.image],
                pose: o.image,
                point: o.point,
                pixel: o.pixel,
            })
            .collect(),
    };
    let mut start = truth.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut n = || rng.random_range(-1.0..1.0);
    for pose in start.poses.iter_mut().skip(2) {
        pose.rotation =
            UnitQuaternion::from_scaled_axis(Vector3::new(n(), n(), n()) * 0.002) * pose.rotation;
        pose.translation += Vector3::new(n(), n(), n()) * 0.01;
    }
    for p in start.points.iter_mut() {
        *p += Vector3::new(n(), n(), n()) * 0.01;
    }
    (truth, start)
}

fn main() {
    let sizes: Vec<usize> = std::env::var("SHERD_BA_SIZES")
        .ok()
        .map(|s| s.split(',').filter_map(|v| v.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![50, 500, 2000]);
    println!(
        "{:>6} {:>8} {:>9} {:>7} {:>6} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8}",
        "images",
        "points",
        "obs",
        "solver",
        "iters",
        "total_s",
        "s/iter",
        "jac_s",
        "schur_s",
        "solve_s",
        "update_s",
        "err0_px",
        "err_px"
    );
    for &n in &sizes {
        let (truth, mut start) = problem(n);
        let err0 = start.mean_reprojection_error();
        let linear_solver = match std::env::var("SHERD_BA_SOLVER").as_deref() {
            Ok("dense") => LinearSolverKind::DenseCholesky,
            Ok("sparse") => LinearSolverKind::SparseCholesky,
            Ok("pcg") => LinearSolverKind::ConjugateGradients,
            _ => LinearSolverKind::Auto,
        };
        let mut options = BundleOptions {
            linear_solver,
            ..Default::default()
        };
        options.fix_gauge(&truth, 0, 1);
        let t = Instant::now();
        let summary = match solve_bundle(&mut start, &options) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("{n} images: {e}");
                continue;
            }
        };
        let total = t.elapsed().as_secs_f64();
        let iterations = summary.iterations.len().max(1);
        println!(
            "{:>6} {:>8} {:>9} {:>7} {:>6} {:>10.3} {:>10.4} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>8.3} {:>8.3}",
            n,
            start.points.len(),
            start.observations.len(),
            format!("{:?}", summary.linear_solver).chars().take(7).collect::<String>(),
            iterations,
            total,
            total / iterations as f64,
            summary.times.jacobian.as_secs_f64(),
            summary.times.schur.as_secs_f64(),
            summary.times.solve.as_secs_f64(),
            summary.times.update.as_secs_f64(),
            err0,
            start.mean_reprojection_error(),
        );
        println!(
            "        convergence: cost {:.4e} -> {:.4e}, {} accepted steps, {:?}; truth error {:.3} px",
            summary.initial_cost,
            summary.final_cost,
            summary.num_successful_steps,
            summary.termination,
            truth.mean_reprojection_error()
        );
        if n == sizes[0] {
            let dir = std::env::temp_dir().join(format!("sherd-ba-bench-{}", std::process::id()));
            if std::fs::create_dir_all(&dir).is_ok() {
                let path = dir.join(format!("synthetic-{n}.bal"));
                let round_trip = write_bal(&truth, &path).and_then(|_| read_bal(&path));
                match round_trip {
                    Ok(read) => println!(
                        "        BAL {}: {} cameras, {} points, {} observations, mean error {:.3} px",
                        path.display(),
                        read.poses.len(),
                        read.points.len(),
                        read.observations.len(),
                        read.mean_reprojection_error()
                    ),
                    Err(e) => eprintln!("BAL round trip failed: {e}"),
                }
            }
        }
    }
}
