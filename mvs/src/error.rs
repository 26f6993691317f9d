//! Errors of the MVS crate. Every error that concerns a file names it.

/// Errors of densification, fusion, cloud I/O and evaluation.
#[derive(Debug, thiserror::Error)]
pub enum MvsError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is wrong (parse error, bad size, unsupported format).
    #[error("{path}: {message}")]
    BadFile {
        /// The file concerned.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// The scene (cameras, poses, points) cannot be densified as given.
    #[error("invalid scene: {0}")]
    InvalidScene(String),
    /// The COLMAP model could not be read.
    #[error(transparent)]
    Model(#[from] sherd_sfm::model::ModelError),
    /// An option is out of its documented range.
    #[error("invalid option: {0}")]
    InvalidOption(String),
    /// The call was stopped through its control (the source chain holds
    /// [`sherd_io::Cancelled`]).
    #[error("stopped")]
    Cancelled(#[from] sherd_io::Cancelled),
    /// The work cannot fit in the memory the system has left (checked before it starts).
    #[error("not enough memory: {0}")]
    InsufficientMemory(String),
}

impl MvsError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }

    pub(crate) fn bad_file(path: &std::path::Path, message: impl Into<String>) -> Self {
        Self::BadFile {
            path: path.display().to_string(),
            message: message.into(),
        }
    }
}
