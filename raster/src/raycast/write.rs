//! Writers for the per-pixel buffers: PNG (8/16-bit) for viewing, NPY for lossless values.
//! Every file is written to a temporary name beside the target and renamed into place.

use std::io::Cursor;
use std::path::Path;

use image::{ImageBuffer, ImageFormat, Luma, Rgb};

use super::buffers::{DepthBuffer, FaceBuffer, MaskBuffer, NormalBuffer};
use crate::RasterError;

/// Writes `bytes` to `path` through the one atomic writer (`sherd_io`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RasterError> {
    Ok(sherd_io::write_atomic(path, bytes)?)
}

/// NPY (format 1.0) bytes of a C-ordered array; `descr` is the numpy dtype string.
pub fn npy_bytes(descr: &str, shape: &[usize], data: &[u8]) -> Vec<u8> {
    let shape_text = match shape {
        [n] => format!("({n},)"),
        _ => format!(
            "({})",
            shape
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header =
        format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape_text}, }}");
    // Magic (6) + version (2) + length (2) + header must be a multiple of 64, ending in '\n'.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

fn f32_le(values: impl Iterator<Item = f32>) -> Vec<u8> {
    values.flat_map(|v| v.to_le_bytes()).collect()
}

fn encode_png<P, C>(path: &Path, image: &ImageBuffer<P, C>) -> Result<Vec<u8>, RasterError>
where
    P: image::Pixel + image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = Cursor::new(Vec::new());
    image
        .write_to(&mut bytes, ImageFormat::Png)
        .map_err(|e| RasterError::File {
            path: path.display().to_string(),
            message: format!("cannot encode PNG: {e}"),
        })?;
    Ok(bytes.into_inner())
}

fn size_error(path: &Path) -> RasterError {
    RasterError::File {
        path: path.display().to_string(),
        message: "buffer size does not match its width and height".into(),
    }
}

impl DepthBuffer {
    /// Lossless f32 depth as NPY, shape (height, width).
    pub fn write_npy(&self, path: &Path) -> Result<(), RasterError> {
        let shape = [self.height as usize, self.width as usize];
        write_atomic(
            path,
            &npy_bytes("<f4", &shape, &f32_le(self.depth.iter().copied())),
        )
    }

    /// 16-bit PNG of `round(depth * scale)`, clamped to 1..=65535 where hit, 0 where not
    /// (e.g. scale 1000 stores millimetres for a model in metres).
    pub fn write_png16(&self, path: &Path, scale: f64) -> Result<(), RasterError> {
        let values: Vec<u16> = self
            .depth
            .iter()
            .map(|&d| {
                if d > 0.0 {
                    (d as f64 * scale).round().clamp(1.0, 65535.0) as u16
                } else {
                    0
                }
            })
            .collect();
        let image = ImageBuffer::<Luma<u16>, _>::from_raw(self.width, self.height, values)
            .ok_or_else(|| size_error(path))?;
        write_atomic(path, &encode_png(path, &image)?)
    }
}

impl MaskBuffer {
    /// 8-bit grey PNG (0 / 255).
    pub fn write_png(&self, path: &Path) -> Result<(), RasterError> {
        let image =
            ImageBuffer::<Luma<u8>, _>::from_raw(self.width, self.height, self.data.clone())
                .ok_or_else(|| size_error(path))?;
        write_atomic(path, &encode_png(path, &image)?)
    }
}

impl FaceBuffer {
    /// Face ids as NPY int32, shape (height, width), -1 where no hit.
    pub fn write_face_npy(&self, path: &Path) -> Result<(), RasterError> {
        let bytes: Vec<u8> = self.face.iter().flat_map(|v| v.to_le_bytes()).collect();
        let shape = [self.height as usize, self.width as usize];
        write_atomic(path, &npy_bytes("<i4", &shape, &bytes))
    }

    /// Barycentrics (u, v) as NPY f32, shape (height, width, 2).
    pub fn write_barycentric_npy(&self, path: &Path) -> Result<(), RasterError> {
        let bytes = f32_le(self.barycentric.iter().flat_map(|b| b.iter().copied()));
        let shape = [self.height as usize, self.width as usize, 2];
        write_atomic(path, &npy_bytes("<f4", &shape, &bytes))
    }

    /// Face ids packed into an RGB PNG (id + 1 as 24-bit big-endian: 0 = no hit), lossless
    /// for up to 16.7 million faces.
    pub fn write_face_png(&self, path: &Path) -> Result<(), RasterError> {
        if self.face.iter().any(|&f| f >= 0xFF_FFFF) {
            return Err(RasterError::File {
                path: path.display().to_string(),
                message: "face ids above 16777214 do not fit a 24-bit PNG; use NPY".into(),
            });
        }
        let bytes: Vec<u8> = self
            .face
            .iter()
            .flat_map(|&f| {
                let id = (f + 1) as u32;
                [(id >> 16) as u8, (id >> 8) as u8, id as u8]
            })
            .collect();
        let image = ImageBuffer::<Rgb<u8>, _>::from_raw(self.width, self.height, bytes)
            .ok_or_else(|| size_error(path))?;
        write_atomic(path, &encode_png(path, &image)?)
    }
}

impl NormalBuffer {
    /// Normals as NPY f32, shape (height, width, 3).
    pub fn write_npy(&self, path: &Path) -> Result<(), RasterError> {
        let bytes = f32_le(self.normals.iter().flat_map(|n| n.iter().copied()));
        let shape = [self.height as usize, self.width as usize, 3];
        write_atomic(path, &npy_bytes("<f4", &shape, &bytes))
    }

    /// RGB PNG of `(n + 1) / 2` (black where no hit).
    pub fn write_png(&self, path: &Path) -> Result<(), RasterError> {
        let bytes: Vec<u8> = self
            .normals
            .iter()
            .flat_map(|n| {
                if n == &[0.0; 3] {
                    [0u8; 3]
                } else {
                    n.map(|c| ((c + 1.0) * 127.5).round().clamp(0.0, 255.0) as u8)
                }
            })
            .collect();
        let image = ImageBuffer::<Rgb<u8>, _>::from_raw(self.width, self.height, bytes)
            .ok_or_else(|| size_error(path))?;
        write_atomic(path, &encode_png(path, &image)?)
    }
}
