//! Comparison of two reconstructions by image name, after a similarity alignment.
//!
//! The other model is aligned to the reference with Umeyama on the camera centres of the images
//! registered in both (matched by NAME: tools number images differently). Errors are then
//! measured per image: centre distance (absolute, in reference units, and relative to the
//! reference extent = the largest distance between two reference camera centres, the
//! definition behind the oracles' `centre_error_rel_extent` in `metrics.json`) and rotation
//! angle. Errors are also given relative to the reference radius (the largest distance of a
//! reference centre to their centroid): the figure quoted in `oracles/README.md` for COLMAP 3.8
//! vs pycolmap 4.2.1 on Sceaux ("7.6e-4 of extent, 0.049 deg") is the MAX centre error over that
//! radius and the MAX rotation error.

use std::collections::BTreeMap;

use nalgebra::Point3;
use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sherd_geometry::pose::rotation_angle;
use sherd_geometry::Sim3;

use super::stats::{max_pairwise_distance, ReprojectionStats};
use super::{ModelError, Reconstruction};

/// Options of [`compare`]. Defaults: plain least-squares alignment over all common images.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Fit the alignment with LO-RANSAC over the centres (robust to a few wrong cameras);
    /// errors are still reported for every common image.
    pub robust: bool,
    /// Inlier threshold of the robust fit, as a fraction of the reference extent.
    pub inlier_threshold_rel: f64,
    /// RANSAC iterations of the robust fit.
    pub iterations: usize,
    /// Seed of the robust fit (deterministic results).
    pub seed: u64,
}

impl Default for CompareOptions {
    fn default() -> Self {
        Self {
            robust: false,
            inlier_threshold_rel: 0.01,
            iterations: 1000,
            seed: 0,
        }
    }
}

impl CompareOptions {
    /// Checks a positive inlier threshold and, for a robust fit, at least one iteration.
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.inlier_threshold_rel > 0.0 && self.inlier_threshold_rel.is_finite()) {
            return Err(ModelError::Invalid(format!(
                "compare: inlier_threshold_rel must be positive, got {}",
                self.inlier_threshold_rel
            )));
        }
        if self.robust && self.iterations == 0 {
            return Err(ModelError::Invalid(
                "compare: a robust fit needs at least one iteration".to_string(),
            ));
        }
        Ok(())
    }
}

/// Mean, median and max of a set of errors (numpy conventions: the median of an even count is
/// the mean of the two middle values).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ErrorSummary {
    /// Mean.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// Largest value.
    pub max: f64,
}

impl ErrorSummary {
    /// The summary of `values` (zeros when empty).
    pub fn of(values: &[f64]) -> Self {
        if values.is_empty() {
            return Self::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        };
        Self {
            mean: v.iter().sum::<f64>() / n as f64,
            median,
            max: v[n - 1],
        }
    }
}

/// Errors of one image common to both models.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageError {
    /// Image name.
    pub name: String,
    /// Distance between the reference centre and the aligned centre (reference units).
    pub centre_error: f64,
    /// `centre_error` divided by the reference extent.
    pub centre_error_rel_extent: f64,
    /// Angle between the reference rotation and the aligned rotation, in degrees.
    pub rotation_error_deg: f64,
    /// Whether the robust fit counted this image as an inlier (always true without it).
    pub inlier: bool,
}

/// The result of [`compare`].
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Images in the reference.
    pub num_images_reference: usize,
    /// Images in the other model.
    pub num_images_other: usize,
    /// Registered images in the reference.
    pub registered_reference: usize,
    /// Registered images in the other model.
    pub registered_other: usize,
    /// Names registered in both.
    pub common: usize,
    /// Registered in the reference only, sorted.
    pub missing: Vec<String>,
    /// Registered in the other model only, sorted.
    pub extra: Vec<String>,
    /// Largest distance between two registered reference centres.
    pub reference_extent: f64,
    /// Largest distance of a registered reference centre to their centroid.
    pub reference_radius: f64,
    /// `reference_from_other`, the similarity applied to the other model.
    pub alignment: Sim3,
    /// RMS of the centre errors of the images used by the fit (reference units).
    pub residual_rms: f64,
    /// Centre errors (reference units).
    pub centre_error: ErrorSummary,
    /// Centre errors divided by `reference_extent`.
    pub centre_error_rel_extent: ErrorSummary,
    /// Centre errors divided by `reference_radius`.
    pub centre_error_rel_radius: ErrorSummary,
    /// Rotation errors in degrees.
    pub rotation_error_deg: ErrorSummary,
    /// Per common image, sorted by name.
    pub per_image: Vec<ImageError>,
    /// Mean of the reference's stored per-point reprojection errors (pixels).
    pub mean_stored_reprojection_error_reference: f64,
    /// Mean of the other model's stored per-point reprojection errors (pixels).
    pub mean_stored_reprojection_error_other: f64,
    /// Recomputed reprojection errors of the reference.
    pub reprojection_reference: ReprojectionStats,
    /// Recomputed reprojection errors of the other model.
    pub reprojection_other: ReprojectionStats,
}

/// Aligns `other` to `reference` by image name and measures pose errors (see the module doc).
/// Needs at least 3 common registered images with non-collinear centres.
pub fn compare(
    reference: &Reconstruction,
    other: &Reconstruction,
    options: &CompareOptions,
) -> Result<Comparison, ModelError> {
    options.validate()?;
    let ref_by_name: BTreeMap<&str, _> = reference
        .registered_images()
        .map(|i| (i.name.as_str(), i))
        .collect();
    let other_by_name: BTreeMap<&str, _> = other
        .registered_images()
        .map(|i| (i.name.as_str(), i))
        .collect();
    let common: Vec<(&str, _, _)> = ref_by_name
        .iter()
        .filter_map(|(name, a)| other_by_name.get(name).map(|b| (*name, *a, *b)))
        .collect();
    let missing = ref_by_name
        .keys()
        .filter(|n| !other_by_name.contains_key(*n))
        .map(|n| n.to_string())
        .collect();
    let extra = other_by_name
        .keys()
        .filter(|n| !ref_by_name.contains_key(*n))
        .map(|n| n.to_string())
        .collect();
    if common.len() < 3 {
        return Err(ModelError::Invalid(format!(
            "compare: {} images registered in both models (by name); at least 3 are needed",
            common.len()
        )));
    }
    let reference_centres = reference.registered_centres();
    let reference_extent = max_pairwise_distance(&reference_centres);
    let reference_radius = max_distance_to_centroid(&reference_centres);
    let dst: Vec<Point3<f64>> = common.iter().map(|(_, a, _)| a.centre()).collect();
    let src: Vec<Point3<f64>> = common.iter().map(|(_, _, b)| b.centre()).collect();
    let degenerate = || {
        ModelError::Invalid(
            "compare: the common camera centres are collinear or coincide; no alignment".into(),
        )
    };
    let (alignment, inliers) = if options.robust {
        robust_fit(
            &src,
            &dst,
            options.inlier_threshold_rel * reference_extent,
            options,
        )
        .ok_or_else(degenerate)?
    } else {
        (
            Sim3::umeyama(&src, &dst, true).ok_or_else(degenerate)?,
            vec![true; src.len()],
        )
    };

    let mut per_image = Vec::with_capacity(common.len());
    let mut sum_sq = 0.0;
    let mut num_fit = 0usize;
    for (k, (name, a, b)) in common.iter().enumerate() {
        let aligned = alignment.transform_rigid(&b.cam_from_world);
        let centre_error = (aligned.centre() - a.centre()).norm();
        if inliers[k] {
            sum_sq += centre_error * centre_error;
            num_fit += 1;
        }
        per_image.push(ImageError {
            name: name.to_string(),
            centre_error,
            centre_error_rel_extent: if reference_extent > 0.0 {
                centre_error / reference_extent
            } else {
                f64::NAN
            },
            rotation_error_deg: rotation_angle(&a.cam_from_world.rotation, &aligned.rotation)
                .to_degrees(),
            inlier: inliers[k],
        });
    }
    let pick = |f: fn(&ImageError) -> f64| -> Vec<f64> { per_image.iter().map(f).collect() };
    Ok(Comparison {
        num_images_reference: reference.images.len(),
        num_images_other: other.images.len(),
        registered_reference: ref_by_name.len(),
        registered_other: other_by_name.len(),
        common: common.len(),
        missing,
        extra,
        reference_extent,
        reference_radius,
        alignment,
        residual_rms: (sum_sq / num_fit.max(1) as f64).sqrt(),
        centre_error: ErrorSummary::of(&pick(|e| e.centre_error)),
        centre_error_rel_extent: ErrorSummary::of(&pick(|e| e.centre_error_rel_extent)),
        centre_error_rel_radius: ErrorSummary::of(
            &per_image
                .iter()
                .map(|e| e.centre_error / reference_radius)
                .collect::<Vec<_>>(),
        ),
        rotation_error_deg: ErrorSummary::of(&pick(|e| e.rotation_error_deg)),
        per_image,
        mean_stored_reprojection_error_reference: reference.mean_stored_reprojection_error(),
        mean_stored_reprojection_error_other: other.mean_stored_reprojection_error(),
        reprojection_reference: reference.reprojection_stats(),
        reprojection_other: other.reprojection_stats(),
    })
}

/// The largest distance of a point to the centroid of all (0 when empty).
pub fn max_distance_to_centroid(points: &[Point3<f64>]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let centroid = points
        .iter()
        .fold(nalgebra::Vector3::zeros(), |acc, p| acc + p.coords)
        / points.len() as f64;
    points
        .iter()
        .map(|p| (p.coords - centroid).norm())
        .fold(0.0, f64::max)
}

/// LO-RANSAC over centre correspondences: minimal samples of 3, the model with most inliers
/// (ties: lower inlier error) wins, then is refined by least squares on its inliers until the
/// inlier set stops changing.
fn robust_fit(
    src: &[Point3<f64>],
    dst: &[Point3<f64>],
    threshold: f64,
    options: &CompareOptions,
) -> Option<(Sim3, Vec<bool>)> {
    let n = src.len();
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let score = |t: &Sim3| -> (Vec<bool>, usize, f64) {
        let mut mask = vec![false; n];
        let (mut count, mut cost) = (0usize, 0.0);
        for i in 0..n {
            let e = (t.transform_point(&src[i]) - dst[i]).norm();
            if e <= threshold {
                mask[i] = true;
                count += 1;
                cost += e * e;
            }
        }
        (mask, count, cost)
    };
    let mut best: Option<(Sim3, Vec<bool>, usize, f64)> = None;
    for _ in 0..options.iterations {
        let idx = sample(&mut rng, n, 3);
        let s: Vec<_> = idx.iter().map(|i| src[i]).collect();
        let d: Vec<_> = idx.iter().map(|i| dst[i]).collect();
        let Some(t) = Sim3::umeyama(&s, &d, true) else {
            continue;
        };
        let (mask, count, cost) = score(&t);
        let better = best
            .as_ref()
            .is_none_or(|b| count > b.2 || (count == b.2 && cost < b.3));
        if better {
            best = Some((t, mask, count, cost));
        }
        if count == n {
            break;
        }
    }
    let (mut t, mut mask, _, _) = best?;
    // Local optimisation: refit on the inliers while the set changes (bounded).
    for _ in 0..10 {
        let s: Vec<_> = (0..n).filter(|&i| mask[i]).map(|i| src[i]).collect();
        let d: Vec<_> = (0..n).filter(|&i| mask[i]).map(|i| dst[i]).collect();
        let Some(refit) = Sim3::umeyama(&s, &d, true) else {
            break;
        };
        let (new_mask, count, _) = score(&refit);
        if count < s.len() && count < 3 {
            break;
        }
        t = refit;
        if new_mask == mask {
            break;
        }
        mask = new_mask;
    }
    Some((t, mask))
}
