//! `sherd refine-mesh`: photometric refinement of a mesh from the model's photos.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use sherd_mvs::refine::{refine_mesh_controlled, RefineOptions};

#[derive(Args)]
pub struct RefineArgs {
    /// Mesh to refine (.ply, .obj, .gltf or .glb), in the model's frame.
    #[arg(long)]
    pub mesh: PathBuf,
    /// COLMAP model folder (undistorted PINHOLE model, text or binary).
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of the model's images.
    #[arg(long)]
    pub images: PathBuf,
    /// Folder of per-image masks (`<image name>.png`, as `sherd masks` writes them).
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// Output mesh: .ply (binary), .obj or .glb.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Image scales, coarse to fine (each half the next; the last is the working size).
    #[arg(long, default_value_t = 1)]
    pub scales: u32,
    /// Iterations per scale.
    #[arg(long, default_value_t = 2)]
    pub iterations: u32,
    /// Taubin smoothing weight after each iteration (0: none).
    #[arg(long, default_value_t = 0.3, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub smoothness: f64,
    /// Images at 1/2^LEVEL of their size.
    #[arg(long, default_value_t = 0)]
    pub resolution_level: u32,
    /// All working images together at most this many megapixels (0: no limit).
    #[arg(long, default_value_t = 200.0, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub max_megapixels: f64,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub threads: Option<usize>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

pub fn run_refine(args: RefineArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let options = RefineOptions {
        scales: args.scales,
        iterations: args.iterations,
        smoothness: args.smoothness,
        resolution_level: args.resolution_level,
        max_megapixels: args.max_megapixels,
        ..RefineOptions::default()
    };
    options.validate()?;
    let pool = {
        let mut builder = rayon::ThreadPoolBuilder::new();
        if let Some(n) = args.threads {
            builder = builder.num_threads(n);
        }
        builder.build().context("creating the thread pool")?
    };
    let mesh = sherd_raster::io::read_mesh(&args.mesh)?;
    let scene = sherd_mvs::read_scene(&args.model)
        .with_context(|| format!("--model {}", args.model.display()))?;
    let (refined, report) = pool.install(|| -> anyhow::Result<_> {
        let source = sherd_mvs::FolderImages::for_refine(
            &scene,
            &args.images,
            args.masks.as_deref(),
            &options,
        );
        refine_mesh_controlled(
            &mesh,
            &scene,
            &source,
            &options,
            &sherd_io::Control::default(),
        )
        .with_context(|| format!("refining {}", args.mesh.display()))
    })?;
    if let Some(note) = &report.note {
        eprintln!("note: {note}");
    }
    if let Some(parent) = args.output.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    sherd_raster::io::write_mesh(&args.output, &refined)?;
    let seconds = start.elapsed().as_secs_f64();
    let first = report.iterations.first();
    let last = report.iterations.last();
    if args.json {
        let iterations: Vec<serde_json::Value> = report
            .iterations
            .iter()
            .map(|i| {
                serde_json::json!({
                    "level": i.level,
                    "scored_vertices": i.scored_vertices,
                    "confident_vertices": i.confident_vertices,
                    "mean_score": i.mean_score,
                    "mean_move": i.mean_move,
                })
            })
            .collect();
        let summary = serde_json::json!({
            "vertices": refined.num_vertices(),
            "faces": refined.num_faces(),
            "iterations": iterations,
            "image_bytes": report.image_bytes,
            "note": report.note,
            "seconds": {
                "total": seconds,
                "load": report.load_time.as_secs_f64(),
                "visibility": report.visibility_time.as_secs_f64(),
                "search": report.search_time.as_secs_f64(),
            },
            "output": args.output.display().to_string(),
        });
        println!("{summary}");
    } else {
        println!(
            "{} vertices, {} iterations, mean NCC {:.3} -> {:.3} (at the last scale's start: {:.3}), \
             images {:.0} MB, {seconds:.1} s (load {:.1}, visibility {:.1}, search {:.1}) -> {}",
            refined.num_vertices(),
            report.iterations.len(),
            first.map_or(f64::NAN, |i| i.mean_score),
            last.map_or(f64::NAN, |i| i.mean_score),
            report
                .iterations
                .iter()
                .find(|i| i.level == 0)
                .map_or(f64::NAN, |i| i.mean_score),
            report.image_bytes as f64 / 1e6,
            report.load_time.as_secs_f64(),
            report.visibility_time.as_secs_f64(),
            report.search_time.as_secs_f64(),
            args.output.display()
        );
    }
    Ok(())
}
