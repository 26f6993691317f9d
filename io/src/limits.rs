//! The one size guard: every allocation whose size comes from a file (an image header, a camera
//! in a model, an ENVI header) or from an option (`--scale`, `--dilate`) is checked here first,
//! so a lying or huge size gives an error naming the input instead of an abort.
//!
//! Limits (process-wide, read once):
//! - image pixels: [`DEFAULT_MAX_IMAGE_PIXELS`] (200 MP: 4.4x the 45 MP photos of the D5.3
//!   capture), raised with `SHERD_MAX_IMAGE_PIXELS=N` or the CLI's `--max-image-pixels N`;
//! - one buffer: [`DEFAULT_MAX_ALLOC_BYTES`] (8 GiB, a third of the 24 GiB target machine),
//!   raised with `SHERD_MAX_ALLOC_BYTES=N` or `--max-alloc-bytes N`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use crate::error::SizeError;

/// Default largest image (width x height) any stage decodes or allocates.
pub const DEFAULT_MAX_IMAGE_PIXELS: u64 = 200_000_000;
/// Default largest single buffer, in bytes.
pub const DEFAULT_MAX_ALLOC_BYTES: u64 = 8 << 30;
/// Environment variable raising the image limit.
pub const MAX_IMAGE_PIXELS_ENV: &str = "SHERD_MAX_IMAGE_PIXELS";
/// Environment variable raising the buffer limit.
pub const MAX_ALLOC_BYTES_ENV: &str = "SHERD_MAX_ALLOC_BYTES";

/// 0 = not overridden by the application.
static IMAGE_OVERRIDE: AtomicU64 = AtomicU64::new(0);
static ALLOC_OVERRIDE: AtomicU64 = AtomicU64::new(0);

fn from_env(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.trim().replace('_', "").parse::<u64>().ok())
        .filter(|&v| v > 0)
        .unwrap_or(default)
}

/// The image limit in pixels (the application's override, else the environment, else default).
pub fn max_image_pixels() -> u64 {
    static ENV: OnceLock<u64> = OnceLock::new();
    match IMAGE_OVERRIDE.load(Ordering::Relaxed) {
        0 => *ENV.get_or_init(|| from_env(MAX_IMAGE_PIXELS_ENV, DEFAULT_MAX_IMAGE_PIXELS)),
        v => v,
    }
}

/// The buffer limit in bytes.
pub fn max_alloc_bytes() -> u64 {
    static ENV: OnceLock<u64> = OnceLock::new();
    match ALLOC_OVERRIDE.load(Ordering::Relaxed) {
        0 => *ENV.get_or_init(|| from_env(MAX_ALLOC_BYTES_ENV, DEFAULT_MAX_ALLOC_BYTES)),
        v => v,
    }
}

/// Sets the image limit for this process (the CLI's `--max-image-pixels`); 0 restores default.
pub fn set_max_image_pixels(pixels: u64) {
    IMAGE_OVERRIDE.store(pixels, Ordering::Relaxed);
}

/// Sets the buffer limit for this process (the CLI's `--max-alloc-bytes`); 0 restores default.
pub fn set_max_alloc_bytes(bytes: u64) {
    ALLOC_OVERRIDE.store(bytes, Ordering::Relaxed);
}

/// Checks an image or raster of `width x height` before it is allocated; its pixel count.
/// `what` names the input ("photos/a.jpg", "camera 3 of model/cameras.bin", "--scale").
pub fn check_image_size(width: u64, height: u64, what: &str) -> Result<usize, SizeError> {
    if width == 0 || height == 0 {
        return Err(SizeError {
            what: what.to_string(),
            message: format!("image size {width} x {height} is empty"),
        });
    }
    let limit = max_image_pixels();
    let pixels = width.checked_mul(height).filter(|&p| p <= limit);
    let Some(pixels) = pixels else {
        return Err(SizeError {
            what: what.to_string(),
            message: format!(
                "image size {width} x {height} ({:.0} MP) is over the limit of {:.0} MP \
                 (raise it with --max-image-pixels or {MAX_IMAGE_PIXELS_ENV})",
                width as f64 * height as f64 / 1e6,
                limit as f64 / 1e6
            ),
        });
    };
    usize::try_from(pixels).map_err(|_| SizeError {
        what: what.to_string(),
        message: format!("image size {width} x {height} does not fit in memory on this platform"),
    })
}

/// Checks a buffer of `count` elements of `elem_bytes` each before it is allocated; `count`.
pub fn check_buffer(count: u64, elem_bytes: u64, what: &str) -> Result<usize, SizeError> {
    let limit = max_alloc_bytes();
    let bytes = count.checked_mul(elem_bytes).filter(|&b| b <= limit);
    let Some(_) = bytes else {
        return Err(SizeError {
            what: what.to_string(),
            message: format!(
                "{count} elements of {elem_bytes} bytes ({:.1} GB) are over the limit of {:.1} GB \
                 for one buffer (raise it with --max-alloc-bytes or {MAX_ALLOC_BYTES_ENV})",
                count as f64 * elem_bytes as f64 / 1e9,
                limit as f64 / 1e9
            ),
        });
    };
    usize::try_from(count).map_err(|_| SizeError {
        what: what.to_string(),
        message: format!("{count} elements do not fit in memory on this platform"),
    })
}
