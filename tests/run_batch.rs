//! `sherd run` over several artefact folders: the jobs share a bounded thread budget, results
//! come back in input order, one broken artefact does not stop the others, and identical
//! artefacts give identical models (fixed seed and thread count).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Instant;

use sherd::pipeline::run::batch::batch_out_dir;
use sherd::pipeline::run::{run_batch, Progress, StageReport};

mod support;
use support::tiny_artefact;

/// Every stage start and end: artefact, stage, worker threads of the pool it ran in, time.
#[derive(Default)]
struct Recorder {
    events: Mutex<Vec<(String, String, usize, Instant)>>,
}

impl Progress for Recorder {
    fn stage_started(&self, artefact: &str, stage: &str) {
        self.push(artefact, &format!("start {stage}"));
    }
    fn stage_finished(&self, artefact: &str, report: &StageReport) {
        self.push(artefact, &format!("end {}", report.name));
    }
}

impl Recorder {
    fn push(&self, artefact: &str, what: &str) {
        let threads = rayon::current_num_threads();
        self.events.lock().unwrap().push((
            artefact.to_string(),
            what.to_string(),
            threads,
            Instant::now(),
        ));
    }

    /// First and last event time of an artefact.
    fn span(&self, artefact: &str) -> (Instant, Instant) {
        let events = self.events.lock().unwrap();
        let times: Vec<Instant> = events
            .iter()
            .filter(|e| e.0 == artefact)
            .map(|e| e.3)
            .collect();
        assert!(!times.is_empty(), "no stage of {artefact} ran");
        (*times.iter().min().unwrap(), *times.iter().max().unwrap())
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn a_batch_shares_the_threads_and_survives_a_broken_artefact() {
    let tmp = tempfile::tempdir().unwrap();
    let pot_a = tmp.path().join("pot_a");
    let (config, _scene) = tiny_artefact(&pot_a);
    let pot_b = tmp.path().join("pot_b");
    copy_dir(&pot_a, &pot_b);
    // A broken artefact: one of its photos is a truncated PNG.
    let broken = tmp.path().join("broken");
    copy_dir(&pot_a, &broken);
    let mut photos: Vec<PathBuf> = std::fs::read_dir(broken.join("images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    photos.sort();
    let bad = photos[3].clone();
    let bytes = std::fs::read(&bad).unwrap();
    std::fs::write(&bad, &bytes[..bytes.len() / 3]).unwrap();
    let bad_name = bad.file_name().unwrap().to_string_lossy().into_owned();

    let out = tmp.path().join("out");
    let jobs: Vec<(PathBuf, PathBuf)> = [&pot_a, &broken, &pot_b]
        .iter()
        .map(|d| (d.to_path_buf(), batch_out_dir(&out, d)))
        .collect();
    assert_eq!(jobs[0].1, out.join("pot_a"));
    let recorder = Recorder::default();
    let items = run_batch(&jobs, Some(&config), 2, 2, &recorder);

    // Input order, one result each; the broken one names its bad file.
    let dirs: Vec<&PathBuf> = items.iter().map(|i| &i.artefact_dir).collect();
    assert_eq!(dirs, vec![&pot_a, &broken, &pot_b]);
    let err = match &items[1].result {
        Ok(_) => panic!("the truncated photo was accepted"),
        Err(e) => format!("{e:#}"),
    };
    assert!(err.contains(&bad_name), "{err}");
    for item in [&items[0], &items[2]] {
        let summary = item.result.as_ref().unwrap();
        assert!(summary.mesh.as_ref().is_some_and(|p| p.is_file()));
        assert!(summary.report_html.as_ref().is_some_and(|p| p.is_file()));
        let model = sherd_sfm::model::read_model(summary.model_dir.as_ref().unwrap()).unwrap();
        assert_eq!(model.registered_images().count(), 16);
    }

    // Two jobs on two threads: every stage ran in a pool of one worker, and the jobs ran at
    // the same time (the second good artefact started before the first had finished).
    {
        let events = recorder.events.lock().unwrap();
        assert!(!events.is_empty());
        for (artefact, what, threads, _) in events.iter() {
            assert_eq!(*threads, 1, "{artefact} {what} ran on {threads} threads");
        }
    }
    let (_, a_end) = recorder.span("pot_a");
    let (b_start, _) = recorder.span("pot_b");
    assert!(b_start < a_end, "the two jobs did not overlap");

    // Same inputs, same thread count: the same model, byte for byte.
    let model_bytes = |item: &sherd::pipeline::run::batch::BatchItem| {
        let dir = item.result.as_ref().unwrap().model_dir.clone().unwrap();
        (
            std::fs::read(dir.join("images.bin")).unwrap(),
            std::fs::read(dir.join("points3D.bin")).unwrap(),
        )
    };
    assert!(model_bytes(&items[0]) == model_bytes(&items[2]));

    // The CLI: the good artefact is reused, the broken one reported, the exit status fails.
    let config_path = tmp.path().join("sherd.toml");
    std::fs::write(&config_path, toml::to_string(&config).unwrap()).unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_sherd"))
        .args(["--threads", "2", "run"])
        .arg(&pot_a)
        .arg(&broken)
        .arg("-o")
        .arg(&out)
        .args(["--jobs", "2", "--json", "--config"])
        .arg(&config_path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("1 of 2 artefacts failed"), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let runs = json.as_array().unwrap();
    assert_eq!(runs.len(), 2);
    assert!(runs[1]["error"].as_str().unwrap().contains(&bad_name));
    let stages = runs[0]["stages"].as_array().unwrap();
    let sparse = stages
        .iter()
        .find(|s| s["stage"].as_str().unwrap().ends_with("sparse"))
        .unwrap();
    assert_eq!(sparse["status"], "reused", "{sparse}");
}
