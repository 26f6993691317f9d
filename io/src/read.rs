//! Reading an input file whole, bounded: only regular files (a name inside a file may point at
//! `/dev/zero` or a FIFO), and no larger than the size guard's buffer limit.

use std::path::Path;

/// Reads `path` whole after checking it is a regular file within [`crate::max_alloc_bytes`].
pub fn read_input(path: &Path) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a folder, device or pipe)",
        ));
    }
    let limit = crate::max_alloc_bytes();
    if meta.len() > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!(
                "{} bytes is over the limit of {limit} for one buffer (raise it with \
                 --max-alloc-bytes or {})",
                meta.len(),
                crate::limits::MAX_ALLOC_BYTES_ENV
            ),
        ));
    }
    std::fs::read(path)
}
