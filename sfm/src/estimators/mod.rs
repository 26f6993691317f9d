//! Minimal solvers wrapped as RANSAC estimators, robust estimation (RANSAC, LO-RANSAC),
//! two-view geometry estimation (COLMAP's classification) and absolute pose (P3P, EPnP).
//!
//! Layer: estimators, above geometry (geometry -> estimators -> ba -> mapper). Its modules
//! import the geometry layer and each other; never the bundle adjuster, the mapper or the
//! database. Errors are [`EstimatorError`]. The non-linear refinement of an absolute pose is a
//! one-image bundle adjustment, so it lives in `ba::pose_refinement`.

pub mod absolute_pose;
pub mod epnp;
pub mod error;
pub mod p3p;
pub mod ransac;
pub mod two_view;
pub mod two_view_geometry;

pub use absolute_pose::{estimate_absolute_pose, AbsolutePoseOptions, AbsolutePoseResult};
pub use error::{Estimation, EstimatorError};
pub use ransac::{lo_ransac, ransac, Estimator, RansacOptions, RansacReport};
pub use two_view_geometry::{
    estimate_two_view_geometry, TwoViewConfig, TwoViewGeometry, TwoViewGeometryOptions,
};
