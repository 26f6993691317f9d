//! Kill `sherd run` with SIGKILL at chosen moments and check that each resumed run ends with the
//! same outputs as an uninterrupted one (timings aside), with no leftovers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sha2::{Digest, Sha256};

/// Files whose content carries timings: compared by their timing-free parts only.
const TIMED_FILES: [&str; 2] = ["stage.json", "report.html"];

/// Runs `sherd --threads 2 run artefact -o out`; panics with stderr when it fails.
pub fn run_to_end(sherd: &Path, artefact: &Path, out: &Path) -> Duration {
    let t0 = Instant::now();
    let o = Command::new(sherd)
        .args(["--threads", "2", "run"])
        .arg(artefact)
        .arg("-o")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "sherd run {}: {}",
        out.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    t0.elapsed()
}

/// Starts the same run and SIGKILLs it after `after`: `Ok(())` when it was killed, `Err(t)` when it
/// had finished by itself after `t` (the kill did not land).
pub fn run_and_kill(
    sherd: &Path,
    artefact: &Path,
    out: &Path,
    after: Duration,
) -> Result<(), Duration> {
    let mut child = Command::new(sherd)
        .args(["--threads", "2", "run"])
        .arg(artefact)
        .arg("-o")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while t0.elapsed() < after {
        if child.try_wait().unwrap().is_some() {
            return Err(t0.elapsed());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    Ok(())
}

/// Kills a fresh run in `out` at `moment` of its length, first guessed as `reference_time`: a run
/// that finishes before the kill (the machine ran faster than for the reference) is thrown away
/// and tried again at the same fraction of the length it just took, so every moment lands.
/// Returns when it killed.
fn kill_at(
    sherd: &Path,
    artefact: &Path,
    out: &Path,
    reference_time: Duration,
    moment: f64,
) -> Duration {
    let mut length = reference_time;
    for _ in 0..4 {
        let after = length.mul_f64(moment);
        match run_and_kill(sherd, artefact, out, after) {
            Ok(()) => return after,
            Err(took) => {
                std::fs::remove_dir_all(out).unwrap();
                length = took.mul_f64(0.97);
            }
        }
    }
    panic!("the run finished before the kill at {moment:.3} of its length four times");
}

/// Every file under `dir` (relative path -> SHA-256 of its timing-free content).
pub fn digest_tree(dir: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let rel = path.strip_prefix(dir).unwrap().display().to_string();
            out.insert(rel, digest_file(&path));
        }
    }
    out
}

fn digest_file(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap();
    let name = path.file_name().unwrap().to_string_lossy();
    let content = if name == TIMED_FILES[0] {
        // The record's fingerprint and output hashes, not its seconds; the report's record
        // depends on the run's stage table (done or reused, seconds), so only its outputs
        // that carry no timings count.
        let mut v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
        if let Some(outputs) = v["outputs"].as_object_mut() {
            outputs.retain(|rel, _| !TIMED_FILES.iter().any(|t| rel.ends_with(t)));
        }
        let is_report = path
            .parent()
            .and_then(|p| p.file_name())
            .is_some_and(|n| n.to_string_lossy().ends_with("_report"));
        let fingerprint = if is_report {
            &serde_json::Value::Null
        } else {
            &v["fingerprint"]
        };
        format!("{fingerprint} {}", v["outputs"]).into_bytes()
    } else if name == TIMED_FILES[1] {
        // The report's page: its numbers vary with time, and it says which stages this run
        // did and which it reused; everything else must not change.
        String::from_utf8_lossy(&bytes)
            .replace("reused", "done")
            .chars()
            .filter(|c| !c.is_ascii_digit() && *c != '.')
            .collect::<String>()
            .into_bytes()
    } else {
        bytes
    };
    Sha256::digest(&content)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Names that must not remain after a finished run: partial stage folders, temporaries.
pub fn leftovers(dir: &Path) -> Vec<PathBuf> {
    let mut bad = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            if name.ends_with(".partial") || name.ends_with(".old") || name.contains(".sherd-tmp") {
                bad.push(path.clone());
            }
            if path.is_dir() {
                stack.push(path);
            }
        }
    }
    bad
}

/// Kills a run at each of `moments` (fractions of `reference_time`) in a fresh output folder,
/// resumes it to the end and compares with the reference tree. Returns one line per moment.
pub fn kill_and_resume(
    sherd: &Path,
    artefact: &Path,
    reference: &Path,
    work: &Path,
    reference_time: Duration,
    moments: &[f64],
) -> Vec<String> {
    let expected = digest_tree(reference);
    let mut lines = Vec::new();
    for (k, &m) in moments.iter().enumerate() {
        let out = work.join(format!("kill_{k:02}"));
        let after = kill_at(sherd, artefact, &out, reference_time, m);
        let resumed = run_to_end(sherd, artefact, &out);
        let got = digest_tree(&out);
        let differing: Vec<&String> = expected
            .keys()
            .chain(got.keys())
            .filter(|rel| expected.get(*rel) != got.get(*rel))
            .collect();
        assert!(
            differing.is_empty(),
            "killed at {:.2} s ({m:.3} of the run): {} files differ after the resume: {differing:?}",
            after.as_secs_f64(),
            differing.len()
        );
        let left = leftovers(&out);
        assert!(left.is_empty(), "leftovers after the resume: {left:?}");
        lines.push(format!(
            "moment {k:2}: killed at {:6.2} s ({:4.1} %), resume {:6.2} s, {} files identical",
            after.as_secs_f64(),
            100.0 * m,
            resumed.as_secs_f64(),
            got.len()
        ));
        std::fs::remove_dir_all(&out).unwrap();
    }
    lines
}
