//! sherd-segment: hyperspectral cubes and their segmentation.
//!
//! ENVI cubes (read/write, memory-mapped), Specim IQ capture folders, pseudo-RGB, masks,
//! specular exclusion, SNV, smoothing, PCA, HDBSCAN with the semantics of the Python
//! `hdbscan` 0.8.x package, cluster post-processing, label images and summaries.

// Index loops over several parallel arrays read better than zipped iterators here.
#![allow(clippy::needless_range_loop)]

pub mod background;
pub mod envi;
pub mod error;
pub mod features;
pub mod hdbscan;
pub mod io_util;
pub mod mask;
pub mod metrics;
pub mod output;
pub mod postprocess;
pub mod recipe;
pub mod rgb;
pub mod specim;
pub mod synthetic;

pub use error::{Result, SegmentError};
