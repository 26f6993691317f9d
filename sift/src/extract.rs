//! The COLMAP CPU extractor (`ExtractSiftFeaturesCPU`) on top of the VLFeat pipeline: octave
//! by octave detection, up to `max_num_orientations` orientations per keypoint, L1-root u8
//! descriptors, whole DoG levels kept coarsest first up to `max_num_features`.

use std::path::Path;

use rayon::prelude::*;

use crate::describe::{
    accumulate_descriptor, gradients, l1_root_to_u8, orientations, vlfeat_normalize,
    DescriptorScratch, ExpnTable,
};
use crate::detect::{detect, RawKeypoint};
use crate::grey::{downscale, read_grey, read_grey_for_sift, GreyImage, SiftGrey};
use crate::options::SiftExtractionOptions;
use crate::scale_space::{first_octave, next_octave, octave_size, ScaleSpaceParams};
use crate::{Descriptor, Features, Keypoint, SiftError};

/// Smallest image side accepted (the first octave's filters need a few pixels).
pub const MIN_IMAGE_SIDE: u32 = 16;
/// Octaves smaller than this are not built ("as many octaves as fit").
const MIN_OCTAVE_SIDE: usize = 8;

/// An octave after detection: its keypoints (in scan order, so each DoG level is one run)
/// and the Gaussian levels s_min+1..=s_max-2 that gradients are computed from.
struct DetectedOctave {
    w: usize,
    h: usize,
    levels: Vec<Vec<f32>>,
    keypoints: Vec<RawKeypoint>,
}

/// COLMAP's `FeatureKeypoint(x, y, scale, orientation)` from a VLFeat keypoint.
fn colmap_keypoint(x: f64, y: f64, sigma: f64, angle: f64) -> Keypoint {
    let (x, y, scale, angle) = (x as f32 + 0.5, y as f32 + 0.5, sigma as f32, angle as f32);
    let (s, c) = angle.sin_cos();
    Keypoint {
        x,
        y,
        a11: scale * c,
        a12: -scale * s,
        a21: scale * s,
        a22: scale * c,
    }
}

/// Extracts SIFT features of an 8-bit grey image, keypoints in the pixel frame of `grey`.
pub fn extract_grey(grey: &GreyImage, opts: &SiftExtractionOptions) -> Result<Features, SiftError> {
    opts.validate()?;
    let (img, scale_x, scale_y) = downscale(grey.clone(), opts.max_image_size);
    Ok(extract_rescaled(&img, scale_x, scale_y, opts))
}

/// Extracts SIFT features of an image decoded for SIFT ([`read_grey_for_sift`]), keypoints in
/// the pixel frame of the full-size image.
pub(crate) fn extract_sift_grey(
    img: &SiftGrey,
    opts: &SiftExtractionOptions,
) -> Result<Features, SiftError> {
    opts.validate()?;
    Ok(extract_rescaled(&img.grey, img.scale_x, img.scale_y, opts))
}

/// Features of `img` (already at most `max_image_size`), keypoints divided by the factors
/// `img` size / full size.
fn extract_rescaled(
    img: &GreyImage,
    scale_x: f64,
    scale_y: f64,
    opts: &SiftExtractionOptions,
) -> Features {
    // The image as given: larger than `max_doubled_size`, it is not doubled.
    let given_side = (img.width as f64 / scale_x).max(img.height as f64 / scale_y);
    let opts = &SiftExtractionOptions {
        first_octave: if opts.first_octave < 0 && given_side > opts.max_doubled_size as f64 + 0.5 {
            0
        } else {
            opts.first_octave
        },
        ..opts.clone()
    };
    let mut features = extract_unscaled(img, opts);
    if scale_x != 1.0 || scale_y != 1.0 {
        let (sx, sy) = ((1.0 / scale_x) as f32, (1.0 / scale_y) as f32);
        for k in &mut features.keypoints {
            k.x *= sx;
            k.y *= sy;
            k.a11 *= sx;
            k.a12 *= sy;
            k.a21 *= sx;
            k.a22 *= sy;
        }
    }
    features
}

fn extract_unscaled(img: &GreyImage, opts: &SiftExtractionOptions) -> Features {
    let params = ScaleSpaceParams::new(opts.octave_resolution, opts.first_octave);
    let (width, height) = (img.width, img.height);
    let dsp_scales: Vec<f64> = if opts.domain_size_pooling {
        let n = opts.dsp_num_scales;
        (0..n)
            .map(|i| {
                if n == 1 {
                    opts.dsp_min_scale
                } else {
                    opts.dsp_min_scale
                        + (opts.dsp_max_scale - opts.dsp_min_scale) * i as f64 / (n - 1) as f64
                }
            })
            .collect()
    } else {
        vec![1.0]
    };

    // Pass 1, octave by octave: detect, and keep only the Gaussian levels the gradients need
    // (s_min+1..=s_max-2), so that descriptors are computed only for the DoG levels that
    // survive the `max_num_features` budget (COLMAP computes all and then drops some).
    let (w0, h0) = octave_size(width, height, opts.first_octave);
    if w0 < MIN_OCTAVE_SIDE || h0 < MIN_OCTAVE_SIDE {
        return Features::default();
    }
    let mut detected = detect_octaves(img, &params, opts, opts.peak_threshold);
    let found: usize = detected.iter().map(|d| d.keypoints.len()).sum();
    if found < opts.adaptive_min_num_features && opts.min_peak_threshold < opts.peak_threshold {
        // Too few: detect once at the lowest threshold, then keep exactly what detection at
        // the largest halved threshold reaching the target count would have found.
        detected = detect_octaves(img, &params, opts, opts.min_peak_threshold);
        let threshold = adaptive_threshold(&detected, opts);
        for d in &mut detected {
            d.keypoints.retain(|k| k.passes(threshold));
        }
    }

    // Level budget: whole DoG levels (octave, s), coarsest first, until more than
    // `max_num_features` keypoints (counted before orientations) are kept.
    let mut level_sizes: Vec<(usize, i32, usize)> = Vec::new(); // (octave index, s, count)
    for (oi, d) in detected.iter().enumerate() {
        for k in &d.keypoints {
            match level_sizes.last_mut() {
                Some((o, s, n)) if *o == oi && *s == k.is => *n += 1,
                _ => level_sizes.push((oi, k.is, 1)),
            }
        }
    }
    let mut first_kept = 0;
    let mut count = 0;
    for (i, &(_, _, n)) in level_sizes.iter().enumerate().rev() {
        count += n;
        if count > opts.max_num_features {
            first_kept = i;
            break;
        }
    }
    let kept: std::collections::HashSet<(usize, i32)> = level_sizes[first_kept..]
        .iter()
        .map(|&(o, s, _)| (o, s))
        .collect();

    // Pass 2: gradients, orientations and descriptors of the kept levels.
    let expn = ExpnTable::new();
    let mut out = Features::default();
    for (oi, d) in detected.into_iter().enumerate() {
        let needed: Vec<bool> = (params.s_min + 1..=params.s_max - 2)
            .map(|s| kept.contains(&(oi, s)))
            .collect();
        if !needed.iter().any(|&n| n) {
            continue;
        }
        let grad = gradients(d.levels, d.w, d.h);
        let keypoints: Vec<&RawKeypoint> = d
            .keypoints
            .iter()
            .filter(|k| kept.contains(&(oi, k.is)))
            .collect();
        let per_keypoint: Vec<Vec<(Keypoint, Descriptor)>> = keypoints
            .par_iter()
            .map_init(
                || ([0f32; 128], Box::<DescriptorScratch>::default()),
                |(acc, padded), k| {
                    let mut angles = [0f64; 4];
                    let n = if opts.upright {
                        1
                    } else {
                        orientations(&grad, &params, &expn, k, &mut angles)
                    };
                    angles[..n.min(opts.max_num_orientations)]
                        .iter()
                        .map(|&angle| {
                            let mut sum = [0f32; 128];
                            for &f in &dsp_scales {
                                accumulate_descriptor(
                                    &grad, &params, &expn, k, angle, f, padded, acc,
                                );
                                for (s, a) in sum.iter_mut().zip(acc.iter()) {
                                    *s += *a;
                                }
                            }
                            vlfeat_normalize(&mut sum);
                            (
                                colmap_keypoint(k.x, k.y, k.sigma, angle),
                                l1_root_to_u8(&sum),
                            )
                        })
                        .collect()
                },
            )
            .collect();
        for (k, d) in per_keypoint.into_iter().flatten() {
            out.keypoints.push(k);
            out.descriptors.push(d);
        }
    }
    out
}

/// Pass 1 at `peak_threshold`: every octave's keypoints and the Gaussian levels their
/// gradients need.
fn detect_octaves(
    img: &GreyImage,
    params: &ScaleSpaceParams,
    opts: &SiftExtractionOptions,
    peak_threshold: f64,
) -> Vec<DetectedOctave> {
    let (width, height) = (img.width, img.height);
    let pixels: Vec<f32> = img.data.iter().map(|&v| v as f32 / 255.0).collect();
    let mut detected: Vec<DetectedOctave> = Vec::new();
    let mut octave = Some(first_octave(params, &pixels, width, height));
    drop(pixels);
    while let Some(mut oct) = octave.take() {
        let keypoints = detect(&oct, params, peak_threshold, opts.edge_threshold);
        if detected.len() + 1 < opts.num_octaves {
            octave = next_octave(params, &oct, width, height, MIN_OCTAVE_SIDE);
        }
        let lo = 1;
        let hi = (params.s_max - 2 - params.s_min) as usize;
        let levels: Vec<Vec<f32>> = oct.gauss.drain(lo..=hi).collect();
        detected.push(DetectedOctave {
            w: oct.w,
            h: oct.h,
            levels,
            keypoints,
        });
    }
    detected
}

/// The largest of `peak_threshold` / 2, / 4, ... (not below `min_peak_threshold`, which ends
/// the sequence) at which `detected` (found at `min_peak_threshold`) has at least
/// `adaptive_target_num_features` keypoints.
fn adaptive_threshold(detected: &[DetectedOctave], opts: &SiftExtractionOptions) -> f64 {
    let count = |t: f64| {
        detected
            .iter()
            .flat_map(|d| &d.keypoints)
            .filter(|k| k.passes(t))
            .count()
    };
    let mut threshold = opts.peak_threshold;
    loop {
        threshold = (threshold / 2.0).max(opts.min_peak_threshold);
        if threshold <= opts.min_peak_threshold
            || count(threshold) >= opts.adaptive_target_num_features
        {
            return threshold;
        }
    }
}

/// Keeps the features whose keypoint lies on a mask pixel > 0 (COLMAP's `MaskKeypoints`:
/// pixel (floor x, floor y) in the 0.5-centred convention).
pub fn apply_mask(features: &mut Features, mask: &GreyImage) {
    let keep: Vec<bool> = features
        .keypoints
        .iter()
        .map(|k| {
            let (x, y) = (k.x as i64, k.y as i64);
            x >= 0
                && y >= 0
                && (x as usize) < mask.width
                && (y as usize) < mask.height
                && mask.data[y as usize * mask.width + x as usize] > 0
        })
        .collect();
    let mut i = 0;
    features.keypoints.retain(|_| {
        i += 1;
        keep[i - 1]
    });
    let mut j = 0;
    features.descriptors.retain(|_| {
        j += 1;
        keep[j - 1]
    });
}

/// Reads an image (and optionally its mask, same size, features kept where mask > 0) and
/// extracts its features. Errors name the file.
pub fn extract_file(
    path: &Path,
    mask_path: Option<&Path>,
    opts: &SiftExtractionOptions,
) -> Result<Features, SiftError> {
    extract_file_sized(path, mask_path, opts).map(|(f, _, _)| f)
}

/// As [`extract_file`], also returning the image's full width and height. The image is decoded
/// at the size SIFT needs ([`read_grey_for_sift`]: a large JPEG with DCT scaling); keypoints are
/// in the full-size pixel frame.
pub fn extract_file_sized(
    path: &Path,
    mask_path: Option<&Path>,
    opts: &SiftExtractionOptions,
) -> Result<(Features, u32, u32), SiftError> {
    opts.validate()?;
    let img = read_grey_for_sift(path, opts.max_image_size)?;
    let (width, height) = (img.full_width, img.full_height);
    if width < MIN_IMAGE_SIDE || height < MIN_IMAGE_SIDE {
        return Err(SiftError::TooSmall {
            path: path.display().to_string(),
            width,
            height,
            min: MIN_IMAGE_SIDE,
        });
    }
    let mask = match mask_path {
        Some(p) => {
            let m = read_grey(p)?;
            if m.width != width as usize || m.height != height as usize {
                return Err(SiftError::MaskSize {
                    path: p.display().to_string(),
                    mask_width: m.width as u32,
                    mask_height: m.height as u32,
                    width,
                    height,
                });
            }
            Some(m)
        }
        None => None,
    };
    let mut features = extract_sift_grey(&img, opts)?;
    drop(img);
    if let Some(m) = &mask {
        apply_mask(&mut features, m);
    }
    Ok((features, width, height))
}
