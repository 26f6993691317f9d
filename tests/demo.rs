//! End to end: `sherd demo`'s pipeline on its synthetic scene. The demo's table shows the issue
//! bars; this test guards each stage against regressions with the thresholds noted below.

fn value(report: &sherd::demo::DemoReport, stage: &str, what: &str) -> f64 {
    report
        .checks
        .iter()
        .find(|c| c.stage == stage && c.what.contains(what))
        .map(|c| c.value)
        .unwrap_or_else(|| panic!("no check {stage}/{what}:\n{}", report.table()))
}

#[test]
fn demo_stages_match_the_ground_truth() {
    let dir = tempfile::tempdir().expect("temp dir");
    // The stage checks and the standalone SfM stage (the full pipeline is `sherd demo`'s
    // default, minutes long; tests/run_resume.rs covers `sherd run`).
    let report = sherd::demo::run(&sherd::demo::DemoOptions {
        pipeline: false,
        ..sherd::demo::DemoOptions::new(dir.path())
    })
    .expect("demo runs");
    let table = report.table();
    eprintln!("{table}");
    // Model I/O, ray casting and SIFT meet their bars.
    for c in report
        .checks
        .iter()
        .filter(|c| ["model", "raster", "sift"].contains(&c.stage))
    {
        assert!(c.ok, "{} / {} missed its bar:\n{table}", c.stage, c.what);
    }
    // SfM: every view registered, rotations within the demo's 0.1 deg bar.
    // HSI clustering of the artefact's cube: the painted regions the HSI camera sees are
    // recovered (ARI bar 0.9).
    assert!(value(&report, "hsi", "cluster ARI") >= 0.9, "{table}");
    // Keypoints carry no convention bias against the true cameras.
    assert!(value(&report, "sfm", "keypoint bias") < 0.05, "{table}");
    let views = value(&report, "sfm", "registered views");
    assert!(views >= 48.0, "{table}");
    assert!(
        value(&report, "sfm", "max rotation error") <= 0.1,
        "{table}"
    );
    assert!(value(&report, "sfm", "max centre error") < 0.02, "{table}");
    assert!(dir.path().join("checks/truth/sparse/cameras.bin").exists());
    // The artefact folder that `sherd run` discovers.
    let artefact = dir.path().join("artefact");
    let capture = sherd::segment::specim::find_capture(&artefact.join("hsi")).expect("capture");
    assert!(capture.raw.is_some() && capture.dark.is_some() && capture.white.is_some());
    assert!(capture.reflectance.is_some() && capture.viewfinder.is_some());
    assert!(artefact.join("truth/sparse/images.txt").exists());
    assert!(artefact.join("truth/hsi_camera/cameras.txt").exists());
    assert!(dir.path().join("sparse/images.bin").exists());
}
