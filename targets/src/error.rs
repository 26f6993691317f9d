//! Errors of the target-selection crate.

/// Everything that can go wrong while selecting targets. Messages name the input concerned.
#[derive(Debug, thiserror::Error)]
pub enum TargetsError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    #[error("invalid label image: {0}")]
    InvalidLabels(String),
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    #[error("no face of the mesh is visible from the HSI camera ({0})")]
    NothingVisible(String),
    #[error("registration failed: {0}")]
    Registration(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

impl TargetsError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }
    pub(crate) fn file(path: &std::path::Path, message: impl Into<String>) -> Self {
        Self::File {
            path: path.display().to_string(),
            message: message.into(),
        }
    }
}
