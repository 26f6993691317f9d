//! Model folders: format detection, reading and writing either format, atomic file writes.

use std::path::Path;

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
