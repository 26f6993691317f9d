//! `sherd targets` on real data: the OpenMVS Sceaux castle mesh with one COLMAP camera as the
//! "HSI" camera and a k-means label image of that photo; the Stanford bunny with a JSON camera.
//! Outputs are validated against targets/schema/targets.schema.json.

#[path = "../targets/tests/support/schema.rs"]
mod schema;

use std::path::{Path, PathBuf};
use std::process::Command;

fn shared() -> Option<PathBuf> {
    sherd_testkit::shared("")
}

fn schema_file() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/targets/schema/targets.schema.json"
    ))
    .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn check_report(path: &Path, def: &str) -> serde_json::Value {
    let sch = schema_file();
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let errors = schema::validate(&sch, &sch["definitions"][def], &v);
    assert!(errors.is_empty(), "{}: {errors:?}", path.display());
    v
}

/// k-means (k = 4, fixed initial centres spread over the grey range) on the photo's colours;
/// labels 1..=4.
fn kmeans_labels(photo: &Path, out: &Path) {
    let img = image::open(photo).unwrap().to_rgb8();
    let px: Vec<[f32; 3]> = img
        .pixels()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    let mut centres: Vec<[f32; 3]> = (0..4).map(|i| [40.0 + 60.0 * i as f32; 3]).collect();
    let mut assign = vec![0u16; px.len()];
    for _ in 0..8 {
        let mut sum = [[0f64; 4]; 4];
        for (a, p) in assign.iter_mut().zip(&px) {
            let k = (0..4)
                .min_by(|&i, &j| {
                    let d = |c: &[f32; 3]| (0..3).map(|t| (p[t] - c[t]).powi(2)).sum::<f32>();
                    d(&centres[i]).total_cmp(&d(&centres[j]))
                })
                .unwrap();
            *a = k as u16;
            for t in 0..3 {
                sum[k][t] += p[t] as f64;
            }
            sum[k][3] += 1.0;
        }
        for k in 0..4 {
            if sum[k][3] > 0.0 {
                centres[k] = [0, 1, 2].map(|t| (sum[k][t] / sum[k][3]) as f32);
            }
        }
    }
    let labels: Vec<u16> = assign.iter().map(|a| a + 1).collect();
    image::ImageBuffer::<image::Luma<u16>, _>::from_raw(img.width(), img.height(), labels)
        .unwrap()
        .save(out)
        .unwrap();
}

#[test]
fn sceaux_castle_mesh_with_a_colmap_camera_and_kmeans_labels() {
    let Some(shared) = shared() else { return };
    let und = shared.join("oracles/sceaux_castle/colmap-3.8-undistorted");
    let mesh = shared.join("oracles/sceaux_castle/openmvs-2.3.0/scene_dense_mesh.ply");
    let dir = tempfile::tempdir().unwrap();
    let labels = dir.path().join("labels.png");
    kmeans_labels(&und.join("images/100_7100.JPG"), &labels);
    let out = dir.path().join("out");
    let status = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["targets", "--mesh"])
        .arg(&mesh)
        .arg("--model")
        .arg(und.join("sparse"))
        .args(["--image", "100_7100.JPG", "--labels"])
        .arg(&labels)
        // The SfM model has no metric scale; take one model unit as 1 m (the facade is ~10 m).
        .args(["--units-per-cm", "0.01", "--artifact", "sceaux", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let xr = check_report(&out.join("sceaux_xrf_report.json"), "xrf_report");
    assert_eq!(xr["targets"].as_array().unwrap().len(), 3);
    let rr = check_report(&out.join("sceaux_raman_targets.json"), "raman_report");
    let kept = rr["results"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["skipped"] == false)
        .count();
    assert!(kept >= 1, "no cluster got Raman targets");
    for f in [
        "sceaux_xrf.ply",
        "sceaux_raman.ply",
        "sceaux_clusters_debug.png",
        "sceaux_xrf_flatness.png",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
}

#[test]
fn bunny_with_a_json_camera_and_missing_scale_error() {
    let Some(shared) = shared() else { return };
    let mesh = shared.join("data/mesh/bunny/bun_zipper.ply");
    let dir = tempfile::tempdir().unwrap();
    // Camera 60 cm in front of the bunny (+z), looking back at it; the mesh is in metres.
    let cam = serde_json::json!({
        "model": "PINHOLE", "width": 512, "height": 512, "params": [1400.0, 1400.0, 256.0, 256.0],
        "cam_from_world": {"rotation_wxyz": [0.0, 1.0, 0.0, 0.0], "translation": [0.017, 0.11, 0.6]}
    });
    let cam_path = dir.path().join("cam.json");
    std::fs::write(&cam_path, cam.to_string()).unwrap();
    let out = dir.path().join("out");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_sherd"))
            .args(["targets", "--mesh"])
            .arg(&mesh)
            .arg("--camera-json")
            .arg(&cam_path)
            .args(extra)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap()
    };
    let missing = run(&[]);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("missing scale"));
    let ok = run(&["--units-per-cm", "0.01", "--artifact", "bunny"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let xr = check_report(&out.join("bunny_xrf_report.json"), "xrf_report");
    let targets = xr["targets"].as_array().unwrap();
    assert!(!targets.is_empty());
    // Every target faces the camera (normal towards +z, where the camera is).
    for t in targets {
        assert!(t["normal"][2].as_f64().unwrap() > 0.0, "{t}");
    }
}
