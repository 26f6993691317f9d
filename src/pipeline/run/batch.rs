//! Many artefacts in one process with a bounded thread budget: `jobs` artefacts at a time, each
//! in its own rayon pool of `threads / jobs` workers (so the total never exceeds `threads`).
//! On a cluster, run one `sherd run ARTEFACT -o OUT/NAME --threads N` per scheduler task
//! instead; every artefact is independent and resumable.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use super::{run_artefact_with, Progress, RunConfig, RunSummary};

/// One artefact's result in a batch.
pub struct BatchItem {
    pub artefact_dir: PathBuf,
    pub out_dir: PathBuf,
    pub result: anyhow::Result<RunSummary>,
}

/// Output folder of an artefact in a batch: `out_root/<artefact folder name>`.
pub fn batch_out_dir(out_root: &Path, artefact_dir: &Path) -> PathBuf {
    let name = artefact_dir
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "artefact".into());
    out_root.join(name)
}

/// Runs every (artefact folder, output folder) pair; results in input order. One failing
/// artefact does not stop the others. `threads` 0 means all cores. `config` `None` reads each
/// artefact's own sherd.toml.
pub fn run_batch(
    artefacts: &[(PathBuf, PathBuf)],
    config: Option<&RunConfig>,
    jobs: usize,
    threads: usize,
    progress: &dyn Progress,
) -> Vec<BatchItem> {
    let total = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    let jobs = jobs.clamp(1, artefacts.len().max(1));
    let per_job = (total / jobs).max(1);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<BatchItem>>> =
        Mutex::new((0..artefacts.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some((dir, out_dir)) = artefacts.get(i) else {
                    break;
                };
                let result = (|| {
                    let mut cfg = match config {
                        Some(c) => c.clone(),
                        None => super::Artefact::discover(dir, None)?.config,
                    };
                    cfg.run.threads = per_job;
                    run_artefact_with(dir, out_dir, Some(&cfg), progress)
                })();
                if let Ok(mut r) = results.lock() {
                    r[i] = Some(BatchItem {
                        artefact_dir: dir.clone(),
                        out_dir: out_dir.clone(),
                        result,
                    });
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_default()
        .into_iter()
        .flatten()
        .collect()
}
