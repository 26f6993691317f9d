//! sherd-geometry: the camera models (COLMAP's conventions and parameter orders) with their
//! analytic Jacobians, rigid and similarity transforms, and Umeyama alignment. It depends on
//! nalgebra only, so that structure from motion, target selection and rendering share one
//! projection without pulling in image or mesh I/O.
//!
//! A camera 5 units in front of the origin projects it to the principal point, and the
//! Jacobian of the pixel with respect to the point is the perspective one:
//!
//! ```
//! use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
//! use sherd_geometry::{Camera, CameraModelId, Rigid3};
//!
//! // SIMPLE_PINHOLE: f, cx, cy in pixels.
//! let camera = Camera::new(CameraModelId::SimplePinhole, 64, 64, vec![64.0, 32.0, 32.0])?;
//! let cam_from_world = Rigid3::new(UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 5.0));
//! let point_in_cam = cam_from_world.transform_point(&Point3::origin());
//! assert_eq!(camera.project(&point_in_cam.coords), Some(Point2::new(32.0, 32.0)));
//! let j = camera.project_with_jacobians(&point_in_cam.coords).unwrap();
//! assert!((j.d_pixel_d_point[(0, 0)] - 64.0 / 5.0).abs() < 1e-12);
//! # Ok::<(), sherd_geometry::GeometryError>(())
//! ```

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod camera;
pub mod pose;

pub use camera::{Camera, CameraModelId, OrthoCamera, ProjectionJacobians};
pub use pose::{Rigid3, Sim3};

/// Errors of the geometry crate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A camera is unusable (unsupported model, wrong parameter count, non-finite or
    /// non-positive values, bad size or pose).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
}
