//! Image loading as COLMAP does it for SIFT: 8-bit grey via FreeImage's Rec. 709 luma, rounded.

use std::path::Path;

use image::{DynamicImage, GrayImage};

use crate::SiftError;

/// An 8-bit grey image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct GreyImage {
    pub width: usize,
    pub height: usize,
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

/// Decodes an image file; errors name the file (missing, truncated, corrupt, unsupported).
pub fn decode(path: &Path) -> Result<DynamicImage, SiftError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| SiftError::Io {
        path: name.clone(),
        source: e,
    })?;
    let read_err = |message: String| SiftError::ImageRead {
        path: name.clone(),
        message,
    };
    let format = image::guess_format(&bytes).map_err(|e| read_err(e.to_string()))?;
    if format == image::ImageFormat::Jpeg && jpeg_is_truncated(&bytes) {
        return Err(read_err("truncated JPEG (no end-of-image marker)".into()));
    }
    let img =
        image::load_from_memory_with_format(&bytes, format).map_err(|e| read_err(e.to_string()))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(SiftError::ZeroSize {
            path: name,
            width: img.width(),
            height: img.height(),
        });
    }
    Ok(img)
}

/// Reads an image file as 8-bit grey.
pub fn read_grey(path: &Path) -> Result<GreyImage, SiftError> {
    Ok(to_grey(&decode(path)?))
}

/// COLMAP's `ScaleBitmap`: if the larger side exceeds `max_image_size`, downscale with a
/// bilinear filter to `floor(side * scale)` and return the per-axis factors
/// `new_size / old_size` (1 when untouched).
pub fn downscale(img: GreyImage, max_image_size: u32) -> (GreyImage, f64, f64) {
    let max_side = img.width.max(img.height);
    if max_side <= max_image_size as usize {
        return (img, 1.0, 1.0);
    }
    let scale = max_image_size as f64 / max_side as f64;
    let new_w = ((img.width as f64 * scale) as usize).max(1);
    let new_h = ((img.height as f64 * scale) as usize).max(1);
    let (w, h) = (img.width, img.height);
    let Some(buf) = GrayImage::from_raw(w as u32, h as u32, img.data) else {
        // Unreachable for a well-formed GreyImage; keep a defined result anyway.
        return (
            GreyImage {
                width: 0,
                height: 0,
                data: Vec::new(),
            },
            1.0,
            1.0,
        );
    };
    let small = image::imageops::resize(
        &buf,
        new_w as u32,
        new_h as u32,
        image::imageops::FilterType::Triangle,
    );
    (
        GreyImage {
            width: new_w,
            height: new_h,
            data: small.into_raw(),
        },
        new_w as f64 / w as f64,
        new_h as f64 / h as f64,
    )
}
