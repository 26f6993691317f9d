//! `sherd run` on a tiny synthetic artefact: a crash in the middle of densification, then a
//! rerun that resumes without redoing SfM; the report shows pictures.

use std::path::Path;

use sherd::pipeline::run::{run_artefact, RunConfig, StageStatus};
use sherd_synth::{SceneSpec, SyntheticScene};

/// Writes the tiny turntable scene as an artefact folder (photos only, known PINHOLE camera).
fn tiny_artefact(root: &Path) -> RunConfig {
    let scene = SyntheticScene::generate(&SceneSpec::tiny()).unwrap();
    let images = root.join("images");
    std::fs::create_dir_all(&images).unwrap();
    for (img, view) in scene.images.iter().zip(&scene.views) {
        let name = if view.name.ends_with(".png") {
            view.name.clone()
        } else {
            format!("{}.png", view.name)
        };
        img.save(images.join(name)).unwrap();
    }
    let camera = &scene.views[0].camera;
    let mut config = RunConfig::default();
    config.camera.model = camera.model.name().to_string();
    config.camera.params = camera.params.clone();
    config.camera.fix_intrinsics = true;
    config.mesh.depth = 6;
    config.report.picture_size = 96;
    config.report.views = 2;
    config.run.threads = 2;
    config
}

#[test]
fn a_crash_during_densify_resumes_without_redoing_sfm() {
    let tmp = tempfile::tempdir().unwrap();
    let artefact = tmp.path().join("sherd_tiny");
    let out = tmp.path().join("out");
    let mut config = tiny_artefact(&artefact);

    config.fail_stage = Some("densify".into());
    let err = run_artefact(&artefact, &out, &config).unwrap_err();
    let message = format!("{err:#}");
    assert!(
        message.contains("05_densify") && message.contains("resume"),
        "{message}"
    );
    // SfM is committed; densify left only its partial folder.
    let sparse_record = out.join("02_sparse/stage.json");
    let before = std::fs::read(&sparse_record).unwrap();
    assert!(out.join("02_sparse/model/images.bin").is_file());
    assert!(!out.join("05_densify").exists());
    assert!(out.join(".05_densify.partial").exists());

    config.fail_stage = None;
    let summary = run_artefact(&artefact, &out, &config).unwrap();
    let sparse = summary.stage("sparse").unwrap();
    assert_eq!(sparse.status, StageStatus::Reused, "{}", summary.table());
    // Reusing is hashing the photos and reading a record, not matching and mapping again.
    assert!(
        sparse.seconds < sparse.work_seconds,
        "{}",
        summary.table()
    );
    assert_eq!(std::fs::read(&sparse_record).unwrap(), before);
    assert_eq!(summary.stage("densify").unwrap().status, StageStatus::Done);
    assert!(!out.join(".05_densify.partial").exists());
    let cloud = sherd_raster::io::ply::read_point_cloud(summary.fused_cloud.as_ref().unwrap()).unwrap();
    assert!(cloud.len() > 100, "{} points", cloud.len());
    assert_eq!(summary.model_dir.as_deref(), Some(out.join("02_sparse/model").as_path()));

    // The report exists and references pictures that exist and are not blank.
    let html_path = summary.report_html.clone().unwrap();
    let html = std::fs::read_to_string(&html_path).unwrap();
    assert!(html.contains("05_densify") && html.contains("reused"));
    let pictures: Vec<&str> = html
        .split("<img src=\"")
        .skip(1)
        .filter_map(|s| s.split('"').next())
        .collect();
    assert!(!pictures.is_empty(), "{html}");
    for rel in pictures {
        let img = image::open(html_path.parent().unwrap().join(rel))
            .unwrap()
            .to_rgb8();
        let non_white = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
        assert!(
            non_white * 50 > img.pixels().count(),
            "{rel}: only {non_white} drawn pixels"
        );
    }

    // A third run with nothing changed redoes nothing but the report.
    let again = run_artefact(&artefact, &out, &config).unwrap();
    for st in &again.stages {
        assert!(
            !matches!(st.status, StageStatus::Done) || st.name == "11_report",
            "{}",
            again.table()
        );
    }
    // Changing a densify option reruns densify and what follows, not SfM.
    config.densify.min_views = 2;
    let changed = run_artefact(&artefact, &out, &config).unwrap();
    assert_eq!(changed.stage("sparse").unwrap().status, StageStatus::Reused);
    assert_eq!(changed.stage("densify").unwrap().status, StageStatus::Done);
}
