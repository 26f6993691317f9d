//! What the tests that run a numpy/scipy port of the Python reference share: whether python3
//! with numpy and scipy is there, and .npy files for the port's inputs.

use std::path::Path;
use std::process::Command;

use sherd_raster::raycast::npy_bytes;

/// Whether python3 with numpy and scipy runs (prints why the caller skips when not).
pub fn python_ok() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import numpy, scipy"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("skipping: python3 with numpy and scipy is absent");
    }
    ok
}

/// A little-endian f64 array of `shape` as .npy.
pub fn write_f8(path: &Path, shape: &[usize], data: &[f64]) {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, npy_bytes("<f8", shape, &bytes)).unwrap();
}

/// A little-endian i64 array of `shape` as .npy.
pub fn write_i8(path: &Path, shape: &[usize], data: &[i64]) {
    let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, npy_bytes("<i8", shape, &bytes)).unwrap();
}
