//! sherd-raster: image formation. Camera models (COLMAP conventions), poses and similarity
//! transforms, triangle meshes and their I/O, BVH ray casting into per-pixel buffers.

#![forbid(unsafe_code)]

pub mod camera;
pub mod io;
pub mod mesh;
pub mod pose;
pub mod raycast;

pub use camera::{Camera, CameraModelId, OrthoCamera, ProjectionJacobians};
pub use mesh::{Mesh, Texture};
pub use pose::{Rigid3, Sim3};

/// Errors of the raster crate. I/O errors carry the path they concern.
#[derive(Debug, thiserror::Error)]
pub enum RasterError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}
