//! `sherd run`: an artefact folder through every stage, each in its own resumable folder.
//!
//! ```text
//! OUT/01_pseudo_rgb   HSI pseudo-RGB image (skipped without HSI)
//! OUT/02_sparse       features, matching, SfM (photos + the HSI image as its own camera)
//! OUT/03_undistort    PINHOLE images and model (skipped when the model is already pinhole)
//! OUT/04_masks        bounding-box crop, coarse mesh, per-image masks
//! OUT/05_densify      PatchMatch + fusion: fused.ply
//! OUT/06_mesh         mesh.ply
//! OUT/07_texture      textured.glb
//! OUT/08_hsi_camera   HSI camera (re-registered through the mesh) as COLMAP text files + JSON,
//!                     HSI band projected on the mesh
//! OUT/09_clustering   HSI cluster labels, in the artefact mask (hsi/mask.png, else the mesh's
//!                     silhouette in the HSI camera, else a spectral background model)
//! OUT/10_targets      pXRF and Raman targets
//! OUT/11_enriched     enriched.glb: textured mesh, HSI layers, HSI camera, targets
//! OUT/12_report       report.html and its pictures
//! ```
//! Each folder has a `stage.json`; see [`stage`] for the resume rules.

pub mod artefact;
pub mod batch;
pub mod config;
mod enriched;
pub mod hsi_mask;
pub mod hsi_patch;
pub mod hsi_register;
mod hsi_stages;
pub mod mvs_stages;
pub mod projection;
mod report_stage;
mod sfm_stages;
pub mod stage;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

pub use artefact::{Artefact, BoundingBox, HsiInput};
pub use batch::{run_batch, BatchItem};
pub use config::RunConfig;
pub use hsi_stages::{open_cube, Cube};
pub use sfm_stages::{hsi_sparse_image, initial_camera_for, sparse_options, HSI_IMAGE_NAME};
pub use stage::{Stage, StageReport, StageStatus};

use stage::StageRunner;

/// The stage folders in order ([`Stage::folder_name`] of [`Stage::ALL`]).
pub const STAGES: [&str; 12] = {
    let mut names = [""; 12];
    let mut i = 0;
    while i < names.len() {
        names[i] = Stage::ALL[i].folder_name();
        i += 1;
    }
    names
};

/// What a run produced: per-stage status and time, and the paths of the main outputs.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// The artefact's name.
    pub artefact: String,
    /// The output folder the stage folders are in.
    pub out_dir: PathBuf,
    /// One report per stage reached (done, reused or skipped), in stage order.
    pub stages: Vec<StageReport>,
    /// Wall-clock time of the whole run, in seconds.
    pub seconds: f64,
    /// COLMAP model (binary) of the photos and the HSI image.
    pub model_dir: Option<PathBuf>,
    /// The HSI camera: a COLMAP text model folder (cameras.txt, images.txt, points3D.txt).
    pub hsi_camera_dir: Option<PathBuf>,
    /// The fused dense point cloud (`fused.ply`).
    pub fused_cloud: Option<PathBuf>,
    /// The mesh (`mesh.ply`).
    pub mesh: Option<PathBuf>,
    /// The textured mesh (`textured.glb`).
    pub textured_glb: Option<PathBuf>,
    /// 16-bit cluster label image (cube orientation).
    pub label_image: Option<PathBuf>,
    /// The pXRF and Raman target JSON files.
    pub target_jsons: Vec<PathBuf>,
    /// The enriched model: textured mesh, HSI layers and camera, targets.
    pub enriched_glb: Option<PathBuf>,
    /// The HTML report (`report.html`).
    pub report_html: Option<PathBuf>,
}

impl RunSummary {
    /// The summary as `sherd run --json` prints it (stages with status, seconds and notes;
    /// the output paths).
    pub fn to_json(&self) -> serde_json::Value {
        let s = self;
        let p = |p: &Option<PathBuf>| p.as_ref().map(|p| p.display().to_string());
        serde_json::json!({
            "artefact": s.artefact,
            "output": s.out_dir.display().to_string(),
            "seconds": s.seconds,
            "stages": s.stages.iter().map(|st| serde_json::json!({
                "stage": st.name, "status": st.status.label(), "seconds": st.seconds,
                "work_seconds": st.work_seconds, "notes": st.notes,
            })).collect::<Vec<_>>(),
            "model": p(&s.model_dir),
            "hsi_camera": p(&s.hsi_camera_dir),
            "fused_cloud": p(&s.fused_cloud),
            "mesh": p(&s.mesh),
            "textured_glb": p(&s.textured_glb),
            "labels": p(&s.label_image),
            "targets": s.target_jsons.iter().map(|t| t.display().to_string()).collect::<Vec<_>>(),
            "report": p(&s.report_html),
        })
    }

    /// The stage timing table printed at the end of `sherd run`.
    pub fn table(&self) -> String {
        let mut s = format!("{:<15} {:>9} {:>9}  status\n", "stage", "this run", "work");
        for st in &self.stages {
            s.push_str(&format!(
                "{:<15} {:>8.2}s {:>8.2}s  {}\n",
                st.name,
                st.seconds,
                st.work_seconds,
                st.status.label()
            ));
        }
        s.push_str(&format!("{:<15} {:>8.2}s\n", "total", self.seconds));
        s
    }

    /// The report of a stage, by folder name (`02_sparse`) or bare name (`sparse`).
    pub fn stage(&self, name: &str) -> Option<&StageReport> {
        self.stages
            .iter()
            .find(|s| s.name == name || stage::stage_name(&s.name) == name)
    }
}

/// Reports progress of a run (the CLI draws bars; the library prints nothing).
pub trait Progress: Sync {
    /// Called when a stage (folder name) of the artefact starts.
    fn stage_started(&self, _artefact: &str, _stage: &str) {}
    /// Called when a stage of the artefact has finished, with its report.
    fn stage_finished(&self, _artefact: &str, _report: &StageReport) {}
    /// The control the stages report their steps to and stop through (the sparse chain and
    /// densification check it between units of work, the runner before each stage); a
    /// cancelled run fails as any failed stage does, its stage retired.
    fn control(&self) -> Option<sherd_io::Control> {
        None
    }
}

/// Where the sparse stage's model comes from when it is not computed from scratch: `sherd
/// watch` hands over the model it grew while the photos arrived. Called with what the batch
/// chain would get (the photos by name and the HSI image with its own camera, the initial
/// camera, the options from sherd.toml).
pub trait SparseSource: Sync {
    /// The sparse chain's result for these images.
    fn sparse(
        &self,
        images: &[crate::pipeline::sparse::SparseImage],
        camera: &sherd_raster::Camera,
        opts: &crate::pipeline::sparse::SparseOptions,
        control: &sherd_io::Control,
    ) -> anyhow::Result<crate::pipeline::sparse::SparseResult>;
}

/// No progress output.
pub struct Quiet;
impl Progress for Quiet {}

/// Runs every stage on an artefact folder into `out_dir` (resuming what is already done).
pub fn run_artefact(
    artefact_dir: &Path,
    out_dir: &Path,
    config: &RunConfig,
) -> anyhow::Result<RunSummary> {
    run_artefact_with(artefact_dir, out_dir, Some(config), &Quiet)
}

/// As [`run_artefact`]; `config` `None` reads the artefact's `sherd.toml` (or the defaults).
pub fn run_artefact_with(
    artefact_dir: &Path,
    out_dir: &Path,
    config: Option<&RunConfig>,
    progress: &dyn Progress,
) -> anyhow::Result<RunSummary> {
    run_artefact_using(artefact_dir, out_dir, config, progress, None, None)
}

/// As [`run_artefact_with`], with the sparse stage's model from `sparse` (when given) and
/// stopping after the stage `last_stage` (`None`: all stages).
pub fn run_artefact_using(
    artefact_dir: &Path,
    out_dir: &Path,
    config: Option<&RunConfig>,
    progress: &dyn Progress,
    sparse: Option<&dyn SparseSource>,
    last_stage: Option<Stage>,
) -> anyhow::Result<RunSummary> {
    let stages = match last_stage {
        None => &Stage::ALL[..],
        Some(last) => &Stage::ALL[..=last as usize],
    };
    let start = Instant::now();
    let artefact = Artefact::discover(artefact_dir, config)?;
    artefact.config.validate()?;
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create the output folder {}", out_dir.display()))?;
    let runner = StageRunner {
        out_dir: out_dir.to_path_buf(),
        fail_stage: artefact.config.fail_stage.clone(),
    };
    let threads = artefact.config.run.threads;
    let mut summary = RunSummary {
        artefact: artefact.name.clone(),
        out_dir: out_dir.to_path_buf(),
        ..Default::default()
    };
    let body = |summary: &mut RunSummary| -> anyhow::Result<()> {
        let ctx = Ctx {
            artefact: &artefact,
            runner: &runner,
            control: progress.control().unwrap_or_default(),
            sparse_source: sparse,
        };
        for (i, &name) in stages.iter().enumerate() {
            progress.stage_started(&artefact.name, name.folder_name());
            let report = ctx
                .control
                .check()
                .map_err(anyhow::Error::from)
                .and_then(|()| ctx.run_stage(name, summary))
                .map_err(|e| {
                    // The failed stage's and later stages' folders are from an earlier run: move
                    // them aside so nothing in OUT looks current that this run did not make.
                    let retired = match runner.retire(&Stage::ALL[i..]) {
                        Ok(moved) if !moved.is_empty() => format!(
                            "; the earlier outputs of {} were moved to {}",
                            moved.join(", "),
                            out_dir.join(stage::RETIRED_DIR).display()
                        ),
                        Ok(_) => String::new(),
                        Err(r) => format!("; moving the later stages aside also failed: {r:#}"),
                    };
                    e.context(format!(
                        "stage {name} of {} failed; the stages before it are kept in {}{retired}. \
                     Fix the problem and run `sherd run {} -o {}` again to resume from {name}",
                        artefact.name,
                        out_dir.display(),
                        artefact_dir.display(),
                        out_dir.display()
                    ))
                })?;
            progress.stage_finished(&artefact.name, &report);
            summary.stages.push(report);
            summary.seconds = start.elapsed().as_secs_f64();
        }
        Ok(())
    };
    if threads > 0 {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .with_context(|| format!("cannot start {threads} worker threads"))?;
        pool.install(|| body(&mut summary))?;
    } else {
        body(&mut summary)?;
    }
    summary.seconds = start.elapsed().as_secs_f64();
    Ok(summary)
}

/// What every stage needs.
pub(crate) struct Ctx<'a> {
    pub artefact: &'a Artefact,
    pub runner: &'a StageRunner,
    /// Progress events and cancellation ([`Progress::control`]).
    pub control: sherd_io::Control,
    /// The sparse model's source instead of the sparse chain ([`SparseSource`]).
    pub sparse_source: Option<&'a dyn SparseSource>,
}

impl Ctx<'_> {
    pub fn config(&self) -> &RunConfig {
        &self.artefact.config
    }

    /// The committed folder of a stage when it produced `rel` (a done or reused stage).
    pub fn output(&self, stage: Stage, rel: &str) -> Option<PathBuf> {
        let record = self.runner.record(stage)?;
        record
            .outputs
            .contains_key(rel)
            .then(|| self.runner.folder(stage).join(rel))
    }

    fn run_stage(&self, name: Stage, summary: &mut RunSummary) -> anyhow::Result<StageReport> {
        let report = match name {
            Stage::PseudoRgb => hsi_stages::pseudo_rgb(self)?,
            Stage::Sparse => sfm_stages::sparse(self)?,
            Stage::Undistort => sfm_stages::undistort(self)?,
            Stage::Masks => mvs_stages::masks(self)?,
            Stage::Densify => mvs_stages::densify(self)?,
            Stage::Mesh => mvs_stages::mesh(self)?,
            Stage::Texture => mvs_stages::texture(self)?,
            Stage::HsiCamera => hsi_stages::hsi_camera(self)?,
            Stage::Clustering => hsi_stages::clustering(self)?,
            Stage::Targets => hsi_stages::targets(self)?,
            Stage::Enriched => enriched::enriched(self, &summary.target_jsons)?,
            Stage::Report => report_stage::report_stage(self, summary)?,
        };
        let done = matches!(report.status, StageStatus::Done | StageStatus::Reused);
        if done {
            self.collect_outputs(name, summary);
        }
        Ok(report)
    }

    /// Fills the summary's output paths from a finished stage.
    fn collect_outputs(&self, name: Stage, summary: &mut RunSummary) {
        match name {
            Stage::Sparse => summary.model_dir = self.model_dir(),
            Stage::Densify => summary.fused_cloud = self.output(name, "fused.ply"),
            Stage::Mesh => summary.mesh = self.output(name, "mesh.ply"),
            Stage::Texture => summary.textured_glb = self.output(name, "textured.glb"),
            Stage::Clustering => summary.label_image = self.output(name, "labels.png"),
            Stage::HsiCamera => {
                summary.hsi_camera_dir = self
                    .output(name, "colmap/cameras.txt")
                    .and_then(|p| p.parent().map(Path::to_path_buf))
            }
            Stage::Targets => {
                if let Some(record) = self.runner.record(name) {
                    summary.target_jsons = record
                        .outputs
                        .keys()
                        .filter(|k| k.ends_with(".json"))
                        .map(|k| self.runner.folder(name).join(k))
                        .collect();
                }
            }
            Stage::Enriched => summary.enriched_glb = self.output(name, "enriched.glb"),
            Stage::Report => summary.report_html = self.output(name, "report.html"),
            Stage::PseudoRgb | Stage::Undistort | Stage::Masks => {}
        }
    }

    /// The sparse model folder (binary), when the sparse stage is done.
    pub fn model_dir(&self) -> Option<PathBuf> {
        self.output(Stage::Sparse, "model/images.bin")
            .and_then(|p| p.parent().map(Path::to_path_buf))
    }
}
