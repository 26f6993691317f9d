//! `sherd run` killed with SIGKILL at random moments resumes to byte-identical outputs (timings
//! aside) with nothing half-written left: three moments on the tiny artefact here; the demo's
//! capture at 20 moments by hand:
//! `cargo test --release --test kill_resume -- --ignored --nocapture`.

use std::path::Path;

mod support;
use support::kill::{kill_and_resume, leftovers, run_to_end};
use support::tiny_artefact;

/// Moments (fractions of the reference run's time) from a fixed seed, spread over the run.
fn moments(n: usize, seed: u64) -> Vec<f64> {
    let mut state = seed;
    let mut next = || {
        // SplitMix64: reproducible without a dependency.
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    // One moment per equal slice of the run, at a random place inside it.
    (0..n)
        .map(|k| (k as f64 + next()) / n as f64 * 0.97)
        .collect()
}

fn check(artefact: &Path, work: &Path, n: usize) {
    let sherd = Path::new(env!("CARGO_BIN_EXE_sherd"));
    let reference = work.join("reference");
    let reference_time = run_to_end(sherd, artefact, &reference);
    assert!(leftovers(&reference).is_empty());
    let lines = kill_and_resume(
        sherd,
        artefact,
        &reference,
        work,
        reference_time,
        &moments(n, 21),
    );
    println!(
        "reference run {:.2} s; {} kills:",
        reference_time.as_secs_f64(),
        lines.len()
    );
    for l in lines {
        println!("{l}");
    }
}

#[test]
fn tiny_run_killed_at_three_moments_resumes_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let artefact = tmp.path().join("tiny");
    let (config, _scene) = tiny_artefact(&artefact);
    std::fs::write(
        artefact.join("sherd.toml"),
        toml::to_string(&config).unwrap(),
    )
    .unwrap();
    check(&artefact, tmp.path(), 3);
}

/// The bar's version: the demo's capture (48 photos + HSI), 20 moments (about 20 runs).
#[test]
#[ignore = "about 20 minutes: run by hand with --ignored"]
fn demo_run_killed_at_twenty_moments_resumes_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let sherd = env!("CARGO_BIN_EXE_sherd");
    let o = std::process::Command::new(sherd)
        .args(["--threads", "2", "demo", "--capture-only", "-o"])
        .arg(tmp.path().join("demo"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let n = std::env::var("SHERD_KILL_MOMENTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    check(&tmp.path().join("demo/artefact"), tmp.path(), n);
}
