//! Texture images: loading (any format the image crate reads here) and PNG encoding.

use std::path::Path;

use super::{file_error, write_atomic};
use crate::{RasterError, Texture};

/// Loads an image file as an RGBA texture.
pub fn load_texture(path: &Path) -> Result<Texture, RasterError> {
    let img = sherd_io::decode_image(path)
        .map_err(|e| file_error(path, format!("cannot load texture: {}", e.reason())))?;
    Ok(texture_from_image(img))
}

pub(crate) fn texture_from_image(img: image::DynamicImage) -> Texture {
    let rgba = img.into_rgba8();
    Texture {
        width: rgba.width(),
        height: rgba.height(),
        rgba: rgba.into_raw(),
    }
}

fn check(texture: &Texture) -> Result<(), String> {
    if texture.rgba.len() != texture.width as usize * texture.height as usize * 4
        || texture.width == 0
    {
        return Err(format!(
            "texture is {}x{} but has {} bytes",
            texture.width,
            texture.height,
            texture.rgba.len()
        ));
    }
    Ok(())
}

/// Encodes a texture as PNG (RGBA, or RGB when fully opaque, which is smaller).
pub(crate) fn encode_png(texture: &Texture) -> Result<Vec<u8>, String> {
    check(texture)?;
    let mut out = std::io::Cursor::new(Vec::new());
    let opaque = texture.rgba.chunks_exact(4).all(|p| p[3] == 255);
    let result = if opaque {
        let rgb: Vec<u8> = texture
            .rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        image::RgbImage::from_raw(texture.width, texture.height, rgb)
            .ok_or("bad texture size")?
            .write_to(&mut out, image::ImageFormat::Png)
    } else {
        image::RgbaImage::from_raw(texture.width, texture.height, texture.rgba.clone())
            .ok_or("bad texture size")?
            .write_to(&mut out, image::ImageFormat::Png)
    };
    result.map_err(|e| format!("cannot encode texture as PNG: {e}"))?;
    Ok(out.into_inner())
}

/// Encodes a texture as JPEG (alpha dropped).
pub(crate) fn encode_jpeg(texture: &Texture, quality: u8) -> Result<Vec<u8>, String> {
    check(texture)?;
    let rgb: Vec<u8> = texture
        .rgba
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    let img =
        image::RgbImage::from_raw(texture.width, texture.height, rgb).ok_or("bad texture size")?;
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100))
        .encode_image(&img)
        .map_err(|e| format!("cannot encode texture as JPEG: {e}"))?;
    Ok(out)
}

pub(crate) fn write_texture_png(path: &Path, texture: &Texture) -> Result<(), RasterError> {
    let bytes = encode_png(texture).map_err(|m| file_error(path, m))?;
    write_atomic(path, &bytes)
}
