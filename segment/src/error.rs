//! Errors of the segment crate. File errors carry the path they concern.

/// Everything that can go wrong reading cubes, preparing features or clustering.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A file exists but its content is wrong (bad header, truncated data, ...).
    #[error("{path}: {message}")]
    File {
        /// The file concerned.
        path: String,
        /// What is wrong with it.
        message: String,
    },
    /// Input data that cannot be processed (NaN features, too few pixels, ...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// The cube shows no signal above its noise (every band is noise): nothing to cluster.
    #[error("no signal: {0}")]
    NoSignal(String),
    /// Options that are out of range.
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    /// A PNG could not be read or written.
    #[error("{path}: {message}")]
    Image {
        /// The image file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

impl SegmentError {
    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        SegmentError::Io {
            path: path.display().to_string(),
            source,
        }
    }
    pub(crate) fn file(path: &std::path::Path, message: impl Into<String>) -> Self {
        SegmentError::File {
            path: path.display().to_string(),
            message: message.into(),
        }
    }
}

/// Result with a [`SegmentError`].
pub type Result<T> = std::result::Result<T, SegmentError>;
