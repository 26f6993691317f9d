//! The file-system helpers every sherd crate shares, one per concern:
//!
//! - [`atomic`]: the one atomic writer. Every output is written to a temporary name unique to
//!   the process in the destination folder, every write is checked, the file is fsynced and then
//!   renamed over its final name; on any failure the temporary file is removed, so a final name
//!   only ever holds a complete file. A set of files that belong together (a COLMAP model) is
//!   committed together with [`atomic::AtomicBatch`].
//! - [`limits`]: the one size guard, called before any allocation whose size comes from a file
//!   or an option (image and camera sizes, buffers), with documented limits that can be raised.
//! - [`control`]: progress events and cancellation of long calls ([`Control`], [`Cancelled`]).
//! - [`fault`]: fault injection for tests (a writer that reports "disk full" after N bytes).
//!
//! Errors name the user's path (never the temporary one) and say "disk full (ENOSPC)" when the
//! file system is full.
//!
//! [`write_atomic`] leaves either the complete file or nothing, and no temporary file behind:
//!
//! ```
//! use sherd_io::{atomic::is_temporary_name, write_atomic};
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("points.txt");
//! write_atomic(&path, b"1 2 3\n")?;
//! assert_eq!(std::fs::read(&path)?, b"1 2 3\n");
//!
//! // A failed write (here: the folder does not exist) names the final path.
//! let err = write_atomic(&dir.path().join("missing/points.txt"), b"").unwrap_err();
//! assert!(err.path.ends_with("missing/points.txt"));
//!
//! let names: Vec<_> = std::fs::read_dir(dir.path())?.map(|e| e.unwrap().file_name()).collect();
//! assert_eq!(names.len(), 1);
//! assert!(!is_temporary_name(&names[0]));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

pub mod atomic;
pub mod control;
pub mod error;
pub mod fault;
#[cfg(feature = "image")]
pub mod image_io;
pub mod limits;
pub mod read;

pub use atomic::{
    copy_atomic, write_atomic, write_atomic_with, AtomicBatch, AtomicFile, StagedDir,
};
pub use control::{is_cancelled_error, Cancelled, Control, Progress};
pub use error::{SizeError, WriteError};
#[cfg(feature = "image")]
pub use image_io::{decode_image, encode_image, image_size, write_image, ImageFileError};
pub use limits::{check_buffer, check_image_size, max_alloc_bytes, max_image_pixels};
pub use read::read_input;
