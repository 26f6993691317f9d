//! `sherd model` end to end: compare against ground truth reproduces the oracle metrics, and
//! convert + info agree with the oracle counts.

use std::path::PathBuf;
use std::process::Command;

mod support;

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn sherd(args: &[&std::ffi::OsStr]) -> serde_json::Value {
    serde_json::from_slice(&support::sherd_ok(args).stdout).unwrap()
}

#[test]
fn compare_json_reproduces_temple_metrics() {
    let Some(shared) = shared() else { return };
    let gt = shared.join("data/temple_sparse_ring/templeSR_par.txt");
    let model = shared.join("oracles/temple_sparse_ring/colmap-3.8");
    let ours = sherd(&[
        "model".as_ref(),
        "compare".as_ref(),
        gt.as_os_str(),
        model.as_os_str(),
        "--json".as_ref(),
    ]);
    let text = std::fs::read_to_string(model.join("metrics.json")).unwrap();
    let oracle: serde_json::Value = serde_json::from_str(&text).unwrap();
    let acc = &oracle["accuracy_vs_gt"];
    assert_eq!(ours["common"], acc["registered"]);
    assert_eq!(ours["missing"], acc["missing"]);
    let close = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        assert!((a - b).abs() <= 1e-4 * b.abs(), "{what}: {a} vs {b}");
    };
    close(&ours["reference_extent"], &acc["gt_extent"], "extent");
    close(
        &ours["alignment"]["scale"],
        &acc["alignment"]["scale"],
        "scale",
    );
    for group in [
        "centre_error",
        "centre_error_rel_extent",
        "rotation_error_deg",
    ] {
        for key in ["mean", "median", "max"] {
            close(
                &ours[group][key],
                &acc[group][key],
                &format!("{group}.{key}"),
            );
        }
    }
}

#[test]
fn convert_to_binary_then_info_keeps_the_oracle_counts() {
    let Some(shared) = shared() else { return };
    let model = shared.join("oracles/sceaux_castle/colmap-3.8");
    let dir = tempfile::tempdir().unwrap();
    let bin = dir.path().join("bin");
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["model", "convert"])
        .arg(&model)
        .arg("-o")
        .arg(&bin)
        .args(["--output-type", "bin"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = sherd(&[
        "model".as_ref(),
        "info".as_ref(),
        bin.as_os_str(),
        "--json".as_ref(),
    ]);
    // oracles/README.md: 11/11 registered, 7,633 points, mean track length 4.77, 0.39 px.
    assert_eq!(info["registered_images"], 11);
    assert_eq!(info["points3d"], 7633);
    assert!((info["mean_track_length"].as_f64().unwrap() - 4.77).abs() < 0.005);
    assert!((info["mean_reprojection_error_stored_px"].as_f64().unwrap() - 0.39).abs() < 0.005);
}

#[test]
fn a_folder_without_a_model_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["model", "info"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("not a model"), "{err}");
}
