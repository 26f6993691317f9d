//! Options mirroring COLMAP's `SiftExtractionOptions` and `SiftMatchingOptions` (CPU paths).

use crate::SiftError;

/// SIFT extraction options; defaults are COLMAP 3.8's but for the adaptive peak threshold
/// (`adaptive_min_num_features`), which changes only images with few keypoints;
/// [`SiftExtractionOptions::colmap`] gives COLMAP's exactly.
#[derive(Debug, Clone, PartialEq)]
pub struct SiftExtractionOptions {
    /// Images whose larger side exceeds this are downscaled (bilinear) before extraction and
    /// keypoints are rescaled back to the original pixel frame. Default 3200.
    pub max_image_size: u32,
    /// Keep whole DoG levels, coarsest first, until more than this many keypoints are kept
    /// (counted before orientation assignment, as COLMAP does). Default 8192.
    pub max_num_features: usize,
    /// First octave; -1 doubles the image. Default -1.
    pub first_octave: i32,
    /// With `first_octave` -1, only images whose larger side (as given, before
    /// `max_image_size`) is at most this are doubled; larger ones start at octave 0. Default
    /// `u32::MAX`: all, as COLMAP. 3200 (do not double what `max_image_size` downscales) halves
    /// sparse on 66 photos of 4272 x 2848 (92 -> 40 s, 1.88 -> 0.68 GB; rotation error mean 0.006
    /// -> 0.014 deg) but on 216 photos of 8256 x 5504 leaves 11,240 points and a 0.144 deg worst
    /// rotation (0.079 doubled).
    pub max_doubled_size: u32,
    /// Number of octaves (fewer when the image is too small). Default 4.
    pub num_octaves: usize,
    /// Scales per octave. Default 3.
    pub octave_resolution: usize,
    /// Threshold on |DoG| after refinement. Default 0.02 / 3.
    pub peak_threshold: f64,
    /// Edge threshold r of the test tr^2/det < (r+1)^2/r. Default 10.
    pub edge_threshold: f64,
    /// Orientations kept per keypoint (the first local maxima, as COLMAP's CPU path). Default 2.
    pub max_num_orientations: usize,
    /// Single orientation 0 for every keypoint. Default false.
    pub upright: bool,
    /// Domain-size pooling (Dong & Soatto): average descriptors over a range of scales.
    /// Default false.
    pub domain_size_pooling: bool,
    /// DSP smallest scale factor. Default 1/6.
    pub dsp_min_scale: f64,
    /// DSP largest scale factor. Default 3.
    pub dsp_max_scale: f64,
    /// DSP number of scales. Default 10.
    pub dsp_num_scales: usize,
    /// Adaptive peak threshold: an image with fewer keypoints than this at `peak_threshold`
    /// (a plain, dark or low-contrast surface: tens of keypoints where a textured photo has
    /// thousands) is detected again at halved thresholds, down to `min_peak_threshold`,
    /// keeping the largest threshold that reaches `adaptive_target_num_features` (what
    /// COLMAP's users do by hand for texture-poor objects). 0 disables it (COLMAP). Images
    /// with at least this many keypoints are unchanged bit for bit. Default 250.
    pub adaptive_min_num_features: usize,
    /// Keypoints the adaptive peak threshold aims for. Default 1000 (on a plaster ring of 16,
    /// the threshold reaching about 400 per photo registered all 16 at 0.86 deg mean error,
    /// the one reaching 1000 at 0.29).
    pub adaptive_target_num_features: usize,
    /// Lowest threshold the adaptive peak threshold goes to (none when `peak_threshold` is at
    /// or below it). Default 0.02 / 3 / 16 (below it, on a surface seen with a grey level of
    /// sensor noise, the noise's extrema dominate).
    pub min_peak_threshold: f64,
}

impl Default for SiftExtractionOptions {
    fn default() -> Self {
        Self {
            max_image_size: 3200,
            max_num_features: 8192,
            first_octave: -1,
            max_doubled_size: u32::MAX,
            num_octaves: 4,
            octave_resolution: 3,
            peak_threshold: 0.02 / 3.0,
            edge_threshold: 10.0,
            max_num_orientations: 2,
            upright: false,
            domain_size_pooling: false,
            dsp_min_scale: 1.0 / 6.0,
            dsp_max_scale: 3.0,
            dsp_num_scales: 10,
            adaptive_min_num_features: 250,
            adaptive_target_num_features: 1000,
            min_peak_threshold: 0.02 / 3.0 / 16.0,
        }
    }
}

impl SiftExtractionOptions {
    /// COLMAP 3.8's options exactly: the defaults without the adaptive peak threshold.
    pub fn colmap() -> Self {
        Self {
            adaptive_min_num_features: 0,
            ..Self::default()
        }
    }

    /// Checks the ranges COLMAP checks.
    pub fn validate(&self) -> Result<(), SiftError> {
        let bad = |m: &str| Err(SiftError::InvalidOptions(m.to_string()));
        if self.max_image_size == 0 {
            return bad("max_image_size must be > 0");
        }
        if self.max_num_features == 0 {
            return bad("max_num_features must be > 0");
        }
        if !(-1..=8).contains(&self.first_octave) {
            return bad("first_octave must be in -1..=8");
        }
        if self.num_octaves == 0 || self.num_octaves > 16 {
            return bad("num_octaves must be in 1..=16");
        }
        if self.octave_resolution == 0 || self.octave_resolution > 16 {
            return bad("octave_resolution must be in 1..=16");
        }
        if !(self.peak_threshold > 0.0) || !self.peak_threshold.is_finite() {
            return bad("peak_threshold must be > 0");
        }
        if self.adaptive_min_num_features > 0
            && (!(self.min_peak_threshold > 0.0) || !self.min_peak_threshold.is_finite())
        {
            return bad("min_peak_threshold must be > 0");
        }
        if !(self.edge_threshold > 0.0) || !self.edge_threshold.is_finite() {
            return bad("edge_threshold must be > 0");
        }
        if self.max_num_orientations == 0 || self.max_num_orientations > 4 {
            return bad("max_num_orientations must be in 1..=4");
        }
        if self.domain_size_pooling
            && (!(self.dsp_min_scale > 0.0)
                || !(self.dsp_max_scale >= self.dsp_min_scale)
                || self.dsp_num_scales == 0)
        {
            return bad("dsp scales must satisfy 0 < min <= max and num_scales > 0");
        }
        Ok(())
    }
}

/// Descriptor matching options; defaults are COLMAP 3.8's `SiftMatchingOptions`.
#[derive(Debug, Clone, PartialEq)]
pub struct SiftMatchingOptions {
    /// Lowe's ratio test on angular distances. Default 0.8.
    pub max_ratio: f32,
    /// Maximum angular distance (radians) of a match. Default 0.7.
    pub max_distance: f32,
    /// Keep only mutual best matches. Default true.
    pub cross_check: bool,
    /// Keep at most this many matches per pair (COLMAP drops the pair's excess). Default 32768.
    pub max_num_matches: usize,
}

impl Default for SiftMatchingOptions {
    fn default() -> Self {
        Self {
            max_ratio: 0.8,
            max_distance: 0.7,
            cross_check: true,
            max_num_matches: 32768,
        }
    }
}

impl SiftMatchingOptions {
    /// Checks the ranges: `max_ratio` in (0, 1], `max_distance` positive and finite,
    /// `max_num_matches` positive.
    pub fn validate(&self) -> Result<(), SiftError> {
        if !(self.max_ratio > 0.0 && self.max_ratio <= 1.0) {
            return Err(SiftError::InvalidOptions(
                "max_ratio must be in (0, 1]".into(),
            ));
        }
        if !(self.max_distance > 0.0 && self.max_distance.is_finite()) {
            return Err(SiftError::InvalidOptions("max_distance must be > 0".into()));
        }
        if self.max_num_matches == 0 {
            return Err(SiftError::InvalidOptions(
                "max_num_matches must be > 0".into(),
            ));
        }
        Ok(())
    }
}
