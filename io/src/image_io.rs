//! Image files through the guard and the writer: the size is read from the header and checked
//! before anything is decoded, the decoder's own allocation limit is set (a header can lie), and
//! encoded images go through the atomic writer.

use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageFormat, ImageReader};

use crate::error::{SizeError, WriteError};
use crate::limits::{check_image_size, max_alloc_bytes};

/// Why an image could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ImageFileError {
    /// The file could not be opened or read.
    #[error("cannot read image {}: {source}", path.display())]
    Io {
        /// The image.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: std::io::Error,
    },
    /// The content is not an image this build reads, or it is corrupt.
    #[error("cannot decode image {}: {message}", path.display())]
    Decode {
        /// The image.
        path: PathBuf,
        /// What the decoder said.
        message: String,
    },
    /// The image is larger than the size guard allows.
    #[error(transparent)]
    Size(#[from] SizeError),
    /// The image could not be encoded or written.
    #[error(transparent)]
    Write(#[from] WriteError),
}

impl ImageFileError {
    /// The problem without the path, for callers whose own error names the file.
    pub fn reason(&self) -> String {
        match self {
            Self::Io { source, .. } => source.to_string(),
            Self::Decode { message, .. } => message.clone(),
            Self::Size(e) => e.message.clone(),
            Self::Write(e) => e.to_string(),
        }
    }
}

fn open(path: &Path) -> Result<ImageReader<std::io::BufReader<std::fs::File>>, ImageFileError> {
    let io = |source| ImageFileError::Io {
        path: path.to_path_buf(),
        source,
    };
    ImageReader::open(path)
        .map_err(io)?
        .with_guessed_format()
        .map_err(io)
}

fn decode_error(path: &Path, e: impl std::fmt::Display) -> ImageFileError {
    ImageFileError::Decode {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Width and height from the header, without decoding; checked against the size guard.
pub fn image_size(path: &Path) -> Result<(u32, u32), ImageFileError> {
    let (w, h) = open(path)?
        .into_dimensions()
        .map_err(|e| decode_error(path, e))?;
    check_image_size(w as u64, h as u64, &path.display().to_string())?;
    Ok((w, h))
}

/// Decodes an image after checking its header's size against the guard.
pub fn decode_image(path: &Path) -> Result<DynamicImage, ImageFileError> {
    image_size(path)?;
    let mut reader = open(path)?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(max_alloc_bytes());
    reader.limits(limits);
    reader.decode().map_err(|e| decode_error(path, e))
}

/// Encodes `img` in the format its extension names (PNG when there is none or it is unknown).
pub fn encode_image(path: &Path, img: &DynamicImage) -> Result<Vec<u8>, ImageFileError> {
    let format = ImageFormat::from_path(path).unwrap_or(ImageFormat::Png);
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), format)
        .map_err(|e| {
            ImageFileError::Write(WriteError::new(
                path,
                std::io::Error::other(format!("cannot encode image: {e}")),
            ))
        })?;
    Ok(bytes)
}

/// Encodes and writes `img` atomically.
pub fn write_image(path: &Path, img: &DynamicImage) -> Result<(), ImageFileError> {
    let bytes = encode_image(path, img)?;
    crate::atomic::write_atomic(path, &bytes)?;
    Ok(())
}
