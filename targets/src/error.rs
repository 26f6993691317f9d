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
    /// The mesh is unusable (the message says why).
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// The HSI camera is unusable (model, parameters, size or pose).
    #[error("invalid camera: {0}")]
    InvalidCamera(String),
    /// The label image is unusable (size, content).
    #[error("invalid label image: {0}")]
    InvalidLabels(String),
    /// An option is out of range.
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    /// The HSI camera sees no face of the mesh.
    #[error("no face of the mesh is visible from the HSI camera ({0})")]
    NothingVisible(String),
    /// Silhouette registration found no camera.
    #[error("registration failed: {0}")]
    Registration(String),
    /// A file's content is wrong (not the JSON expected, an unreadable image, ...).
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
