//! Errors of bundle adjustment and its file formats.

use crate::estimators::EstimatorError;
use crate::geometry::camera_model::CameraModelError;

/// Errors of the bundle adjuster and the BAL reader/writer.
#[derive(Debug, thiserror::Error)]
pub enum BaError {
    /// The problem is inconsistent (indices out of range, non-finite values, bad models).
    #[error("invalid bundle problem: {0}")]
    InvalidProblem(String),
    /// An option is out of range.
    #[error("invalid bundle options: {0}")]
    InvalidOptions(String),
    /// Camera `camera` (its index in the problem or the mapper input) cannot be projected.
    #[error("camera {camera}: {source}")]
    InvalidCamera {
        /// The camera's index.
        camera: usize,
        /// What is wrong with it.
        #[source]
        source: CameraModelError,
    },
    /// An estimation on the way (absolute pose before its refinement) could not run.
    #[error(transparent)]
    Estimator(#[from] EstimatorError),
    /// The linear solver failed (for example a matrix that is not positive definite).
    #[error("linear solver failed: {0}")]
    LinearSolver(String),
    /// A BAL file is malformed.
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
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// The call was stopped through its [`sherd_io::Control`] (the source chain holds
    /// [`sherd_io::Cancelled`]).
    #[error("mapping stopped")]
    Cancelled(#[from] sherd_io::Cancelled),
}
