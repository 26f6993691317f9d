//! End to end: `sherd demo`'s pipeline on its synthetic scene meets every bar it reports.

#[test]
fn demo_meets_its_bars() {
    let dir = tempfile::tempdir().expect("temp dir");
    let report = sherd::demo::run(&sherd::demo::DemoOptions {
        output: dir.path().to_path_buf(),
        seed: 1,
        small: false,
    })
    .expect("demo runs");
    let table = report.table();
    eprintln!("{table}");
    assert!(report.checks.len() >= 10, "too few checks:\n{table}");
    assert!(report.all_ok(), "demo checks failed:\n{table}");
    assert!(dir.path().join("truth/sparse/cameras.bin").exists());
    assert!(dir.path().join("truth/mesh.ply").exists());
}
