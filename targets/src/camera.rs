//! The HSI camera: intrinsics (COLMAP conventions, pixel (c, r) spans [c, c+1) x [r, r+1)) and its
//! pose `cam_from_world` in the mesh frame, in centimetres. The camera looks along +z.

use std::path::Path;

use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use sherd_raster::{Camera, CameraModelId, Rigid3};

use crate::TargetsError;

/// A perspective camera with optional radial distortion (k1, k2; tangential p1, p2).
#[derive(Debug, Clone, PartialEq)]
pub struct HsiCamera {
    pub width: u32,
    pub height: u32,
    /// Focal lengths in pixels; a negative `fx` is a mirrored image (from registration).
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    /// Pose in the mesh frame, translation in centimetres.
    pub cam_from_world: Rigid3,
}

impl HsiCamera {
    /// A distortion-free pinhole camera.
    pub fn pinhole(
        width: u32,
        height: u32,
        f: [f64; 2],
        c: [f64; 2],
        cam_from_world: Rigid3,
    ) -> Self {
        Self {
            width,
            height,
            fx: f[0],
            fy: f[1],
            cx: c[0],
            cy: c[1],
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            cam_from_world,
        }
    }

    /// From a COLMAP camera and its pose. `units_per_cm` converts the pose translation (model units)
    /// to centimetres. Supported: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV.
    pub fn from_colmap(
        camera: &Camera,
        cam_from_world: &Rigid3,
        units_per_cm: f64,
    ) -> Result<Self, TargetsError> {
        let p = &camera.params;
        if p.len() != camera.model.num_params() {
            return Err(TargetsError::InvalidCamera(format!(
                "{} needs {} parameters, got {}",
                camera.model.name(),
                camera.model.num_params(),
                p.len()
            )));
        }
        let pose = Rigid3 {
            rotation: cam_from_world.rotation,
            translation: cam_from_world.translation / units_per_cm,
        };
        let mut c = Self::pinhole(camera.width, camera.height, [0.0; 2], [0.0; 2], pose);
        match camera.model {
            CameraModelId::SimplePinhole => (c.fx, c.fy, c.cx, c.cy) = (p[0], p[0], p[1], p[2]),
            CameraModelId::Pinhole => (c.fx, c.fy, c.cx, c.cy) = (p[0], p[1], p[2], p[3]),
            CameraModelId::SimpleRadial => {
                (c.fx, c.fy, c.cx, c.cy, c.k1) = (p[0], p[0], p[1], p[2], p[3])
            }
            CameraModelId::Radial => {
                (c.fx, c.fy, c.cx, c.cy, c.k1, c.k2) = (p[0], p[0], p[1], p[2], p[3], p[4])
            }
            CameraModelId::OpenCv => {
                (c.fx, c.fy, c.cx, c.cy) = (p[0], p[1], p[2], p[3]);
                (c.k1, c.k2, c.p1, c.p2) = (p[4], p[5], p[6], p[7]);
            }
            other => {
                return Err(TargetsError::InvalidCamera(format!(
                    "camera model {} is not supported for the HSI camera",
                    other.name()
                )))
            }
        }
        c.validate()?;
        Ok(c)
    }

    pub fn validate(&self) -> Result<(), TargetsError> {
        let vals = [
            self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.p1, self.p2,
        ];
        if self.width == 0 || self.height == 0 {
            return Err(TargetsError::InvalidCamera("image size is zero".into()));
        }
        if vals.iter().any(|v| !v.is_finite()) || self.fx == 0.0 || self.fy == 0.0 {
            return Err(TargetsError::InvalidCamera(format!(
                "invalid intrinsics {vals:?}"
            )));
        }
        let t = self.cam_from_world.translation;
        if !t.iter().all(|v| v.is_finite()) {
            return Err(TargetsError::InvalidCamera("pose is not finite".into()));
        }
        Ok(())
    }

    fn has_distortion(&self) -> bool {
        self.k1 != 0.0 || self.k2 != 0.0 || self.p1 != 0.0 || self.p2 != 0.0
    }

    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        if !self.has_distortion() {
            return (x, y);
        }
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (x * radial + dx, y * radial + dy)
    }

    /// Camera-frame point to pixel; `None` behind the camera.
    pub fn project_in_cam(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if p.z <= 1e-9 {
            return None;
        }
        let (x, y) = self.distort(p.x / p.z, p.y / p.z);
        Some((self.fx * x + self.cx, self.fy * y + self.cy))
    }

    pub fn project(&self, point_in_world: &Point3<f64>) -> Option<(f64, f64)> {
        self.project_in_cam(&self.cam_from_world.transform_point(point_in_world))
    }

    /// Unit ray direction in the camera frame through pixel (u, v) (Newton undistortion).
    pub fn ray_in_cam(&self, u: f64, v: f64) -> Vector3<f64> {
        let (xd, yd) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (mut x, mut y) = (xd, yd);
        if self.has_distortion() {
            for _ in 0..20 {
                let (px, py) = self.distort(x, y);
                let (ex, ey) = (px - xd, py - yd);
                if ex.abs() + ey.abs() < 1e-12 {
                    break;
                }
                // Numeric Jacobian: cheap enough for per-target use.
                let h = 1e-7;
                let (ax, ay) = self.distort(x + h, y);
                let (bx, by) = self.distort(x, y + h);
                let (j00, j10, j01, j11) =
                    ((ax - px) / h, (ay - py) / h, (bx - px) / h, (by - py) / h);
                let det = j00 * j11 - j01 * j10;
                if det.abs() < 1e-15 {
                    break;
                }
                x -= (j11 * ex - j01 * ey) / det;
                y -= (-j10 * ex + j00 * ey) / det;
            }
        }
        Vector3::new(x, y, 1.0).normalize()
    }

    /// Camera centre in the world (mesh, cm) frame.
    pub fn centre_in_world(&self) -> Point3<f64> {
        let w = self.cam_from_world.inverse();
        Point3::from(w.translation)
    }

    /// World ray (origin, unit direction) through pixel (u, v).
    pub fn ray_in_world(&self, u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let d = self.cam_from_world.rotation.inverse() * self.ray_in_cam(u, v);
        (self.centre_in_world(), d)
    }

    /// The optical axis (+z of the camera) in the world frame.
    pub fn axis_in_world(&self) -> Vector3<f64> {
        self.cam_from_world.rotation.inverse() * Vector3::z()
    }

    /// The camera file format of `--camera-json` (and of the saved registration).
    pub fn to_json(&self, units_per_cm: f64) -> CameraJson {
        let q = self.cam_from_world.rotation;
        CameraJson {
            model: "OPENCV".into(),
            width: self.width,
            height: self.height,
            params: vec![
                self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.p1, self.p2,
            ],
            cam_from_world: PoseJson {
                rotation_wxyz: [q.w, q.i, q.j, q.k],
                translation: (self.cam_from_world.translation * units_per_cm).into(),
            },
            datacube_angle: None,
        }
    }
}

/// `{ "model": "PINHOLE", "width": W, "height": H, "params": [...], "cam_from_world":
/// { "rotation_wxyz": [w, x, y, z], "translation": [x, y, z] }, "datacube_angle": deg }`.
/// Parameters in COLMAP order; translation in model units.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CameraJson {
    pub model: String,
    pub width: u32,
    pub height: u32,
    pub params: Vec<f64>,
    pub cam_from_world: PoseJson,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub datacube_angle: Option<i64>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoseJson {
    pub rotation_wxyz: [f64; 4],
    pub translation: [f64; 3],
}

impl CameraJson {
    pub fn read(path: &Path) -> Result<Self, TargetsError> {
        let text = std::fs::read_to_string(path).map_err(|e| TargetsError::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| TargetsError::file(path, format!("not a camera JSON: {e}")))
    }

    /// The COLMAP camera and pose it describes.
    pub fn to_colmap(&self) -> Result<(Camera, Rigid3), TargetsError> {
        let model = CameraModelId::from_name(&self.model).ok_or_else(|| {
            TargetsError::InvalidCamera(format!("unknown camera model {}", self.model))
        })?;
        let camera = Camera::new(model, self.width, self.height, self.params.clone())
            .map_err(|e| TargetsError::InvalidCamera(e.to_string()))?;
        let [w, x, y, z] = self.cam_from_world.rotation_wxyz;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        if q.norm().is_nan() || q.norm() <= 1e-12 {
            return Err(TargetsError::InvalidCamera(
                "rotation quaternion is zero".into(),
            ));
        }
        let pose = Rigid3 {
            rotation: UnitQuaternion::from_quaternion(q),
            translation: Vector3::from(self.cam_from_world.translation),
        };
        Ok((camera, pose))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_and_ray_are_inverse_with_distortion() {
        let pose = Rigid3 {
            rotation: UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3),
            translation: Vector3::new(1.0, 2.0, 30.0),
        };
        let cam = Camera::new(
            CameraModelId::OpenCv,
            640,
            480,
            vec![500.0, 510.0, 320.0, 240.0, -0.1, 0.02, 0.001, -0.002],
        )
        .unwrap();
        let c = HsiCamera::from_colmap(&cam, &pose, 1.0).unwrap();
        for (u, v) in [(10.5, 20.5), (320.0, 240.0), (600.0, 470.0)] {
            let (o, d) = c.ray_in_world(u, v);
            let (pu, pv) = c.project(&(o + 25.0 * d)).unwrap();
            assert!(
                (pu - u).abs() < 1e-6 && (pv - v).abs() < 1e-6,
                "{u},{v} -> {pu},{pv}"
            );
        }
    }
}
