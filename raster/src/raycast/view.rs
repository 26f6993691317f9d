//! Where per-pixel rays come from: a perspective camera with its pose, or an orthographic one.

use nalgebra::{Point2, Point3, Vector3};

use crate::{Camera, OrthoCamera, RasterError, Rigid3};

/// A source of one ray per pixel centre. Directions are scaled so that their camera-frame z
/// component is 1: the ray parameter of a hit is then its camera-frame depth.
pub trait View: Sync {
    /// Image width in pixels.
    fn width(&self) -> u32;
    /// Image height in pixels.
    fn height(&self) -> u32;
    /// Ray (origin, direction) in world coordinates through the centre of pixel (col, row),
    /// i.e. through the COLMAP pixel coordinate (col + 0.5, row + 0.5).
    fn ray_in_world(&self, col: u32, row: u32) -> (Point3<f64>, Vector3<f64>);
    /// The transform from world to camera frame (for camera-frame normals).
    fn cam_from_world(&self) -> &Rigid3;
}

/// A perspective COLMAP camera seen from a pose.
#[derive(Debug, Clone)]
pub struct PerspectiveView<'a> {
    camera: &'a Camera,
    cam_from_world: Rigid3,
    world_from_cam: Rigid3,
}

impl<'a> PerspectiveView<'a> {
    /// Checks the camera (supported model, parameters) and pose (finite).
    pub fn new(camera: &'a Camera, cam_from_world: Rigid3) -> Result<Self, RasterError> {
        camera.validate()?;
        let finite = cam_from_world.translation.iter().all(|c| c.is_finite())
            && cam_from_world.rotation.coords.iter().all(|c| c.is_finite());
        if !finite {
            return Err(RasterError::InvalidCamera(
                "camera pose is not finite".into(),
            ));
        }
        if camera.width == 0 || camera.height == 0 {
            return Err(RasterError::InvalidCamera(format!(
                "image size {}x{} is empty",
                camera.width, camera.height
            )));
        }
        Ok(Self {
            camera,
            cam_from_world,
            world_from_cam: cam_from_world.inverse(),
        })
    }

    /// The camera this view casts through.
    pub fn camera(&self) -> &Camera {
        self.camera
    }
}

impl View for PerspectiveView<'_> {
    fn width(&self) -> u32 {
        self.camera.width
    }

    fn height(&self) -> u32 {
        self.camera.height
    }

    fn ray_in_world(&self, col: u32, row: u32) -> (Point3<f64>, Vector3<f64>) {
        let pixel = Point2::new(col as f64 + 0.5, row as f64 + 0.5);
        let xy = self.camera.cam_from_img(pixel);
        let dir_in_cam = Vector3::new(xy.x, xy.y, 1.0);
        let origin = Point3::from(self.world_from_cam.translation);
        (origin, self.world_from_cam.rotation * dir_in_cam)
    }

    fn cam_from_world(&self) -> &Rigid3 {
        &self.cam_from_world
    }
}

impl View for OrthoCamera {
    fn width(&self) -> u32 {
        self.width
    }

    fn height(&self) -> u32 {
        self.height
    }

    fn ray_in_world(&self, col: u32, row: u32) -> (Point3<f64>, Vector3<f64>) {
        let pixel = Point2::new(col as f64 + 0.5, row as f64 + 0.5);
        let origin_in_cam = self.ray_origin_in_cam(pixel);
        let world_from_cam = self.cam_from_world.inverse();
        (
            world_from_cam.transform_point(&origin_in_cam),
            world_from_cam.rotation * Vector3::z(),
        )
    }

    fn cam_from_world(&self) -> &Rigid3 {
        &self.cam_from_world
    }
}
