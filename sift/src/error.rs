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
    /// An option is out of its range (the message names it).
    #[error("invalid options: {0}")]
    InvalidOptions(String),
    /// An image could not be decoded.
    #[error("{path}: cannot read image: {message}")]
    ImageRead {
        /// The image file.
        path: String,
        /// The decoder's reason.
        message: String,
    },
    /// An image has zero width or height.
    #[error("{path}: image has zero size ({width}x{height})")]
    ZeroSize {
        /// The image file.
        path: String,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// An image is smaller than SIFT needs ([`MIN_IMAGE_SIDE`](crate::MIN_IMAGE_SIDE)).
    #[error("{path}: image is too small for SIFT ({width}x{height}, need at least {min}x{min})")]
    TooSmall {
        /// The image file.
        path: String,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
        /// The smallest side accepted, in pixels.
        min: u32,
    },
    /// A mask's size differs from its image's.
    #[error("{path}: mask is {mask_width}x{mask_height} but the image is {width}x{height}")]
    MaskSize {
        /// The mask file.
        path: String,
        /// Mask width in pixels.
        mask_width: u32,
        /// Mask height in pixels.
        mask_height: u32,
        /// Image width in pixels.
        width: u32,
        /// Image height in pixels.
        height: u32,
    },
    /// A pair list file is malformed (a line without two names, an unknown image).
    #[error("{path}: {message}")]
    PairList {
        /// The pair list file.
        path: String,
        /// What is wrong, with the line number.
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
    /// Features that cannot be used as given (the message says why).
    #[error("invalid features: {0}")]
    InvalidFeatures(String),
}
