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
    /// The artefact folder.
    pub artefact_dir: PathBuf,
    /// Its output folder.
    pub out_dir: PathBuf,
    /// The run's summary, or why it failed.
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

/// The (artefact folder, output folder) pairs of a batch: `out_root/<folder name>` with an
/// output root, else `ARTEFACT/sherd_out`. Refuses, before any work, two artefacts that would
/// write into the same output folder (the same folder given twice, or two folders of the same
/// name such as `A` and `other/A`): the second would silently replace the first's results.
pub fn batch_plan(
    artefacts: &[PathBuf],
    out_root: Option<&Path>,
) -> anyhow::Result<Vec<(PathBuf, PathBuf)>> {
    let mut seen: std::collections::HashMap<PathBuf, &Path> = std::collections::HashMap::new();
    let mut pairs = Vec::with_capacity(artefacts.len());
    for dir in artefacts {
        let out = match out_root {
            Some(root) => batch_out_dir(root, dir),
            None => dir.join("sherd_out"),
        };
        // Compared through the canonical artefact folder, so that `A` and `./A` collide too. A
        // folder that does not exist is left to fail on its own ("not a folder").
        let key = dir.canonicalize().ok().map(|c| match out_root {
            Some(root) => root.join(c.file_name().unwrap_or(c.as_os_str())),
            None => c.join("sherd_out"),
        });
        if let Some(first) = key.and_then(|k| seen.insert(k, dir)) {
            anyhow::bail!(
                "{} and {} would both write to {}; give each artefact its own folder name \
                 (or run them one at a time with their own -o)",
                first.display(),
                dir.display(),
                out.display()
            );
        }
        pairs.push((dir.clone(), out));
    }
    Ok(pairs)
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
    run_batch_adjusted(artefacts, config, &|_| {}, jobs, threads, progress)
}

/// As [`run_batch`], with `adjust` applied to each artefact's options (its own sherd.toml or
/// `config`) before it runs: command-line settings such as `sherd run --colmap-compatible`.
pub fn run_batch_adjusted(
    artefacts: &[(PathBuf, PathBuf)],
    config: Option<&RunConfig>,
    adjust: &(dyn Fn(&mut RunConfig) + Sync),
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
                    adjust(&mut cfg);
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
