//! Errors of model I/O and comparison. Every error names the file it concerns.

use std::path::Path;

/// Errors of reading, writing and comparing reconstruction models.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    /// An I/O error on `path`.
    #[error("{path}: {source}")]
    Io {
        /// The file concerned.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A text file with a malformed line (1-based line number).
    #[error("{path}:{line}: {message}")]
    Parse {
        /// The file.
        path: String,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A malformed binary file, a missing file or an inconsistent model.
    #[error("{path}: {message}")]
    Format {
        /// The file (or model folder) concerned.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// A problem that concerns no single file (for example, too few common images to compare).
    #[error("{0}")]
    Invalid(String),
}

impl ModelError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.display().to_string(),
            source,
        }
    }

    pub(crate) fn parse(path: &Path, line: usize, message: impl Into<String>) -> Self {
        Self::Parse {
            path: path.display().to_string(),
            line,
            message: message.into(),
        }
    }

    pub(crate) fn format(path: &Path, message: impl Into<String>) -> Self {
        Self::Format {
            path: path.display().to_string(),
            message: message.into(),
        }
    }
}
