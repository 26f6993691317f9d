//! `sherd eval cloud` and `sherd densify` from the command line.

use std::process::Command;

use nalgebra::Point3;
use sherd_mvs::PointCloud;
use sherd_raster::io::ply::{write_point_cloud_ply, PlyFormat};

#[test]
fn eval_cloud_reports_accuracy_and_completeness() {
    let tmp = tempfile::tempdir().unwrap();
    // A: 4 points, 3 of them within 0.01 of B's points; B: 2 points, both near A.
    let a = PointCloud {
        positions: vec![
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(1.005, 0.0, 0.0),
            Point3::new(5.0, 5.0, 5.0),
        ],
        ..Default::default()
    };
    let b = PointCloud {
        positions: vec![Point3::new(0.0, 0.0, 0.008), Point3::new(1.0, 0.0, 0.0)],
        ..Default::default()
    };
    let (pa, pb) = (tmp.path().join("a.ply"), tmp.path().join("b.ply"));
    write_point_cloud_ply(&pa, &a, PlyFormat::BinaryLittleEndian).unwrap();
    write_point_cloud_ply(&pb, &b, PlyFormat::BinaryLittleEndian).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["eval", "cloud"])
        .arg(&pa)
        .arg(&pb)
        .args(["--tau", "0.01", "--json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let s = &v["scores"][0];
    assert_eq!(s["accuracy"].as_f64().unwrap(), 0.75);
    assert_eq!(s["completeness"].as_f64().unwrap(), 1.0);
    let f = 2.0 * 0.75 / 1.75;
    assert!((s["f_score"].as_f64().unwrap() - f).abs() < 1e-12);
}

#[test]
fn densify_with_a_missing_image_fails_without_output() {
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("sparse");
    std::fs::create_dir_all(&model).unwrap();
    std::fs::write(model.join("cameras.txt"), "1 PINHOLE 32 24 30 30 16 12\n").unwrap();
    std::fs::write(
        model.join("images.txt"),
        "1 1 0 0 0 0 0 0 1 a.png\n16 12 1\n2 1 0 0 0 -0.5 0 0 1 b.png\n16 12 1\n",
    )
    .unwrap();
    std::fs::write(
        model.join("points3D.txt"),
        "1 0 0 5 128 128 128 0.5 1 0 2 0\n",
    )
    .unwrap();
    let images = tmp.path().join("images");
    std::fs::create_dir_all(&images).unwrap();
    image::RgbImage::new(32, 24)
        .save(images.join("a.png"))
        .unwrap();
    let output = tmp.path().join("dense.ply");
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .arg("densify")
        .arg("--model")
        .arg(&model)
        .arg("--images")
        .arg(&images)
        .arg("-o")
        .arg(&output)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("b.png") && stderr.contains("missing"),
        "{stderr}"
    );
    assert!(!output.exists());
    assert!(!tmp.path().join("dense.ply.tmp").exists());
}
