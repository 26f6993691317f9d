//! sherd-sfm: reconstruction models and COLMAP I/O, two-view geometry, minimal solvers, RANSAC,
//! triangulation, bundle adjustment and the incremental mapper.

pub mod ba;
pub mod database;
pub mod estimators;
pub mod geometry;
pub mod mapper;
pub mod model;
