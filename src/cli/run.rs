//! `sherd run`, `sherd dense` and `sherd config`.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};
use sherd::pipeline::progress;
use sherd::pipeline::run::{
    batch::batch_plan, batch::run_batch_adjusted, mvs_stages, run_artefact_using, Progress,
    RunConfig, RunSummary, Stage, StageReport, STAGES,
};

#[derive(Args)]
pub struct DenseArgs {
    /// COLMAP model folder (undistorted PINHOLE model, text or binary).
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of the model's images.
    #[arg(long)]
    pub images: PathBuf,
    /// Output folder: fused.ply, mesh.ply, textured.glb.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Options file (the [densify], [mesh] and [texture] sections of sherd.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
}

#[derive(Args)]
pub struct RunArgs {
    /// Artefact folder(s): photos in images/ (or the folder), optional hsi/, sherd.toml,
    /// bbox.json, robot.json.
    #[arg(required = true)]
    pub artefacts: Vec<PathBuf>,
    /// Output folder (default ARTEFACT/sherd_out). With several artefacts: one sub-folder per
    /// artefact, named after it.
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Options for every artefact instead of each one's sherd.toml.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Artefacts processed at the same time; the threads (--threads or all cores) are shared.
    #[arg(long, default_value_t = 1, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub jobs: usize,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Stop after this stage (a stage folder name, e.g. 02_sparse); a later run resumes.
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(STAGES))]
    pub last_stage: Option<String>,
    /// COLMAP's behaviour in the sparse stage, for cross-validation against COLMAP: sets
    /// `[sparse] colmap_compatible = true` on every artefact's options (principal point fixed,
    /// COLMAP's mapper thresholds and fixed SIFT threshold).
    #[arg(long)]
    pub colmap_compatible: bool,
    /// Make the named stage fail after its work (for resume tests; also SHERD_FAIL_STAGE).
    #[arg(long, hide = true)]
    pub fail_stage: Option<String>,
}

#[derive(Subcommand)]
pub enum ConfigCommand {
    /// Print the default sherd.toml (also `sherd config --print-defaults`).
    #[command(long_flag = "print-defaults")]
    PrintDefaults,
    /// Check a sherd.toml and print it with every default filled in.
    Check { file: PathBuf },
}

/// One bar per artefact, advancing a step per stage; and a progress line per stage start and
/// end (above the bars on a terminal, plain stderr lines when piped).
pub(crate) struct Bars {
    bars: Mutex<HashMap<String, indicatif::ProgressBar>>,
    multi: indicatif::MultiProgress,
}

impl Bars {
    pub(crate) fn new() -> Self {
        let multi = indicatif::MultiProgress::new();
        super::install_progress_sink(&multi);
        Self {
            bars: Mutex::new(HashMap::new()),
            multi,
        }
    }

    fn with_bar(&self, artefact: &str, f: impl FnOnce(&indicatif::ProgressBar)) {
        if let Ok(mut bars) = self.bars.lock() {
            let bar = bars.entry(artefact.to_string()).or_insert_with(|| {
                let bar = super::progress(STAGES.len() as u64, artefact);
                self.multi.add(bar)
            });
            f(bar);
        }
    }

    pub(crate) fn finish(&self) {
        if let Ok(bars) = self.bars.lock() {
            for bar in bars.values() {
                bar.finish_and_clear();
            }
        }
    }
}

impl Progress for Bars {
    fn stage_started(&self, artefact: &str, stage: &str) {
        progress::line(&format!("{artefact}: {stage} started"));
        self.with_bar(artefact, |b| b.set_message(format!("{artefact}: {stage}")));
    }
    fn stage_finished(&self, artefact: &str, report: &StageReport) {
        progress::line(&format!(
            "{artefact}: {} {} in {:.1} s",
            report.name,
            report.status.label(),
            report.seconds
        ));
        self.with_bar(artefact, |b| b.inc(1));
    }
}

pub(crate) fn print_summary(s: &RunSummary) {
    println!("{} -> {}", s.artefact, s.out_dir.display());
    print!("{}", s.table());
    if let Some(r) = &s.report_html {
        println!("report: {}", r.display());
    }
}

pub fn run_run(args: RunArgs) -> anyhow::Result<()> {
    let mut config = args.config.as_deref().map(RunConfig::read).transpose()?;
    let fail_stage = args
        .fail_stage
        .clone()
        .or_else(|| std::env::var("SHERD_FAIL_STAGE").ok());
    if fail_stage.is_some() {
        // The hook lives in the config; without --config use each artefact's own file.
        let mut c = match config.take() {
            Some(c) => c,
            None if args.artefacts.len() == 1 => {
                sherd::pipeline::run::Artefact::discover(&args.artefacts[0], None)?.config
            }
            None => anyhow::bail!("--fail-stage with several artefacts needs --config"),
        };
        c.fail_stage = fail_stage;
        config = Some(c);
    }
    // Command-line settings on top of each artefact's options.
    let adjust = |c: &mut RunConfig| {
        if args.colmap_compatible {
            c.sparse.colmap_compatible = true;
        }
    };
    if let Some(c) = &mut config {
        adjust(c);
    }
    let bars = Bars::new();
    if args.artefacts.len() == 1 {
        let dir = &args.artefacts[0];
        if config.is_none() && args.colmap_compatible {
            let mut c = sherd::pipeline::run::Artefact::discover(dir, None)?.config;
            adjust(&mut c);
            config = Some(c);
        }
        let out = args.output.clone().unwrap_or_else(|| dir.join("sherd_out"));
        let result = run_artefact_using(
            dir,
            &out,
            config.as_ref(),
            &bars,
            None,
            // The parser admits only the folder names of STAGES.
            args.last_stage.as_deref().and_then(Stage::parse),
        );
        bars.finish();
        let summary = result?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&summary.to_json())?);
        } else {
            print_summary(&summary);
        }
        return Ok(());
    }
    if args.last_stage.is_some() {
        anyhow::bail!("--last-stage takes one artefact");
    }
    let threads = rayon::current_num_threads();
    let pairs = batch_plan(&args.artefacts, args.output.as_deref())?;
    let items = run_batch_adjusted(&pairs, config.as_ref(), &adjust, args.jobs, threads, &bars);
    bars.finish();
    let mut failed = 0;
    let mut json = Vec::new();
    for item in &items {
        match &item.result {
            Ok(s) => {
                if args.json {
                    json.push(s.to_json());
                } else {
                    print_summary(s);
                    println!();
                }
            }
            Err(e) => {
                failed += 1;
                eprintln!("error: {}: {e:#}", item.artefact_dir.display());
                json.push(
                    serde_json::json!({"artefact": item.artefact_dir.display().to_string(),
                    "output": item.out_dir.display().to_string(), "error": format!("{e:#}")}),
                );
            }
        }
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    }
    if failed > 0 {
        anyhow::bail!("{failed} of {} artefacts failed", items.len());
    }
    Ok(())
}

pub fn run_dense(args: DenseArgs) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(p) => RunConfig::read(p)?,
        None => RunConfig::default(),
    };
    let start = Instant::now();
    std::fs::create_dir_all(&args.output)
        .with_context(|| format!("cannot create {}", args.output.display()))?;
    let scene = sherd_mvs::read_scene(&args.model)?;
    let options = mvs_stages::densify_options(&config.densify);
    let source = sherd_mvs::FolderImages::for_densify(&scene, &args.images, None, &options);
    let dense = sherd_mvs::densify_from(
        &scene,
        &source,
        &options,
        &args.output.join(".densify-scratch"),
        &sherd::pipeline::progress::StageProgress::new("densify"),
    )?;
    let cloud_path = args.output.join("fused.ply");
    sherd_raster::io::ply::write_point_cloud_ply(
        &cloud_path,
        &dense.cloud,
        sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
    )?;
    println!(
        "densify: {} points from {} views in {:.1} s -> {}",
        dense.cloud.len(),
        dense.views.len(),
        start.elapsed().as_secs_f64(),
        cloud_path.display()
    );
    if config.mesh.skip {
        return Ok(());
    }
    let t = Instant::now();
    let mut cloud = dense.cloud;
    let (mesh, notes) = mvs_stages::mesh_cloud(
        &mut cloud,
        &config.mesh,
        &mvs_stages::camera_centres(&scene),
        &sherd_io::Control::default(),
    )?;
    let mesh_path = args.output.join("mesh.ply");
    sherd_raster::io::write_mesh(&mesh_path, &mesh)?;
    println!(
        "mesh: {notes} in {:.1} s -> {}",
        t.elapsed().as_secs_f64(),
        mesh_path.display()
    );
    if config.texture.skip {
        return Ok(());
    }
    let t = Instant::now();
    let (textured, notes) = mvs_stages::texture_with(
        &mesh,
        &scene,
        &args.images,
        &config.texture,
        &sherd_io::Control::default(),
    )?;
    let glb = args.output.join("textured.glb");
    sherd_raster::io::write_glb(&glb, &textured, &sherd_raster::io::GlbOptions::default())?;
    println!(
        "texture: {notes} in {:.1} s -> {}",
        t.elapsed().as_secs_f64(),
        glb.display()
    );
    println!("total {:.1} s", start.elapsed().as_secs_f64());
    Ok(())
}

pub fn run_config(c: ConfigCommand) -> anyhow::Result<()> {
    match c {
        ConfigCommand::PrintDefaults => print!("{}", RunConfig::defaults_toml()),
        ConfigCommand::Check { file } => {
            let config = RunConfig::read(&file)?;
            print!(
                "{}",
                toml::to_string(&config).context("encoding the configuration")?
            );
        }
    }
    Ok(())
}
