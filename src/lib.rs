//! sherd: the pipeline from an artefact folder to the enriched model, and re-exports of the
//! library crates.

#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub use sherd_mvs as mvs;
pub use sherd_raster as raster;
pub use sherd_segment as segment;
pub use sherd_sfm as sfm;
pub use sherd_sift as sift;
pub use sherd_synth as synthetic;
pub use sherd_targets as targets;
pub mod demo;
pub mod pipeline;
pub mod report;
