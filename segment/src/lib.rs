//! sherd-segment: hyperspectral cubes and their segmentation.
//!
//! ENVI cubes (read/write, memory-mapped), Specim IQ capture folders, pseudo-RGB, masks,
//! specular exclusion, SNV, smoothing, PCA, per-band noise estimation and MNF, HDBSCAN with
//! the semantics of the Python `hdbscan` 0.8.x package, the merging of clusters equal within
//! the noise, cluster post-processing, label images and summaries, and synthetic cubes.

// Index loops over several parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub mod background;
pub mod default_features;
pub mod envi;
pub mod error;
pub mod features;
pub mod hdbscan;
pub mod io_util;
pub mod mask;
pub mod metrics;
pub mod noise;
pub mod noise_merge;
pub mod output;
pub mod postprocess;
pub mod recipe;
pub mod rgb;
pub mod specim;
pub mod synthetic;
pub mod synthetic_materials;

pub use error::{Result, SegmentError};
