//! Writing a synthetic capture's photos in bounded memory: each view is rendered, (optionally)
//! upsampled, encoded (PNG, or JPEG with an EXIF focal length) and written, then dropped; only
//! its [`Silhouette`] (a few bytes per row) is kept for the checks.
//!
//! # Memory model
//!
//! At most [`PhotoOptions::in_flight`] views are in flight at once (rendered in parallel with
//! rayon, in chunks of that many views; each view's rows are rendered in parallel too). A view
//! in flight holds its render (3 bytes per render pixel), the upsampled photo (3 bytes per photo
//! pixel) and the encoded file: about 190 MB for a 45 MP photo rendered at half size, so 3 views
//! in flight stay under 0.6 GB whatever the number of views. The scene itself (mesh, texture
//! pyramid: 12 bytes per texel, 270 MB for a 4096 x 4096 texture) is shared by all views.
//!
//! # Rendering at a lower size
//!
//! [`PhotoOptions::render_scale`] = k renders each view with the camera scaled by 1/k (focal
//! length and principal point; the photo size must be a multiple of k) and upsamples the result
//! bilinearly by k (pixel centres at (i + 0.5) / k, COLMAP's convention, so the upsampled photo
//! has no shift against the true full-size camera). Ray casting is the cost (about 45 M rays for
//! one 45 MP photo); a half-size render (k = 2) costs a quarter of that, and the pipeline sees
//! the same detail where it looks: SIFT and the depth maps work at most at 3200 px (COLMAP's
//! `max_image_size`), below the 4128 px of a half-size D5.3 render. What is lost is detail
//! finer than 2 photo pixels (silhouettes are 2 px soft), which only texturing at full size
//! could see.

use std::io::Cursor;
use std::path::{Path, PathBuf};

use image::RgbImage;
use rayon::prelude::*;
use sherd_raster::raycast::write_atomic;
use sherd_raster::{Camera, RasterError};

use crate::cameras::SynthView;
use crate::render::{RenderOptions, Renderer, Silhouette};
use crate::SynthError;

/// How photos are encoded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PhotoFormat {
    /// Lossless PNG (the demo's default).
    Png,
    /// Baseline JPEG of this quality (1-100) with an EXIF segment giving the focal length
    /// (FocalLength, FocalPlaneX/YResolution in pixels per cm, PixelX/YDimension), as a camera
    /// writes it.
    Jpeg {
        /// JPEG quality, 1-100.
        quality: u8,
    },
}

impl PhotoFormat {
    /// The file extension.
    pub fn extension(&self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Jpeg { .. } => "jpg",
        }
    }
}

/// Options of the photos of a capture. Defaults: PNG, full-size render, 2 views in flight,
/// a 35.9 mm wide sensor (the Nikon Z7 II of D5.3) for the EXIF focal length in millimetres.
#[derive(Debug, Clone, PartialEq)]
pub struct PhotoOptions {
    /// How photos are encoded.
    pub format: PhotoFormat,
    /// Photo pixels per rendered pixel (1: render at the photo size; see the module docs).
    pub render_scale: u32,
    /// Views rendered and encoded at the same time (bounds the memory; 0 = the rayon threads,
    /// at most 4).
    pub in_flight: usize,
    /// Sensor width in millimetres, for the EXIF focal length (mm) and focal-plane resolution.
    pub sensor_width_mm: f64,
}

impl Default for PhotoOptions {
    fn default() -> Self {
        Self {
            format: PhotoFormat::Png,
            render_scale: 1,
            in_flight: 0,
            sensor_width_mm: 35.9,
        }
    }
}

impl PhotoOptions {
    /// Checks a JPEG quality in 1..=100, `render_scale` in 1..=8 and a positive sensor width.
    pub fn validate(&self) -> Result<(), SynthError> {
        let quality_ok = match self.format {
            PhotoFormat::Jpeg { quality } => (1..=100).contains(&quality),
            PhotoFormat::Png => true,
        };
        let ok = quality_ok
            && (1..=8).contains(&self.render_scale)
            && self.sensor_width_mm.is_finite()
            && self.sensor_width_mm > 0.0;
        if !ok {
            return Err(SynthError::InvalidSpec(format!(
                "bad photo options {self:?}"
            )));
        }
        Ok(())
    }

    /// Views in flight: `in_flight`, or the rayon threads (at most 4) when 0.
    pub fn views_in_flight(&self) -> usize {
        match self.in_flight {
            0 => rayon::current_num_threads().clamp(1, 4),
            n => n,
        }
    }
}

/// `camera` for an image `k` times smaller: focal lengths and principal point divided by `k`.
pub fn scaled_camera(camera: &Camera, k: u32) -> Result<Camera, SynthError> {
    if k == 1 {
        return Ok(camera.clone());
    }
    if !camera.width.is_multiple_of(k) || !camera.height.is_multiple_of(k) {
        return Err(SynthError::InvalidSpec(format!(
            "photo size {}x{} is not a multiple of the render scale {k}",
            camera.width, camera.height
        )));
    }
    let linear = if camera.model.has_single_focal() {
        3
    } else {
        4
    };
    let mut params = camera.params.clone();
    for p in params.iter_mut().take(linear) {
        *p /= k as f64;
    }
    Ok(Camera::new(
        camera.model,
        camera.width / k,
        camera.height / k,
        params,
    )?)
}

/// Bilinear upsampling by an integer factor, pixel centres aligned: photo pixel centre
/// X + 0.5 samples the source at (X + 0.5) / k (source pixel centres at i + 0.5), edges
/// clamped.
pub fn upsample(src: &RgbImage, k: u32) -> RgbImage {
    if k <= 1 {
        return src.clone();
    }
    let (sw, sh) = (src.width() as usize, src.height() as usize);
    let (w, h) = (sw * k as usize, sh * k as usize);
    // Per output column: the two source columns and the weight of the second.
    let taps = |n: usize, x: usize| {
        let u = (x as f64 + 0.5) / k as f64 - 0.5;
        let i = u.floor();
        let f = (u - i) as f32;
        let i = i as i64;
        let clamp = |v: i64| v.clamp(0, n as i64 - 1) as usize;
        (clamp(i), clamp(i + 1), f)
    };
    let cols: Vec<(usize, usize, f32)> = (0..w).map(|x| taps(sw, x)).collect();
    let raw = src.as_raw();
    let mut out = vec![0u8; 3 * w * h];
    out.par_chunks_mut(3 * w).enumerate().for_each(|(y, row)| {
        let (r0, r1, fy) = taps(sh, y);
        let (a, b) = (
            &raw[3 * r0 * sw..3 * (r0 + 1) * sw],
            &raw[3 * r1 * sw..3 * (r1 + 1) * sw],
        );
        for (x, &(c0, c1, fx)) in cols.iter().enumerate() {
            for c in 0..3 {
                let top = a[3 * c0 + c] as f32 * (1.0 - fx) + a[3 * c1 + c] as f32 * fx;
                let bottom = b[3 * c0 + c] as f32 * (1.0 - fx) + b[3 * c1 + c] as f32 * fx;
                row[3 * x + c] = (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8;
            }
        }
    });
    RgbImage::from_raw(w as u32, h as u32, out).unwrap_or_else(|| src.clone())
}

fn rational(v: f64, den: u32) -> exif::Rational {
    exif::Rational {
        num: (v * den as f64).round().clamp(0.0, u32::MAX as f64) as u32,
        denom: den,
    }
}

/// The EXIF (TIFF) bytes of a photo taken with `camera`: Make, Model, FocalLength (mm),
/// FocalPlaneX/YResolution (pixels per cm, unit 3), PixelX/YDimension. A reader gets the focal
/// length in pixels back as FocalLength * FocalPlaneXResolution / 10 (relative error ~1e-8).
/// No FocalLengthIn35mmFilm: it is a whole number of millimetres (1 % off here) and readers
/// prefer it when present.
pub fn exif_bytes(camera: &Camera, sensor_width_mm: f64) -> Result<Vec<u8>, SynthError> {
    use exif::{Field, In, Tag, Value};
    let (fx, _) = camera.focal_lengths();
    let px_per_mm = camera.width as f64 / sensor_width_mm;
    let focal_mm = fx / px_per_mm;
    let field = |tag, value| Field {
        tag,
        ifd_num: In::PRIMARY,
        value,
    };
    let fields = [
        field(Tag::Make, Value::Ascii(vec![b"sherd".to_vec()])),
        field(
            Tag::Model,
            Value::Ascii(vec![b"sherd-synth turntable camera".to_vec()]),
        ),
        field(
            Tag::FocalLength,
            Value::Rational(vec![rational(focal_mm, 1_000_000)]),
        ),
        field(
            Tag::FocalPlaneXResolution,
            Value::Rational(vec![rational(px_per_mm * 10.0, 100_000)]),
        ),
        field(
            Tag::FocalPlaneYResolution,
            Value::Rational(vec![rational(px_per_mm * 10.0, 100_000)]),
        ),
        field(Tag::FocalPlaneResolutionUnit, Value::Short(vec![3])),
        field(Tag::PixelXDimension, Value::Long(vec![camera.width])),
        field(Tag::PixelYDimension, Value::Long(vec![camera.height])),
    ];
    let mut writer = exif::experimental::Writer::new();
    for f in &fields {
        writer.push_field(f);
    }
    let mut out = Cursor::new(Vec::new());
    writer
        .write(&mut out, false)
        .map_err(|e| SynthError::InvalidSpec(format!("cannot encode EXIF: {e}")))?;
    Ok(out.into_inner())
}

/// Encodes a photo taken with `camera` in `format`.
pub fn encode_photo(
    img: &RgbImage,
    camera: &Camera,
    options: &PhotoOptions,
) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let mut bytes = Vec::new();
    match options.format {
        PhotoFormat::Png => {
            image::codecs::png::PngEncoder::new(&mut bytes)
                .write_image(
                    img.as_raw(),
                    img.width(),
                    img.height(),
                    image::ExtendedColorType::Rgb8,
                )
                .map_err(|e| format!("cannot encode PNG: {e}"))?;
        }
        PhotoFormat::Jpeg { quality } => {
            let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality);
            let exif = exif_bytes(camera, options.sensor_width_mm).map_err(|e| e.to_string())?;
            enc.set_exif_metadata(exif)
                .map_err(|e| format!("cannot add EXIF: {e}"))?;
            enc.write_image(
                img.as_raw(),
                img.width(),
                img.height(),
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| format!("cannot encode JPEG: {e}"))?;
        }
    }
    Ok(bytes)
}

/// Renders view `index` at the render scale, upsamples it to the photo size.
pub fn render_photo(
    renderer: &Renderer<'_>,
    view: &SynthView,
    render: &RenderOptions,
    options: &PhotoOptions,
    index: usize,
) -> Result<(RgbImage, Silhouette), SynthError> {
    let k = options.render_scale.max(1);
    if k == 1 {
        return renderer.render_photo(view, render, index as u64);
    }
    let small = SynthView {
        name: view.name.clone(),
        camera: scaled_camera(&view.camera, k)?,
        cam_from_world: view.cam_from_world,
    };
    let (img, mut silhouette) = renderer.render_photo(&small, render, index as u64)?;
    silhouette.scale = k;
    Ok((upsample(&img, k), silhouette))
}

/// Renders, encodes and writes every view's photo as `dir/VIEW_NAME` (written to a temporary
/// name and renamed), at most [`PhotoOptions::views_in_flight`] at a time; calls `on_written`
/// after each photo (from worker threads). Returns the silhouettes, in view order.
pub fn write_photos(
    renderer: &Renderer<'_>,
    views: &[SynthView],
    render: &RenderOptions,
    options: &PhotoOptions,
    dir: &Path,
    on_written: &(dyn Fn(usize) + Sync),
) -> Result<Vec<Silhouette>, SynthError> {
    options.validate()?;
    let in_flight = options.views_in_flight();
    let indices: Vec<usize> = (0..views.len()).collect();
    let mut silhouettes = Vec::with_capacity(views.len());
    for chunk in indices.chunks(in_flight) {
        let done: Vec<Result<Silhouette, SynthError>> = chunk
            .par_iter()
            .map(|&i| {
                let view = &views[i];
                let (img, silhouette) = render_photo(renderer, view, render, options, i)?;
                let path: PathBuf = dir.join(&view.name);
                let bytes = encode_photo(&img, &view.camera, options).map_err(|message| {
                    RasterError::File {
                        path: path.display().to_string(),
                        message,
                    }
                })?;
                drop(img);
                write_atomic(&path, &bytes)?;
                on_written(i);
                Ok(silhouette)
            })
            .collect();
        for s in done {
            silhouettes.push(s?);
        }
    }
    Ok(silhouettes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cameras::CameraSpec;

    #[test]
    fn upsampling_keeps_pixel_centres() {
        // A horizontal ramp: value = 10 * (col + 0.5). Upsampled by 2, the interior photo
        // pixel X (centre X + 0.5 = source (X + 0.5) / 2) has 10 * (X + 0.5) / 2.
        let src = RgbImage::from_fn(8, 2, |x, _| {
            let v = (10.0 * (x as f64 + 0.5)).round() as u8;
            image::Rgb([v, v, v])
        });
        let up = upsample(&src, 2);
        assert_eq!(up.dimensions(), (16, 4));
        for x in 1..15u32 {
            let want = 10.0 * (x as f64 + 0.5) / 2.0;
            let got = up.get_pixel(x, 1)[0] as f64;
            assert!((got - want).abs() <= 0.5 + 1e-9, "x {x}: {got} vs {want}");
        }
    }

    #[test]
    fn scaled_camera_projects_to_scaled_pixels() {
        let cam = CameraSpec::default().camera().unwrap();
        let half = scaled_camera(&cam, 2).unwrap();
        assert_eq!((half.width, half.height), (320, 240));
        let p = nalgebra::Vector3::new(0.1, -0.05, 1.0);
        let (a, b) = (cam.project(&p).unwrap(), half.project(&p).unwrap());
        assert!((a.coords / 2.0 - b.coords).norm() < 1e-12);
        assert!(scaled_camera(&cam, 7).is_err());
    }

    #[test]
    fn jpeg_carries_the_focal_length_in_exif() {
        let cam = CameraSpec::default().camera().unwrap();
        let img = RgbImage::from_pixel(64, 48, image::Rgb([90, 120, 30]));
        let opts = PhotoOptions {
            format: PhotoFormat::Jpeg { quality: 90 },
            ..PhotoOptions::default()
        };
        let bytes = encode_photo(&img, &cam, &opts).unwrap();
        let exif = exif::Reader::new()
            .read_from_container(&mut Cursor::new(&bytes))
            .unwrap();
        let get = |tag| match &exif.get_field(tag, exif::In::PRIMARY).unwrap().value {
            exif::Value::Rational(v) => v[0].to_f64(),
            exif::Value::Short(v) => v[0] as f64,
            exif::Value::Long(v) => v[0] as f64,
            other => panic!("{other:?}"),
        };
        // As the pipeline reads it: f_px = f_mm * (res per cm / 10) * width / PixelXDimension.
        let f_px = get(exif::Tag::FocalLength) * get(exif::Tag::FocalPlaneXResolution) / 10.0
            * cam.width as f64
            / get(exif::Tag::PixelXDimension);
        assert_eq!(get(exif::Tag::FocalPlaneResolutionUnit), 3.0);
        assert!((f_px / cam.params[0] - 1.0).abs() < 1e-6, "{f_px}");
        let back = image::load_from_memory(&bytes).unwrap();
        assert_eq!((back.width(), back.height()), (64, 48));
    }
}
