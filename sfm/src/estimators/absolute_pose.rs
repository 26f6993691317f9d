//! Absolute pose: LO-RANSAC over P3P with EPnP as the local estimator, optional focal length
//! search (COLMAP's sampled focal factors). The non-linear refinement that usually follows is
//! `ba::pose_refinement` (`estimate_and_refine_absolute_pose` does both).
//!
//! Layer: estimators. It imports the geometry layer (camera models) and the estimators beside
//! it; never the bundle adjuster, the mapper or the database.

use super::epnp::EpnpEstimator;
use super::error::{Estimation, EstimatorError};
use super::p3p::P3pEstimator;
use super::ransac::{lo_ransac, RansacOptions};
use crate::geometry::camera_model::unproject;
use nalgebra::{Matrix3x4, Rotation3, UnitQuaternion, Vector2, Vector3};
use sherd_geometry::{Camera, Rigid3};

/// Options (COLMAP's `AbsolutePoseEstimationOptions` defaults: 12 px, confidence 0.99999).
#[derive(Debug, Clone)]
pub struct AbsolutePoseOptions {
    /// `max_error` is in pixels; it is converted to normalised units with the focal length.
    pub ransac: RansacOptions,
    /// Search the focal length (factors 0.1..10 of the given one, log-spaced).
    pub estimate_focal_length: bool,
    /// Focal lengths tried when estimating it.
    pub num_focal_length_samples: usize,
    /// Smallest focal length tried, relative to the given one.
    pub min_focal_length_ratio: f64,
    /// Largest focal length tried, relative to the given one.
    pub max_focal_length_ratio: f64,
}

impl Default for AbsolutePoseOptions {
    fn default() -> Self {
        Self {
            ransac: RansacOptions {
                max_error: 12.0,
                min_inlier_ratio: 0.1,
                confidence: 0.99999,
                max_num_trials: 10_000,
                ..Default::default()
            },
            estimate_focal_length: false,
            num_focal_length_samples: 30,
            min_focal_length_ratio: 0.1,
            max_focal_length_ratio: 10.0,
        }
    }
}

/// An estimated pose.
#[derive(Debug, Clone)]
pub struct AbsolutePoseResult {
    /// The estimated pose.
    pub cam_from_world: Rigid3,
    /// The camera, with the focal length updated if it was estimated.
    pub camera: Camera,
    /// Number of inliers.
    pub num_inliers: usize,
    /// Inlier flag per correspondence.
    pub inlier_mask: Vec<bool>,
    /// RANSAC trials run.
    pub num_trials: usize,
}

pub(crate) fn rigid_from_matrix(m: &Matrix3x4<f64>) -> Rigid3 {
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    Rigid3 {
        rotation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r)),
        translation: Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
    }
}

/// Estimates `cam_from_world` from 2D pixels and their 3D points. `Ok(None)` if RANSAC finds no
/// model; errors for an unsupported camera.
pub fn estimate_absolute_pose(
    camera: &Camera,
    pixels: &[Vector2<f64>],
    points_in_world: &[Vector3<f64>],
    options: &AbsolutePoseOptions,
) -> Result<Option<AbsolutePoseResult>, EstimatorError> {
    const ESTIMATION: Estimation = Estimation::AbsolutePose;
    ESTIMATION.check_camera(camera, "camera")?;
    ESTIMATION.check_ransac(&options.ransac)?;
    if pixels.len() != points_in_world.len() {
        return Err(EstimatorError::CorrespondenceCount {
            estimation: ESTIMATION,
            first: pixels.len(),
            second: points_in_world.len(),
        });
    }
    let focal_ids = camera.model.focal_indices();
    let focal = focal_ids.iter().map(|&i| camera.params[i]).sum::<f64>() / focal_ids.len() as f64;
    let factors: Vec<f64> = if options.estimate_focal_length && options.num_focal_length_samples > 1
    {
        let (lo, hi) = (
            options.min_focal_length_ratio.ln(),
            options.max_focal_length_ratio.ln(),
        );
        let n = options.num_focal_length_samples;
        (0..n)
            .map(|i| (lo + (hi - lo) * i as f64 / (n - 1) as f64).exp())
            .collect()
    } else {
        vec![1.0]
    };
    let mut best: Option<(usize, Camera, super::ransac::RansacReport<Matrix3x4<f64>>)> = None;
    for factor in factors {
        let mut scaled = camera.clone();
        for &i in focal_ids {
            scaled.params[i] *= factor;
        }
        let normalized: Vec<Vector2<f64>> = pixels
            .iter()
            .map(|p| unproject(scaled.model, &scaled.params, p))
            .collect();
        let mut ransac = options.ransac.clone();
        ransac.max_error = options.ransac.max_error / (focal * factor);
        let report = lo_ransac(
            &P3pEstimator,
            Some(&EpnpEstimator),
            &normalized,
            points_in_world,
            &ransac,
        );
        if report.success
            && best
                .as_ref()
                .is_none_or(|(n, _, _)| report.num_inliers > *n)
        {
            best = Some((report.num_inliers, scaled, report));
        }
    }
    let Some((_, camera_out, report)) = best else {
        return Ok(None);
    };
    let Some(model) = report.model.as_ref() else {
        return Ok(None);
    };
    let cam_from_world = rigid_from_matrix(model);
    Ok(Some(AbsolutePoseResult {
        cam_from_world,
        camera: camera_out,
        num_inliers: report.num_inliers,
        inlier_mask: report.inlier_mask,
        num_trials: report.num_trials,
    }))
}
