//! sherd-sift: SIFT detection and description with COLMAP/VLFeat semantics, descriptor matching.
//!
//! Extraction follows COLMAP 3.8's CPU extractor, which runs VLFeat's SIFT: see
//! [`extract_file`] / [`extract_grey`] and [`SiftExtractionOptions`].

// Index loops mirror VLFeat's reference formulas; negated comparisons deliberately reject
// NaN; descriptor kernels take their scratch explicitly.
#![allow(
    clippy::needless_range_loop,
    clippy::neg_cmp_op_on_partial_ord,
    clippy::too_many_arguments
)]

mod blur;
mod describe;
mod detect;
mod dot;
mod error;
mod extract;
pub mod grey;
mod matching;
mod options;
pub mod oracle;
pub mod pairs;
mod scale_space;
pub mod track_pairs;

pub use error::SiftError;
pub use extract::{apply_mask, extract_file, extract_file_sized, extract_grey, MIN_IMAGE_SIDE};
pub use grey::GreyImage;
pub use matching::match_descriptors;
pub use options::{SiftExtractionOptions, SiftMatchingOptions};

/// A keypoint in COLMAP's convention: position (pixel centre of the top-left pixel at 0.5, 0.5)
/// and the affine shape `[a11 a12; a21 a22]` (scale times rotation), as COLMAP stores in the
/// 6-column `keypoints` table.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Keypoint {
    pub x: f32,
    pub y: f32,
    pub a11: f32,
    pub a12: f32,
    pub a21: f32,
    pub a22: f32,
}

impl Keypoint {
    /// Isotropic scale (COLMAP's `ComputeScale`).
    pub fn scale(&self) -> f32 {
        0.5 * ((self.a11 * self.a11 + self.a21 * self.a21).sqrt()
            + (self.a12 * self.a12 + self.a22 * self.a22).sqrt())
    }

    /// Orientation in radians (COLMAP's `ComputeOrientation`).
    pub fn orientation(&self) -> f32 {
        self.a21.atan2(self.a11)
    }
}

/// A SIFT descriptor as COLMAP stores it: 128 bytes.
pub type Descriptor = [u8; 128];

/// One image's features: keypoints and descriptors, in the same order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Features {
    pub keypoints: Vec<Keypoint>,
    pub descriptors: Vec<Descriptor>,
}

/// A match between feature `idx1` of the first image and `idx2` of the second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FeatureMatch {
    pub idx1: u32,
    pub idx2: u32,
}
