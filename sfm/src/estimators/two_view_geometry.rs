//! Two-view geometry estimation: F, H and (for calibrated pairs) E by LO-RANSAC, classified
//! with COLMAP's decision rules into a [`TwoViewConfig`], with the watermark test and an
//! optional relative pose.
//!
//! Layer: estimators. It imports the geometry layer (camera models, relative pose,
//! triangulation) and the estimators beside it (RANSAC, the minimal two-view solvers); never the
//! bundle adjuster, the mapper or the database.

use super::error::{Estimation, EstimatorError};
use super::ransac::{lo_ransac, RansacOptions, RansacReport};
use super::two_view::{
    EssentialFivePoint, FundamentalEightPoint, FundamentalSevenPoint, HomographyDlt, Translation2d,
};
use crate::geometry::camera_model::unproject;
use crate::geometry::relative_pose::{pose_from_essential, pose_from_homography};
use crate::geometry::triangulation::{camera_center, triangulation_angle};
use nalgebra::{Matrix3, Vector2, Vector3};
use sherd_geometry::{Camera, Rigid3};
use sherd_sift::FeatureMatch;

/// COLMAP's two-view geometry configuration codes (`TwoViewGeometry::ConfigurationType`),
/// stored in the database's `two_view_geometries.config`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TwoViewConfig {
    /// `UNDEFINED`: not verified.
    Undefined = 0,
    /// `DEGENERATE`: too few inliers or no consistent model.
    Degenerate = 1,
    /// `CALIBRATED`: an essential matrix explains the matches.
    Calibrated = 2,
    /// `UNCALIBRATED`: a fundamental matrix explains the matches.
    Uncalibrated = 3,
    /// `PLANAR`: a homography of a plane seen with a baseline.
    Planar = 4,
    /// `PANORAMIC`: a homography of a pure rotation (no baseline).
    Panoramic = 5,
    /// `PLANAR_OR_PANORAMIC`: a homography, not told apart.
    PlanarOrPanoramic = 6,
    /// `WATERMARK`: a 2D translation in the image borders.
    Watermark = 7,
    /// `MULTIPLE`: several models.
    Multiple = 8,
}

impl TwoViewConfig {
    /// Every configuration, in code order.
    pub const ALL: [TwoViewConfig; 9] = [
        Self::Undefined,
        Self::Degenerate,
        Self::Calibrated,
        Self::Uncalibrated,
        Self::Planar,
        Self::Panoramic,
        Self::PlanarOrPanoramic,
        Self::Watermark,
        Self::Multiple,
    ];

    /// The configuration of a COLMAP code.
    pub fn from_code(code: i64) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| *c as i64 == code)
    }

    /// COLMAP's code.
    pub fn code(self) -> i64 {
        self as i64
    }
}

/// COLMAP's `TwoViewGeometryOptions` (defaults are COLMAP's).
#[derive(Debug, Clone)]
pub struct TwoViewGeometryOptions {
    /// Fewer matches or inliers than this: degenerate. Default 15.
    pub min_num_inliers: usize,
    /// E/F inlier ratio above which the pair is calibrated. Default 0.95.
    pub min_e_f_inlier_ratio: f64,
    /// H/E (or H/F) inlier ratio above which the pair is planar or panoramic. Default 0.8.
    pub max_h_inlier_ratio: f64,
    /// Share of the inliers that a 2D translation in the borders must explain for a watermark.
    /// Default 0.7.
    pub watermark_min_inlier_ratio: f64,
    /// Fraction of the image diagonal that counts as the border for the watermark test.
    pub watermark_border_size: f64,
    /// Test for watermarks. Default true.
    pub detect_watermark: bool,
    /// Decompose E or H into a relative pose (refines PLANAR_OR_PANORAMIC into PLANAR or
    /// PANORAMIC).
    pub compute_relative_pose: bool,
    /// `max_error` in pixels.
    pub ransac: RansacOptions,
}

impl Default for TwoViewGeometryOptions {
    fn default() -> Self {
        Self {
            min_num_inliers: 15,
            min_e_f_inlier_ratio: 0.95,
            max_h_inlier_ratio: 0.8,
            watermark_min_inlier_ratio: 0.7,
            watermark_border_size: 0.1,
            detect_watermark: true,
            compute_relative_pose: false,
            ransac: RansacOptions {
                max_error: 4.0,
                min_inlier_ratio: 0.25,
                confidence: 0.999,
                dyn_num_trials_multiplier: 3.0,
                min_num_trials: 100,
                max_num_trials: 10_000,
                seed: 0,
            },
        }
    }
}

/// The verified geometry of an image pair (COLMAP's `TwoViewGeometry`): what
/// [`estimate_two_view_geometry`] finds, and what the database stores in
/// `two_view_geometries` (matrices that are `None` are stored as zeros, as COLMAP does).
#[derive(Debug, Clone, PartialEq)]
pub struct TwoViewGeometry {
    /// The configuration.
    pub config: TwoViewConfig,
    /// Inlier matches of the chosen model (feature indices in the first and second image).
    pub inlier_matches: Vec<FeatureMatch>,
    /// Essential matrix, in normalised camera coordinates; `None` when not estimated.
    pub essential: Option<Matrix3<f64>>,
    /// Fundamental matrix, in pixel coordinates; `None` when not estimated.
    pub fundamental: Option<Matrix3<f64>>,
    /// Homography, in pixel coordinates; `None` when not estimated.
    pub homography: Option<Matrix3<f64>>,
    /// Relative pose of image 2 from image 1 (unit baseline; zero for PANORAMIC). Set by
    /// estimation when `compute_relative_pose` is on; `None` where COLMAP stored none (the
    /// zero quaternion of 3.8's matcher).
    pub cam2_from_cam1: Option<Rigid3>,
    /// Median triangulation angle (radians) of the inliers, set with the relative pose by
    /// estimation. Not stored in the database: `None` when read from it.
    pub tri_angle: Option<f64>,
}

impl TwoViewGeometry {
    /// An unverified pair: undefined configuration, no inliers, no matrices.
    pub fn undefined() -> Self {
        Self {
            config: TwoViewConfig::Undefined,
            inlier_matches: Vec::new(),
            essential: None,
            fundamental: None,
            homography: None,
            cam2_from_cam1: None,
            tri_angle: None,
        }
    }

    /// A pair with too few inliers or no consistent model.
    fn degenerate() -> Self {
        Self {
            config: TwoViewConfig::Degenerate,
            ..Self::undefined()
        }
    }

    /// The same geometry seen from the other image first (COLMAP's `Invert`): matches
    /// swapped, F and E transposed, H inverted (`None` if singular), the pose inverted.
    pub fn inverted(&self) -> Self {
        Self {
            config: self.config,
            inlier_matches: self
                .inlier_matches
                .iter()
                .map(|m| FeatureMatch {
                    idx1: m.idx2,
                    idx2: m.idx1,
                })
                .collect(),
            essential: self.essential.map(|e| e.transpose()),
            fundamental: self.fundamental.map(|f| f.transpose()),
            homography: self.homography.and_then(|h| h.try_inverse()),
            cam2_from_cam1: self.cam2_from_cam1.map(|p| p.inverse()),
            tri_angle: self.tri_angle,
        }
    }
}

fn mean_focal(camera: &Camera) -> f64 {
    let ids = camera.model.focal_indices();
    ids.iter().map(|&i| camera.params[i]).sum::<f64>() / ids.len() as f64
}

fn calibration(camera: &Camera) -> Matrix3<f64> {
    let f = camera.model.focal_indices();
    let c = camera.model.principal_point_indices();
    let fx = camera.params[f[0]];
    let fy = camera.params[*f.last().unwrap_or(&f[0])];
    Matrix3::new(
        fx,
        0.0,
        camera.params[c[0]],
        0.0,
        fy,
        camera.params[c[1]],
        0.0,
        0.0,
        1.0,
    )
}

fn count(mask: &[bool]) -> usize {
    mask.iter().filter(|m| **m).count()
}

/// COLMAP's watermark test: do the inliers near the border of both images follow one 2D
/// translation?
fn is_watermark(
    options: &TwoViewGeometryOptions,
    camera1: &Camera,
    pixels1: &[Vector2<f64>],
    camera2: &Camera,
    pixels2: &[Vector2<f64>],
    inlier_mask: &[bool],
) -> bool {
    let num_inliers = count(inlier_mask);
    if num_inliers == 0 {
        return false;
    }
    let border = |camera: &Camera, p: &Vector2<f64>| -> bool {
        let (w, h) = (camera.width as f64, camera.height as f64);
        let m = options.watermark_border_size * (w * w + h * h).sqrt();
        p.x < m || p.y < m || p.x > w - m || p.y > h - m
    };
    let mut a = Vec::new();
    let mut b = Vec::new();
    for i in 0..inlier_mask.len() {
        if inlier_mask[i] && border(camera1, &pixels1[i]) && border(camera2, &pixels2[i]) {
            a.push(pixels1[i]);
            b.push(pixels2[i]);
        }
    }
    if a.is_empty() {
        return false;
    }
    let report = lo_ransac::<_, Translation2d>(&Translation2d, None, &a, &b, &options.ransac);
    report.num_inliers as f64 / num_inliers as f64 >= options.watermark_min_inlier_ratio
}

/// Estimates and classifies the geometry of an image pair from its feature matches:
/// `matches[i]` pairs `keypoints1[matches[i].idx1]` with `keypoints2[matches[i].idx2]` (pixel
/// coordinates). `calibrated`: the focal lengths are known (COLMAP: both cameras have a prior
/// focal length), so E is estimated besides F and H. Fewer matches than `min_num_inliers`, or
/// no model with that many inliers, give a DEGENERATE geometry.
pub fn estimate_two_view_geometry(
    camera1: &Camera,
    keypoints1: &[Vector2<f64>],
    camera2: &Camera,
    keypoints2: &[Vector2<f64>],
    matches: &[FeatureMatch],
    calibrated: bool,
    options: &TwoViewGeometryOptions,
) -> Result<TwoViewGeometry, EstimatorError> {
    const ESTIMATION: Estimation = Estimation::TwoViewGeometry;
    ESTIMATION.check_camera(camera1, "camera1")?;
    ESTIMATION.check_camera(camera2, "camera2")?;
    ESTIMATION.check_ransac(&options.ransac)?;
    let mut pixels1 = Vec::with_capacity(matches.len());
    let mut pixels2 = Vec::with_capacity(matches.len());
    for m in matches {
        match (
            keypoints1.get(m.idx1 as usize),
            keypoints2.get(m.idx2 as usize),
        ) {
            (Some(p1), Some(p2)) => {
                pixels1.push(*p1);
                pixels2.push(*p2);
            }
            _ => {
                return Err(EstimatorError::MatchOutOfRange {
                    estimation: ESTIMATION,
                    idx1: m.idx1,
                    idx2: m.idx2,
                    num_keypoints1: keypoints1.len(),
                    num_keypoints2: keypoints2.len(),
                })
            }
        }
    }
    let (pixels1, pixels2) = (&pixels1[..], &pixels2[..]);
    let n = pixels1.len();
    if n < options.min_num_inliers {
        return Ok(TwoViewGeometry::degenerate());
    }
    let normalized1: Vec<Vector2<f64>> = pixels1
        .iter()
        .map(|p| unproject(camera1.model, &camera1.params, p))
        .collect();
    let normalized2: Vec<Vector2<f64>> = pixels2
        .iter()
        .map(|p| unproject(camera2.model, &camera2.params, p))
        .collect();
    let f_report = lo_ransac(
        &FundamentalSevenPoint,
        Some(&FundamentalEightPoint),
        pixels1,
        pixels2,
        &options.ransac,
    );
    let h_report = lo_ransac(
        &HomographyDlt,
        Some(&HomographyDlt),
        pixels1,
        pixels2,
        &options.ransac,
    );
    let e_report: Option<RansacReport<Matrix3<f64>>> = calibrated.then(|| {
        let mut ransac = options.ransac.clone();
        ransac.max_error = 0.5
            * (options.ransac.max_error / mean_focal(camera1)
                + options.ransac.max_error / mean_focal(camera2));
        lo_ransac(
            &EssentialFivePoint,
            Some(&EssentialFivePoint),
            &normalized1,
            &normalized2,
            &ransac,
        )
    });
    let f_inliers = f_report.num_inliers;
    let h_inliers = h_report.num_inliers;
    let mut geometry = TwoViewGeometry::degenerate();
    geometry.fundamental = f_report.model.filter(|_| f_report.success);
    geometry.homography = h_report.model.filter(|_| h_report.success);
    let min = options.min_num_inliers;
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    let mut best_mask: &[bool];
    let e_inliers = e_report.as_ref().map_or(0, |r| r.num_inliers);
    let e_success = e_report.as_ref().is_some_and(|r| r.success);
    if e_success && ratio(e_inliers, f_inliers) > options.min_e_f_inlier_ratio && e_inliers >= min {
        let e_report = e_report.as_ref().unwrap_or(&f_report);
        geometry.essential = e_report.model;
        best_mask = if e_inliers >= f_inliers {
            &e_report.inlier_mask
        } else {
            &f_report.inlier_mask
        };
        if ratio(h_inliers, e_inliers) > options.max_h_inlier_ratio {
            geometry.config = TwoViewConfig::PlanarOrPanoramic;
            if h_inliers > count(best_mask) {
                best_mask = &h_report.inlier_mask;
            }
        } else {
            geometry.config = TwoViewConfig::Calibrated;
        }
    } else if f_report.success && f_inliers >= min {
        best_mask = &f_report.inlier_mask;
        if ratio(h_inliers, f_inliers) > options.max_h_inlier_ratio {
            geometry.config = TwoViewConfig::PlanarOrPanoramic;
            if h_inliers > f_inliers {
                best_mask = &h_report.inlier_mask;
            }
        } else {
            geometry.config = TwoViewConfig::Uncalibrated;
        }
    } else if h_report.success && h_inliers >= min {
        best_mask = &h_report.inlier_mask;
        geometry.config = TwoViewConfig::PlanarOrPanoramic;
    } else {
        return Ok(TwoViewGeometry::degenerate());
    }
    geometry.inlier_matches = matches
        .iter()
        .zip(best_mask)
        .filter(|(_, inlier)| **inlier)
        .map(|(m, _)| *m)
        .collect();
    if options.detect_watermark
        && is_watermark(options, camera1, pixels1, camera2, pixels2, best_mask)
    {
        geometry.config = TwoViewConfig::Watermark;
        return Ok(geometry);
    }
    if options.compute_relative_pose {
        estimate_relative_pose(
            &mut geometry,
            best_mask,
            camera1,
            camera2,
            &normalized1,
            &normalized2,
        );
    }
    Ok(geometry)
}

/// Sets the relative pose, the median triangulation angle and PLANAR or PANORAMIC from the
/// inliers (`inlier_mask`, one flag per correspondence) of the chosen model.
fn estimate_relative_pose(
    geometry: &mut TwoViewGeometry,
    inlier_mask: &[bool],
    camera1: &Camera,
    camera2: &Camera,
    normalized1: &[Vector2<f64>],
    normalized2: &[Vector2<f64>],
) {
    let (x1, x2): (Vec<_>, Vec<_>) = inlier_mask
        .iter()
        .enumerate()
        .filter(|(_, m)| **m)
        .map(|(i, _)| (normalized1[i], normalized2[i]))
        .unzip();
    let k1 = calibration(camera1);
    let k2 = calibration(camera2);
    let pose = match geometry.config {
        TwoViewConfig::Calibrated | TwoViewConfig::Uncalibrated => {
            let e = match (geometry.essential, geometry.fundamental) {
                (Some(e), _) if geometry.config == TwoViewConfig::Calibrated => Some(e),
                (_, Some(f)) => Some(k2.transpose() * f * k1),
                _ => None,
            };
            e.and_then(|e| pose_from_essential(&e, &x1, &x2))
        }
        TwoViewConfig::Planar | TwoViewConfig::Panoramic | TwoViewConfig::PlanarOrPanoramic => {
            let h = geometry.homography.and_then(|h| {
                let k2_inv = k2.try_inverse()?;
                Some(k2_inv * h * k1)
            });
            let pose = h.and_then(|h| pose_from_homography(&h, &x1, &x2));
            if let Some(p) = &pose {
                geometry.config = if p.cam2_from_cam1.translation.norm() == 0.0 {
                    TwoViewConfig::Panoramic
                } else {
                    TwoViewConfig::Planar
                };
            }
            pose
        }
        _ => None,
    };
    if let Some(pose) = pose {
        let center1 = Vector3::zeros();
        let center2 = camera_center(&pose.cam2_from_cam1);
        let mut angles: Vec<f64> = pose
            .points_in_cam1
            .iter()
            .map(|p| triangulation_angle(&center1, &center2, p))
            .collect();
        angles.sort_by(|a, b| a.total_cmp(b));
        geometry.tri_angle = Some(angles.get(angles.len() / 2).copied().unwrap_or(0.0));
        geometry.cam2_from_cam1 = Some(pose.cam2_from_cam1);
    }
}
