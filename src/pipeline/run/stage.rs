//! Resumable stages: each stage owns `OUT/NN_name/` with a `stage.json` (options, input hashes,
//! output hashes, seconds). A stage whose record matches its current inputs and options, and
//! whose outputs are still there unchanged in size, is skipped. A stage writes into
//! `OUT/.NN_name.partial/` and renames it into place only when it succeeded, so a crash or an
//! error never leaves a half-written stage folder that looks done.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// The folder (inside the output folder) that holds stage folders retired by a failed run.
pub const RETIRED_DIR: &str = ".stale";

/// A stage of `sherd run`, in the order they run; each owns the folder
/// [`Stage::folder_name`] in the output folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    /// `01_pseudo_rgb`: the HSI cube's pseudo-RGB image.
    PseudoRgb,
    /// `02_sparse`: SIFT, matching, incremental SfM.
    Sparse,
    /// `03_undistort`: pinhole images and model.
    Undistort,
    /// `04_masks`: object masks from the sparse model.
    Masks,
    /// `05_densify`: depth maps and the fused cloud.
    Densify,
    /// `06_mesh`: the surface (and its optional refinement).
    Mesh,
    /// `07_texture`: the textured GLB.
    Texture,
    /// `08_hsi_camera`: the HSI camera registered to the model.
    HsiCamera,
    /// `09_clustering`: HSI clusters.
    Clustering,
    /// `10_targets`: pXRF / Raman targets.
    Targets,
    /// `11_enriched`: the enriched GLB.
    Enriched,
    /// `12_report`: the HTML report.
    Report,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 12] = [
        Stage::PseudoRgb,
        Stage::Sparse,
        Stage::Undistort,
        Stage::Masks,
        Stage::Densify,
        Stage::Mesh,
        Stage::Texture,
        Stage::HsiCamera,
        Stage::Clustering,
        Stage::Targets,
        Stage::Enriched,
        Stage::Report,
    ];

    /// The stage's folder in the output folder (`05_densify`).
    pub const fn folder_name(self) -> &'static str {
        match self {
            Stage::PseudoRgb => "01_pseudo_rgb",
            Stage::Sparse => "02_sparse",
            Stage::Undistort => "03_undistort",
            Stage::Masks => "04_masks",
            Stage::Densify => "05_densify",
            Stage::Mesh => "06_mesh",
            Stage::Texture => "07_texture",
            Stage::HsiCamera => "08_hsi_camera",
            Stage::Clustering => "09_clustering",
            Stage::Targets => "10_targets",
            Stage::Enriched => "11_enriched",
            Stage::Report => "12_report",
        }
    }

    /// The bare name (`densify`).
    pub fn name(self) -> &'static str {
        stage_name(self.folder_name())
    }

    /// The stage of a folder name (`05_densify`) or bare name (`densify`).
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|s| s.folder_name() == name || s.name() == name)
    }
}

impl std::fmt::Display for Stage {
    /// The folder name.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.folder_name())
    }
}

/// The record a finished stage leaves in its folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// The stage folder name (`05_densify`).
    pub stage: String,
    /// The sherd version that did the work.
    pub sherd_version: String,
    /// Hash of the stage name, options and input hashes: equal means "same work".
    pub fingerprint: String,
    /// The stage's options, as JSON.
    pub options: serde_json::Value,
    /// Input name (a file, or an upstream stage output) -> SHA-256 of its content.
    pub inputs: BTreeMap<String, String>,
    /// Output path relative to the stage folder -> SHA-256 and size.
    pub outputs: BTreeMap<String, OutputRecord>,
    /// Free-form facts about the result (counts, chosen fallbacks).
    pub notes: serde_json::Value,
    /// Seconds the stage's work took, output hashing included.
    pub seconds: f64,
}

/// One output file of a stage, as its record lists it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutputRecord {
    /// SHA-256 of the file's content, lowercase hex.
    pub sha256: String,
    /// The file's size in bytes.
    pub bytes: u64,
}

/// How a stage ended in this run.
#[derive(Debug, Clone, PartialEq)]
pub enum StageStatus {
    /// Ran now.
    Done,
    /// Found done with the same inputs and options; not run again.
    Reused,
    /// Not run: its inputs are absent or it was switched off (the reason says which).
    Skipped(String),
    /// The API this stage needs has not landed in this build.
    NotAvailable(String),
}

impl StageStatus {
    /// The status as the summary prints it (`done`, `reused`, `skipped: REASON`, `not available: REASON`).
    pub fn label(&self) -> String {
        match self {
            Self::Done => "done".into(),
            Self::Reused => "reused".into(),
            Self::Skipped(r) => format!("skipped: {r}"),
            Self::NotAvailable(r) => format!("not available: {r}"),
        }
    }
}

/// One stage's line in the summary.
#[derive(Debug, Clone)]
pub struct StageReport {
    /// The stage.
    pub stage: Stage,
    /// The stage folder name (`05_densify`).
    pub name: String,
    /// The stage folder inside the output folder.
    pub folder: PathBuf,
    /// How the stage ended.
    pub status: StageStatus,
    /// Seconds spent in this run (about 0 when reused).
    pub seconds: f64,
    /// Seconds the work took when it was done (the record's, for reused stages).
    pub work_seconds: f64,
    /// The stage's notes (null when it did not run).
    pub notes: serde_json::Value,
}

/// What a stage body returns: the outputs it wrote (relative to its folder) and notes.
#[derive(Debug, Default)]
pub struct StageOutput {
    /// Paths of the files written, relative to the stage folder.
    pub files: Vec<String>,
    /// Free-form facts about the result, kept in the record.
    pub notes: serde_json::Value,
}

/// A stage body's verdict before doing any work.
pub enum Plan {
    /// Do the work (or reuse a matching earlier result).
    Run,
    /// Skip the stage for the given reason.
    Skip(String),
    /// The stage cannot run in this build, for the given reason.
    NotAvailable(String),
}

/// SHA-256 of a file's bytes, streamed.
pub fn hash_file(path: &Path) -> anyhow::Result<String> {
    use std::io::Read;
    let mut file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file
            .read(&mut buf)
            .with_context(|| format!("cannot read {}", path.display()))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// SHA-256 of bytes, lowercase hex.
pub fn hash_bytes(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Runs stages in one output folder.
pub struct StageRunner {
    /// The output folder the stage folders are in.
    pub out_dir: PathBuf,
    /// Name of a stage that must fail after its work (test hook, see `RunConfig::fail_stage`).
    pub fail_stage: Option<String>,
}

impl StageRunner {
    /// The folder of a stage: `out_dir/NN_name`.
    pub fn folder(&self, stage: Stage) -> PathBuf {
        self.out_dir.join(stage.folder_name())
    }

    /// The committed record of a stage, if any.
    pub fn record(&self, stage: Stage) -> Option<StageRecord> {
        let text = std::fs::read_to_string(self.folder(stage).join("stage.json")).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// Runs (or reuses) one stage. `inputs` are (name, content hash); `body` writes its outputs
    /// into the folder it is given (a temporary one) and lists them.
    pub fn run<O: Serialize>(
        &self,
        stage: Stage,
        options: &O,
        inputs: BTreeMap<String, String>,
        plan: Plan,
        body: impl FnOnce(&Path) -> anyhow::Result<StageOutput>,
    ) -> anyhow::Result<StageReport> {
        let start = Instant::now();
        let folder_name = stage.folder_name();
        let folder = self.folder(stage);
        let report = |status, work_seconds, notes| StageReport {
            stage,
            name: folder_name.to_string(),
            folder: folder.clone(),
            status,
            seconds: start.elapsed().as_secs_f64(),
            work_seconds,
            notes,
        };
        let status = match plan {
            Plan::Run => None,
            Plan::Skip(reason) => Some(StageStatus::Skipped(reason)),
            Plan::NotAvailable(reason) => Some(StageStatus::NotAvailable(reason)),
        };
        if let Some(status) = status {
            // A stage that does not run now must not leave an older result for later stages
            // to pick up: the output folder reflects this run.
            if folder.exists() {
                std::fs::remove_dir_all(&folder)
                    .with_context(|| format!("cannot remove the stale {}", folder.display()))?;
            }
            return Ok(report(status, 0.0, serde_json::Value::Null));
        }
        let options = serde_json::to_value(options).context("encoding stage options")?;
        let fingerprint = fingerprint(folder_name, &options, &inputs);
        self.restore_retired(stage, &fingerprint)?;
        if let Some(old) = self.record(stage) {
            if old.fingerprint == fingerprint && outputs_intact(&folder, &old) {
                return Ok(report(StageStatus::Reused, old.seconds, old.notes));
            }
        }
        let partial = self.out_dir.join(format!(".{folder_name}.partial"));
        if partial.exists() {
            std::fs::remove_dir_all(&partial)
                .with_context(|| format!("cannot remove the leftover {}", partial.display()))?;
        }
        std::fs::create_dir_all(&partial)
            .with_context(|| format!("cannot create {}", partial.display()))?;
        let output = body(&partial)?;
        if self.fail_stage.as_deref() == Some(stage.name()) {
            anyhow::bail!("stage {folder_name} aborted on request (test hook)");
        }
        let mut outputs = BTreeMap::new();
        for rel in &output.files {
            let path = partial.join(rel);
            let bytes = std::fs::metadata(&path)
                .with_context(|| format!("stage {folder_name} did not write {rel}"))?
                .len();
            outputs.insert(
                rel.clone(),
                OutputRecord {
                    sha256: hash_file(&path)?,
                    bytes,
                },
            );
        }
        let record = StageRecord {
            stage: folder_name.to_string(),
            sherd_version: env!("CARGO_PKG_VERSION").to_string(),
            fingerprint,
            options,
            inputs,
            outputs,
            notes: output.notes,
            seconds: start.elapsed().as_secs_f64(),
        };
        let json = serde_json::to_vec_pretty(&record).context("encoding stage.json")?;
        let record_path = partial.join("stage.json");
        sherd_io::write_atomic(&record_path, &json)?;
        // Replace the old folder: move it aside first so a crash between the two renames
        // leaves either the old or the new stage, never a mix.
        if folder.exists() {
            let old = self.out_dir.join(format!(".{folder_name}.old"));
            if old.exists() {
                std::fs::remove_dir_all(&old)
                    .with_context(|| format!("cannot remove {}", old.display()))?;
            }
            std::fs::rename(&folder, &old)
                .with_context(|| format!("cannot move {} aside", folder.display()))?;
            std::fs::rename(&partial, &folder)
                .with_context(|| format!("cannot rename {} into place", partial.display()))?;
            std::fs::remove_dir_all(&old)
                .with_context(|| format!("cannot remove {}", old.display()))?;
        } else {
            std::fs::rename(&partial, &folder)
                .with_context(|| format!("cannot rename {} into place", partial.display()))?;
        }
        let retired = self.retired_folder(stage);
        if retired.exists() {
            std::fs::remove_dir_all(&retired)
                .with_context(|| format!("cannot remove {}", retired.display()))?;
        }
        Ok(report(StageStatus::Done, record.seconds, record.notes))
    }

    /// Where a stage's folder goes when a run fails at or before it (see [`Self::retire`]).
    fn retired_folder(&self, stage: Stage) -> PathBuf {
        self.out_dir.join(RETIRED_DIR).join(stage.folder_name())
    }

    /// Moves the folders of `stages` (a failed stage and those after it) out of the output
    /// folder, into `OUT/.stale/`: they came from an earlier run whose inputs or options may no
    /// longer hold, so they must not look current. A later run that matches one of them exactly
    /// brings it back instead of redoing the work.
    pub fn retire(&self, stages: &[Stage]) -> anyhow::Result<Vec<String>> {
        let mut moved = Vec::new();
        for &name in stages {
            let folder = self.folder(name);
            if !folder.exists() {
                continue;
            }
            let retired = self.retired_folder(name);
            if retired.exists() {
                std::fs::remove_dir_all(&retired)
                    .with_context(|| format!("cannot remove {}", retired.display()))?;
            }
            std::fs::create_dir_all(self.out_dir.join(RETIRED_DIR))
                .with_context(|| format!("cannot create {}", self.out_dir.display()))?;
            std::fs::rename(&folder, &retired)
                .with_context(|| format!("cannot move {} aside", folder.display()))?;
            moved.push(name.to_string());
        }
        Ok(moved)
    }

    /// Brings a retired folder back when it is exactly this run's work (same fingerprint,
    /// outputs intact) and the stage has no current folder.
    fn restore_retired(&self, stage: Stage, fingerprint: &str) -> anyhow::Result<()> {
        let (folder, retired) = (self.folder(stage), self.retired_folder(stage));
        if folder.exists() || !retired.exists() {
            return Ok(());
        }
        let record = std::fs::read_to_string(retired.join("stage.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<StageRecord>(&t).ok());
        if let Some(record) = record {
            if record.fingerprint == fingerprint && outputs_intact(&retired, &record) {
                std::fs::rename(&retired, &folder)
                    .with_context(|| format!("cannot restore {}", retired.display()))?;
            }
        }
        Ok(())
    }

    /// Adds the photos' hashes as the sparse stage recorded them (`images/...`): the stages that
    /// read the photos depend on them as well as on the model.
    pub fn photo_inputs(&self, inputs: &mut BTreeMap<String, String>) {
        if let Some(record) = self.record(Stage::Sparse) {
            inputs.extend(
                record
                    .inputs
                    .into_iter()
                    .filter(|(k, _)| k.starts_with("images/")),
            );
        }
    }

    /// The input hashes a downstream stage takes from an upstream stage's outputs.
    pub fn upstream(
        &self,
        stage: Stage,
        inputs: &mut BTreeMap<String, String>,
    ) -> anyhow::Result<()> {
        let record = self
            .record(stage)
            .with_context(|| format!("stage {stage} has no stage.json; it must run first"))?;
        for (rel, out) in record.outputs {
            inputs.insert(format!("{stage}/{rel}"), out.sha256);
        }
        Ok(())
    }
}

/// "05_densify" -> "densify".
pub fn stage_name(folder_name: &str) -> &str {
    folder_name
        .split_once('_')
        .map(|(_, n)| n)
        .unwrap_or(folder_name)
}

fn fingerprint(
    folder_name: &str,
    options: &serde_json::Value,
    inputs: &BTreeMap<String, String>,
) -> String {
    let mut hasher = Sha256::new();
    hasher.update(folder_name.as_bytes());
    hasher.update([0]);
    hasher.update(options.to_string().as_bytes());
    for (k, v) in inputs {
        hasher.update([0]);
        hasher.update(k.as_bytes());
        hasher.update([1]);
        hasher.update(v.as_bytes());
    }
    hex(&hasher.finalize())
}

/// Every recorded output still exists with its recorded size (content is not rehashed:
/// sizes catch truncation cheaply; a changed upstream is caught by the fingerprint).
fn outputs_intact(folder: &Path, record: &StageRecord) -> bool {
    record.outputs.iter().all(|(rel, out)| {
        std::fs::metadata(folder.join(rel))
            .map(|m| m.len() == out.bytes)
            .unwrap_or(false)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_stage(dir: &Path, text: &str) -> anyhow::Result<StageOutput> {
        std::fs::write(dir.join("a.txt"), text)?;
        Ok(StageOutput {
            files: vec!["a.txt".into()],
            notes: serde_json::Value::Null,
        })
    }

    #[test]
    fn a_stage_is_reused_with_the_same_inputs_and_redone_when_they_change() {
        let tmp = tempfile::tempdir().unwrap();
        let runner = StageRunner {
            out_dir: tmp.path().to_path_buf(),
            fail_stage: None,
        };
        let inputs = BTreeMap::from([("x".to_string(), hash_bytes(b"x"))]);
        let r = runner
            .run(Stage::PseudoRgb, &1, inputs.clone(), Plan::Run, |d| {
                write_stage(d, "one")
            })
            .unwrap();
        assert_eq!(r.status, StageStatus::Done);
        let record = runner.record(Stage::PseudoRgb).unwrap();
        assert_eq!(record.outputs["a.txt"].sha256, hash_bytes(b"one"));
        // Same inputs and options: the body must not run.
        let r = runner
            .run(Stage::PseudoRgb, &1, inputs.clone(), Plan::Run, |_| {
                panic!("must not rerun")
            })
            .unwrap();
        assert_eq!(r.status, StageStatus::Reused);
        // Another option value reruns it and replaces the output.
        let r = runner
            .run(Stage::PseudoRgb, &2, inputs.clone(), Plan::Run, |d| {
                write_stage(d, "two")
            })
            .unwrap();
        assert_eq!(r.status, StageStatus::Done);
        let text = std::fs::read_to_string(tmp.path().join("01_pseudo_rgb/a.txt")).unwrap();
        assert_eq!(text, "two");
        // A truncated output reruns it too.
        std::fs::write(tmp.path().join("01_pseudo_rgb/a.txt"), "t").unwrap();
        let r = runner
            .run(Stage::PseudoRgb, &2, inputs, Plan::Run, |d| {
                write_stage(d, "two")
            })
            .unwrap();
        assert_eq!(r.status, StageStatus::Done);
    }

    #[test]
    fn a_failing_stage_leaves_the_committed_folder_untouched() {
        let tmp = tempfile::tempdir().unwrap();
        let runner = StageRunner {
            out_dir: tmp.path().to_path_buf(),
            fail_stage: None,
        };
        runner
            .run(Stage::PseudoRgb, &1, BTreeMap::new(), Plan::Run, |d| {
                write_stage(d, "one")
            })
            .unwrap();
        let before = std::fs::read(tmp.path().join("01_pseudo_rgb/stage.json")).unwrap();
        let err = runner.run(Stage::PseudoRgb, &2, BTreeMap::new(), Plan::Run, |d| {
            write_stage(d, "half")?;
            anyhow::bail!("boom")
        });
        assert!(err.is_err());
        assert_eq!(
            std::fs::read(tmp.path().join("01_pseudo_rgb/stage.json")).unwrap(),
            before
        );
        assert_eq!(
            std::fs::read_to_string(tmp.path().join("01_pseudo_rgb/a.txt")).unwrap(),
            "one"
        );
    }
}
