//! Bundle adjustment on synthetic scenes with known truth: convergence to the noise level,
//! agreement of the three linear solvers, robust losses, constant parameters, BAL round trip.

use nalgebra::{Point3, UnitQuaternion, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_geometry::CameraModelId;
use sherd_sfm::ba::bal::{read_bal, write_bal};
use sherd_sfm::ba::{
    solve_bundle, BundleObservation, BundleOptions, BundleProblem, LinearSolverKind, LossFunction,
    Termination,
};
use sherd_synth::correspondences::{bundle_scene, BundleScene, BundleSceneOptions};

fn problem_from(scene: &BundleScene) -> BundleProblem {
    BundleProblem {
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
    }
}

fn perturb(problem: &mut BundleProblem, seed: u64, skip_poses: &[usize]) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut n = || rng.random_range(-1.0..1.0);
    for (i, pose) in problem.poses.iter_mut().enumerate() {
        if skip_poses.contains(&i) {
            continue;
        }
        let d = Vector3::new(n(), n(), n()) * 0.01;
        pose.rotation = UnitQuaternion::from_scaled_axis(d) * pose.rotation;
        pose.translation += Vector3::new(n(), n(), n()) * 0.05;
    }
    for p in problem.points.iter_mut() {
        *p += Vector3::new(n(), n(), n()) * 0.05;
    }
    for c in problem.cameras.iter_mut() {
        c.params[0] *= 1.0 + 0.02 * n();
    }
}

fn centre(pose: &sherd_geometry::Rigid3) -> Vector3<f64> {
    pose.inverse().transform_point(&Point3::origin()).coords
}

fn scene(num_images: usize, seed: u64) -> BundleScene {
    bundle_scene(&BundleSceneOptions {
        num_images,
        points_per_image: 120,
        noise_px: 0.5,
        seed,
        ..Default::default()
    })
}

#[test]
fn converges_to_noise_level_and_truth() {
    let scene = scene(25, 1);
    let truth = problem_from(&scene);
    let mut problem = truth.clone();
    let mut options = BundleOptions::default();
    options.fix_gauge(&truth, 0, 1);
    // The gauge poses stay at their true values, so the result is comparable to the truth.
    perturb(&mut problem, 2, &[0]);
    problem.poses[1] = truth.poses[1];
    let before = problem.mean_reprojection_error();
    let summary = solve_bundle(&mut problem, &options).unwrap();
    let after = problem.mean_reprojection_error();
    let at_truth = truth.mean_reprojection_error();
    assert!(before > 5.0, "perturbation too small: {before}");
    // At the optimum the error is at most the truth's (which is a feasible point).
    assert!(after <= at_truth + 1e-6, "{after} vs truth {at_truth}");
    // Gaussian noise of 0.5 px: the mean residual norm is about 0.5 sqrt(pi/2) = 0.63.
    assert!(after > 0.45 && after < 0.7, "mean reprojection {after}");
    assert!(summary.final_cost < summary.initial_cost * 1e-3);
    assert!(matches!(
        summary.termination,
        Termination::FunctionTolerance
            | Termination::ParameterTolerance
            | Termination::GradientTolerance
    ));
    assert_eq!(summary.linear_solver, LinearSolverKind::DenseCholesky);
    let worst_centre = problem
        .poses
        .iter()
        .zip(&truth.poses)
        .map(|(a, b)| (centre(a) - centre(b)).norm())
        .fold(0.0, f64::max);
    assert!(
        worst_centre < 0.02,
        "worst camera centre error {worst_centre}"
    );
    let focal_error = (problem.cameras[0].params[0] - truth.cameras[0].params[0]).abs();
    assert!(focal_error < 2.0, "focal error {focal_error} px");
    // The gauge is honoured exactly.
    assert_eq!(problem.poses[0], truth.poses[0]);
    let k = options.constant_pose_coordinates[0].1;
    assert_eq!(
        problem.poses[1].translation[k],
        truth.poses[1].translation[k]
    );
    // Per-phase timers are filled in.
    assert!(summary.times.jacobian.as_nanos() > 0 && summary.times.solve.as_nanos() > 0);
}

/// The bundle adjuster refines every model sherd-geometry projects (one projection for both):
/// from perturbed poses, points and focal lengths it comes back to the noise level, with the
/// distortion parameters free.
#[test]
fn every_supported_camera_model_converges() {
    for &model in CameraModelId::SUPPORTED.iter() {
        let scene = bundle_scene(&BundleSceneOptions {
            num_images: 12,
            points_per_image: 100,
            noise_px: 0.5,
            shared_camera: true,
            model,
            seed: 11,
        });
        assert_eq!(scene.cameras[0].model, model);
        let truth = problem_from(&scene);
        let mut problem = truth.clone();
        let mut options = BundleOptions::default();
        options.fix_gauge(&truth, 0, 1);
        perturb(&mut problem, 12, &[0]);
        problem.poses[1] = truth.poses[1];
        let before = problem.mean_reprojection_error();
        solve_bundle(&mut problem, &options).unwrap();
        let after = problem.mean_reprojection_error();
        let at_truth = truth.mean_reprojection_error();
        assert!(before > 5.0, "{model:?}: perturbation too small: {before}");
        assert!(
            after <= at_truth + 1e-6 && after < 0.7,
            "{model:?}: mean reprojection {after} (truth {at_truth})"
        );
    }
}

#[test]
fn linear_solvers_agree() {
    let scene = bundle_scene(&BundleSceneOptions {
        num_images: 16,
        points_per_image: 80,
        noise_px: 0.5,
        shared_camera: false,
        model: CameraModelId::Radial,
        seed: 5,
    });
    let truth = problem_from(&scene);
    let mut start = truth.clone();
    perturb(&mut start, 6, &[]);
    let mut costs = Vec::new();
    for solver in [
        LinearSolverKind::DenseCholesky,
        LinearSolverKind::SparseCholesky,
        LinearSolverKind::ConjugateGradients,
    ] {
        let mut problem = start.clone();
        let mut options = BundleOptions {
            linear_solver: solver,
            pcg_tolerance: 1e-12,
            max_iterations: 8,
            function_tolerance: 0.0,
            ..Default::default()
        };
        options.fix_gauge(&start, 0, 1);
        let summary = solve_bundle(&mut problem, &options).unwrap();
        assert_eq!(summary.linear_solver, solver);
        costs.push((summary.final_cost, problem));
    }
    let (reference, reference_problem) = &costs[0];
    for (cost, problem) in &costs[1..] {
        assert!(
            (cost - reference).abs() <= 1e-6 * reference,
            "{cost} vs {reference}"
        );
        for (a, b) in problem.points.iter().zip(&reference_problem.points) {
            assert!((a - b).norm() < 1e-5);
        }
    }
}

#[test]
fn robust_loss_resists_gross_outliers() {
    let scene = scene(12, 9);
    let truth = problem_from(&scene);
    let mut corrupted = truth.clone();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for obs in corrupted.observations.iter_mut() {
        if rng.random::<f64>() < 0.05 {
            obs.pixel += Vector2::new(rng.random_range(-80.0..80.0), rng.random_range(-80.0..80.0));
        }
    }
    let mut errors = Vec::new();
    for loss in [LossFunction::Trivial, LossFunction::Cauchy(1.0)] {
        let mut problem = corrupted.clone();
        let mut options = BundleOptions {
            loss,
            ..Default::default()
        };
        options.fix_gauge(&truth, 0, 1);
        solve_bundle(&mut problem, &options).unwrap();
        let error: f64 = problem
            .points
            .iter()
            .zip(&truth.points)
            .map(|(a, b)| (a - b).norm())
            .sum::<f64>()
            / truth.points.len() as f64;
        errors.push(error);
    }
    assert!(
        errors[1] < 0.5 * errors[0],
        "Cauchy {} vs trivial {}",
        errors[1],
        errors[0]
    );
}

#[test]
fn constant_parameters_stay_constant() {
    let scene = scene(9, 3);
    let truth = problem_from(&scene);
    let mut problem = truth.clone();
    perturb(&mut problem, 4, &[]);
    let start = problem.clone();
    let options = BundleOptions {
        constant_poses: vec![2, 5],
        constant_points: vec![0, 7, 11],
        constant_cameras: vec![0],
        max_iterations: 5,
        ..Default::default()
    };
    solve_bundle(&mut problem, &options).unwrap();
    assert_eq!(problem.poses[2], start.poses[2]);
    assert_eq!(problem.poses[5], start.poses[5]);
    for &p in &[0usize, 7, 11] {
        assert_eq!(problem.points[p], start.points[p]);
    }
    assert_eq!(problem.cameras[0].params, start.cameras[0].params);
    assert_ne!(problem.poses[3], start.poses[3]);
}

#[test]
fn invalid_problems_are_rejected() {
    let scene = scene(4, 3);
    let mut problem = problem_from(&scene);
    problem.observations[0].point = problem.points.len();
    let err = solve_bundle(&mut problem, &BundleOptions::default()).unwrap_err();
    assert!(err.to_string().contains("out of range"), "{err}");
    let mut problem = problem_from(&scene);
    // FOV has no projection in sherd-geometry.
    problem.cameras[0].model = CameraModelId::Fov;
    problem.cameras[0].params = vec![1.0; 5];
    let err = solve_bundle(&mut problem, &BundleOptions::default()).unwrap_err();
    assert!(err.to_string().contains("FOV"), "{err}");
    let mut problem = problem_from(&scene);
    problem.cameras[0].params.push(0.0);
    assert!(solve_bundle(&mut problem, &BundleOptions::default()).is_err());
    let options = BundleOptions {
        loss: LossFunction::Huber(-1.0),
        ..Default::default()
    };
    let mut problem = problem_from(&scene);
    assert!(solve_bundle(&mut problem, &options).is_err());
}

#[test]
fn bal_round_trip_preserves_reprojection() {
    let scene = scene(6, 8);
    let problem = problem_from(&scene);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("synthetic.bal");
    write_bal(&problem, &path).unwrap();
    let read = read_bal(&path).unwrap();
    assert_eq!(read.poses.len(), problem.poses.len());
    assert_eq!(read.points.len(), problem.points.len());
    assert_eq!(read.observations.len(), problem.observations.len());
    let a = problem.reprojection_errors();
    let b = read.reprojection_errors();
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    for (p, q) in problem.poses.iter().zip(&read.poses) {
        assert!((centre(p) - centre(q)).norm() < 1e-12);
    }
    // A truncated file names the problem.
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let err = read_bal(&path).unwrap_err().to_string();
    assert!(
        err.contains("synthetic.bal") && err.contains("truncated"),
        "{err}"
    );
}

#[test]
fn sceaux_colmap_model_is_a_bundle_optimum() {
    let rel = "oracles/sceaux_castle/colmap-3.8/images.txt";
    let Some(shared) = sherd_testkit::shared(rel) else {
        return;
    };
    let dir = shared.join("oracles/sceaux_castle/colmap-3.8");
    let mut model = sherd_sfm::model::read_model(&dir).unwrap();
    let original = model.clone();
    let bundle = sherd_sfm::ba::ReconstructionBundle::new(&model).unwrap();
    let before = bundle.problem.mean_reprojection_error();
    // Our projection agrees with the per-point errors COLMAP stored in points3D.txt.
    let (sum, count) = model.points3d.values().fold((0.0, 0usize), |(s, n), p| {
        (s + p.error * p.track.len() as f64, n + p.track.len())
    });
    let stored = sum / count as f64;
    eprintln!("mean reprojection: ours {before:.4} px, COLMAP stored {stored:.4} px");
    assert!(
        (before - stored).abs() < 0.01,
        "ours {before} vs stored {stored}"
    );
    let summary =
        sherd_sfm::ba::adjust_reconstruction(&mut model, &BundleOptions::default()).unwrap();
    let after = sherd_sfm::ba::ReconstructionBundle::new(&model)
        .unwrap()
        .problem
        .mean_reprojection_error();
    assert!(summary.final_cost <= summary.initial_cost);
    eprintln!(
        "after BA: {after:.4} px, {} iterations, {:?}, {:?}",
        summary.iterations.len(),
        summary.termination,
        summary.total_time
    );
    assert!(after <= before + 1e-3, "{after} vs {before}");
    // Starting at COLMAP's optimum, the cameras barely move (1e-3 of the extent is "the same").
    let centres: Vec<_> = original.registered_images().map(|i| i.centre()).collect();
    let extent = sherd_sfm::model::max_pairwise_distance(&centres);
    for image in original.registered_images() {
        let moved = (model.images[&image.id].centre() - image.centre()).norm();
        assert!(
            moved < 1e-3 * extent,
            "{} moved {moved} of {extent}",
            image.name
        );
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    // Enough observations and points for several parallel chunks and Schur parts.
    let scene = bundle_scene(&BundleSceneOptions {
        num_images: 40,
        points_per_image: 400,
        noise_px: 0.5,
        seed: 5,
        ..Default::default()
    });
    let truth = problem_from(&scene);
    let mut start = truth.clone();
    perturb(&mut start, 6, &[0]);
    start.poses[1] = truth.poses[1];
    let mut options = BundleOptions::default();
    options.fix_gauge(&truth, 0, 1);
    assert!(truth.observations.len() > 3 * 2048 && truth.points.len() > 2 * 1024);
    let solve_with = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut problem = start.clone();
        let summary = pool.install(|| solve_bundle(&mut problem, &options).unwrap());
        (problem, summary)
    };
    let (one, s1) = solve_with(1);
    let (three, s3) = solve_with(3);
    // Converged to the noise level: 0.5 x (2 x 0.5^2) per observation expected.
    let noise_cost = 0.25 * truth.observations.len() as f64;
    assert!(
        s1.final_cost < 1.2 * noise_cost && s1.initial_cost > 100.0 * noise_cost,
        "cost {} -> {} (noise level {noise_cost})",
        s1.initial_cost,
        s1.final_cost
    );
    assert_eq!(s1.final_cost.to_bits(), s3.final_cost.to_bits());
    assert_eq!(s1.iterations.len(), s3.iterations.len());
    assert_eq!(one.poses, three.poses);
    assert_eq!(one.points, three.points);
    assert_eq!(one.cameras[0].params, three.cameras[0].params);
}
