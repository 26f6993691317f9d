//! Multi-view geometry: camera models, two-view relations (essential, fundamental, homography),
//! relative pose and triangulation.
//!
//! Layer: geometry, the lowest layer of the crate (geometry -> estimators -> ba -> mapper). Its
//! modules import nalgebra, `sherd_geometry`'s camera and pose types and each other; never the
//! estimators, the bundle adjuster, the mapper or the database.
//!
//! Image points are normalised camera coordinates (`x / z`, `y / z`) unless a name says `pixel`.

pub mod camera_model;
mod elimination;
pub mod essential;
pub mod fundamental;
pub mod homography;
pub mod normalize;
pub mod poly;
pub mod relative_pose;
pub mod triangulation;

pub use essential::essential_five_point;
pub use fundamental::{fundamental_eight_point, fundamental_seven_point};
pub use homography::homography_dlt;
pub use relative_pose::{decompose_essential, pose_from_essential};
pub use triangulation::{triangulate_multi_view, triangulate_two_view, triangulation_angle};
