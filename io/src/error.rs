//! Typed errors of the writer and the size guard.

use std::fmt;
use std::path::{Path, PathBuf};

/// A write that did not complete; `path` is the final name the caller asked for.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {}", path.display(), Reason(source))]
pub struct WriteError {
    /// The final path (not the temporary name).
    pub path: PathBuf,
    /// What the operating system said.
    #[source]
    pub source: std::io::Error,
}

impl WriteError {
    /// An error for the final `path`.
    pub fn new(path: &Path, source: std::io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            source,
        }
    }

    /// True when the file system (or the quota) is full.
    pub fn is_disk_full(&self) -> bool {
        is_disk_full(&self.source)
    }
}

/// ENOSPC, EDQUOT.
const DISK_FULL_CODES: [i32; 2] = [28, 122];
/// EFBIG (also what RLIMIT_FSIZE gives).
const FILE_TOO_LARGE: i32 = 27;

/// True when `e` means the disk (or the quota) is full.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    e.kind() == std::io::ErrorKind::StorageFull
        || e.kind() == std::io::ErrorKind::QuotaExceeded
        || e.raw_os_error()
            .is_some_and(|c| DISK_FULL_CODES.contains(&c))
}

/// The reason part of a write error, with the plain words a user searches for.
struct Reason<'a>(&'a std::io::Error);

impl fmt::Display for Reason<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let e = self.0;
        match e.raw_os_error() {
            Some(28) => write!(f, "disk full (ENOSPC)"),
            Some(122) => write!(f, "disk quota exceeded, disk full (EDQUOT)"),
            Some(FILE_TOO_LARGE) => write!(f, "file too large for this file system (EFBIG)"),
            _ if is_disk_full(e) => write!(f, "disk full ({e})"),
            _ => write!(f, "{e}"),
        }
    }
}

/// A size read from a file or an option that is over a limit (or zero, or overflows).
#[derive(Debug, thiserror::Error)]
#[error("{what}: {message}")]
pub struct SizeError {
    /// What was being sized: a file and its field, or an option.
    pub what: String,
    /// The size and the limit, with how to raise it.
    pub message: String,
}
