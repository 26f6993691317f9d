//! Errors of the sift crate. Every variant that concerns a file names it.

/// Errors of SIFT extraction and matching.
#[derive(Debug, thiserror::Error)]
pub enum SiftError {
    /// An output could not be written (disk full, permissions); names the final path.
    #[error(transparent)]
    Write(#[from] sherd_io::WriteError),
    /// A size read from a file or an option is over the size guard's limit.
    #[error(transparent)]
    Size(#[from] sherd_io::SizeError),
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    #[error("{path}: cannot read image: {message}")]
    ImageRead { path: String, message: String },
    #[error("{path}: image has zero size ({width}x{height})")]
    ZeroSize {
        path: String,
        width: u32,
        height: u32,
    },
    #[error("{path}: image is too small for SIFT ({width}x{height}, need at least {min}x{min})")]
    TooSmall {
        path: String,
        width: u32,
        height: u32,
        min: u32,
    },
    #[error("{path}: mask is {mask_width}x{mask_height} but the image is {width}x{height}")]
    MaskSize {
        path: String,
        mask_width: u32,
        mask_height: u32,
        width: u32,
        height: u32,
    },
    #[error("{path}: {message}")]
    PairList { path: String, message: String },
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("invalid features: {0}")]
    InvalidFeatures(String),
}
