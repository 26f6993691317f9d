//! Errors of the estimators layer.
//!
//! Layer: estimators. It imports the geometry layer's [`CameraModelError`] (kept as a source);
//! the layers above wrap [`EstimatorError`] the same way.

use super::ransac::RansacOptions;
use crate::geometry::camera_model::{check_model, CameraModelError};
use sherd_geometry::Camera;

/// Which estimation an [`EstimatorError`] comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimation {
    /// [`estimate_two_view_geometry`](super::estimate_two_view_geometry).
    TwoViewGeometry,
    /// [`estimate_absolute_pose`](super::estimate_absolute_pose).
    AbsolutePose,
}

impl std::fmt::Display for Estimation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::TwoViewGeometry => "two-view geometry estimation",
            Self::AbsolutePose => "absolute pose estimation",
        })
    }
}

/// Why an estimation could not run: its input or options are unusable. (Too few
/// correspondences, or no model found, is a result, not an error.)
#[derive(Debug, thiserror::Error)]
pub enum EstimatorError {
    /// A camera's model is not supported, or its parameters do not fit the model.
    #[error("{estimation}: {camera}: {source}")]
    UnsupportedCamera {
        /// The estimation.
        estimation: Estimation,
        /// Which camera: `camera1` or `camera2` for two views, `camera` for one.
        camera: &'static str,
        /// What is wrong with it.
        #[source]
        source: CameraModelError,
    },
    /// The RANSAC options are out of range.
    #[error("{estimation}: invalid RANSAC options: {message}")]
    InvalidRansacOptions {
        /// The estimation.
        estimation: Estimation,
        /// Which option, and why.
        message: String,
    },
    /// A match refers to a keypoint index past the keypoints given.
    #[error(
        "{estimation}: match ({idx1}, {idx2}) refers past the keypoints \
         ({num_keypoints1} in the first image, {num_keypoints2} in the second)"
    )]
    MatchOutOfRange {
        /// The estimation.
        estimation: Estimation,
        /// Keypoint index in the first image.
        idx1: u32,
        /// Keypoint index in the second image.
        idx2: u32,
        /// Keypoints given for the first image.
        num_keypoints1: usize,
        /// Keypoints given for the second image.
        num_keypoints2: usize,
    },
    /// The two sides of the correspondences differ in length.
    #[error("{estimation}: {first} correspondences on one side, {second} on the other")]
    CorrespondenceCount {
        /// The estimation.
        estimation: Estimation,
        /// Length of the first side (pixels).
        first: usize,
        /// Length of the second side (pixels or points).
        second: usize,
    },
}

impl Estimation {
    /// `camera` (named `name` in the error) is one this estimation can use.
    pub(crate) fn check_camera(
        self,
        camera: &Camera,
        name: &'static str,
    ) -> Result<(), EstimatorError> {
        check_model(camera.model, &camera.params).map_err(|source| {
            EstimatorError::UnsupportedCamera {
                estimation: self,
                camera: name,
                source,
            }
        })
    }

    /// The RANSAC options are in range.
    pub(crate) fn check_ransac(self, ransac: &RansacOptions) -> Result<(), EstimatorError> {
        ransac
            .validate()
            .map_err(|message| EstimatorError::InvalidRansacOptions {
                estimation: self,
                message,
            })
    }
}
