//! `sherd demo --capture-only`: the capture is written without checks; a negative elevation
//! range (rings below the object, as D5.3 shoots) is accepted by the argument parser; the JPEG
//! photos of the presets carry an EXIF focal length that the pipeline reads back.

use std::process::Command;

use sherd::pipeline::run::artefact::exif_focal_px;
use sherd_synth::{PhotoFormat, PhotoOptions, SyntheticArtefact};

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
    assert_eq!(z.len(), 12);
    // Two rings at -45 and +45 degrees: half the cameras below the object.
    assert_eq!(z.iter().filter(|z| **z < 0.0).count(), 6, "{z:?}");
    assert!(dir.path().join("artefact/images/el00_az000.png").exists());
    assert!(dir.path().join("artefact/hsi/mask.png").exists());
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
