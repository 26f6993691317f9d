//! Orthographic cameras (for silhouettes and top views): parallel rays along the camera +z.

use nalgebra::{Point2, Point3, Vector3};

use crate::{GeometryError, Rigid3};

/// An orthographic camera. Camera frame as for perspective cameras (x right, y down, z
/// forward); the pixel of a camera-frame point is `(x / pixel_size + cx, y / pixel_size + cy)`,
/// whatever its depth. Rays start on the camera's z = 0 plane and go along +z, so place the
/// camera in front of the object.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrthoCamera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Size of one pixel in world units.
    pub pixel_size: f64,
    /// Pixel where the camera's z axis pierces the image (COLMAP convention: (w/2, h/2) is the
    /// image centre).
    pub principal_point: Point2<f64>,
    /// The pose: maps world points into the camera frame.
    pub cam_from_world: Rigid3,
}

impl OrthoCamera {
    /// A camera centred on its z axis.
    pub fn new(
        width: u32,
        height: u32,
        pixel_size: f64,
        cam_from_world: Rigid3,
    ) -> Result<Self, GeometryError> {
        let camera = Self {
            width,
            height,
            pixel_size,
            principal_point: Point2::new(width as f64 / 2.0, height as f64 / 2.0),
            cam_from_world,
        };
        camera.validate()?;
        Ok(camera)
    }

    /// Checks that the pixel size is positive and finite and the principal point finite.
    pub fn validate(&self) -> Result<(), GeometryError> {
        if !(self.pixel_size > 0.0 && self.pixel_size.is_finite()) {
            return Err(GeometryError::InvalidCamera(format!(
                "orthographic pixel size must be positive and finite, got {}",
                self.pixel_size
            )));
        }
        if !(self.principal_point.x.is_finite() && self.principal_point.y.is_finite()) {
            return Err(GeometryError::InvalidCamera(
                "orthographic principal point is not finite".into(),
            ));
        }
        Ok(())
    }

    /// Pixel of a camera-frame point (depth ignored).
    pub fn project(&self, point_in_cam: &Vector3<f64>) -> Point2<f64> {
        Point2::new(
            point_in_cam.x / self.pixel_size + self.principal_point.x,
            point_in_cam.y / self.pixel_size + self.principal_point.y,
        )
    }

    /// Origin (camera frame, on z = 0) of the ray through a pixel; its direction is +z.
    pub fn ray_origin_in_cam(&self, pixel: Point2<f64>) -> Point3<f64> {
        Point3::new(
            (pixel.x - self.principal_point.x) * self.pixel_size,
            (pixel.y - self.principal_point.y) * self.pixel_size,
            0.0,
        )
    }
}
