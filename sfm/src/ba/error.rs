//! Errors of bundle adjustment and its file formats.

/// Errors of the bundle adjuster and the BAL reader/writer.
#[derive(Debug, thiserror::Error)]
pub enum BaError {
    #[error("invalid bundle problem: {0}")]
    InvalidProblem(String),
    #[error("invalid bundle options: {0}")]
    InvalidOptions(String),
    #[error("camera model {0} is not supported by the bundle adjuster")]
    UnsupportedModel(&'static str),
    #[error("linear solver failed: {0}")]
    LinearSolver(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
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
