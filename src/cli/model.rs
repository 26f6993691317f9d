//! `sherd model` subcommands: info, convert, compare.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::{Args, Subcommand, ValueEnum};
use sherd_sfm::model::{
    compare, read_any, write_model, CompareOptions, ErrorSummary, ModelFormat, Reconstruction,
};

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Summary of a model: counts, track lengths, reprojection error, camera extent.
    Info(InfoArgs),
    /// Convert a model between COLMAP text and binary (or write ground truth as COLMAP).
    Convert(ConvertArgs),
    /// Align model B to model A by image name and report pose errors.
    Compare(CompareArgs),
}

#[derive(Args)]
pub struct InfoArgs {
    /// A COLMAP model folder (text or binary), a Middlebury *_par.txt or a folder of
    /// Strecha .camera files.
    pub model: PathBuf,
    /// Print a JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum OutputType {
    Txt,
    Bin,
}

#[derive(Args)]
pub struct ConvertArgs {
    /// Input model (as for `info`).
    pub input: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    pub output: PathBuf,
    #[arg(long, value_enum)]
    pub output_type: OutputType,
}

#[derive(Args)]
pub struct CompareArgs {
    /// Reference model (as for `info`); errors are in its units.
    pub a: PathBuf,
    /// Model aligned onto the reference.
    pub b: PathBuf,
    /// Fit the alignment with LO-RANSAC over camera centres (robust to wrong cameras).
    #[arg(long)]
    pub robust: bool,
    /// Inlier threshold of --robust, as a fraction of the reference extent.
    #[arg(long, default_value_t = 0.01, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub inlier_threshold: f64,
    /// Print a JSON report instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(cmd: ModelCommand) -> anyhow::Result<()> {
    match cmd {
        ModelCommand::Info(a) => info(&a),
        ModelCommand::Convert(a) => convert(&a),
        ModelCommand::Compare(a) => run_compare(&a),
    }
}

fn load(path: &Path) -> anyhow::Result<Reconstruction> {
    read_any(path).with_context(|| format!("cannot read model {}", path.display()))
}

fn info(args: &InfoArgs) -> anyhow::Result<()> {
    let rec = load(&args.model)?;
    let mut summary = sherd::report::model_json::info_json(&rec);
    summary["model"] = args.model.display().to_string().into();
    summary["camera_models"] = rec
        .cameras
        .values()
        .map(|c| {
            serde_json::json!({
                "id": c.id.0, "model": c.camera.model.name(),
                "width": c.camera.width, "height": c.camera.height, "params": c.camera.params,
            })
        })
        .collect::<Vec<_>>()
        .into();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    // The summary has them already: recomputing would traverse every observation again.
    let reproj = &summary["reprojection_error_recomputed_px"];
    println!("Model: {}", args.model.display());
    println!("Cameras: {}", rec.cameras.len());
    for c in rec.cameras.values().take(5) {
        println!(
            "  {} {} {}x{} {:?}",
            c.id,
            c.camera.model.name(),
            c.camera.width,
            c.camera.height,
            c.camera.params
        );
    }
    println!("Images: {}", rec.images.len());
    println!("Registered images: {}", rec.num_registered_images());
    println!("Points: {}", rec.points3d.len());
    println!("Observations: {}", rec.num_observations());
    println!("Mean track length: {:.6}", rec.mean_track_length());
    println!(
        "Mean observations per image: {:.6}",
        rec.mean_observations_per_registered_image()
    );
    println!(
        "Mean reprojection error: {:.6}px (stored), {:.6}px (recomputed over {} observations)",
        rec.mean_stored_reprojection_error(),
        reproj["mean"].as_f64().unwrap_or(f64::NAN),
        reproj["num_observations"].as_u64().unwrap_or(0)
    );
    println!("Camera extent: {:.6}", rec.camera_extent());
    if !rec.rigs.is_empty() {
        println!("Rigs: {}, frames: {}", rec.rigs.len(), rec.frames.len());
    }
    Ok(())
}

fn convert(args: &ConvertArgs) -> anyhow::Result<()> {
    let rec = load(&args.input)?;
    let format = match args.output_type {
        OutputType::Txt => ModelFormat::Text,
        OutputType::Bin => ModelFormat::Binary,
    };
    write_model(&rec, &args.output, format)
        .with_context(|| format!("cannot write model {}", args.output.display()))?;
    tracing::info!(
        "wrote {} images and {} points to {}",
        rec.num_registered_images(),
        rec.points3d.len(),
        args.output.display()
    );
    Ok(())
}

fn run_compare(args: &CompareArgs) -> anyhow::Result<()> {
    let a = load(&args.a)?;
    let b = load(&args.b)?;
    let options = CompareOptions {
        robust: args.robust,
        inlier_threshold_rel: args.inlier_threshold,
        ..CompareOptions::default()
    };
    let c = compare(&a, &b, &options)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&sherd::report::model_json::comparison_json(
                Some(&args.a),
                Some(&args.b),
                &c
            ))?
        );
        return Ok(());
    }
    println!("Reference (A): {}", args.a.display());
    println!("Other (B):     {}", args.b.display());
    println!(
        "Registered: A {}/{}, B {}/{}, common {}",
        c.registered_reference,
        c.num_images_reference,
        c.registered_other,
        c.num_images_other,
        c.common
    );
    if !c.missing.is_empty() {
        println!("Missing in B: {}", c.missing.join(", "));
    }
    if !c.extra.is_empty() {
        println!("Only in B: {}", c.extra.join(", "));
    }
    println!(
        "Reference extent (max centre distance): {:.6}, radius: {:.6}",
        c.reference_extent, c.reference_radius
    );
    println!(
        "Alignment: scale {:.9}, residual rms {:.6e}",
        c.alignment.scale, c.residual_rms
    );
    let line = |name: &str, s: &ErrorSummary| {
        println!(
            "{name:<32} mean {:.4e}  median {:.4e}  max {:.4e}",
            s.mean, s.median, s.max
        );
    };
    line("Centre error:", &c.centre_error);
    line("Centre error / extent:", &c.centre_error_rel_extent);
    line("Centre error / radius:", &c.centre_error_rel_radius);
    line("Rotation error (deg):", &c.rotation_error_deg);
    println!(
        "Mean reprojection error: A {:.4} px, B {:.4} px (stored); A {:.4} px, B {:.4} px (recomputed)",
        c.mean_stored_reprojection_error_reference,
        c.mean_stored_reprojection_error_other,
        c.reprojection_reference.mean,
        c.reprojection_other.mean
    );
    Ok(())
}
