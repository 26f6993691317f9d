//! `sherd run` on a tiny synthetic artefact: a crash in the middle of densification, then a
//! rerun that resumes without redoing SfM; the report shows pictures.

use std::path::Path;

use sherd::pipeline::run::{run_artefact, StageStatus};

mod support;
use support::tiny_artefact;

#[test]
fn a_crash_during_densify_resumes_without_redoing_sfm() {
    let tmp = tempfile::tempdir().unwrap();
    let artefact = tmp.path().join("sherd_tiny");
    let out = tmp.path().join("out");
    let (mut config, _scene) = tiny_artefact(&artefact);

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
    assert!(sparse.seconds < sparse.work_seconds, "{}", summary.table());
    assert_eq!(std::fs::read(&sparse_record).unwrap(), before);
    assert_eq!(summary.stage("densify").unwrap().status, StageStatus::Done);
    assert!(!out.join(".05_densify.partial").exists());
    let cloud =
        sherd_raster::io::ply::read_point_cloud(summary.fused_cloud.as_ref().unwrap()).unwrap();
    assert!(cloud.len() > 100, "{} points", cloud.len());
    assert_eq!(
        summary.model_dir.as_deref(),
        Some(out.join("02_sparse/model").as_path())
    );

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

    screenshot_is_not_blank(&html_path, tmp.path());

    // A third run with nothing changed redoes nothing but the report.
    let again = run_artefact(&artefact, &out, &config).unwrap();
    for st in &again.stages {
        assert!(
            !matches!(st.status, StageStatus::Done) || st.name == "12_report",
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

/// Opens the report in headless Chromium (Debian `chromium`), takes a screenshot and checks
/// that it shows more than a blank page: the ray-cast pictures are drawn.
fn screenshot_is_not_blank(html: &Path, tmp: &Path) {
    let chromium = Path::new("/usr/bin/chromium");
    if !chromium.is_file() {
        eprintln!("skipping the report screenshot: /usr/bin/chromium is absent (apt-get install chromium)");
        return;
    }
    let shot = tmp.join("report.png");
    let status = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1000,1400",
            "--virtual-time-budget=3000",
        ])
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", html.display()))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(status.success(), "chromium failed: {status}");
    let img = image::open(&shot).unwrap().to_rgb8();
    let background = img.get_pixel(0, 0).0;
    let drawn = img.pixels().filter(|p| p.0 != background).count();
    let mut colours: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    colours.sort_unstable();
    colours.dedup();
    // Text alone draws a few percent of the page in a handful of greys; the pictures add
    // thousands of shaded colours.
    assert!(
        drawn * 20 > img.pixels().count(),
        "only {drawn} drawn pixels"
    );
    assert!(colours.len() > 200, "only {} colours", colours.len());
}

/// A stage that fails after an option change must not leave the later stages of the earlier
/// options looking current; going back to the earlier options brings them back unredone.
#[test]
fn a_failure_after_an_option_change_retires_the_later_stages() {
    let tmp = tempfile::tempdir().unwrap();
    let artefact = tmp.path().join("sherd_tiny");
    let out = tmp.path().join("out");
    let (mut config, _scene) = tiny_artefact(&artefact);
    run_artefact(&artefact, &out, &config).unwrap();
    let later = ["05_densify", "06_mesh", "07_texture"];
    let before: Vec<Vec<u8>> = later
        .iter()
        .map(|s| std::fs::read(out.join(s).join("stage.json")).unwrap())
        .collect();

    let original = config.clone();
    config.densify.num_views += 1;
    config.fail_stage = Some("densify".into());
    let message = format!("{:#}", run_artefact(&artefact, &out, &config).unwrap_err());
    assert!(message.contains(".stale"), "{message}");
    for stage in later {
        assert!(!out.join(stage).exists(), "{stage} still looks current");
        assert!(out.join(".stale").join(stage).join("stage.json").is_file());
    }
    assert!(
        out.join("02_sparse/stage.json").is_file(),
        "earlier stages stay"
    );

    let summary = run_artefact(&artefact, &out, &original).unwrap();
    for (stage, old) in later.iter().zip(&before) {
        let st = summary.stage(stage).unwrap();
        assert_eq!(st.status, StageStatus::Reused, "{}", summary.table());
        assert_eq!(
            &std::fs::read(out.join(stage).join("stage.json")).unwrap(),
            old
        );
    }
}
