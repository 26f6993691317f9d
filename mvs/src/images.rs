//! Images at the working resolution: grey levels for matching, colours for the cloud, masks.

use std::path::Path;

use image::imageops::FilterType;

use crate::MvsError;

/// One view's image resampled to the working size.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Grey levels in 0..255, row-major.
    pub gray: Vec<f32>,
    /// Colours, row-major.
    pub rgb: Vec<[u8; 3]>,
    /// `true` where pixels take part; `None` means every pixel does.
    pub mask: Option<Vec<bool>>,
}

impl ViewImage {
    /// Builds a view image from an RGB buffer of `width * height` pixels.
    pub fn from_rgb(width: u32, height: u32, rgb: Vec<[u8; 3]>) -> Self {
        let gray = rgb.iter().map(|c| luma(*c)).collect();
        Self {
            width,
            height,
            gray,
            rgb,
            mask: None,
        }
    }
}

fn luma(c: [u8; 3]) -> f32 {
    0.299 * c[0] as f32 + 0.587 * c[1] as f32 + 0.114 * c[2] as f32
}

/// The working size of an image: halved `level` times, then scaled down so that its larger
/// side is at most `max_resolution`, but not below `min_resolution` (OpenMVS's semantics of
/// `--resolution-level`, `--max-resolution`, `--min-resolution`).
pub fn working_size(
    width: u32,
    height: u32,
    level: u32,
    max_resolution: u32,
    min_resolution: u32,
) -> (u32, u32) {
    let larger = width.max(height) as f64;
    let mut scale = 1.0 / f64::from(1u32 << level.min(16));
    if larger * scale > max_resolution as f64 {
        scale = max_resolution as f64 / larger;
    }
    if larger * scale < min_resolution as f64 {
        scale = (min_resolution as f64 / larger).min(1.0);
    }
    let w = ((width as f64 * scale).round() as u32).max(1);
    let h = ((height as f64 * scale).round() as u32).max(1);
    (w, h)
}

/// Checks in-memory images against the views they belong to (`images[i]` to `views[i]`): one
/// per view, not empty, colours (and grey levels when `grey` is asked for, and a mask when
/// present) of `width * height` pixels.
pub(crate) fn check_view_images(
    views: &[crate::View],
    images: &[ViewImage],
    grey: bool,
) -> Result<(), MvsError> {
    if images.len() != views.len() {
        return Err(MvsError::InvalidScene(format!(
            "{} images for {} views",
            images.len(),
            views.len()
        )));
    }
    for (view, img) in views.iter().zip(images) {
        let n = img.width as usize * img.height as usize;
        if n == 0
            || img.rgb.len() != n
            || (grey && img.gray.len() != n)
            || img.mask.as_ref().is_some_and(|m| m.len() != n)
        {
            return Err(MvsError::InvalidScene(format!(
                "image {}: {}x{} with buffers of {} colours, {} grey levels: they do not match \
                 its size",
                view.name,
                img.width,
                img.height,
                img.rgb.len(),
                img.gray.len()
            )));
        }
    }
    Ok(())
}

/// The working sizes of a capture's images: [`working_size`] of each, then, when they add up to
/// more than `max_total_pixels` (0: no limit), all scaled by one factor so that they fit. The
/// mesh cannot use more samples than a few per grid cell, so a capture of hundreds of 45 MP
/// photos gets smaller depth maps instead of hours of PatchMatch (OpenMVS users pick a larger
/// `--resolution-level` by hand for the same reason).
pub fn capture_working_sizes(
    sizes: &[(u32, u32)],
    level: u32,
    max_resolution: u32,
    min_resolution: u32,
    max_total_pixels: u64,
) -> Vec<(u32, u32)> {
    let sizes: Vec<(u32, u32)> = sizes
        .iter()
        .map(|&(w, h)| working_size(w, h, level, max_resolution, min_resolution))
        .collect();
    let total: u64 = sizes.iter().map(|&(w, h)| w as u64 * h as u64).sum();
    if max_total_pixels == 0 || total <= max_total_pixels {
        return sizes;
    }
    let scale = (max_total_pixels as f64 / total as f64).sqrt();
    sizes
        .into_iter()
        .map(|(w, h)| {
            (
                ((w as f64 * scale).floor() as u32).max(1),
                ((h as f64 * scale).floor() as u32).max(1),
            )
        })
        .collect()
}

/// The error of an image whose size is not its camera's.
fn size_mismatch(path: &Path, got: (u32, u32), camera: (u32, u32)) -> MvsError {
    MvsError::bad_file(
        path,
        format!(
            "image is {}x{} but its camera is {}x{}",
            got.0, got.1, camera.0, camera.1
        ),
    )
}

/// A JPEG of `full` size wanted at `size`, at most half of it: decoded with DCT scaling at the
/// smallest of 1/2, 1/4, 1/8 that is still at least `size` (a 12 MP photo for 1651-pixel depth
/// maps: half the decoding work and a quarter of the resampling). `None` when that does not
/// apply (not a JPEG, not 8-bit grey or RGB, not a reduction of at least 2).
fn decode_jpeg_reduced(
    path: &Path,
    full: (u32, u32),
    size: (u32, u32),
) -> Result<Option<image::RgbImage>, MvsError> {
    if size.0.saturating_mul(2) > full.0 || size.1.saturating_mul(2) > full.1 {
        return Ok(None);
    }
    let is_jpeg = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("jpg") || e.eq_ignore_ascii_case("jpeg"));
    if !is_jpeg {
        return Ok(None);
    }
    let bad =
        |e: &dyn std::fmt::Display| MvsError::bad_file(path, format!("cannot read image: {e}"));
    let file = std::fs::File::open(path).map_err(|e| MvsError::io(path, e))?;
    let mut decoder = jpeg_decoder::Decoder::new(std::io::BufReader::new(file));
    decoder.read_info().map_err(|e| bad(&e))?;
    let Some(info) = decoder.info() else {
        return Ok(None);
    };
    if (u32::from(info.width), u32::from(info.height)) != full {
        return Err(size_mismatch(
            path,
            (u32::from(info.width), u32::from(info.height)),
            full,
        ));
    }
    let to_u16 = |v: u32| u16::try_from(v).unwrap_or(u16::MAX);
    let (w, h) = decoder
        .scale(to_u16(size.0), to_u16(size.1))
        .map_err(|e| bad(&e))?;
    let pixels = decoder.decode().map_err(|e| bad(&e))?;
    let (w, h) = (u32::from(w), u32::from(h));
    let rgb = match info.pixel_format {
        jpeg_decoder::PixelFormat::RGB24 => pixels,
        jpeg_decoder::PixelFormat::L8 => pixels.iter().flat_map(|&v| [v, v, v]).collect(),
        _ => return Ok(None),
    };
    image::RgbImage::from_raw(w, h, rgb)
        .map(Some)
        .ok_or_else(|| bad(&"the JPEG decoded to fewer pixels than its size"))
}

/// Reads an image, checks it has the size its camera claims, and resamples it to `size`.
/// A mask (non-zero = keep), if given, has the image's full size or the working size `size`.
pub fn load_view_image(
    path: &Path,
    expected_size: (u32, u32),
    size: (u32, u32),
    mask_path: Option<&Path>,
) -> Result<ViewImage, MvsError> {
    load_view_image_with(path, expected_size, size, mask_path, false)
}

/// [`load_view_image`]; with `any_mask_size`, a mask of any size is resampled to `size`
/// (masks rendered at another stage's working size).
pub(crate) fn load_view_image_with(
    path: &Path,
    expected_size: (u32, u32),
    size: (u32, u32),
    mask_path: Option<&Path>,
    any_mask_size: bool,
) -> Result<ViewImage, MvsError> {
    // The header first: a wrong or huge size is refused before anything is decoded.
    let header_size =
        crate::undistort::image_size(path, crate::undistort::default_max_input_pixels())?;
    if header_size != expected_size {
        return Err(size_mismatch(path, header_size, expected_size));
    }
    // A reduced decode checks the JPEG's own size against the camera's.
    let img = match decode_jpeg_reduced(path, expected_size, size)? {
        Some(img) => img,
        None => {
            let img = sherd_io::decode_image(path)
                .map_err(|e| {
                    MvsError::bad_file(path, format!("cannot read image: {}", e.reason()))
                })?
                .to_rgb8();
            if img.dimensions() != expected_size {
                return Err(size_mismatch(path, img.dimensions(), expected_size));
            }
            img
        }
    };
    let img = if img.dimensions() == size {
        img
    } else {
        image::imageops::resize(&img, size.0, size.1, FilterType::Triangle)
    };
    let rgb: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let mut view = ViewImage::from_rgb(size.0, size.1, rgb);
    if let Some(mask_path) = mask_path {
        // At the image's full size, or already at the working size (the masks stage renders
        // them there).
        let mask_size =
            crate::undistort::image_size(mask_path, crate::undistort::default_max_input_pixels())?;
        if !any_mask_size && mask_size != expected_size && mask_size != size {
            return Err(MvsError::bad_file(
                mask_path,
                format!(
                    "mask is {}x{} but its image is {}x{} (working size {}x{})",
                    mask_size.0, mask_size.1, expected_size.0, expected_size.1, size.0, size.1
                ),
            ));
        }
        let m = sherd_io::decode_image(mask_path)
            .map_err(|e| {
                MvsError::bad_file(mask_path, format!("cannot read mask: {}", e.reason()))
            })?
            .to_luma8();
        if m.dimensions() != mask_size {
            return Err(MvsError::bad_file(
                mask_path,
                format!(
                    "mask decodes to {}x{} but its header says {}x{}",
                    m.width(),
                    m.height(),
                    mask_size.0,
                    mask_size.1
                ),
            ));
        }
        let m = if m.dimensions() == size {
            m
        } else {
            image::imageops::resize(&m, size.0, size.1, FilterType::Nearest)
        };
        view.mask = Some(m.pixels().map(|p| p.0[0] > 0).collect());
    }
    Ok(view)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jpeg_wanted_at_half_size_or_less_is_decoded_reduced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("photo.jpg");
        let img = image::RgbImage::from_fn(400, 300, |x, y| {
            let v = |a: f64| (127.5 + 127.0 * a.sin()) as u8;
            image::Rgb([
                v(x as f64 * 0.05),
                v(y as f64 * 0.07),
                v((x + y) as f64 * 0.03),
            ])
        });
        img.save(&path).unwrap();
        let size = (150, 112);
        assert!(decode_jpeg_reduced(&path, (400, 300), size)
            .unwrap()
            .is_some_and(|r| r.dimensions() == (200, 150)));
        let ours = load_view_image(&path, (400, 300), size, None).unwrap();
        let full = image::imageops::resize(
            &image::open(&path).unwrap().to_rgb8(),
            size.0,
            size.1,
            FilterType::Triangle,
        );
        let diff: f64 = ours
            .rgb
            .iter()
            .zip(full.pixels())
            .map(|(a, b)| {
                (0..3)
                    .map(|c| (a[c] as f64 - b.0[c] as f64).abs())
                    .sum::<f64>()
            })
            .sum::<f64>()
            / (3 * ours.rgb.len()) as f64;
        assert!(diff < 2.0, "mean abs difference to the full decode {diff}");
        // Not at most half: the full decode.
        assert!(decode_jpeg_reduced(&path, (400, 300), (201, 150))
            .unwrap()
            .is_none());
        // A camera of another size: refused, naming the file.
        let err = load_view_image(&path, (800, 600), (150, 112), None).unwrap_err();
        assert!(err.to_string().contains("photo.jpg"), "{err}");
        assert!(decode_jpeg_reduced(&path, (200, 200), (50, 50)).is_err());
    }

    #[test]
    fn capture_sizes_fit_the_pixel_budget() {
        let photos = vec![(4272, 2848); 66];
        // Under the budget: OpenMVS's working size (level 1).
        let sizes = capture_working_sizes(&photos, 1, 3200, 640, 0);
        assert!(sizes.iter().all(|&s| s == (2136, 1424)));
        let sizes = capture_working_sizes(&photos, 1, 3200, 640, 300_000_000);
        assert!(sizes.iter().all(|&s| s == (2136, 1424)));
        // Over it: one factor for all, the total within the budget, the aspect kept.
        let budget = 120_000_000;
        let sizes = capture_working_sizes(&photos, 1, 3200, 640, budget);
        let total: u64 = sizes.iter().map(|&(w, h)| w as u64 * h as u64).sum();
        assert!(total <= budget && total > budget * 99 / 100, "{total}");
        assert!(sizes.iter().all(|&s| s == sizes[0]));
        let (w, h) = sizes[0];
        assert!((w as f64 / h as f64 - 1.5).abs() < 0.01, "{w}x{h}");
    }
}
