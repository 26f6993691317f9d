//! Model folders: format detection, reading and writing either format, atomic file writes.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use super::{read_binary, read_text, write_binary, write_text, ModelError, Reconstruction};

/// The two COLMAP model encodings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelFormat {
    /// `cameras.txt`, `images.txt`, `points3D.txt` (+ `rigs.txt`, `frames.txt` in 4.x).
    Text,
    /// `cameras.bin`, `images.bin`, `points3D.bin`.
    Binary,
}

/// Which format a model folder holds. Binary wins when both are complete (as COLMAP does).
pub fn detect_format(dir: &Path) -> Result<ModelFormat, ModelError> {
    let has_all = |ext: &str| {
        ["cameras", "images", "points3D"]
            .iter()
            .all(|n| dir.join(format!("{n}.{ext}")).is_file())
    };
    if !dir.is_dir() {
        return Err(ModelError::format(dir, "not a folder"));
    }
    if has_all("bin") {
        Ok(ModelFormat::Binary)
    } else if has_all("txt") {
        Ok(ModelFormat::Text)
    } else {
        Err(ModelError::format(
            dir,
            "no COLMAP model here (needs cameras, images and points3D as .bin or .txt)",
        ))
    }
}

/// Reads a COLMAP model folder in whichever format it holds.
pub fn read_model(dir: &Path) -> Result<Reconstruction, ModelError> {
    match detect_format(dir)? {
        ModelFormat::Text => read_text(dir),
        ModelFormat::Binary => read_binary(dir),
    }
}

/// Writes a COLMAP model folder in the given format.
pub fn write_model(
    rec: &Reconstruction,
    dir: &Path,
    format: ModelFormat,
) -> Result<(), ModelError> {
    match format {
        ModelFormat::Text => write_text(rec, dir),
        ModelFormat::Binary => write_binary(rec, dir),
    }
}

pub(crate) fn read_to_string(path: &Path) -> Result<String, ModelError> {
    std::fs::read_to_string(path).map_err(|e| ModelError::io(path, e))
}

/// Writes `bytes` to a temporary file beside `path`, then renames it over `path`, so a reader
/// never sees a half-written file.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ModelError> {
    let file_name = path
        .file_name()
        .ok_or_else(|| ModelError::format(path, "not a file path"))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp: PathBuf = path.with_file_name(tmp_name);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(ModelError::io(path, e));
    }
    Ok(())
}
