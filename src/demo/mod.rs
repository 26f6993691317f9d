//! `sherd demo`: a synthetic artefact through every stage that exists, each result compared with
//! the ground truth the generator knows.
//!
//! Each stage returns [`Check`]s: a measured figure, the bar it must meet and whether it does.

mod stages;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use sherd_synth::{SceneSpec, SyntheticScene};

pub use stages::ground_truth_model;

/// Options of the demo.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    pub output: PathBuf,
    pub seed: u64,
    /// Scene size: `false` is the turntable ring used by default, `true` a tiny scene for tests.
    pub small: bool,
}

/// One measured figure against its bar.
#[derive(Debug, Clone)]
pub struct Check {
    pub stage: &'static str,
    pub what: String,
    pub value: f64,
    pub bar: String,
    pub ok: bool,
}

impl Check {
    pub fn at_most(stage: &'static str, what: impl Into<String>, value: f64, max: f64) -> Self {
        Self {
            stage,
            what: what.into(),
            value,
            bar: format!("<= {max}"),
            ok: value <= max,
        }
    }

    pub fn at_least(stage: &'static str, what: impl Into<String>, value: f64, min: f64) -> Self {
        Self {
            stage,
            what: what.into(),
            value,
            bar: format!(">= {min}"),
            ok: value >= min,
        }
    }
}

/// Timing of one stage.
#[derive(Debug, Clone)]
pub struct StageTime {
    pub stage: &'static str,
    pub seconds: f64,
}

/// Everything the demo measured.
#[derive(Debug, Clone, Default)]
pub struct DemoReport {
    pub checks: Vec<Check>,
    pub times: Vec<StageTime>,
}

impl DemoReport {
    pub fn all_ok(&self) -> bool {
        self.checks.iter().all(|c| c.ok)
    }

    /// A plain-text table of the checks and the stage times.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "{:<9} {:<58} {:>14} {:>12}  ok\n",
            "stage", "measure", "value", "bar"
        ));
        for c in &self.checks {
            s.push_str(&format!(
                "{:<9} {:<58} {:>14.6} {:>12}  {}\n",
                c.stage,
                c.what,
                c.value,
                c.bar,
                if c.ok { "yes" } else { "NO" }
            ));
        }
        s.push_str("\nstage times:\n");
        for t in &self.times {
            s.push_str(&format!("  {:<9} {:>8.2} s\n", t.stage, t.seconds));
        }
        s
    }

    fn timed<T>(
        &mut self,
        stage: &'static str,
        f: impl FnOnce(&mut Vec<Check>) -> anyhow::Result<T>,
    ) -> anyhow::Result<T> {
        let start = Instant::now();
        let out = f(&mut self.checks).with_context(|| format!("demo stage {stage}"))?;
        self.times.push(StageTime {
            stage,
            seconds: start.elapsed().as_secs_f64(),
        });
        Ok(out)
    }
}

/// The scene the demo uses.
pub fn demo_scene_spec(seed: u64, small: bool) -> SceneSpec {
    let mut spec = if small {
        SceneSpec::tiny()
    } else {
        // Two rings of 12 views: enough overlap for matching and SfM, fast on 2 cores.
        let mut s = SceneSpec::turntable_default();
        s.turntable.elevations = 2;
        s.turntable.azimuths = 24;
        s.turntable.min_elevation_deg = 15.0;
        s.turntable.max_elevation_deg = 40.0;
        s
    };
    spec.seed = seed;
    spec
}

/// Runs the demo: builds the scene, writes its ground truth under `output`, runs each stage.
pub fn run(opts: &DemoOptions) -> anyhow::Result<DemoReport> {
    std::fs::create_dir_all(&opts.output)
        .with_context(|| format!("cannot create {}", opts.output.display()))?;
    let mut report = DemoReport::default();
    let spec = demo_scene_spec(opts.seed, opts.small);
    let scene = report.timed("scene", |_| {
        SyntheticScene::generate(&spec).context("synthetic scene generation")
    })?;
    let out: &Path = &opts.output;
    report.timed("truth", |checks| stages::write_truth(&scene, out, checks))?;
    report.timed("raster", |checks| stages::raster(&scene, checks))?;
    report.timed("sift", |checks| stages::sift(&scene, checks))?;
    report.timed("hsi", |checks| stages::hsi(opts.seed, checks))?;
    let sparse = report.timed("sfm", |checks| stages::sfm(&scene, checks))?;
    let sparse_dir = out.join("sparse");
    std::fs::create_dir_all(&sparse_dir)
        .with_context(|| format!("cannot create {}", sparse_dir.display()))?;
    sherd_sfm::model::write_model(&sparse, &sparse_dir, sherd_sfm::model::ModelFormat::Binary)?;
    Ok(report)
}
