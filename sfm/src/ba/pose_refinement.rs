//! Non-linear refinement of an absolute pose (and optionally the focal length and distortion)
//! on pixel reprojection errors, with COLMAP's Cauchy loss; a one-image bundle adjustment with
//! the points held fixed. Also absolute pose estimation followed by that refinement.
//!
//! Layer: ba. It imports the bundle adjuster beside it and the estimators layer (RANSAC
//! absolute pose); never the mapper or the database.

use super::{
    solve_bundle, BaError, BundleObservation, BundleOptions, BundleProblem, BundleSummary,
    LossFunction,
};
use crate::estimators::{estimate_absolute_pose, AbsolutePoseOptions, AbsolutePoseResult};
use nalgebra::{Vector2, Vector3};
use sherd_geometry::{Camera, Rigid3};

/// Options of [`refine_absolute_pose`] (COLMAP's `AbsolutePoseRefinementOptions` defaults).
#[derive(Debug, Clone)]
pub struct PoseRefinementOptions {
    /// Scale (pixels) of the Cauchy loss.
    pub loss_scale: f64,
    /// Iterations at most.
    pub max_iterations: usize,
    /// Refine the focal length too.
    pub refine_focal_length: bool,
    /// Refine the extra (distortion) parameters too.
    pub refine_extra_params: bool,
}

impl Default for PoseRefinementOptions {
    fn default() -> Self {
        Self {
            loss_scale: 1.0,
            max_iterations: 100,
            refine_focal_length: false,
            refine_extra_params: false,
        }
    }
}

/// Refined pose and camera.
#[derive(Debug, Clone)]
pub struct PoseRefinementResult {
    /// The refined pose.
    pub cam_from_world: Rigid3,
    /// The camera (refined where asked).
    pub camera: Camera,
    /// The solver's summary.
    pub summary: BundleSummary,
}

/// Refines `cam_from_world` on the correspondences flagged in `inlier_mask` (all if empty).
pub fn refine_absolute_pose(
    camera: &Camera,
    cam_from_world: &Rigid3,
    pixels: &[Vector2<f64>],
    points_in_world: &[Vector3<f64>],
    inlier_mask: &[bool],
    options: &PoseRefinementOptions,
) -> Result<PoseRefinementResult, BaError> {
    if pixels.len() != points_in_world.len() {
        return Err(BaError::InvalidProblem(format!(
            "{} pixels for {} points",
            pixels.len(),
            points_in_world.len()
        )));
    }
    let mut problem = BundleProblem {
        cameras: vec![camera.clone()],
        poses: vec![*cam_from_world],
        points: Vec::new(),
        observations: Vec::new(),
    };
    for (i, (pixel, point)) in pixels.iter().zip(points_in_world).enumerate() {
        if !inlier_mask.is_empty() && !inlier_mask.get(i).copied().unwrap_or(false) {
            continue;
        }
        problem.observations.push(BundleObservation {
            camera: 0,
            pose: 0,
            point: problem.points.len(),
            pixel: *pixel,
        });
        problem.points.push(*point);
    }
    let bundle_options = BundleOptions {
        loss: LossFunction::Cauchy(options.loss_scale),
        max_iterations: options.max_iterations,
        refine_focal_length: options.refine_focal_length,
        refine_principal_point: false,
        refine_extra_params: options.refine_extra_params,
        constant_points: (0..problem.points.len()).collect(),
        ..Default::default()
    };
    let summary = solve_bundle(&mut problem, &bundle_options)?;
    Ok(PoseRefinementResult {
        cam_from_world: problem.poses[0],
        camera: problem.cameras.swap_remove(0),
        summary,
    })
}

/// [`estimate_absolute_pose`] (LO-RANSAC, with the focal length search if asked), then
/// [`refine_absolute_pose`] of its pose on its inliers, as COLMAP registers an image. The focal
/// length is refined too when it was searched (`options.estimate_focal_length`), whatever
/// `refinement.refine_focal_length` says. `Ok(None)` if RANSAC finds no model.
pub fn estimate_and_refine_absolute_pose(
    camera: &Camera,
    pixels: &[Vector2<f64>],
    points_in_world: &[Vector3<f64>],
    options: &AbsolutePoseOptions,
    refinement: &PoseRefinementOptions,
) -> Result<Option<AbsolutePoseResult>, BaError> {
    let Some(estimate) = estimate_absolute_pose(camera, pixels, points_in_world, options)? else {
        return Ok(None);
    };
    let mut refinement = refinement.clone();
    refinement.refine_focal_length |= options.estimate_focal_length;
    let refined = refine_absolute_pose(
        &estimate.camera,
        &estimate.cam_from_world,
        pixels,
        points_in_world,
        &estimate.inlier_mask,
        &refinement,
    )?;
    Ok(Some(AbsolutePoseResult {
        cam_from_world: refined.cam_from_world,
        camera: refined.camera,
        ..estimate
    }))
}
