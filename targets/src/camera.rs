//! The HSI camera: a COLMAP camera (pixel (c, r) spans [c, c+1) x [r, r+1)) and its pose
//! `cam_from_world` in the mesh frame, in centimetres. The camera looks along +z. Projection and
//! rays are those of [`sherd_geometry::Camera`], so every COLMAP model (distortion included) works.

use std::path::Path;

use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use sherd_geometry::{Camera, CameraModelId, Rigid3};
use sherd_raster::raycast::PerspectiveView;

use crate::TargetsError;

/// A COLMAP camera posed in the mesh's cm frame.
#[derive(Debug, Clone, PartialEq)]
pub struct HsiCamera {
    /// Intrinsics; a negative first focal length is a mirrored image (from registration).
    pub camera: Camera,
    /// Pose in the mesh frame, translation in centimetres.
    pub cam_from_world: Rigid3,
}

impl HsiCamera {
    /// A distortion-free `PINHOLE` camera. Not validated here: see [`HsiCamera::validate`].
    pub fn pinhole(
        width: u32,
        height: u32,
        f: [f64; 2],
        c: [f64; 2],
        cam_from_world: Rigid3,
    ) -> Self {
        Self {
            camera: Camera {
                model: CameraModelId::Pinhole,
                width,
                height,
                params: vec![f[0], f[1], c[0], c[1]],
            },
            cam_from_world,
        }
    }

    /// From a COLMAP camera and its pose. `units_per_cm` converts the pose translation (model units)
    /// to centimetres. Any model sherd_raster supports.
    pub fn from_colmap(
        camera: &Camera,
        cam_from_world: &Rigid3,
        units_per_cm: f64,
    ) -> Result<Self, TargetsError> {
        let c = Self {
            camera: camera.clone(),
            cam_from_world: Rigid3 {
                rotation: cam_from_world.rotation,
                translation: cam_from_world.translation / units_per_cm,
            },
        };
        c.validate()?;
        Ok(c)
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.camera.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.camera.height
    }

    /// The checks of the ray caster's view: supported model, parameters, image size, pose.
    pub fn validate(&self) -> Result<(), TargetsError> {
        self.view().map(|_| ())
    }

    /// The per-pixel rays of this camera for [`sherd_raster::raycast::RayCaster`].
    pub fn view(&self) -> Result<PerspectiveView<'_>, TargetsError> {
        PerspectiveView::new(&self.camera, self.cam_from_world)
            .map_err(|e| TargetsError::InvalidCamera(e.to_string()))
    }

    /// Camera-frame point to pixel; `None` behind the camera.
    pub fn project_in_cam(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        self.camera.project(&p.coords).map(|px| (px.x, px.y))
    }

    /// World-frame (mesh, cm) point to pixel; `None` behind the camera.
    pub fn project(&self, point_in_world: &Point3<f64>) -> Option<(f64, f64)> {
        self.project_in_cam(&self.cam_from_world.transform_point(point_in_world))
    }

    /// Unit ray direction in the camera frame through pixel (u, v).
    pub fn ray_in_cam(&self, u: f64, v: f64) -> Vector3<f64> {
        self.camera.ray_in_cam(Point2::new(u, v)).into_inner()
    }

    /// Camera centre in the world (mesh, cm) frame.
    pub fn centre_in_world(&self) -> Point3<f64> {
        self.cam_from_world.centre()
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
            model: self.camera.model.name().into(),
            width: self.camera.width,
            height: self.camera.height,
            params: self.camera.params.clone(),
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
    /// COLMAP model name (`PINHOLE`, `SIMPLE_RADIAL`, ...).
    pub model: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Parameters in COLMAP order (focal lengths and principal point in pixels).
    pub params: Vec<f64>,
    /// The camera pose, translation in model units.
    pub cam_from_world: PoseJson,
    /// The capture's Specim `datacube_angle` in degrees, when recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub datacube_angle: Option<i64>,
}

/// A pose in a camera JSON: `cam_from_world`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoseJson {
    /// Rotation as a quaternion (w, x, y, z).
    pub rotation_wxyz: [f64; 4],
    /// Translation (model units).
    pub translation: [f64; 3],
}

impl CameraJson {
    /// Reads a camera JSON file.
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
