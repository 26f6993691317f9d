//! Undistortion of a COLMAP model and its images to PINHOLE cameras, with the semantics of
//! COLMAP's `image_undistorter` (`UndistortCamera`, `WarpImageBetweenCameras`):
//!
//! - the focal lengths are kept; the image size is scaled so that the undistorted image
//!   contains all distorted pixels (`blank_pixels = 1`) or no blank pixels (`blank_pixels = 0`,
//!   the default), interpolated in between, clipped to `[min_scale, max_scale]`, and the
//!   principal point is scaled with the size;
//! - `max_image_size` then rescales the camera (COLMAP `Camera::Rescale`);
//! - every undistorted pixel centre is mapped to the distorted image and sampled bilinearly
//!   (black outside);
//! - 2D points are mapped to the undistorted camera; poses and 3D points are unchanged.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use image::RgbImage;
use nalgebra::Point2;
use rayon::prelude::*;
use sherd_raster::{Camera, CameraModelId};
use sherd_sfm::model::{CameraId, ModelFormat, Reconstruction};

use crate::MvsError;

/// Images larger than this many pixels are refused rather than decoded: the size guard's
/// process-wide limit (`sherd_io::limits`, 200 MP unless raised).
pub fn default_max_input_pixels() -> u64 {
    sherd_io::max_image_pixels()
}

/// Options of undistortion. Defaults are COLMAP's `UndistortCameraOptions`.
#[derive(Debug, Clone, PartialEq)]
pub struct UndistortOptions {
    /// 0: no blank pixels in the output (crop); 1: every input pixel is kept. Default 0.
    pub blank_pixels: f64,
    /// Smallest size scale of the undistorted image relative to the distorted one. Default 0.2.
    pub min_scale: f64,
    /// Largest size scale. Default 2.0.
    pub max_scale: f64,
    /// Larger side of the undistorted images at most this (COLMAP `max_image_size`, -1 = none).
    pub max_image_size: Option<u32>,
    /// JPEG quality of written `.jpg`/`.jpeg` images (COLMAP writes "superb" quality).
    pub jpeg_quality: u8,
    /// Encoding of the written model (COLMAP writes binary).
    pub model_format: ModelFormat,
    /// Input images with more pixels than this are refused with an error naming them.
    pub max_input_pixels: u64,
}

impl Default for UndistortOptions {
    fn default() -> Self {
        Self {
            blank_pixels: 0.0,
            min_scale: 0.2,
            max_scale: 2.0,
            max_image_size: None,
            jpeg_quality: 95,
            model_format: ModelFormat::Binary,
            max_input_pixels: default_max_input_pixels(),
        }
    }
}

impl UndistortOptions {
    /// The checks of COLMAP's `UndistortCamera`.
    pub fn validate(&self) -> Result<(), MvsError> {
        if !(0.0..=1.0).contains(&self.blank_pixels) {
            return Err(MvsError::InvalidOption(format!(
                "blank_pixels must be in [0, 1], got {}",
                self.blank_pixels
            )));
        }
        if !(self.min_scale > 0.0 && self.min_scale <= self.max_scale && self.max_scale.is_finite())
        {
            return Err(MvsError::InvalidOption(format!(
                "scales must satisfy 0 < min_scale <= max_scale, got {} and {}",
                self.min_scale, self.max_scale
            )));
        }
        if self.max_image_size == Some(0) {
            return Err(MvsError::InvalidOption(
                "max_image_size must be positive".into(),
            ));
        }
        if !(1..=100).contains(&self.jpeg_quality) {
            return Err(MvsError::InvalidOption(format!(
                "jpeg_quality must be in 1..=100, got {}",
                self.jpeg_quality
            )));
        }
        Ok(())
    }
}

fn camera_error(what: &str, e: impl std::fmt::Display) -> MvsError {
    MvsError::InvalidScene(format!("{what}: {e}"))
}

/// The PINHOLE camera of the undistorted image of `camera` (COLMAP `UndistortCamera`, without
/// its region-of-interest options).
pub fn undistort_camera(camera: &Camera, options: &UndistortOptions) -> Result<Camera, MvsError> {
    options.validate()?;
    camera
        .validate()
        .map_err(|e| camera_error("cannot undistort camera", e))?;
    if camera.width == 0 || camera.height == 0 {
        return Err(MvsError::InvalidScene(
            "cannot undistort a camera with an empty image size".into(),
        ));
    }
    let (fx, fy) = camera.focal_lengths();
    let c = camera.principal_point();
    let (w, h) = (camera.width as f64, camera.height as f64);
    let mut cx = c.x;
    let mut cy = c.y;
    let mut width = camera.width;
    let mut height = camera.height;
    if !camera.is_pinhole() {
        // Undistorted pixel of a distorted pixel, in the pinhole camera before scaling.
        let undistorted = |x: f64, y: f64| {
            let xy = camera.cam_from_img(Point2::new(x, y));
            (fx * xy.x + cx, fy * xy.y + cy)
        };
        let (mut left_min, mut left_max) = (f64::MAX, f64::MIN);
        let (mut right_min, mut right_max) = (f64::MAX, f64::MIN);
        for y in 0..camera.height {
            let yc = y as f64 + 0.5;
            let l = undistorted(0.5, yc).0;
            let r = undistorted(w - 0.5, yc).0;
            left_min = left_min.min(l);
            left_max = left_max.max(l);
            right_min = right_min.min(r);
            right_max = right_max.max(r);
        }
        let (mut top_min, mut top_max) = (f64::MAX, f64::MIN);
        let (mut bottom_min, mut bottom_max) = (f64::MAX, f64::MIN);
        for x in 0..camera.width {
            let xc = x as f64 + 0.5;
            let t = undistorted(xc, 0.5).1;
            let b = undistorted(xc, h - 0.5).1;
            top_min = top_min.min(t);
            top_max = top_max.max(t);
            bottom_min = bottom_min.min(b);
            bottom_max = bottom_max.max(b);
        }
        // Scale so that the undistorted image contains all distorted pixels ...
        let min_scale_x = (cx / (cx - left_min)).min((w - 0.5 - cx) / (right_max - cx));
        let min_scale_y = (cy / (cy - top_min)).min((h - 0.5 - cy) / (bottom_max - cy));
        // ... or has no blank pixels.
        let max_scale_x = (cx / (cx - left_max)).max((w - 0.5 - cx) / (right_min - cx));
        let max_scale_y = (cy / (cy - top_max)).max((h - 0.5 - cy) / (bottom_min - cy));
        let b = options.blank_pixels;
        let scale_x = (1.0 / (min_scale_x * b + max_scale_x * (1.0 - b)))
            .clamp(options.min_scale, options.max_scale);
        let scale_y = (1.0 / (min_scale_y * b + max_scale_y * (1.0 - b)))
            .clamp(options.min_scale, options.max_scale);
        if !(scale_x.is_finite() && scale_y.is_finite()) {
            return Err(MvsError::InvalidScene(format!(
                "{} camera {}x{}: the distortion is not invertible over the image",
                camera.model.name(),
                camera.width,
                camera.height
            )));
        }
        // COLMAP truncates the scaled size.
        width = (scale_x * w).max(1.0) as u32;
        height = (scale_y * h).max(1.0) as u32;
        cx *= width as f64 / w;
        cy *= height as f64 / h;
    }
    let mut pinhole = Camera::new(CameraModelId::Pinhole, width, height, vec![fx, fy, cx, cy])
        .map_err(|e| camera_error("undistorted camera", e))?;
    if let Some(max_size) = options.max_image_size {
        let scale = (max_size as f64 / width as f64).min(max_size as f64 / height as f64);
        if scale < 1.0 {
            pinhole = pinhole
                .rescaled(scale, scale)
                .map_err(|e| camera_error("undistorted camera", e))?;
        }
    }
    Ok(pinhole)
}

/// Where each undistorted pixel comes from: distorted pixel coordinates (COLMAP convention,
/// pixel centres at +0.5) per undistorted pixel, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct UndistortMap {
    /// The original camera.
    pub distorted: Camera,
    /// The PINHOLE camera of the undistorted images.
    pub undistorted: Camera,
    /// Distorted pixel per undistorted pixel.
    pub source_xy: Vec<[f32; 2]>,
}

impl UndistortMap {
    /// The map from `undistorted` (a pinhole camera) to `distorted`.
    pub fn new(distorted: &Camera, undistorted: &Camera) -> Self {
        let (w, h) = (undistorted.width as usize, undistorted.height as usize);
        let mut source_xy = vec![[0f32; 2]; w * h];
        source_xy
            .par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(row, out)| {
                for (col, o) in out.iter_mut().enumerate() {
                    let xy =
                        undistorted.cam_from_img(Point2::new(col as f64 + 0.5, row as f64 + 0.5));
                    let p = distorted.img_from_cam(xy);
                    *o = [p.x as f32, p.y as f32];
                }
            });
        Self {
            distorted: distorted.clone(),
            undistorted: undistorted.clone(),
            source_xy,
        }
    }

    /// Resamples a distorted image (of the distorted camera's size) bilinearly; black where
    /// the source falls outside the image.
    pub fn warp(&self, image: &RgbImage) -> Result<RgbImage, MvsError> {
        if image.dimensions() != (self.distorted.width, self.distorted.height) {
            return Err(MvsError::InvalidScene(format!(
                "image is {}x{} but its camera is {}x{}",
                image.width(),
                image.height(),
                self.distorted.width,
                self.distorted.height
            )));
        }
        let (w, h) = (
            self.undistorted.width as usize,
            self.undistorted.height as usize,
        );
        let (sw, sh) = (image.width() as usize, image.height() as usize);
        let src = image.as_raw();
        let mut out = vec![0u8; w * h * 3];
        let (max_x, max_y) = ((sw - 1) as f32, (sh - 1) as f32);
        out.par_chunks_mut((3 * w).max(1))
            .enumerate()
            .for_each(|(row, out_row)| {
                for (col, px) in out_row.chunks_exact_mut(3).enumerate() {
                    let [x, y] = self.source_xy[row * w + col];
                    // Pixel centres at integer positions.
                    let (x, y) = (x - 0.5, y - 0.5);
                    if !(x >= 0.0 && y >= 0.0 && x <= max_x && y <= max_y) {
                        continue;
                    }
                    // Non-negative: truncation is the floor.
                    let (x0, y0) = (x as usize, y as usize);
                    let (x1, y1) = ((x0 + 1).min(sw - 1), (y0 + 1).min(sh - 1));
                    let (ax, ay) = (x - x0 as f32, y - y0 as f32);
                    let weights = [
                        (1.0 - ax) * (1.0 - ay),
                        ax * (1.0 - ay),
                        (1.0 - ax) * ay,
                        ax * ay,
                    ];
                    let at = [
                        (y0 * sw + x0) * 3,
                        (y0 * sw + x1) * 3,
                        (y1 * sw + x0) * 3,
                        (y1 * sw + x1) * 3,
                    ];
                    for (ch, v) in px.iter_mut().enumerate() {
                        let sum: f32 = (0..4)
                            .map(|k| weights[k] * f32::from(src[at[k] + ch]))
                            .sum();
                        *v = (sum + 0.5).clamp(0.0, 255.0) as u8;
                    }
                }
            });
        RgbImage::from_raw(w as u32, h as u32, out)
            .ok_or_else(|| MvsError::InvalidScene("undistorted image buffer size".into()))
    }
}

/// An undistorted model and, per camera, the original (distorted) camera.
#[derive(Debug, Clone)]
pub struct UndistortedModel {
    /// The same images, poses and 3D points, with PINHOLE cameras and undistorted 2D points.
    /// Only registered images (and the cameras they use) are kept.
    pub reconstruction: Reconstruction,
    /// The original camera of each camera id.
    pub distorted_cameras: BTreeMap<CameraId, Camera>,
}

impl UndistortedModel {
    /// The resampling map of a camera's images (computed on demand: it holds one entry per
    /// undistorted pixel).
    pub fn map(&self, id: CameraId) -> Option<UndistortMap> {
        let distorted = self.distorted_cameras.get(&id)?;
        let undistorted = &self.reconstruction.cameras.get(&id)?.camera;
        Some(UndistortMap::new(distorted, undistorted))
    }
}

/// Undistorts the cameras and 2D points of a model.
pub fn undistort_model(
    rec: &Reconstruction,
    options: &UndistortOptions,
) -> Result<UndistortedModel, MvsError> {
    options.validate()?;
    if rec.num_registered_images() == 0 {
        return Err(MvsError::InvalidScene(
            "the model has no registered images".into(),
        ));
    }
    let mut out = rec.clone();
    out.images.retain(|_, image| image.registered);
    let used: std::collections::BTreeSet<CameraId> =
        out.images.values().map(|i| i.camera_id).collect();
    out.cameras.retain(|id, _| used.contains(id));
    // Tracks keep only observations by kept images (the writers check both sides).
    let images = &out.images;
    for point in out.points3d.values_mut() {
        point.track.retain(|t| images.contains_key(&t.image_id));
    }
    out.points3d.retain(|_, p| !p.track.is_empty());
    let points = &out.points3d;
    for image in out.images.values_mut() {
        for p in &mut image.points2d {
            if p.point3d_id.is_some_and(|id| !points.contains_key(&id)) {
                p.point3d_id = None;
            }
        }
    }
    let mut distorted_cameras = BTreeMap::new();
    for (id, record) in out.cameras.iter_mut() {
        let undistorted = undistort_camera(&record.camera, options)
            .map_err(|e| MvsError::InvalidScene(format!("camera {id}: {e}")))?;
        if undistorted.width as u64 * undistorted.height as u64 > options.max_input_pixels {
            return Err(MvsError::InvalidScene(format!(
                "camera {id}: undistorted images of {}x{} exceed the limit of {:.0} Mpx",
                undistorted.width,
                undistorted.height,
                options.max_input_pixels as f64 / 1e6
            )));
        }
        distorted_cameras.insert(*id, std::mem::replace(&mut record.camera, undistorted));
    }
    for image in out.images.values_mut() {
        let (Some(distorted), Some(undistorted)) = (
            distorted_cameras.get(&image.camera_id),
            out.cameras.get(&image.camera_id),
        ) else {
            return Err(MvsError::InvalidScene(format!(
                "image {} uses unknown camera {}",
                image.name, image.camera_id
            )));
        };
        for p in &mut image.points2d {
            let xy = distorted.cam_from_img(p.xy);
            p.xy = undistorted.camera.img_from_cam(xy);
        }
    }
    Ok(UndistortedModel {
        reconstruction: out,
        distorted_cameras,
    })
}

/// What `undistort_folder` wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct UndistortSummary {
    /// Images written.
    pub images: usize,
    /// Cameras in the model.
    pub cameras: usize,
    /// Folder of the undistorted images.
    pub images_dir: PathBuf,
    /// Folder of the PINHOLE model.
    pub model_dir: PathBuf,
}

/// Reads an image's size from its header (no decoding), refusing huge images.
pub fn image_size(path: &Path, max_pixels: u64) -> Result<(u32, u32), MvsError> {
    if !path.is_file() {
        return Err(MvsError::bad_file(path, "image of the model is missing"));
    }
    let (w, h) = image::ImageReader::open(path)
        .map_err(|e| MvsError::io(path, e))?
        .with_guessed_format()
        .map_err(|e| MvsError::io(path, e))?
        .into_dimensions()
        .map_err(|e| MvsError::bad_file(path, format!("cannot read image header: {e}")))?;
    if w as u64 * h as u64 > max_pixels {
        return Err(MvsError::bad_file(
            path,
            format!(
                "image is {w}x{h} ({:.0} Mpx), more than the limit of {:.0} Mpx; downscale it first \
                 or raise the limit with --max-image-pixels",
                (w as f64 * h as f64) / 1e6,
                max_pixels as f64 / 1e6
            ),
        ));
    }
    Ok((w, h))
}

fn encode(image: &RgbImage, name: &str, quality: u8, path: &Path) -> Result<Vec<u8>, MvsError> {
    let lower = name.to_ascii_lowercase();
    let mut bytes = Vec::new();
    let result = if lower.ends_with(".jpg") || lower.ends_with(".jpeg") {
        match (u16::try_from(image.width()), u16::try_from(image.height())) {
            (Ok(w), Ok(h)) => jpeg_encoder::Encoder::new(&mut bytes, quality)
                .encode(image.as_raw(), w, h, jpeg_encoder::ColorType::Rgb)
                .map_err(|e| image::ImageError::IoError(std::io::Error::other(e.to_string()))),
            // Past JPEG's 65535-pixel limit: the same error as image's encoder gives.
            _ => image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality)
                .encode_image(image),
        }
    } else {
        let format = image::ImageFormat::from_path(path).unwrap_or(image::ImageFormat::Png);
        image.write_to(&mut std::io::Cursor::new(&mut bytes), format)
    };
    result.map_err(|e| MvsError::bad_file(path, format!("cannot encode image: {e}")))?;
    Ok(bytes)
}

/// Writes `bytes` to `path` through the one atomic writer (`sherd_io`).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), MvsError> {
    Ok(sherd_io::write_atomic(path, bytes)?)
}

/// Undistorts a model and its images: writes `out_dir/images/<name>` and the PINHOLE model in
/// `out_dir/sparse` (as `colmap image_undistorter --output_type COLMAP`). Every input image is
/// checked (present, readable header, the size of its camera, not huge) before anything is
/// written; each file is written under a temporary name and renamed.
pub fn undistort_folder(
    rec: &Reconstruction,
    images_dir: &Path,
    out_dir: &Path,
    options: &UndistortOptions,
) -> Result<UndistortSummary, MvsError> {
    let model = undistort_model(rec, options)?;
    let images: Vec<_> = model.reconstruction.images.values().collect();
    for image in &images {
        let path = images_dir.join(&image.name);
        let size = image_size(&path, options.max_input_pixels)?;
        let distorted = &model.distorted_cameras[&image.camera_id];
        let expected = (distorted.width, distorted.height);
        if size != expected {
            return Err(MvsError::bad_file(
                &path,
                format!(
                    "image is {}x{} but its camera is {}x{}",
                    size.0, size.1, expected.0, expected.1
                ),
            ));
        }
    }
    let out_images = out_dir.join("images");
    let out_model = out_dir.join("sparse");
    for dir in [&out_images, &out_model] {
        std::fs::create_dir_all(dir).map_err(|e| MvsError::io(dir, e))?;
    }
    // One map at a time (8 bytes per pixel; cameras may be per image): the images grouped by
    // camera, each group's images undistorted in parallel, one image per thread in memory.
    let mut by_camera: BTreeMap<CameraId, Vec<&sherd_sfm::model::Image>> = BTreeMap::new();
    for image in &images {
        by_camera.entry(image.camera_id).or_default().push(image);
    }
    for (camera_id, group) in by_camera {
        let map = model.map(camera_id).ok_or_else(|| {
            MvsError::InvalidScene(format!("camera {}: unknown camera", camera_id.0))
        })?;
        group.par_iter().try_for_each(|image| {
            let src_path = images_dir.join(&image.name);
            let dst_path = out_images.join(&image.name);
            if let Some(parent) = dst_path.parent() {
                std::fs::create_dir_all(parent).map_err(|e| MvsError::io(parent, e))?;
            }
            if map.distorted == map.undistorted {
                // Already pinhole at its size: the bytes are the undistorted image.
                let bytes = std::fs::read(&src_path).map_err(|e| MvsError::io(&src_path, e))?;
                return write_atomic(&dst_path, &bytes);
            }
            let distorted = sherd_io::decode_image(&src_path)
                .map_err(|e| {
                    MvsError::bad_file(&src_path, format!("cannot read image: {}", e.reason()))
                })?
                .to_rgb8();
            let undistorted = map
                .warp(&distorted)
                .map_err(|e| MvsError::bad_file(&src_path, e.to_string()))?;
            drop(distorted);
            let bytes = encode(&undistorted, &image.name, options.jpeg_quality, &dst_path)?;
            write_atomic(&dst_path, &bytes)
        })?;
    }
    sherd_sfm::model::write_model(&model.reconstruction, &out_model, options.model_format)?;
    Ok(UndistortSummary {
        images: images.len(),
        cameras: model.distorted_cameras.len(),
        images_dir: out_images,
        model_dir: out_model,
    })
}
