//! sherd-raster: image formation. Triangle meshes and their I/O, BVH ray casting into
//! per-pixel buffers. The camera models and poses it renders with are sherd-geometry's,
//! re-exported here ([`camera`], [`pose`]) for the crates that render.
//!
//! A camera 5 units in front of a square projects the square's centre to the image centre, and
//! the depth buffer cast through it sees the square at depth 5:
//!
//! ```
//! use nalgebra::{Point2, Point3, UnitQuaternion, Vector3};
//! use sherd_raster::raycast::{PerspectiveView, RayCaster};
//! use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};
//!
//! // SIMPLE_PINHOLE: f, cx, cy in pixels.
//! let camera = Camera::new(CameraModelId::SimplePinhole, 64, 64, vec![64.0, 32.0, 32.0])?;
//! let cam_from_world = Rigid3::new(UnitQuaternion::identity(), Vector3::new(0.0, 0.0, 5.0));
//! let point_in_cam = cam_from_world.transform_point(&Point3::origin());
//! assert_eq!(camera.project(&point_in_cam.coords), Some(Point2::new(32.0, 32.0)));
//!
//! // A 2 x 2 square in the z = 0 plane of the world frame.
//! let mesh = Mesh {
//!     positions: vec![
//!         Point3::new(-1.0, -1.0, 0.0),
//!         Point3::new(1.0, -1.0, 0.0),
//!         Point3::new(1.0, 1.0, 0.0),
//!         Point3::new(-1.0, 1.0, 0.0),
//!     ],
//!     faces: vec![[0, 1, 2], [0, 2, 3]],
//!     ..Mesh::default()
//! };
//! let caster = RayCaster::new(&mesh)?;
//! let depth = caster.depth_buffer(&PerspectiveView::new(&camera, cam_from_world)?);
//! let centre = depth.depth[32 * 64 + 32];
//! assert!((centre - 5.0).abs() < 1e-4);
//! assert_eq!(depth.depth[0], 0.0); // the corner pixel sees nothing
//! # Ok::<(), sherd_raster::RasterError>(())
//! ```

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod io;
pub mod mesh;
pub mod raycast;

pub use mesh::{Mesh, Texture};
pub use pose::{Rigid3, Sim3};
pub use sherd_geometry::{camera, pose, GeometryError};
pub use sherd_geometry::{Camera, CameraModelId, OrthoCamera, ProjectionJacobians};

/// Errors of the raster crate. I/O errors carry the path they concern.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    /// A camera is unusable (unsupported model, wrong parameter count, non-finite or
    /// non-positive values, bad size or pose).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// A camera or pose was refused by sherd-geometry.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A mesh is unusable (non-finite positions, face indices out of range, inconsistent
    /// attribute lengths, no faces).
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// A file's content or format is wrong (a malformed mesh, an unknown extension, a buffer
    /// that cannot be encoded).
    #[error("{path}: {message}")]
    File {
        /// The file concerned.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// An I/O error on `path`.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
}
