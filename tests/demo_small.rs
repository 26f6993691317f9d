//! `sherd demo --small` ("a tiny scene, for a quick look") runs to the end, with and without the
//! pipeline: its views register and its compare steps find what they compare (it used to fail
//! on every run: SfM registered none of the 160x120 views).

use std::process::Command;

fn demo(args: &[&str]) -> String {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["--threads", "2", "demo", "--small", "-o"])
        .arg(dir.path())
        .args(args)
        .env("SHERD_QUIET", "1")
        .output()
        .expect("sherd runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
}

/// The value column of the table row whose measure contains `what`.
fn value(table: &str, stage: &str, what: &str) -> f64 {
    table
        .lines()
        .find(|l| l.starts_with(stage) && l.contains(what))
        .and_then(|l| l.split_whitespace().rev().nth(3))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no {stage} / {what} in:\n{table}"))
}

#[test]
fn small_demo_without_the_pipeline_registers_every_view() {
    let table = demo(&["--no-pipeline"]);
    assert_eq!(value(&table, "sfm", "registered views"), 24.0, "{table}");
    assert!(value(&table, "sift", "mean keypoints") >= 200.0, "{table}");
}

#[test]
fn small_demo_runs_the_whole_pipeline() {
    let table = demo(&[]);
    assert_eq!(value(&table, "run", "photos registered"), 24.0, "{table}");
    assert!(
        value(&table, "run", "mesh samples within") >= 0.95,
        "{table}"
    );
    assert!(value(&table, "run", "targets produced") >= 1.0, "{table}");
}
