//! What the root package's tests share: a tiny synthetic artefact folder, running the CLI.
// Each test file uses what it needs of this module.
#![allow(dead_code)]

pub mod kill;

use std::path::Path;
use std::process::{Command, Output};

use sherd::pipeline::run::RunConfig;
use sherd_synth::{SceneSpec, SyntheticScene};

/// Writes a small turntable scene (one ring of 16 views, 400 x 300, close to the object) as an
/// artefact folder (photos only, in `root/images`) and returns the options that run it quickly
/// (known PINHOLE camera, small depth maps and grids) with the scene, for its truth.
pub fn tiny_artefact(root: &Path) -> (RunConfig, SyntheticScene) {
    let mut spec = SceneSpec::tiny();
    spec.turntable.elevations = 1;
    spec.turntable.azimuths = 16;
    spec.turntable.min_elevation_deg = 25.0;
    spec.turntable.max_elevation_deg = 25.0;
    spec.turntable.radius = 0.16;
    spec.turntable.camera.width = 400;
    spec.turntable.camera.height = 300;
    spec.turntable.camera.focal_px = 200.0 / 25f64.to_radians().tan();
    let scene = SyntheticScene::generate(&spec).unwrap();
    let images = root.join("images");
    std::fs::create_dir_all(&images).unwrap();
    for (img, view) in scene.images.iter().zip(&scene.views) {
        img.save(images.join(image_name(&view.name))).unwrap();
    }
    let camera = &scene.views[0].camera;
    let mut config = RunConfig::default();
    config.camera.model = camera.model.name().to_string();
    config.camera.params = camera.params.clone();
    config.camera.fix_intrinsics = true;
    // The tests are about the pipeline's behaviour, not about quality at full size.
    config.densify.resolution_level = 1;
    config.densify.min_resolution = 0;
    config.densify.num_views = 3;
    config.densify.coarse_iterations = 2;
    config.mesh.depth = 6;
    config.texture.resolution_level = 1;
    config.report.picture_size = 96;
    config.report.views = 2;
    config.run.threads = 2;
    (config, scene)
}

/// The file name a view's photo is saved under.
pub fn image_name(view_name: &str) -> String {
    if view_name.ends_with(".png") {
        view_name.to_string()
    } else {
        format!("{view_name}.png")
    }
}

/// Runs the `sherd` binary and asserts that it succeeds (the message shows its stderr).
pub fn sherd_ok(args: &[&std::ffi::OsStr]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "sherd {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Writes `sherd demo --small --capture-only` into `dir` (photos, HSI capture and truth in
/// `dir/artefact`), asserting that it succeeds.
pub fn small_demo_capture(dir: &Path) {
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["demo", "--small", "--capture-only", "-o"])
        .arg(dir)
        .env("SHERD_QUIET", "1")
        .output()
        .expect("sherd runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
