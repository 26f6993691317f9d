//! sherd-segment: hyperspectral cubes and their segmentation.
//!
//! ENVI cubes (read/write, memory-mapped), Specim IQ capture folders, pseudo-RGB, masks,
//! specular exclusion, SNV, smoothing, PCA, per-band noise estimation and MNF, HDBSCAN with
//! the semantics of the Python `hdbscan` 0.8.x package, the merging of clusters equal within
//! the noise, cluster post-processing, label images and summaries, and synthetic cubes.
//!
//! [`recipe::cluster_cube`] runs a whole recipe on a cube; its clustering step,
//! [`hdbscan::hdbscan`], labels points as the Python package does. Two well separated groups
//! of 2-D points give two clusters:
//!
//! ```
//! use sherd_segment::hdbscan::{hdbscan, HdbscanParams};
//!
//! // 3 x 3 grids of points 0.1 apart, around (0, 0) and (10, 10); n x dim, row-major.
//! let mut points = Vec::new();
//! for centre in [0.0, 10.0] {
//!     for i in 0..9 {
//!         points.push(centre + 0.1 * (i % 3) as f64);
//!         points.push(centre + 0.1 * (i / 3) as f64);
//!     }
//! }
//! let params = HdbscanParams { min_cluster_size: 3, ..HdbscanParams::default() };
//! let labels = hdbscan(&points, 2, &params)?;
//! assert_eq!(labels.len(), 18);
//! assert!(labels[..9].iter().all(|&l| l == labels[0]));
//! assert!(labels[9..].iter().all(|&l| l == labels[9]));
//! assert!(labels[0] >= 0 && labels[9] >= 0 && labels[0] != labels[9]);
//! # Ok::<(), sherd_segment::SegmentError>(())
//! ```

#![warn(missing_docs)]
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
