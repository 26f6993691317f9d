//! Two-view and absolute-pose solvers, RANSAC and triangulation on synthetic problems with
//! known truth (noise and outliers from sherd_synth::correspondences).

use nalgebra::{Matrix3, Matrix3x4, Point3, Vector2, Vector3};
use sherd_geometry::Rigid3;
use sherd_sfm::ba::{estimate_and_refine_absolute_pose, PoseRefinementOptions};
use sherd_sfm::estimators::epnp::epnp;
use sherd_sfm::estimators::p3p::p3p;
use sherd_sfm::estimators::ransac::{compute_num_trials, lo_ransac, RansacOptions};
use sherd_sfm::estimators::two_view::{EssentialFivePoint, HomographyDlt};
use sherd_sfm::estimators::{
    estimate_two_view_geometry, AbsolutePoseOptions, TwoViewConfig, TwoViewGeometry,
    TwoViewGeometryOptions,
};
use sherd_sfm::geometry::essential::{essential_from_pose, sampson_error_squared};
use sherd_sfm::geometry::homography::transfer_error_squared;
use sherd_sfm::geometry::relative_pose::pose_from_essential;
use sherd_sfm::geometry::triangulation::{
    projection_matrix, refine_point, reprojection_error_squared,
};
use sherd_sfm::geometry::{
    essential_five_point, fundamental_eight_point, fundamental_seven_point, homography_dlt,
    triangulate_multi_view, triangulate_two_view,
};
use sherd_sift::FeatureMatch;
use sherd_synth::correspondences::{
    absolute_pose, two_view, AbsolutePoseOptions as SynthPoseOptions, TwoViewOptions, TwoViewScene,
};

/// Two-view geometry of correspondences `pixels1[i] <-> pixels2[i]` (one match each).
fn verify_correspondences(
    camera1: &sherd_geometry::Camera,
    pixels1: &[Vector2<f64>],
    camera2: &sherd_geometry::Camera,
    pixels2: &[Vector2<f64>],
    calibrated: bool,
    options: &TwoViewGeometryOptions,
) -> Result<TwoViewGeometry, sherd_sfm::estimators::EstimatorError> {
    assert_eq!(pixels1.len(), pixels2.len());
    let matches: Vec<FeatureMatch> = (0..pixels1.len() as u32)
        .map(|i| FeatureMatch { idx1: i, idx2: i })
        .collect();
    estimate_two_view_geometry(
        camera1, pixels1, camera2, pixels2, &matches, calibrated, options,
    )
}

fn clean(options: TwoViewOptions) -> TwoViewOptions {
    TwoViewOptions {
        noise_px: 0.0,
        outlier_ratio: 0.0,
        ..options
    }
}

/// Distance between two matrices up to scale and sign (both normalised).
fn projective_distance(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let (a, b) = (a / a.norm(), b / b.norm());
    (a - b).norm().min((a + b).norm())
}

fn rotation_error_deg(a: &Rigid3, b: &Rigid3) -> f64 {
    a.rotation.angle_to(&b.rotation).to_degrees()
}

fn angle_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    (a.dot(b) / (a.norm() * b.norm()))
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn five_point_recovers_true_essential_matrix() {
    for seed in 0..5 {
        let sample = two_view(&clean(TwoViewOptions {
            num_points: 5,
            seed,
            ..Default::default()
        }));
        let truth = essential_from_pose(&sample.cam2_from_cam1);
        let solutions = essential_five_point(&sample.normalized1, &sample.normalized2);
        assert!(!solutions.is_empty() && solutions.len() <= 10);
        let best = solutions
            .iter()
            .map(|e| projective_distance(e, &truth))
            .fold(f64::MAX, f64::min);
        assert!(best < 1e-6, "seed {seed}: closest solution {best}");
        for e in &solutions {
            for (a, b) in sample.normalized1.iter().zip(&sample.normalized2) {
                assert!(sampson_error_squared(e, a, b) < 1e-16);
            }
            // Essential: two equal singular values and one zero.
            let s = e.svd(false, false).singular_values;
            let mut s: Vec<f64> = s.iter().copied().collect();
            s.sort_by(|a, b| b.total_cmp(a));
            assert!((s[0] - s[1]).abs() < 1e-6 && s[2] < 1e-6, "{s:?}");
        }
    }
}

#[test]
fn essential_lo_ransac_and_cheirality_recover_pose() {
    let sample = two_view(&TwoViewOptions {
        num_points: 300,
        noise_px: 0.5,
        outlier_ratio: 0.3,
        seed: 7,
        ..Default::default()
    });
    let options = RansacOptions {
        max_error: 2.0 / 1000.0,
        confidence: 0.999,
        ..Default::default()
    };
    let report = lo_ransac(
        &EssentialFivePoint,
        Some(&EssentialFivePoint),
        &sample.normalized1,
        &sample.normalized2,
        &options,
    );
    assert!(report.success);
    let true_inliers = sample.is_outlier.iter().filter(|o| !**o).count();
    let found_true = report
        .inlier_mask
        .iter()
        .zip(&sample.is_outlier)
        .filter(|(m, o)| **m && !**o)
        .count();
    assert!(
        found_true as f64 >= 0.95 * true_inliers as f64,
        "{found_true} of {true_inliers}"
    );
    // Outliers drawn uniformly can fall near their epipolar line by chance: allow a few.
    assert!(report.num_inliers - found_true <= 10);
    let e = report.model.unwrap();
    let (x1, x2): (Vec<_>, Vec<_>) = report
        .inlier_mask
        .iter()
        .enumerate()
        .filter(|(_, m)| **m)
        .map(|(i, _)| (sample.normalized1[i], sample.normalized2[i]))
        .unzip();
    let pose = pose_from_essential(&e, &x1, &x2).unwrap();
    assert!(pose.points_in_cam1.len() as f64 > 0.95 * x1.len() as f64);
    let rot = rotation_error_deg(&pose.cam2_from_cam1, &sample.cam2_from_cam1);
    let dir = angle_deg(
        &pose.cam2_from_cam1.translation,
        &sample.cam2_from_cam1.translation,
    );
    assert!(rot < 0.2, "rotation error {rot} deg");
    assert!(dir < 2.0, "baseline direction error {dir} deg");
    // Adaptive stopping: far fewer trials than the cap for a 70% inlier ratio.
    assert!(report.num_trials < 200, "{} trials", report.num_trials);
}

#[test]
fn fundamental_solvers_fit_exact_correspondences() {
    let sample = two_view(&clean(TwoViewOptions {
        num_points: 100,
        seed: 3,
        ..Default::default()
    }));
    let k = Matrix3::new(1000.0, 0.0, 640.0, 0.0, 1000.0, 480.0, 0.0, 0.0, 1.0);
    let k_inv = k.try_inverse().unwrap();
    let truth = k_inv.transpose() * essential_from_pose(&sample.cam2_from_cam1) * k_inv;
    let f8 = fundamental_eight_point(&sample.pixels1, &sample.pixels2);
    assert_eq!(f8.len(), 1);
    assert!(projective_distance(&f8[0], &truth) < 1e-6);
    let f7 = fundamental_seven_point(&sample.pixels1[..7], &sample.pixels2[..7]);
    assert!(!f7.is_empty() && f7.len() <= 3);
    let best = f7
        .iter()
        .map(|f| projective_distance(f, &truth))
        .fold(f64::MAX, f64::min);
    assert!(best < 1e-6, "seven-point closest {best}");
    for f in &f7 {
        assert!(f.determinant().abs() < 1e-9 * f.norm().powi(3));
    }
    for (a, b) in sample.pixels1.iter().zip(&sample.pixels2) {
        assert!(sampson_error_squared(&f8[0], a, b) < 1e-12);
    }
}

#[test]
fn homography_dlt_and_ransac_on_a_plane() {
    let sample = two_view(&clean(TwoViewOptions {
        num_points: 60,
        scene: TwoViewScene::Planar,
        seed: 4,
        ..Default::default()
    }));
    let h = homography_dlt(&sample.pixels1, &sample.pixels2).unwrap();
    for (a, b) in sample.pixels1.iter().zip(&sample.pixels2) {
        assert!(transfer_error_squared(&h, a, b) < 1e-12);
    }
    let noisy = two_view(&TwoViewOptions {
        num_points: 200,
        scene: TwoViewScene::Planar,
        noise_px: 0.5,
        outlier_ratio: 0.4,
        seed: 4,
        ..Default::default()
    });
    let report = lo_ransac(
        &HomographyDlt,
        Some(&HomographyDlt),
        &noisy.pixels1,
        &noisy.pixels2,
        &RansacOptions::default(),
    );
    let model = report.model.unwrap();
    // The estimate transfers the clean correspondences within the noise level.
    let rms = (sample
        .pixels1
        .iter()
        .zip(&sample.pixels2)
        .map(|(a, b)| transfer_error_squared(&model, a, b))
        .sum::<f64>()
        / sample.pixels1.len() as f64)
        .sqrt();
    assert!(rms < 1.0, "rms transfer {rms} px");
    let wrong = report
        .inlier_mask
        .iter()
        .zip(&noisy.is_outlier)
        .filter(|(m, o)| **m && **o)
        .count();
    assert!(wrong <= 5, "{wrong} outliers accepted");
}

#[test]
fn triangulation_linear_and_refined() {
    let sample = two_view(&clean(TwoViewOptions {
        num_points: 50,
        seed: 5,
        ..Default::default()
    }));
    let p1 = Matrix3x4::identity();
    let p2 = projection_matrix(&sample.cam2_from_cam1);
    for i in 0..50 {
        let x =
            triangulate_two_view(&p1, &p2, &sample.normalized1[i], &sample.normalized2[i]).unwrap();
        assert!((x - sample.points_in_cam1[i]).norm() < 1e-8 * x.norm());
    }
    // Three views with noise: refinement never increases the reprojection error.
    let third = Rigid3 {
        rotation: nalgebra::UnitQuaternion::from_euler_angles(0.05, -0.1, 0.02),
        translation: Vector3::new(-1.0, 0.2, 0.1),
    };
    let p3 = projection_matrix(&third);
    let mut rng_state = 1u64;
    let mut noise = || {
        rng_state = rng_state.wrapping_mul(6364136223846793005).wrapping_add(1);
        ((rng_state >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 2e-3
    };
    for i in 0..50 {
        let truth = sample.points_in_cam1[i];
        let cams = [p1, p2, p3];
        let obs: Vec<Vector2<f64>> = cams
            .iter()
            .map(|p| {
                let q = p * truth.push(1.0);
                Vector2::new(q.x / q.z + noise(), q.y / q.z + noise())
            })
            .collect();
        let linear = triangulate_multi_view(&cams, &obs).unwrap();
        let refined = refine_point(&cams, &obs, &linear, 10);
        let err = |x: &Vector3<f64>| -> f64 {
            cams.iter()
                .zip(&obs)
                .map(|(p, o)| reprojection_error_squared(p, o, x))
                .sum()
        };
        assert!(err(&refined) <= err(&linear) + 1e-18);
        assert!((refined - truth).norm() < 0.05 * truth.norm());
    }
}

#[test]
fn two_view_classification_follows_colmap_rules() {
    let options = TwoViewGeometryOptions {
        compute_relative_pose: true,
        ..Default::default()
    };
    let general = two_view(&TwoViewOptions {
        seed: 11,
        ..Default::default()
    });
    let cam = &general.camera;
    let g = verify_correspondences(cam, &general.pixels1, cam, &general.pixels2, true, &options)
        .unwrap();
    assert_eq!(g.config, TwoViewConfig::Calibrated);
    assert_eq!(g.config.code(), 2);
    let pose = g.cam2_from_cam1.unwrap();
    assert!(rotation_error_deg(&pose, &general.cam2_from_cam1) < 0.3);
    assert!(angle_deg(&pose.translation, &general.cam2_from_cam1.translation) < 3.0);
    assert!(g.tri_angle.unwrap() > 0.01);
    let u = verify_correspondences(
        cam,
        &general.pixels1,
        cam,
        &general.pixels2,
        false,
        &options,
    )
    .unwrap();
    assert_eq!(u.config, TwoViewConfig::Uncalibrated);

    let planar = two_view(&TwoViewOptions {
        scene: TwoViewScene::Planar,
        seed: 12,
        ..Default::default()
    });
    let p =
        verify_correspondences(cam, &planar.pixels1, cam, &planar.pixels2, true, &options).unwrap();
    assert_eq!(p.config, TwoViewConfig::Planar);
    let pose = p.cam2_from_cam1.unwrap();
    assert!(rotation_error_deg(&pose, &planar.cam2_from_cam1) < 0.5);
    let no_pose = TwoViewGeometryOptions::default();
    let p =
        verify_correspondences(cam, &planar.pixels1, cam, &planar.pixels2, true, &no_pose).unwrap();
    assert_eq!(p.config, TwoViewConfig::PlanarOrPanoramic);

    let rotation = two_view(&TwoViewOptions {
        scene: TwoViewScene::PureRotation,
        seed: 13,
        ..Default::default()
    });
    let r = verify_correspondences(
        cam,
        &rotation.pixels1,
        cam,
        &rotation.pixels2,
        true,
        &options,
    )
    .unwrap();
    assert_eq!(r.config, TwoViewConfig::Panoramic);
    assert!(rotation_error_deg(&r.cam2_from_cam1.unwrap(), &rotation.cam2_from_cam1) < 0.3);

    let few = verify_correspondences(
        cam,
        &general.pixels1[..10],
        cam,
        &general.pixels2[..10],
        true,
        &options,
    )
    .unwrap();
    assert_eq!(few.config, TwoViewConfig::Degenerate);

    // Pure outliers: no model reaches 15 inliers.
    let junk = two_view(&TwoViewOptions {
        outlier_ratio: 1.0,
        num_points: 40,
        seed: 14,
        ..Default::default()
    });
    let d = verify_correspondences(cam, &junk.pixels1, cam, &junk.pixels2, true, &options).unwrap();
    assert_eq!(d.config, TwoViewConfig::Degenerate);
}

#[test]
fn watermark_translation_is_detected() {
    // Matches on the image border that all move by the same 2D offset.
    let cam = sherd_synth::correspondences::simple_pinhole(1000.0, 1280, 960);
    let mut a = Vec::new();
    let mut b = Vec::new();
    for i in 0..60 {
        let p = Vector2::new(20.0 + (i % 10) as f64 * 7.0, 30.0 + (i / 10) as f64 * 9.0);
        a.push(p);
        b.push(p + Vector2::new(3.0, -2.0));
    }
    let g = verify_correspondences(&cam, &a, &cam, &b, true, &TwoViewGeometryOptions::default())
        .unwrap();
    assert_eq!(g.config, TwoViewConfig::Watermark);
}

fn pose_from_matrix(m: &Matrix3x4<f64>) -> Rigid3 {
    let r = nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Rigid3 {
        rotation: nalgebra::UnitQuaternion::from_rotation_matrix(&r),
        translation: m.column(3).into_owned(),
    }
}

fn centre(pose: &Rigid3) -> Vector3<f64> {
    pose.inverse().transform_point(&Point3::origin()).coords
}

#[test]
fn p3p_and_epnp_recover_exact_poses() {
    for seed in 0..10 {
        let sample = absolute_pose(&SynthPoseOptions {
            num_points: 40,
            noise_px: 0.0,
            outlier_ratio: 0.0,
            seed,
            ..Default::default()
        });
        let solutions = p3p(&sample.normalized[..3], &sample.points_in_world[..3]);
        assert!(!solutions.is_empty() && solutions.len() <= 4, "seed {seed}");
        let best = solutions
            .iter()
            .map(|m| {
                let p = pose_from_matrix(m);
                rotation_error_deg(&p, &sample.cam_from_world)
                    + (centre(&p) - centre(&sample.cam_from_world)).norm()
            })
            .fold(f64::MAX, f64::min);
        assert!(best < 1e-6, "seed {seed}: p3p error {best}");
        let m = epnp(&sample.normalized, &sample.points_in_world).unwrap();
        let p = pose_from_matrix(&m);
        assert!(
            rotation_error_deg(&p, &sample.cam_from_world) < 1e-6,
            "seed {seed}"
        );
        assert!((centre(&p) - centre(&sample.cam_from_world)).norm() < 1e-6);
    }
}

#[test]
fn absolute_pose_ransac_with_outliers_and_unknown_focal() {
    let sample = absolute_pose(&SynthPoseOptions {
        num_points: 200,
        noise_px: 0.5,
        outlier_ratio: 0.3,
        seed: 21,
        ..Default::default()
    });
    let result = estimate_and_refine_absolute_pose(
        &sample.camera,
        &sample.pixels,
        &sample.points_in_world,
        &AbsolutePoseOptions::default(),
        &PoseRefinementOptions::default(),
    )
    .unwrap()
    .unwrap();
    let rot = rotation_error_deg(&result.cam_from_world, &sample.cam_from_world);
    let pos = (centre(&result.cam_from_world) - centre(&sample.cam_from_world)).norm();
    assert!(rot < 0.1, "rotation error {rot} deg");
    assert!(pos < 0.02, "centre error {pos}");
    let true_inliers = sample.is_outlier.iter().filter(|o| !**o).count();
    assert!(result.num_inliers >= true_inliers);
    assert!(result.num_inliers <= true_inliers + 15);

    // Focal length 30% off: the sampled search plus refinement recovers it.
    let mut camera = sample.camera.clone();
    camera.params[0] *= 0.7;
    let options = AbsolutePoseOptions {
        estimate_focal_length: true,
        ..Default::default()
    };
    let result = estimate_and_refine_absolute_pose(
        &camera,
        &sample.pixels,
        &sample.points_in_world,
        &options,
        &PoseRefinementOptions::default(),
    )
    .unwrap()
    .unwrap();
    let focal_error = (result.camera.params[0] - 1000.0).abs() / 1000.0;
    assert!(focal_error < 0.01, "focal error {focal_error}");
    let rot = rotation_error_deg(&result.cam_from_world, &sample.cam_from_world);
    assert!(rot < 0.2, "rotation error {rot} deg");
}

#[test]
fn adaptive_trial_count_matches_formula() {
    // ln(1 - 0.99) / ln(1 - 0.5^5) * 3 = -4.60517 / -0.0317487 * 3 = 435.15 -> 436.
    assert_eq!(compute_num_trials(50, 100, 5, 0.99, 3.0), 436);
    assert_eq!(compute_num_trials(100, 100, 5, 0.99, 3.0), 1);
    assert_eq!(compute_num_trials(0, 100, 5, 0.99, 3.0), usize::MAX);
}
