//! The bundle adjustment problem (independent of the reconstruction type) and its options.

use super::error::BaError;
use super::loss::LossFunction;
use crate::geometry::camera_model::{check_model, project};
use nalgebra::{Point3, Vector2, Vector3};
use sherd_geometry::{Camera, Rigid3};

/// One observation: the pixel of point `point` seen in image pose `pose` through `camera`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BundleObservation {
    /// Index into `BundleProblem::cameras`.
    pub camera: usize,
    /// Index into `BundleProblem::poses`.
    pub pose: usize,
    /// Index into `BundleProblem::points`.
    pub point: usize,
    /// Observed pixel (COLMAP convention).
    pub pixel: Vector2<f64>,
}

/// Cameras (intrinsics), image poses `cam_from_world`, points and their observations.
#[derive(Debug, Clone, Default)]
pub struct BundleProblem {
    /// Camera intrinsics.
    pub cameras: Vec<Camera>,
    /// Image poses, `cam_from_world`.
    pub poses: Vec<Rigid3>,
    /// 3D points in the world frame.
    pub points: Vec<Vector3<f64>>,
    /// The observations.
    pub observations: Vec<BundleObservation>,
}

impl BundleProblem {
    /// Checks indices, models and finiteness.
    pub fn validate(&self) -> Result<(), BaError> {
        for (i, camera) in self.cameras.iter().enumerate() {
            check_model(camera.model, &camera.params)
                .map_err(|source| BaError::InvalidCamera { camera: i, source })?;
            if camera.params.iter().any(|p| !p.is_finite()) {
                return Err(BaError::InvalidProblem(format!(
                    "camera {i} has non-finite parameters"
                )));
            }
        }
        for (i, pose) in self.poses.iter().enumerate() {
            if !pose.translation.iter().all(|v| v.is_finite())
                || !pose.rotation.coords.iter().all(|v| v.is_finite())
            {
                return Err(BaError::InvalidProblem(format!("pose {i} is not finite")));
            }
        }
        if let Some(i) = self
            .points
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            return Err(BaError::InvalidProblem(format!("point {i} is not finite")));
        }
        for (k, obs) in self.observations.iter().enumerate() {
            if obs.camera >= self.cameras.len()
                || obs.pose >= self.poses.len()
                || obs.point >= self.points.len()
            {
                return Err(BaError::InvalidProblem(format!(
                    "observation {k} refers to camera {}, pose {}, point {} out of range \
                     ({} cameras, {} poses, {} points)",
                    obs.camera,
                    obs.pose,
                    obs.point,
                    self.cameras.len(),
                    self.poses.len(),
                    self.points.len()
                )));
            }
            if !obs.pixel.iter().all(|v| v.is_finite()) {
                return Err(BaError::InvalidProblem(format!(
                    "observation {k} has a non-finite pixel"
                )));
            }
        }
        Ok(())
    }

    /// Reprojection error (pixels) of every observation; `f64::INFINITY` where the point is
    /// behind the camera.
    pub fn reprojection_errors(&self) -> Vec<f64> {
        self.observations
            .iter()
            .map(|obs| {
                let camera = &self.cameras[obs.camera];
                let p = self.poses[obs.pose]
                    .transform_point(&Point3::from(self.points[obs.point]))
                    .coords;
                if p.z <= 0.0 {
                    return f64::INFINITY;
                }
                match project(camera.model, &camera.params, &p) {
                    Some(proj) => (proj.pixel - obs.pixel).norm(),
                    None => f64::INFINITY,
                }
            })
            .collect()
    }

    /// Mean reprojection error in pixels (COLMAP's "mean reprojection error").
    pub fn mean_reprojection_error(&self) -> f64 {
        let errors = self.reprojection_errors();
        if errors.is_empty() {
            return 0.0;
        }
        errors.iter().sum::<f64>() / errors.len() as f64
    }
}

/// Which linear solver handles the reduced camera system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinearSolverKind {
    /// Dense for <= 50 images (COLMAP's rule), sparse Cholesky for <= 5000, else PCG.
    Auto,
    /// Dense Cholesky of the reduced system.
    DenseCholesky,
    /// Sparse Cholesky of the reduced system.
    SparseCholesky,
    /// Conjugate gradients preconditioned by the block diagonal (block Jacobi).
    ConjugateGradients,
}

/// Options of [`super::solve_bundle`]. Defaults follow COLMAP's bundle adjustment where it has
/// one (trivial loss, 100 iterations, focal and extra parameters refined, principal point fixed);
/// the tolerances are Ceres' defaults, because COLMAP's zero tolerances always run 100 iterations.
#[derive(Debug, Clone)]
pub struct BundleOptions {
    /// Robust loss on the squared residual norm. Default trivial (least squares).
    pub loss: LossFunction,
    /// Levenberg-Marquardt iterations at most. Default 100.
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of an accepted step is below this.
    pub function_tolerance: f64,
    /// Stop when the largest gradient entry is below this.
    pub gradient_tolerance: f64,
    /// Stop when the step is below this relative to the parameters.
    pub parameter_tolerance: f64,
    /// Initial Levenberg-Marquardt damping (multiplies the Hessian diagonal).
    pub initial_damping: f64,
    /// Refine focal lengths. Default true.
    pub refine_focal_length: bool,
    /// Refine principal points. Default false.
    pub refine_principal_point: bool,
    /// Refine the extra (distortion) parameters. Default true.
    pub refine_extra_params: bool,
    /// Cameras whose intrinsics are held fixed.
    pub constant_cameras: Vec<usize>,
    /// Cameras whose principal point is held even with `refine_principal_point` (the mapper's
    /// last refinement holds that of a camera with a single image: one view cannot tell it
    /// from the pose).
    pub constant_principal_points: Vec<usize>,
    /// Poses held fixed.
    pub constant_poses: Vec<usize>,
    /// `(pose, k)`: translation coordinate `k` (0..3) of `pose` held fixed.
    pub constant_pose_coordinates: Vec<(usize, usize)>,
    /// Points held fixed.
    pub constant_points: Vec<usize>,
    /// Solver of the reduced camera system. Default `Auto`.
    pub linear_solver: LinearSolverKind,
    /// Conjugate-gradient iterations at most per step. Default 500.
    pub pcg_max_iterations: usize,
    /// Relative residual at which conjugate gradients stop (an inexact LM step is enough;
    /// 1e-8 made the 2,000-camera benchmark 5x slower per iteration).
    pub pcg_tolerance: f64,
}

impl Default for BundleOptions {
    fn default() -> Self {
        Self {
            loss: LossFunction::Trivial,
            max_iterations: 100,
            function_tolerance: 1e-6,
            gradient_tolerance: 1e-10,
            parameter_tolerance: 1e-8,
            initial_damping: 1e-4,
            refine_focal_length: true,
            refine_principal_point: false,
            refine_extra_params: true,
            constant_cameras: Vec::new(),
            constant_principal_points: Vec::new(),
            constant_poses: Vec::new(),
            constant_pose_coordinates: Vec::new(),
            constant_points: Vec::new(),
            linear_solver: LinearSolverKind::Auto,
            pcg_max_iterations: 500,
            pcg_tolerance: 1e-4,
        }
    }
}

impl BundleOptions {
    /// Checks the loss, non-negative finite tolerances, a positive initial damping and
    /// constant-coordinate indices in 0..3.
    pub fn validate(&self) -> Result<(), BaError> {
        self.loss.validate().map_err(BaError::InvalidOptions)?;
        for (name, v) in [
            ("function_tolerance", self.function_tolerance),
            ("gradient_tolerance", self.gradient_tolerance),
            ("parameter_tolerance", self.parameter_tolerance),
            ("pcg_tolerance", self.pcg_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(BaError::InvalidOptions(format!(
                    "{name} must be finite and >= 0, got {v}"
                )));
            }
        }
        if !(self.initial_damping.is_finite() && self.initial_damping > 0.0) {
            return Err(BaError::InvalidOptions(format!(
                "initial_damping must be > 0, got {}",
                self.initial_damping
            )));
        }
        if let Some(&(_, k)) = self.constant_pose_coordinates.iter().find(|(_, k)| *k > 2) {
            return Err(BaError::InvalidOptions(format!(
                "constant pose coordinate index must be 0..3, got {k}"
            )));
        }
        Ok(())
    }

    /// Fixes the seven-dof gauge the way COLMAP's global BA does: the first pose is constant,
    /// and the translation coordinate of the second pose with the largest baseline component
    /// (relative to the first camera) is constant.
    pub fn fix_gauge(&mut self, problem: &BundleProblem, first: usize, second: usize) {
        self.constant_poses.push(first);
        if let (Some(a), Some(b)) = (problem.poses.get(first), problem.poses.get(second)) {
            // Baseline in camera `second`: t_b - R_b R_a^T t_a.
            let baseline = b.translation - b.rotation * (a.rotation.inverse() * a.translation);
            let k = baseline.iamax();
            self.constant_pose_coordinates.push((second, k));
        }
    }
}
