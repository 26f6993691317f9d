//! `sherd watch`: the sparse model grown while the photos arrive.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clap::Args;
use sherd::pipeline::progress;
use sherd::pipeline::run::{Progress, RunConfig, Stage, StageReport};
use sherd::pipeline::watch::{watch_artefact, WatchOptions};

#[derive(Args)]
pub struct WatchArgs {
    /// Artefact folder; photos are watched in ARTEFACT/images/ (created if missing).
    pub artefact: PathBuf,
    /// Output folder (default ARTEFACT/sherd_out); the watch's own state is in OUT/watch/.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Options instead of the artefact's sherd.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// End the capture after this many photos.
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub until: Option<usize>,
    /// End the capture when no new photo came for this many seconds.
    #[arg(long, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub idle: Option<f64>,
    /// A photo without a NAME.done marker is taken once unchanged this many seconds.
    #[arg(long, default_value_t = 0.5, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub settle: f64,
    /// Seconds between two looks at the folder.
    #[arg(long, default_value_t = 0.2, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub poll: f64,
    /// Stop once the sparse model is finished (stages 01 and 02 of `sherd run`).
    #[arg(long)]
    pub sparse_only: bool,
    /// Print the run's summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// COLMAP's behaviour in the sparse stage, for cross-validation against COLMAP: sets
    /// `[sparse] colmap_compatible = true` on the options (principal point fixed, COLMAP's
    /// mapper thresholds and fixed SIFT threshold).
    #[arg(long)]
    pub colmap_compatible: bool,
}

/// The run's bars plus the control a second Ctrl-C cancels.
struct WatchProgress {
    bars: super::run::Bars,
    control: sherd_io::Control,
}

impl Progress for WatchProgress {
    fn stage_started(&self, artefact: &str, stage: &str) {
        self.bars.stage_started(artefact, stage);
    }
    fn stage_finished(&self, artefact: &str, report: &StageReport) {
        self.bars.stage_finished(artefact, report);
    }
    fn control(&self) -> Option<sherd_io::Control> {
        Some(self.control.clone())
    }
}

pub fn run_watch(args: WatchArgs) -> anyhow::Result<()> {
    let mut config = args.config.as_deref().map(RunConfig::read).transpose()?;
    if args.colmap_compatible {
        // The options watch_artefact would read, with the preset on.
        let mut c = match config.take() {
            Some(c) => c,
            None => {
                let path = args.artefact.join("sherd.toml");
                if path.exists() {
                    RunConfig::read(&path)?
                } else {
                    RunConfig::default()
                }
            }
        };
        c.sparse.colmap_compatible = true;
        config = Some(c);
    }
    let out = args
        .output
        .clone()
        .unwrap_or_else(|| args.artefact.join("sherd_out"));
    let end_capture = Arc::new(AtomicBool::new(false));
    let control = sherd_io::Control::default();
    {
        let (end, control) = (end_capture.clone(), control.clone());
        let presses = AtomicUsize::new(0);
        ctrlc::set_handler(move || {
            if presses.fetch_add(1, Ordering::SeqCst) == 0 {
                progress::line("watch: Ctrl-C: the capture ends; finishing (Ctrl-C again to stop)");
                end.store(true, Ordering::SeqCst);
            } else {
                progress::line("watch: Ctrl-C again: stopping");
                control.cancel();
            }
        })
        .map_err(|e| anyhow::anyhow!("cannot install the Ctrl-C handler: {e}"))?;
    }
    let options = WatchOptions {
        poll: Duration::from_secs_f64(args.poll),
        settle: Duration::from_secs_f64(args.settle),
        until: args.until,
        idle: args.idle.map(Duration::from_secs_f64),
        last_stage: args.sparse_only.then_some(Stage::Sparse),
        end_capture,
    };
    let watch_progress = WatchProgress {
        bars: super::run::Bars::new(),
        control,
    };
    let result = watch_artefact(
        &args.artefact,
        &out,
        config.as_ref(),
        &options,
        &watch_progress,
    );
    watch_progress.bars.finish();
    let outcome = result?;
    let per_photo: Vec<f64> = outcome.photos.iter().map(|(_, t)| t.total()).collect();
    if args.json {
        let mut json = outcome.summary.to_json();
        json["watch"] = serde_json::json!({
            "end": format!("{:?}", outcome.end),
            "photos": outcome.photos.len(),
            "seconds_to_model_after_last_photo": outcome.seconds_to_model_after_last_photo,
            "seconds_per_photo": per_photo,
        });
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        super::run::print_summary(&outcome.summary);
        println!(
            "watch: {} photos; sparse model {:.1} s after the last photo",
            outcome.photos.len(),
            outcome.seconds_to_model_after_last_photo
        );
    }
    Ok(())
}
