//! Image loading as COLMAP does it for SIFT: 8-bit grey via FreeImage's Rec. 709 luma, rounded,
//! and decoding at the size SIFT needs.
//!
//! [`read_grey_for_sift`] decodes a photo for extraction at `max_image_size` (COLMAP's 3200 by
//! default). A JPEG whose larger side is at least twice that is decoded with DCT scaling by 1/2,
//! 1/4 or 1/8 (the largest reduction that keeps the larger side >= `max_image_size`), then
//! resampled with the same bilinear filter as [`downscale`] to the size COLMAP's `ScaleBitmap`
//! gives from the full size; the scale factors are those from the full size, so keypoints are
//! returned in the full-resolution pixel frame. Every other image (smaller JPEGs, PNG, TIFF,
//! CMYK or 12-bit JPEGs) is decoded at full size and downscaled exactly as before, so its
//! features are bit-identical to [`read_grey`] followed by [`crate::extract_grey`].
//!
//! Memory model, per image being decoded (one per extraction thread): the file's bytes, the
//! decoded pixels at the reduced size (RGB, 3 bytes a pixel), their grey conversion (1 byte a
//! pixel) and the resampled grey image. For an 8256x5504 JPEG (45 MP) at the 3200 default that
//! is the file (~5-25 MB), 4128x2752 RGB (34 MB) and grey (11 MB), and 3200x2133 grey (7 MB),
//! instead of 136 MB of RGB and 45 MB of grey at full size; the RGB buffer is dropped before the
//! resampling. [`image_dimensions`] reads only a file's header (for a JPEG, the markers up to
//! the frame header), so that a capture's sizes can be checked before anything is decoded.

use std::io::{BufReader, Cursor, Read, Seek};
use std::path::Path;

use image::{DynamicImage, GrayImage};

use crate::SiftError;

/// An 8-bit grey image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct GreyImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` bytes, top row first.
    pub data: Vec<u8>,
}

/// FreeImage's `GREY(r, g, b)`: Rec. 709 luma rounded to the nearest byte.
#[inline]
fn luma_rec709(r: u8, g: u8, b: u8) -> u8 {
    let v = 0.2126f32 * r as f32 + 0.7152f32 * g as f32 + 0.0722f32 * b as f32 + 0.5;
    v.min(255.0) as u8
}

/// Converts any decoded image to 8-bit grey. Images with more than 8 bits per sample are
/// reduced to 8 bits first (as FreeImage's conversion does), alpha is ignored.
pub fn to_grey(img: &DynamicImage) -> GreyImage {
    let (width, height) = (img.width() as usize, img.height() as usize);
    let data = match img {
        DynamicImage::ImageLuma8(g) => g.as_raw().clone(),
        DynamicImage::ImageRgb8(rgb) => rgb
            .as_raw()
            .chunks_exact(3)
            .map(|p| luma_rec709(p[0], p[1], p[2]))
            .collect(),
        DynamicImage::ImageRgba8(rgba) => rgba
            .as_raw()
            .chunks_exact(4)
            .map(|p| luma_rec709(p[0], p[1], p[2]))
            .collect(),
        DynamicImage::ImageLuma16(_)
        | DynamicImage::ImageLumaA8(_)
        | DynamicImage::ImageLumaA16(_) => img.to_luma8().into_raw(),
        other => other
            .to_rgb8()
            .as_raw()
            .chunks_exact(3)
            .map(|p| luma_rec709(p[0], p[1], p[2]))
            .collect(),
    };
    GreyImage {
        width,
        height,
        data,
    }
}

/// A JPEG whose main image ends before its EOI marker decodes to a partly grey picture
/// without any decoder error; reject it. The EOI must lie in the second half of the file
/// (an EXIF thumbnail has its own EOI near the start; entropy-coded data never contains one).
fn jpeg_is_truncated(bytes: &[u8]) -> bool {
    let tail = &bytes[bytes.len() / 2..];
    !tail.windows(2).any(|w| w == [0xFF, 0xD9])
}

fn read_error(path: &Path, message: impl ToString) -> SiftError {
    SiftError::ImageRead {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

fn io_error(path: &Path, source: std::io::Error) -> SiftError {
    SiftError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn check_size(path: &Path, width: u32, height: u32) -> Result<(), SiftError> {
    if width == 0 || height == 0 {
        return Err(SiftError::ZeroSize {
            path: path.display().to_string(),
            width,
            height,
        });
    }
    // The size guard, before anything of this size is allocated.
    sherd_io::check_image_size(width.into(), height.into(), &path.display().to_string())?;
    Ok(())
}

/// Reads an image file's bytes and format, rejecting a truncated JPEG.
fn read_checked(path: &Path) -> Result<(Vec<u8>, image::ImageFormat), SiftError> {
    let bytes = std::fs::read(path).map_err(|e| io_error(path, e))?;
    let format = image::guess_format(&bytes).map_err(|e| read_error(path, e))?;
    if format == image::ImageFormat::Jpeg && jpeg_is_truncated(&bytes) {
        return Err(read_error(path, "truncated JPEG (no end-of-image marker)"));
    }
    Ok((bytes, format))
}

fn decode_bytes(
    path: &Path,
    bytes: &[u8],
    format: image::ImageFormat,
) -> Result<DynamicImage, SiftError> {
    // The header's size first: a huge (or lying) header must not size the decode.
    let (w, h) = image::ImageReader::with_format(Cursor::new(bytes), format)
        .into_dimensions()
        .map_err(|e| read_error(path, e))?;
    check_size(path, w, h)?;
    let img =
        image::load_from_memory_with_format(bytes, format).map_err(|e| read_error(path, e))?;
    check_size(path, img.width(), img.height())?;
    Ok(img)
}

/// Decodes an image file; errors name the file (missing, truncated, corrupt, unsupported).
pub fn decode(path: &Path) -> Result<DynamicImage, SiftError> {
    let (bytes, format) = read_checked(path)?;
    decode_bytes(path, &bytes, format)
}

/// An image file's width and height from its header, without decoding its pixels (for a JPEG,
/// only the markers up to its frame header are read). Errors name the file.
pub fn image_dimensions(path: &Path) -> Result<(u32, u32), SiftError> {
    let file = std::fs::File::open(path).map_err(|e| io_error(path, e))?;
    let mut reader = BufReader::new(file);
    let mut magic = [0u8; 3];
    let is_jpeg = reader.read_exact(&mut magic).is_ok() && magic == [0xFF, 0xD8, 0xFF];
    reader.rewind().map_err(|e| io_error(path, e))?;
    let (width, height) = if is_jpeg {
        let mut decoder = jpeg_decoder::Decoder::new(reader);
        decoder.read_info().map_err(|e| read_error(path, e))?;
        let info = decoder
            .info()
            .ok_or_else(|| read_error(path, "JPEG without a frame header"))?;
        (info.width as u32, info.height as u32)
    } else {
        image::ImageReader::new(reader)
            .with_guessed_format()
            .map_err(|e| io_error(path, e))?
            .into_dimensions()
            .map_err(|e| read_error(path, e))?
    };
    check_size(path, width, height)?;
    Ok((width, height))
}

/// A grey image decoded for SIFT ([`read_grey_for_sift`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SiftGrey {
    /// The image SIFT runs on: at most `max_image_size` on its larger side.
    pub grey: GreyImage,
    /// The file's full width and height: keypoints are scaled back to this frame.
    pub full_width: u32,
    /// The file's full height in pixels.
    pub full_height: u32,
    /// `grey`'s size over the full size, per axis (1 when not downscaled), as [`downscale`].
    pub scale_x: f64,
    /// As `scale_x`, for the vertical axis.
    pub scale_y: f64,
    /// The JPEG DCT reduction used when decoding: 1 (full decode), 2, 4 or 8.
    pub dct_reduction: u32,
}

impl SiftGrey {
    /// A grey image already in memory, downscaled to `max_image_size` with [`downscale`].
    pub fn from_grey(grey: GreyImage, max_image_size: u32) -> Self {
        let (full_width, full_height) = (grey.width as u32, grey.height as u32);
        let (grey, scale_x, scale_y) = downscale(grey, max_image_size);
        Self {
            grey,
            full_width,
            full_height,
            scale_x,
            scale_y,
            dct_reduction: 1,
        }
    }
}

/// The largest JPEG DCT reduction (2, 4 or 8) that keeps the larger side `max_side` at least
/// `max_image_size`; 1 when the side is below twice `max_image_size`.
pub fn dct_reduction(max_side: u32, max_image_size: u32) -> u32 {
    [8, 4, 2]
        .into_iter()
        .find(|&k| max_image_size > 0 && max_side as u64 >= k as u64 * max_image_size as u64)
        .unwrap_or(1)
}

/// COLMAP's `ScaleBitmap` target size: `floor(side * max_image_size / max_side)` per axis, or
/// `None` when the larger side is within `max_image_size`.
fn sift_size(width: usize, height: usize, max_image_size: u32) -> Option<(usize, usize)> {
    let max_side = width.max(height);
    if max_side <= max_image_size as usize {
        return None;
    }
    let scale = max_image_size as f64 / max_side as f64;
    Some((
        ((width as f64 * scale) as usize).max(1),
        ((height as f64 * scale) as usize).max(1),
    ))
}

/// Bilinear (triangle filter) resampling of a grey image to `new_w` x `new_h`.
fn resize_grey(img: GreyImage, new_w: usize, new_h: usize) -> GreyImage {
    let Some(buf) = GrayImage::from_raw(img.width as u32, img.height as u32, img.data) else {
        // Unreachable for a well-formed GreyImage; keep a defined result anyway.
        return GreyImage {
            width: 0,
            height: 0,
            data: Vec::new(),
        };
    };
    let small = image::imageops::resize(
        &buf,
        new_w as u32,
        new_h as u32,
        image::imageops::FilterType::Triangle,
    );
    GreyImage {
        width: new_w,
        height: new_h,
        data: small.into_raw(),
    }
}

/// Decodes an image file for SIFT at `max_image_size` (see the module docs): a large JPEG with
/// DCT scaling, anything else at full size, then downscaled as COLMAP does. Errors name the
/// file (missing, truncated, corrupt, unsupported).
pub fn read_grey_for_sift(path: &Path, max_image_size: u32) -> Result<SiftGrey, SiftError> {
    let (bytes, format) = read_checked(path)?;
    if format == image::ImageFormat::Jpeg {
        if let Some(scaled) = decode_jpeg_reduced(path, &bytes, max_image_size)? {
            return Ok(scaled);
        }
    }
    let grey = to_grey(&decode_bytes(path, &bytes, format)?);
    drop(bytes);
    Ok(SiftGrey::from_grey(grey, max_image_size))
}

/// The DCT-scaled decode of a JPEG whose larger side is at least twice `max_image_size`;
/// `None` when no reduction applies or the pixel format is not 8-bit grey or RGB (those take
/// the full decode).
fn decode_jpeg_reduced(
    path: &Path,
    bytes: &[u8],
    max_image_size: u32,
) -> Result<Option<SiftGrey>, SiftError> {
    let mut decoder = jpeg_decoder::Decoder::new(Cursor::new(bytes));
    decoder.read_info().map_err(|e| read_error(path, e))?;
    let Some(info) = decoder.info() else {
        return Ok(None);
    };
    let (full_w, full_h) = (info.width as u32, info.height as u32);
    check_size(path, full_w, full_h)?;
    let k = dct_reduction(full_w.max(full_h), max_image_size);
    let channels = match info.pixel_format {
        jpeg_decoder::PixelFormat::L8 => 1,
        jpeg_decoder::PixelFormat::RGB24 => 3,
        _ => return Ok(None),
    };
    let Some((new_w, new_h)) = sift_size(full_w as usize, full_h as usize, max_image_size) else {
        return Ok(None);
    };
    if k == 1 {
        return Ok(None);
    }
    let (req_w, req_h) = (full_w.div_ceil(k) as u16, full_h.div_ceil(k) as u16);
    let (w, h) = decoder
        .scale(req_w, req_h)
        .map_err(|e| read_error(path, e))?;
    let pixels = decoder.decode().map_err(|e| read_error(path, e))?;
    let (w, h) = (w as usize, h as usize);
    if pixels.len() != w * h * channels {
        return Err(read_error(
            path,
            format!(
                "JPEG decoded to {} bytes, expected {w}x{h}x{channels}",
                pixels.len()
            ),
        ));
    }
    let data = if channels == 1 {
        pixels
    } else {
        let grey = pixels
            .chunks_exact(3)
            .map(|p| luma_rec709(p[0], p[1], p[2]))
            .collect();
        drop(pixels);
        grey
    };
    let reduced = GreyImage {
        width: w,
        height: h,
        data,
    };
    let grey = resize_grey(reduced, new_w, new_h);
    Ok(Some(SiftGrey {
        grey,
        full_width: full_w,
        full_height: full_h,
        scale_x: new_w as f64 / full_w as f64,
        scale_y: new_h as f64 / full_h as f64,
        dct_reduction: k,
    }))
}

/// Reads an image file as 8-bit grey.
pub fn read_grey(path: &Path) -> Result<GreyImage, SiftError> {
    Ok(to_grey(&decode(path)?))
}

/// COLMAP's `ScaleBitmap`: if the larger side exceeds `max_image_size`, downscale with a
/// bilinear filter to `floor(side * scale)` and return the per-axis factors
/// `new_size / old_size` (1 when untouched).
pub fn downscale(img: GreyImage, max_image_size: u32) -> (GreyImage, f64, f64) {
    let (w, h) = (img.width, img.height);
    let Some((new_w, new_h)) = sift_size(w, h, max_image_size) else {
        return (img, 1.0, 1.0);
    };
    let small = resize_grey(img, new_w, new_h);
    if small.width == 0 {
        return (small, 1.0, 1.0);
    }
    (small, new_w as f64 / w as f64, new_h as f64 / h as f64)
}
