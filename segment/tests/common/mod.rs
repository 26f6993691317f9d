//! Helpers shared by the oracle tests: locating /work/shared, running the Python oracles.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

pub fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("data/hsi")
}

pub fn python_has(module: &str) -> bool {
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

/// Parameters passed to tests/hdbscan_oracle.py.
#[derive(Clone, Copy)]
pub struct OracleParams<'a> {
    pub mcs: usize,
    pub ms: usize,
    pub method: &'a str,
    pub eps: f64,
    pub single: bool,
    pub approx: bool,
    /// The package's `algorithm` ("best", "prims_kdtree", ...).
    pub algorithm: &'a str,
    /// Run numpy on its portable code path (`NPY_DISABLE_CPU_FEATURES`): its argsort then
    /// orders equal keys as `sherd_segment::hdbscan::npsort` does, on any CPU.
    pub portable_sort: bool,
}

impl Default for OracleParams<'_> {
    fn default() -> Self {
        OracleParams {
            mcs: 5,
            ms: 5,
            method: "eom",
            eps: 0.0,
            single: false,
            approx: false,
            algorithm: "best",
            portable_sort: false,
        }
    }
}

/// Runs the Python `hdbscan` package; returns (labels, seconds).
pub fn python_hdbscan(points: &[f64], dim: usize, p: &OracleParams, tmp: &Path) -> (Vec<i32>, f64) {
    let n = points.len() / dim;
    let pts = tmp.join("points.f64");
    let out = tmp.join("labels.i64");
    let bytes: Vec<u8> = points.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&pts, bytes).unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/hdbscan_oracle.py");
    let mut cmd = Command::new("python3");
    if p.portable_sort {
        cmd.env("NPY_DISABLE_CPU_FEATURES", "X86_V3 X86_V4 AVX2 AVX512F");
    }
    let o = cmd
        .arg(script)
        .arg(&pts)
        .arg(n.to_string())
        .arg(dim.to_string())
        .arg(&out)
        .arg(p.mcs.to_string())
        .arg(p.ms.to_string())
        .arg(p.method)
        .arg(p.eps.to_string())
        .arg(if p.single { "1" } else { "0" })
        .arg(if p.approx { "1" } else { "0" })
        .arg(p.algorithm)
        .output()
        .expect("python3");
    assert!(
        o.status.success(),
        "hdbscan oracle failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !p.portable_sort || err.contains("numpy argsort: portable"),
        "numpy did not take its portable argsort under NPY_DISABLE_CPU_FEATURES: {err}"
    );
    let secs: f64 = String::from_utf8_lossy(&o.stdout)
        .trim()
        .parse()
        .unwrap_or(f64::NAN);
    let labels = std::fs::read(&out)
        .unwrap()
        .chunks_exact(8)
        .map(|c| i64::from_le_bytes(c.try_into().unwrap()) as i32)
        .collect();
    (labels, secs)
}
