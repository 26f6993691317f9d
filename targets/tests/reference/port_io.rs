//! What the tests that run a numpy/scipy port of the Python reference share: whether python3
//! with numpy and scipy is there, and .npy files for the port's inputs.

use std::path::Path;
use std::process::Command;

use sherd_raster::raycast::npy_bytes;
use sherd_targets::MeshDescriptors;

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

/// The mesh the port reads: `V.npy` (vertices in cm) and `F.npy` (faces) in `dir`.
pub fn write_mesh(dir: &Path, d: &MeshDescriptors) {
    let v: Vec<f64> = d
        .positions_cm
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    write_f8(&dir.join("V.npy"), &[d.num_vertices(), 3], &v);
    let f: Vec<i64> = d.faces.iter().flatten().map(|&i| i as i64).collect();
    write_i8(&dir.join("F.npy"), &[d.faces.len(), 3], &f);
}
