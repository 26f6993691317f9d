//! Pinhole views: the only camera model PatchMatch works with (inputs are undistorted first).
//!
//! Pixel coordinates follow COLMAP: the centre of the top-left pixel is (0.5, 0.5), so pixel
//! index `(i, j)` has coordinates `(i + 0.5, j + 0.5)`.

use nalgebra::{Matrix3, Vector3};

use crate::MvsError;

/// Pinhole intrinsics with the image size they belong to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Pinhole {
    /// Checks the intrinsics are usable (positive focal lengths and size, finite values).
    pub fn validate(&self) -> Result<(), MvsError> {
        let finite = [self.fx, self.fy, self.cx, self.cy]
            .iter()
            .all(|v| v.is_finite());
        if !finite || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(MvsError::InvalidScene(format!(
                "camera with focal lengths ({}, {}) and principal point ({}, {}): focal lengths must be positive and finite",
                self.fx, self.fy, self.cx, self.cy
            )));
        }
        if self.width == 0 || self.height == 0 {
            return Err(MvsError::InvalidScene("camera with zero image size".into()));
        }
        Ok(())
    }

    /// The calibration matrix K.
    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// K^-1.
    pub fn k_inv(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0 / self.fx,
            0.0,
            -self.cx / self.fx,
            0.0,
            1.0 / self.fy,
            -self.cy / self.fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// The same camera for an image resampled to `width` x `height` (pixel corners map to
    /// pixel corners, so the principal point scales with the size).
    pub fn resized(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Self {
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            width,
            height,
        }
    }
}

/// One posed image: intrinsics and `cam_from_world` as a rotation matrix and translation.
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// Image file name, relative to the image folder.
    pub name: String,
    /// Intrinsics at this view's image size.
    pub camera: Pinhole,
    /// Rotation of `cam_from_world`.
    pub rotation_cam_from_world: Matrix3<f64>,
    /// Translation of `cam_from_world`.
    pub translation_cam_from_world: Vector3<f64>,
}

impl View {
    /// Camera centre in world coordinates.
    pub fn centre_in_world(&self) -> Vector3<f64> {
        -(self.rotation_cam_from_world.transpose() * self.translation_cam_from_world)
    }

    /// Maps a world point into the camera frame.
    pub fn point_in_cam(&self, point_in_world: &Vector3<f64>) -> Vector3<f64> {
        self.rotation_cam_from_world * point_in_world + self.translation_cam_from_world
    }

    /// Maps a camera-frame point into the world frame.
    pub fn point_in_world(&self, point_in_cam: &Vector3<f64>) -> Vector3<f64> {
        self.rotation_cam_from_world.transpose() * (point_in_cam - self.translation_cam_from_world)
    }

    /// Projects a world point to pixel coordinates and depth; `None` behind the camera.
    pub fn project(&self, point_in_world: &Vector3<f64>) -> Option<(f64, f64, f64)> {
        let p = self.point_in_cam(point_in_world);
        if p.z <= 0.0 {
            return None;
        }
        let c = &self.camera;
        Some((c.fx * p.x / p.z + c.cx, c.fy * p.y / p.z + c.cy, p.z))
    }

    /// The world point at pixel coordinates `(u, v)` and depth `depth` (z in the camera).
    pub fn unproject(&self, u: f64, v: f64, depth: f64) -> Vector3<f64> {
        let c = &self.camera;
        let point_in_cam =
            Vector3::new((u - c.cx) / c.fx * depth, (v - c.cy) / c.fy * depth, depth);
        self.point_in_world(&point_in_cam)
    }

    /// Unit viewing direction (optical axis) in world coordinates.
    pub fn axis_in_world(&self) -> Vector3<f64> {
        self.rotation_cam_from_world.transpose() * Vector3::z()
    }

    /// The view with its intrinsics rescaled to another image size.
    pub fn resized(&self, width: u32, height: u32) -> Self {
        Self {
            camera: self.camera.resized(width, height),
            ..self.clone()
        }
    }
}
