//! `sherd demo --capture-only`: the capture is written without checks; a negative elevation
//! range (rings below the object, as D5.3 shoots) is accepted by the argument parser; the JPEG
//! photos of the presets carry an EXIF focal length that the pipeline reads back.

use std::process::Command;

use sherd::pipeline::run::artefact::exif_focal_px;
use sherd_synth::{PhotoFormat, PhotoOptions, SyntheticArtefact};

mod support;

#[test]
fn demo_accepts_a_negative_elevation_range() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args([
            "demo",
            "--small",
            "--capture-only",
            "--elevation-range",
            "-45",
            "45",
        ])
        .arg("-o")
        .arg(dir.path())
        .env("SHERD_QUIET", "1")
        .output()
        .expect("sherd runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("capture written to"), "{stdout}");
    let truth = sherd::sfm::model::read_model(&dir.path().join("artefact/truth/sparse"))
        .expect("true cameras");
    let z: Vec<f64> = truth
        .images
        .values()
        .map(|i| i.cam_from_world.inverse().translation.z)
        .collect();
    assert_eq!(z.len(), 24);
    // Two rings at -45 and +45 degrees: half the cameras below the object.
    assert_eq!(z.iter().filter(|z| **z < 0.0).count(), 12, "{z:?}");
    assert!(dir.path().join("artefact/images/el00_az000.png").exists());
    assert!(dir.path().join("artefact/truth/hsi_mask.png").exists());
    // No checks ran.
    assert!(!dir.path().join("checks").exists());
}

#[test]
fn demo_help_lists_the_capture_presets() {
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["demo", "--help"])
        .output()
        .expect("sherd runs");
    let help = String::from_utf8_lossy(&out.stdout);
    for word in ["--capture", "d53", "12mp", "--capture-only"] {
        assert!(help.contains(word), "{word} missing from:\n{help}");
    }
}

#[test]
fn jpeg_capture_gives_the_pipeline_its_focal_length() {
    let mut opts = sherd::demo::DemoOptions::new("/tmp/unused");
    opts.small = true;
    let mut spec = sherd::demo::demo_artefact_spec(&opts);
    spec.hsi.samples = 32;
    spec.hsi.lines = 32;
    spec.photos = PhotoOptions {
        format: PhotoFormat::Jpeg { quality: 90 },
        render_scale: 2,
        ..PhotoOptions::default()
    };
    let artefact = SyntheticArtefact::generate(&spec).expect("artefact");
    let dir = tempfile::tempdir().expect("temp dir");
    let written = artefact
        .write_artefact(dir.path(), &|_| {})
        .expect("written");
    let cam = &artefact.views[0].camera;
    let f = exif_focal_px(&written.photos[0], cam.width, cam.height).expect("EXIF focal");
    assert!(
        (f / cam.params[0] - 1.0).abs() < 1e-6,
        "{f} vs {}",
        cam.params[0]
    );
    // The artefact is what `sherd run` discovers.
    let found = sherd::pipeline::run::Artefact::discover(dir.path(), None).expect("discover");
    assert_eq!(found.photos.len(), artefact.views.len());
}

/// `sherd eval mesh` on a small capture's truth: the true mesh against itself is 100 % within
/// the tolerance, the same mesh moved across its thin side (the sherd's wall) by 2 % of the
/// object's size about a tenth (measured: 10 %); the alignment is the
/// model's cameras onto the true ones (here the true cameras themselves, scaled and moved,
/// with the mesh likewise).
#[test]
fn eval_mesh_scores_a_mesh_against_the_truth() {
    let dir = tempfile::tempdir().expect("temp dir");
    support::small_demo_capture(dir.path());
    let truth = dir.path().join("artefact/truth");
    let true_mesh = sherd_raster::io::read_mesh(truth.join("mesh.ply")).expect("true mesh");
    let (lo, hi) = true_mesh.bounds().expect("extent");
    let size = (hi - lo).max() as f64;

    // A "model" frame: the truth scaled by 2 and moved; the mesh in that frame.
    let model_from_truth = sherd_raster::Sim3::new(
        2.0,
        nalgebra::UnitQuaternion::identity(),
        nalgebra::Vector3::new(0.3, -0.1, 0.2),
    );
    let mut model = sherd::sfm::model::read_model(&truth.join("sparse")).expect("true cameras");
    for image in model.images.values_mut() {
        image.cam_from_world = model_from_truth.transform_rigid(&image.cam_from_world);
    }
    let model_dir = dir.path().join("model");
    std::fs::create_dir_all(&model_dir).expect("model folder");
    sherd::sfm::model::write_model(&model, &model_dir, sherd::sfm::model::ModelFormat::Text)
        .expect("model written");
    let write_moved = |name: &str, shift: f64| {
        let mut mesh = true_mesh.clone();
        for p in &mut mesh.positions {
            let q = nalgebra::Point3::from(p.coords.cast::<f64>())
                + nalgebra::Vector3::new(0.0, 0.0, shift);
            *p = model_from_truth.transform_point(&q).cast::<f32>();
        }
        let path = dir.path().join(name);
        sherd_raster::io::write_mesh(&path, &mesh).expect("mesh written");
        path
    };
    let eval = |mesh: &std::path::Path| {
        let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
            .args(["eval", "mesh"])
            .arg(mesh)
            .arg(truth.join("mesh.ply"))
            .arg("--model")
            .arg(&model_dir)
            .arg("--truth-model")
            .arg(truth.join("sparse"))
            .output()
            .expect("sherd runs");
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            out.status.success(),
            "{stdout}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let line = stdout
            .lines()
            .find(|l| l.contains("of the true surface"))
            .unwrap_or_else(|| panic!("{stdout}"));
        let pct: f64 = line
            .rsplit(": ")
            .next()
            .and_then(|v| v.trim_end_matches(" %").parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        pct
    };
    let same = eval(&write_moved("same.ply", 0.0));
    assert!(same > 99.9, "the true mesh: {same} %");
    let moved = eval(&write_moved("moved.ply", 0.02 * size));
    assert!(moved < 30.0, "moved by 2 % of the size: {moved} %");
}
