//! Writing files through a temporary name and a rename, so that no half-written output remains.

use std::path::Path;

use crate::error::Result;

/// Writes `bytes` to `path` through the one atomic writer (`sherd_io`).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    Ok(sherd_io::write_atomic(path, bytes)?)
}
