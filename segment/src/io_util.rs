//! Writing files through a temporary name and a rename, so that no half-written output remains.

use std::path::Path;

use crate::error::{Result, SegmentError};

/// Writes `bytes` to `path` via `path.tmp` + rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path);
    std::fs::write(&tmp, bytes).map_err(|e| SegmentError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| SegmentError::io(path, e))
}

/// The temporary sibling used while writing `path`.
pub fn tmp_path(path: &Path) -> std::path::PathBuf {
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}
