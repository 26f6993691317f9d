//! sherd-sift: SIFT detection and description with COLMAP/VLFeat semantics, descriptor matching.
//!
//! Extraction follows COLMAP 3.8's CPU extractor, which runs VLFeat's SIFT: see
//! [`extract_file`] / [`extract_grey`] and [`SiftExtractionOptions`].
//!
//! A dark Gaussian blob (sigma 2 pixels) on a light 64 x 64 image gives a keypoint at its
//! centre, and its descriptor matches the blob's in a second image where it moved by (3, 2):
//!
//! ```
//! use sherd_sift::{extract_grey, match_descriptors, GreyImage, Keypoint};
//! use sherd_sift::{SiftExtractionOptions, SiftMatchingOptions};
//!
//! let blob = |cx: f32, cy: f32| {
//!     let (width, height) = (64, 64);
//!     let data = (0..width * height)
//!         .map(|i| {
//!             let (x, y) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
//!             let r2 = (x - cx).powi(2) + (y - cy).powi(2);
//!             (230.0 - 180.0 * (-r2 / (2.0 * 2.0 * 2.0)).exp()) as u8
//!         })
//!         .collect();
//!     GreyImage { width, height, data }
//! };
//! // Upright: one orientation per keypoint (the blob is round).
//! let options = SiftExtractionOptions { upright: true, ..Default::default() };
//! let features1 = extract_grey(&blob(32.0, 32.0), &options)?;
//! let features2 = extract_grey(&blob(35.0, 34.0), &options)?;
//! assert_eq!(features1.keypoints.len(), features1.descriptors.len());
//! // Keypoints are in pixels, the top-left pixel's centre at (0.5, 0.5).
//! let near = |k: &Keypoint, x: f32, y: f32| (k.x - x).abs() < 1.0 && (k.y - y).abs() < 1.0;
//! assert!(features1.keypoints.iter().any(|k| near(k, 32.0, 32.0)));
//!
//! let matches = match_descriptors(
//!     &features1.descriptors,
//!     &features2.descriptors,
//!     &SiftMatchingOptions::default(),
//! )?;
//! assert!(!matches.is_empty());
//! for m in &matches {
//!     let (k1, k2) = (features1.keypoints[m.idx1 as usize], features2.keypoints[m.idx2 as usize]);
//!     assert!(near(&k2, k1.x + 3.0, k1.y + 2.0));
//! }
//! # Ok::<(), sherd_sift::SiftError>(())
//! ```

#![warn(missing_docs)]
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
    /// Column in pixels.
    pub x: f32,
    /// Row in pixels.
    pub y: f32,
    /// Affine shape, row 1 column 1.
    pub a11: f32,
    /// Affine shape, row 1 column 2.
    pub a12: f32,
    /// Affine shape, row 2 column 1.
    pub a21: f32,
    /// Affine shape, row 2 column 2.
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
    /// Keypoints in the image's full-size pixel frame.
    pub keypoints: Vec<Keypoint>,
    /// One descriptor per keypoint.
    pub descriptors: Vec<Descriptor>,
}

/// A match between feature `idx1` of the first image and `idx2` of the second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FeatureMatch {
    /// Index of the feature in the first image.
    pub idx1: u32,
    /// Index of the feature in the second image.
    pub idx2: u32,
}
