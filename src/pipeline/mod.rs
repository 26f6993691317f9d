//! The pipeline stages that chain several crates (each crate stays usable on its own).

pub mod images;
pub mod progress;
pub mod run;
pub mod sparse;
pub mod watch;
