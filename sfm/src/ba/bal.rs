//! Bundle Adjustment in the Large (BAL) text format.
//!
//! BAL cameras look down -z with y up, and pixels are relative to the image centre:
//! `P = R X + t`, `p = -P / P.z`, `obs = f (1 + k1 |p|^2 + k2 |p|^4) p`. Our frame (x right,
//! y down, z forward) is BAL's with y and z negated, so `R = F R_bal`, `t = F t_bal` with
//! `F = diag(1, -1, -1)`, and `pixel = (obs.x + cx, -obs.y + cy)` for a RADIAL camera.

use super::error::BaError;
use super::problem::{BundleObservation, BundleProblem};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};
use sherd_geometry::{Camera, CameraModelId, Rigid3};
use std::path::Path;

fn flip() -> Matrix3<f64> {
    Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0))
}

fn file_error(path: &Path, message: impl Into<String>) -> BaError {
    BaError::File {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// Reads a BAL file. Each BAL camera becomes one RADIAL camera (principal point `(0, 0)`,
/// image size unknown: 0 x 0) and one pose; observation `camera` and `pose` are equal.
pub fn read_bal(path: &Path) -> Result<BundleProblem, BaError> {
    let text = std::fs::read_to_string(path).map_err(|source| BaError::Io {
        path: path.display().to_string(),
        source,
    })?;
    let mut tokens = text.split_ascii_whitespace();
    let mut next_number = |what: &str| -> Result<f64, BaError> {
        let token = tokens
            .next()
            .ok_or_else(|| file_error(path, format!("truncated file: missing {what}")))?;
        token
            .parse::<f64>()
            .map_err(|_| file_error(path, format!("{what}: '{token}' is not a number")))
    };
    let count = |v: f64, what: &str| -> Result<usize, BaError> {
        if v >= 0.0 && v.fract() == 0.0 && v < 1e9 {
            Ok(v as usize)
        } else {
            Err(file_error(path, format!("{what} must be a count, got {v}")))
        }
    };
    let num_cameras = count(next_number("camera count")?, "camera count")?;
    let num_points = count(next_number("point count")?, "point count")?;
    let num_observations = count(next_number("observation count")?, "observation count")?;
    let mut observations = Vec::with_capacity(num_observations);
    for k in 0..num_observations {
        let camera = count(next_number("observation camera")?, "observation camera")?;
        let point = count(next_number("observation point")?, "observation point")?;
        let x = next_number("observation x")?;
        let y = next_number("observation y")?;
        if camera >= num_cameras || point >= num_points {
            return Err(file_error(
                path,
                format!("observation {k} refers to camera {camera} / point {point} out of range"),
            ));
        }
        observations.push(BundleObservation {
            camera,
            pose: camera,
            point,
            pixel: Vector2::new(x, -y),
        });
    }
    let mut cameras = Vec::with_capacity(num_cameras);
    let mut poses = Vec::with_capacity(num_cameras);
    for _ in 0..num_cameras {
        let mut v = [0.0; 9];
        for value in v.iter_mut() {
            *value = next_number("camera parameter")?;
        }
        let rotation_bal = Rotation3::from_scaled_axis(Vector3::new(v[0], v[1], v[2]));
        let rotation = flip() * rotation_bal.matrix();
        let translation = flip() * Vector3::new(v[3], v[4], v[5]);
        poses.push(Rigid3 {
            rotation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                rotation,
            )),
            translation,
        });
        cameras.push(Camera {
            model: CameraModelId::Radial,
            width: 0,
            height: 0,
            params: vec![v[6], 0.0, 0.0, v[7], v[8]],
        });
    }
    let mut points = Vec::with_capacity(num_points);
    for _ in 0..num_points {
        let x = next_number("point coordinate")?;
        let y = next_number("point coordinate")?;
        let z = next_number("point coordinate")?;
        points.push(Vector3::new(x, y, z));
    }
    Ok(BundleProblem {
        cameras,
        poses,
        points,
        observations,
    })
}

/// BAL intrinsics `(f, k1, k2)` and principal point of a camera.
fn bal_intrinsics(camera: &Camera) -> Result<([f64; 3], Vector2<f64>), String> {
    let p = &camera.params;
    match camera.model {
        CameraModelId::SimplePinhole => Ok(([p[0], 0.0, 0.0], Vector2::new(p[1], p[2]))),
        CameraModelId::SimpleRadial => Ok(([p[0], p[3], 0.0], Vector2::new(p[1], p[2]))),
        CameraModelId::Radial => Ok(([p[0], p[3], p[4]], Vector2::new(p[1], p[2]))),
        other => Err(format!("{} cannot be written to BAL", other.name())),
    }
}

/// Writes a problem as BAL (one BAL camera per pose, with that pose's intrinsics). The file is
/// written to a temporary name and renamed.
pub fn write_bal(problem: &BundleProblem, path: &Path) -> Result<(), BaError> {
    problem.validate()?;
    // Every pose needs exactly one camera (BAL cameras carry the intrinsics).
    let mut pose_camera: Vec<Option<usize>> = vec![None; problem.poses.len()];
    for obs in &problem.observations {
        match pose_camera[obs.pose] {
            None => pose_camera[obs.pose] = Some(obs.camera),
            Some(c) if c != obs.camera => {
                return Err(file_error(
                    path,
                    format!("pose {} is observed through two cameras", obs.pose),
                ))
            }
            _ => {}
        }
    }
    let mut intrinsics = Vec::with_capacity(problem.poses.len());
    for camera in &pose_camera {
        let camera = camera.map(|c| &problem.cameras[c]);
        intrinsics.push(match camera {
            Some(c) => bal_intrinsics(c).map_err(|m| file_error(path, m))?,
            None => ([1.0, 0.0, 0.0], Vector2::zeros()),
        });
    }
    let mut out = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        out,
        "{} {} {}",
        problem.poses.len(),
        problem.points.len(),
        problem.observations.len()
    );
    for obs in &problem.observations {
        let centre = intrinsics[obs.pose].1;
        let _ = writeln!(
            out,
            "{} {} {:.17e} {:.17e}",
            obs.pose,
            obs.point,
            obs.pixel.x - centre.x,
            -(obs.pixel.y - centre.y)
        );
    }
    for (pose, (k, _)) in problem.poses.iter().zip(&intrinsics) {
        let rotation = flip() * pose.rotation.to_rotation_matrix().matrix();
        let axis = Rotation3::from_matrix_unchecked(rotation).scaled_axis();
        let t = flip() * pose.translation;
        for v in [axis.x, axis.y, axis.z, t.x, t.y, t.z, k[0], k[1], k[2]] {
            let _ = writeln!(out, "{v:.17e}");
        }
    }
    for p in &problem.points {
        for v in [p.x, p.y, p.z] {
            let _ = writeln!(out, "{v:.17e}");
        }
    }
    Ok(sherd_io::write_atomic(path, out.as_bytes())?)
}
