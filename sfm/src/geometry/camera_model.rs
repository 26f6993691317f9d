//! The camera projections of estimation and bundle adjustment, on COLMAP-ordered parameter
//! blocks: a thin layer over sherd-geometry's one projection
//! ([`sherd_geometry::camera::project_params_with_jacobians`]), so every model the camera crate
//! projects (the pinhole, Brown-Conrady and Kannala-Brandt families) is refined here too.
//!
//! Layer: geometry, the lowest layer of the crate. It imports only nalgebra and
//! `sherd_geometry`; the estimators, the bundle adjuster and the mapper import it.

use nalgebra::{Matrix2x3, Point2, SMatrix, Vector2, Vector3};
use sherd_geometry::camera::{cam_from_img_params, project_params_with_jacobians};
use sherd_geometry::CameraModelId;

/// Why a camera cannot be used with the projections here.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CameraModelError {
    /// The camera model (its COLMAP name) has no projection in sherd-geometry.
    #[error("camera model {0} is not supported (sherd projects {supported})", supported = supported_names())]
    UnsupportedModel(&'static str),
    /// The parameter count does not match the model.
    #[error("{model} needs {expected} parameters, got {got}")]
    ParameterCount {
        /// The model's COLMAP name.
        model: &'static str,
        /// The model's parameter count.
        expected: usize,
        /// The parameters given.
        got: usize,
    },
}

fn supported_names() -> String {
    CameraModelId::SUPPORTED
        .iter()
        .map(|m| m.name())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Largest parameter count among the supported models.
pub const MAX_PARAMS: usize = sherd_geometry::camera::MAX_CAMERA_PARAMS;

/// Jacobian of the pixel w.r.t. the camera parameters (unused columns are zero).
pub type ParamJacobian = SMatrix<f64, 2, MAX_PARAMS>;

/// Checks that a model is supported and the parameter count matches.
pub fn check_model(model: CameraModelId, params: &[f64]) -> Result<(), CameraModelError> {
    if !model.is_supported() {
        return Err(CameraModelError::UnsupportedModel(model.name()));
    }
    if params.len() != model.num_params() {
        return Err(CameraModelError::ParameterCount {
            model: model.name(),
            expected: model.num_params(),
            got: params.len(),
        });
    }
    Ok(())
}

/// A projection and its Jacobians.
#[derive(Debug, Clone, Copy)]
pub struct Projection {
    /// The projected pixel.
    pub pixel: Vector2<f64>,
    /// d pixel / d point_in_cam.
    pub d_point: Matrix2x3<f64>,
    /// d pixel / d params.
    pub d_params: ParamJacobian,
}

/// Projects a point in the camera frame (model checked beforehand with [`check_model`]).
/// `None` for points at or behind the camera centre.
pub fn project(
    model: CameraModelId,
    params: &[f64],
    point_in_cam: &Vector3<f64>,
) -> Option<Projection> {
    if point_in_cam.z <= f64::EPSILON {
        return None;
    }
    let p = project_params_with_jacobians(model, params, point_in_cam)?;
    Some(Projection {
        pixel: p.pixel.coords,
        d_point: p.d_pixel_d_point,
        d_params: p.d_pixel_d_params,
    })
}

/// Inverse of the projection to normalised coordinates (the z = 1 plane).
pub fn unproject(model: CameraModelId, params: &[f64], pixel: &Vector2<f64>) -> Vector2<f64> {
    cam_from_img_params(model, params, Point2::from(*pixel)).coords
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobians_match_finite_differences() {
        let point = Vector3::new(0.3, -0.2, 2.0);
        for (model, params) in [
            (CameraModelId::SimplePinhole, vec![800.0, 320.0, 240.0]),
            (CameraModelId::Pinhole, vec![800.0, 810.0, 320.0, 240.0]),
            (CameraModelId::SimpleRadial, vec![800.0, 320.0, 240.0, -0.1]),
            (CameraModelId::Radial, vec![800.0, 320.0, 240.0, -0.1, 0.02]),
            (
                CameraModelId::OpenCv,
                vec![800.0, 810.0, 320.0, 240.0, -0.1, 0.02, 1e-3, -2e-3],
            ),
            (
                CameraModelId::OpenCvFisheye,
                vec![800.0, 810.0, 320.0, 240.0, 0.02, -0.01, 1e-3, 0.0],
            ),
            (
                CameraModelId::RadialFisheye,
                vec![800.0, 320.0, 240.0, 0.02, -0.01],
            ),
        ] {
            let p = project(model, &params, &point).unwrap();
            for k in 0..3 {
                let h = 1e-6;
                let mut a = point;
                let mut b = point;
                a[k] += h;
                b[k] -= h;
                let d = (project(model, &params, &a).unwrap().pixel
                    - project(model, &params, &b).unwrap().pixel)
                    / (2.0 * h);
                assert!(
                    (d - p.d_point.column(k)).norm() < 1e-4,
                    "{model:?} point {k}"
                );
            }
            for k in 0..params.len() {
                let h = 1e-6 * params[k].abs().max(1.0);
                let mut a = params.clone();
                let mut b = params.clone();
                a[k] += h;
                b[k] -= h;
                let d = (project(model, &a, &point).unwrap().pixel
                    - project(model, &b, &point).unwrap().pixel)
                    / (2.0 * h);
                assert!(
                    (d - p.d_params.column(k)).norm() < 1e-4,
                    "{model:?} param {k}"
                );
            }
            let back = unproject(model, &params, &p.pixel);
            assert!((back - Vector2::new(0.15, -0.1)).norm() < 1e-12);
        }
    }
}
