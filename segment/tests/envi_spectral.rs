//! The ENVI reader against Spectral Python on the real cubes in /work/shared/data/hsi.
#![allow(clippy::needless_range_loop)]

use std::path::{Path, PathBuf};
use std::process::Command;

use sherd_segment::envi::{EnviCube, OpenOptions};

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("data/hsi")
}

fn python_has(module: &str) -> bool {
    let ok = Command::new("python3")
        .args(["-c", &format!("import {module}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !ok {
        eprintln!(
            "skipping: python3 module `{module}` is not available (bash .ci/install-oracles)"
        );
    }
    ok
}

/// Runs the Spectral Python dump; returns (values, oracle json).
fn spectral_values(hdr: &Path, data: &Path, tmp: &Path) -> (Vec<f64>, serde_json::Value) {
    let out = tmp.join("cube.f64");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/spectral_dump.py");
    let o = Command::new("python3")
        .arg(script)
        .arg(hdr)
        .arg(data)
        .arg(&out)
        .output()
        .expect("run python3");
    assert!(
        o.status.success(),
        "spectral failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let bytes = std::fs::read(&out).expect("read dump");
    let vals = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    (vals, meta)
}

fn check_cube(hdr: &Path, spectral_hdr: &Path, opts: &OpenOptions) {
    let tmp = tempfile::tempdir().unwrap();
    let cube = EnviCube::open(hdr, opts).unwrap();
    let (vals, meta) = spectral_values(spectral_hdr, &cube.data_path, tmp.path());
    let shape: Vec<usize> = meta["shape"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(
        shape,
        vec![cube.lines(), cube.samples(), cube.bands()],
        "{}",
        hdr.display()
    );
    // Every value identical, through three access paths.
    let bip = cube.to_bip_f32();
    assert_eq!(bip.len(), vals.len());
    for (i, (&a, &b)) in bip.iter().zip(&vals).enumerate() {
        assert_eq!(a as f64, b, "{}: value {i}", hdr.display());
    }
    let (ls, ss, bs) = (cube.lines(), cube.samples(), cube.bands());
    let at = |l: usize, s: usize, b: usize| vals[(l * ss + s) * bs + b];
    let band = cube.band(bs / 2).unwrap();
    for l in 0..ls {
        for s in 0..ss {
            assert_eq!(band[l * ss + s], at(l, s, bs / 2));
        }
    }
    let px = cube.pixel(ls - 1, ss / 3).unwrap();
    for (b, &v) in px.iter().enumerate() {
        assert_eq!(v, at(ls - 1, ss / 3, b));
    }
    let line = cube.line(ls / 2).unwrap();
    for s in 0..ss {
        for b in 0..bs {
            assert_eq!(line[s * bs + b], at(ls / 2, s, b));
        }
    }
    let wl: Vec<f64> = meta["wavelength"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(cube.header.wavelength.clone().unwrap_or_default(), wl);
}

#[test]
fn envi_matches_spectral_python_on_real_cubes() {
    let Some(shared) = shared() else { return };
    if !python_has("spectral") {
        return;
    }
    let hsi = shared.join("data/hsi");
    for rel in [
        "enmap_gamsberg/cubus_gamsberg_subset.hdr",
        "enmap_potsdam/potsdam_mosaic.hdr",
    ] {
        let hdr = hsi.join(rel);
        check_cube(&hdr, &hdr, &OpenOptions::default());
    }
    // plantcv_corn has no `byte order`: Spectral Python refuses it, so give it a copy of the
    // header with `byte order = 0`; our reader warns and assumes little-endian.
    let hdr = hsi.join("plantcv_corn/corn-kernel-hyperspectral.hdr");
    let cube = EnviCube::open(&hdr, &OpenOptions::default()).unwrap();
    assert!(cube.warnings.iter().any(|w| w.contains("byte order")));
    let tmp = tempfile::tempdir().unwrap();
    let mut text = std::fs::read_to_string(&hdr).unwrap();
    text.push_str("\nbyte order = 0\n");
    let fixed = tmp.path().join("corn.hdr");
    std::fs::write(&fixed, text).unwrap();
    check_cube(&hdr, &fixed, &OpenOptions::default());
}
