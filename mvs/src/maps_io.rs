//! Depth, normal and cost maps on disk: NumPy `.npy` (float32, readable with `numpy.load`)
//! and PNG previews. Every file is written to a temporary name and renamed.

use std::io::Write;
use std::path::Path;

use crate::undistort::write_atomic;
use crate::{DepthMap, MvsError};

/// Encodes a little-endian float32 array of the given shape as NumPy `.npy` (format 1.0),
/// through raster's one NPY encoder.
pub fn npy_bytes(shape: &[usize], data: &[f32]) -> Vec<u8> {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    sherd_raster::raycast::npy_bytes("<f4", shape, &bytes)
}

/// Writes `<stem>.depth.npy`, `<stem>.normal.npy` (H x W x 3, reference camera frame),
/// `<stem>.cost.npy` and `<stem>.depth.png` (near = bright, no estimate = black) into `dir`.
pub fn write_depth_map(dir: &Path, stem: &str, map: &DepthMap) -> Result<(), MvsError> {
    let (w, h) = (map.width as usize, map.height as usize);
    write_atomic(
        &dir.join(format!("{stem}.depth.npy")),
        &npy_bytes(&[h, w], &map.depth),
    )?;
    let normals: Vec<f32> = map.normal.iter().flatten().copied().collect();
    write_atomic(
        &dir.join(format!("{stem}.normal.npy")),
        &npy_bytes(&[h, w, 3], &normals),
    )?;
    write_atomic(
        &dir.join(format!("{stem}.cost.npy")),
        &npy_bytes(&[h, w], &map.cost),
    )?;
    let valid: Vec<f32> = map.depth.iter().copied().filter(|d| *d > 0.0).collect();
    let lo = valid.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = valid.iter().copied().fold(0.0f32, f32::max);
    let span = (hi - lo).max(1e-12);
    let preview: Vec<u8> = map
        .depth
        .iter()
        .map(|&d| {
            if d > 0.0 {
                (255.0 - 230.0 * (d - lo) / span).round() as u8
            } else {
                0
            }
        })
        .collect();
    let png_path = dir.join(format!("{stem}.depth.png"));
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image_checked(&preview, map.width, map.height)
        .map_err(|e| MvsError::bad_file(&png_path, format!("cannot encode PNG: {e}")))?;
    write_atomic(&png_path, &png)
}

trait WriteLuma {
    fn write_image_checked(self, data: &[u8], w: u32, h: u32) -> image::ImageResult<()>;
}

impl<W: Write> WriteLuma for image::codecs::png::PngEncoder<W> {
    fn write_image_checked(self, data: &[u8], w: u32, h: u32) -> image::ImageResult<()> {
        use image::ImageEncoder;
        self.write_image(data, w, h, image::ExtendedColorType::L8)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned_and_describes_the_array() {
        let bytes = npy_bytes(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(&bytes[..8], b"\x93NUMPY\x01\x00");
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        assert_eq!((10 + header_len) % 64, 0);
        let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
        assert!(header.contains("'shape': (2, 3)") && header.ends_with('\n'));
        let data = &bytes[10 + header_len..];
        assert_eq!(data.len(), 24);
        assert_eq!(
            f32::from_le_bytes([data[20], data[21], data[22], data[23]]),
            6.0
        );
    }
}
