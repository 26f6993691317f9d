//! Projection with analytic Jacobians, and its inverse, for the pinhole-family models that
//! estimation and bundle adjustment support (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL).
//! Parameters in COLMAP's order.
//!
//! Layer: geometry, the lowest layer of the crate. It imports only nalgebra and
//! `sherd_raster`'s camera types; the estimators, the bundle adjuster and the mapper import it.

use nalgebra::{Matrix2x3, SMatrix, Vector2, Vector3};
use sherd_raster::CameraModelId;

/// Why a camera cannot be used with the projections here.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CameraModelError {
    /// The camera model (its COLMAP name) has no projection here.
    #[error(
        "camera model {0} is not supported (SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL and RADIAL are)"
    )]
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

/// Largest parameter count among the supported models.
pub const MAX_PARAMS: usize = 5;

/// Jacobian of the pixel w.r.t. the camera parameters (unused columns are zero).
pub type ParamJacobian = SMatrix<f64, 2, MAX_PARAMS>;

/// Checks that a model is supported and the parameter count matches.
pub fn check_model(model: CameraModelId, params: &[f64]) -> Result<(), CameraModelError> {
    match model {
        CameraModelId::SimplePinhole
        | CameraModelId::Pinhole
        | CameraModelId::SimpleRadial
        | CameraModelId::Radial => {}
        other => return Err(CameraModelError::UnsupportedModel(other.name())),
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

/// Indices of the focal length parameters.
pub fn focal_indices(model: CameraModelId) -> &'static [usize] {
    match model {
        CameraModelId::Pinhole => &[0, 1],
        _ => &[0],
    }
}

/// Indices of the principal point parameters.
pub fn principal_point_indices(model: CameraModelId) -> &'static [usize] {
    match model {
        CameraModelId::Pinhole => &[2, 3],
        _ => &[1, 2],
    }
}

/// Indices of the distortion parameters.
pub fn extra_indices(model: CameraModelId) -> &'static [usize] {
    match model {
        CameraModelId::SimpleRadial => &[3],
        CameraModelId::Radial => &[3, 4],
        _ => &[],
    }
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
    let z = point_in_cam.z;
    if z <= f64::EPSILON {
        return None;
    }
    let inv_z = 1.0 / z;
    let x = point_in_cam.x * inv_z;
    let y = point_in_cam.y * inv_z;
    let r2 = x * x + y * y;
    // Radial factor, its derivative w.r.t. r^2, and the model's focal lengths.
    let (fx, fy, radial, d_radial) = match model {
        CameraModelId::SimplePinhole => (params[0], params[0], 0.0, 0.0),
        CameraModelId::Pinhole => (params[0], params[1], 0.0, 0.0),
        CameraModelId::SimpleRadial => (params[0], params[0], params[3] * r2, params[3]),
        CameraModelId::Radial => (
            params[0],
            params[0],
            params[3] * r2 + params[4] * r2 * r2,
            params[3] + 2.0 * params[4] * r2,
        ),
        _ => return None,
    };
    let xd = x * (1.0 + radial);
    let yd = y * (1.0 + radial);
    let (cx, cy) = match model {
        CameraModelId::Pinhole => (params[2], params[3]),
        _ => (params[1], params[2]),
    };
    let pixel = Vector2::new(fx * xd + cx, fy * yd + cy);
    // d(xd, yd) / d(x, y).
    let dxd_dx = 1.0 + radial + 2.0 * d_radial * x * x;
    let dxd_dy = 2.0 * d_radial * x * y;
    let dyd_dy = 1.0 + radial + 2.0 * d_radial * y * y;
    let a = Matrix2x3::new(inv_z, 0.0, -x * inv_z, 0.0, inv_z, -y * inv_z);
    let distortion = nalgebra::Matrix2::new(fx * dxd_dx, fx * dxd_dy, fy * dxd_dy, fy * dyd_dy);
    let d_point = distortion * a;
    let mut d_params = ParamJacobian::zeros();
    match model {
        CameraModelId::SimplePinhole => {
            d_params[(0, 0)] = xd;
            d_params[(1, 0)] = yd;
            d_params[(0, 1)] = 1.0;
            d_params[(1, 2)] = 1.0;
        }
        CameraModelId::Pinhole => {
            d_params[(0, 0)] = xd;
            d_params[(1, 1)] = yd;
            d_params[(0, 2)] = 1.0;
            d_params[(1, 3)] = 1.0;
        }
        CameraModelId::SimpleRadial | CameraModelId::Radial => {
            d_params[(0, 0)] = xd;
            d_params[(1, 0)] = yd;
            d_params[(0, 1)] = 1.0;
            d_params[(1, 2)] = 1.0;
            d_params[(0, 3)] = fx * x * r2;
            d_params[(1, 3)] = fy * y * r2;
            if model == CameraModelId::Radial {
                d_params[(0, 4)] = fx * x * r2 * r2;
                d_params[(1, 4)] = fy * y * r2 * r2;
            }
        }
        _ => {}
    }
    Some(Projection {
        pixel,
        d_point,
        d_params,
    })
}

/// Inverse of the projection to normalised coordinates (Newton on the radial factor).
pub fn unproject(model: CameraModelId, params: &[f64], pixel: &Vector2<f64>) -> Vector2<f64> {
    let (fx, fy, cx, cy) = match model {
        CameraModelId::Pinhole => (params[0], params[1], params[2], params[3]),
        _ => (params[0], params[0], params[1], params[2]),
    };
    let xd = (pixel.x - cx) / fx;
    let yd = (pixel.y - cy) / fy;
    let (k1, k2) = match model {
        CameraModelId::SimpleRadial => (params[3], 0.0),
        CameraModelId::Radial => (params[3], params[4]),
        _ => return Vector2::new(xd, yd),
    };
    // Solve rd = r (1 + k1 r^2 + k2 r^4) for r.
    let rd = (xd * xd + yd * yd).sqrt();
    if rd < 1e-15 {
        return Vector2::new(xd, yd);
    }
    let mut r = rd;
    for _ in 0..20 {
        let r2 = r * r;
        let f = r * (1.0 + k1 * r2 + k2 * r2 * r2) - rd;
        let df = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2;
        if df.abs() < 1e-12 {
            break;
        }
        let step = f / df;
        r -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    Vector2::new(xd, yd) * (r / rd)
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
