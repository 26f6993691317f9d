//! `sherd undistort` (COLMAP image_undistorter) and `sherd masks` (coarse-mesh masks, D5.3 §3.4).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::Args;

#[derive(Args)]
pub struct UndistortArgs {
    /// COLMAP model folder (text or binary) or any model `sherd` reads.
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of the model's (distorted) images.
    #[arg(long)]
    pub images: PathBuf,
    /// Output folder: `images/` and `sparse/` (PINHOLE model) are written in it.
    #[arg(short, long)]
    pub output: PathBuf,
    /// 0: crop to no blank pixels (COLMAP default); 1: keep every input pixel.
    #[arg(long, default_value_t = 0.0, value_parser = super::num::unit, allow_hyphen_values = true)]
    pub blank_pixels: f64,
    #[arg(long, default_value_t = 0.2, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub min_scale: f64,
    #[arg(long, default_value_t = 2.0, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub max_scale: f64,
    /// Larger side of the undistorted images at most this many pixels.
    #[arg(long, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub max_image_size: Option<u32>,
    /// Write the model as text instead of binary.
    #[arg(long)]
    pub text: bool,
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub threads: Option<usize>,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args)]
pub struct MasksArgs {
    /// COLMAP model folder with sparse points.
    #[arg(long)]
    pub model: PathBuf,
    /// Image folder (only checked: each mask has its image's size from the model).
    #[arg(long)]
    pub images: Option<PathBuf>,
    /// Output folder: `<DIR>/<image name>.png`, 255 = object (what `densify --masks` reads).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Crop box x0,y0,z0,x1,y1,z1 in the model frame (default: estimated from the points).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, value_parser = super::num::finite)]
    pub bbox: Option<Vec<f64>>,
    /// Dilation radius in pixels.
    #[arg(long, default_value_t = 20)]
    pub dilate: u32,
    /// Coarse surface: `hull` (default, never loses object pixels) or `poisson`.
    #[arg(long, default_value = "hull")]
    pub surface: String,
    /// Also write the coarse mesh (PLY) here.
    #[arg(long)]
    pub mesh: Option<PathBuf>,
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        // Fails only if a pool exists already; then the existing one is used.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global();
    }
    Ok(())
}

pub fn run_undistort(args: UndistortArgs) -> anyhow::Result<()> {
    set_threads(args.threads)?;
    let start = Instant::now();
    let rec = sherd_sfm::model::read_any(&args.model)?;
    let options = sherd_mvs::UndistortOptions {
        blank_pixels: args.blank_pixels,
        min_scale: args.min_scale,
        max_scale: args.max_scale,
        max_image_size: args.max_image_size,
        model_format: if args.text {
            sherd_sfm::model::ModelFormat::Text
        } else {
            sherd_sfm::model::ModelFormat::Binary
        },
        ..Default::default()
    };
    // Images and model together or nothing: staged, moved into place at the end.
    let staged = sherd_io::StagedDir::create(&args.output)?;
    let summary = sherd_mvs::undistort_folder(&rec, &args.images, staged.path(), &options)
        .map_err(|e| {
            anyhow::anyhow!(
                "undistorting into {}: {}",
                args.output.display(),
                staged.named(&e.to_string())
            )
        })?;
    staged.commit()?;
    let seconds = start.elapsed().as_secs_f64();
    if args.json {
        println!(
            "{}",
            serde_json::json!({"images": summary.images, "cameras": summary.cameras,
                "images_dir": summary.images_dir.display().to_string(),
                "model_dir": summary.model_dir.display().to_string(), "seconds": seconds})
        );
    } else {
        println!(
            "{} images ({} cameras) undistorted in {seconds:.1} s -> {} and {}",
            summary.images,
            summary.cameras,
            summary.images_dir.display(),
            summary.model_dir.display()
        );
    }
    Ok(())
}

pub fn run_masks(args: MasksArgs) -> anyhow::Result<()> {
    use sherd_mvs::masks::{CoarseSurface, MaskOptions};
    set_threads(args.threads)?;
    let start = Instant::now();
    let rec = sherd_sfm::model::read_any(&args.model)?;
    let surface = match args.surface.as_str() {
        "hull" => CoarseSurface::ConvexHull,
        "poisson" => CoarseSurface::Poisson,
        other => anyhow::bail!("--surface {other}: expected hull or poisson"),
    };
    // `num_args = 6` would count the comma-separated list as one value: checked here.
    let bbox = match args.bbox.as_deref() {
        None => None,
        Some(&[x0, y0, z0, x1, y1, z1]) => Some(([x0, y0, z0], [x1, y1, z1])),
        Some(other) => anyhow::bail!(
            "--bbox takes x0,y0,z0,x1,y1,z1 (six numbers), got {} values",
            other.len()
        ),
    };
    if let Some((lo, hi)) = bbox {
        anyhow::ensure!(
            (0..3).all(|i| lo[i] < hi[i]),
            "--bbox: x0,y0,z0 must be below x1,y1,z1 on every axis"
        );
    }
    if let Some(dir) = &args.images {
        for image in rec.registered_images() {
            let path = dir.join(&image.name);
            anyhow::ensure!(
                path.is_file(),
                "{}: image of the model is missing",
                path.display()
            );
        }
    }
    let options = MaskOptions {
        bbox,
        dilate_px: args.dilate,
        surface,
        ..Default::default()
    };
    let result = sherd_mvs::masks::coarse_masks_of_model(&rec, &options)
        .with_context(|| format!("masks of the model {}", args.model.display()))?;
    // All masks or none: staged, moved into place once every one is written.
    let staged = sherd_io::StagedDir::create(&args.output)?;
    let written = sherd_mvs::masks::write_masks(staged.path(), &result.masks)
        .map_err(|e| anyhow::anyhow!(staged.named(&e.to_string())))?;
    staged.commit()?;
    if let Some(path) = &args.mesh {
        sherd_raster::io::ply::write_ply(
            path,
            &result.mesh,
            sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
        )?;
    }
    let coverage: f64 = result
        .masks
        .iter()
        .map(|(_, m)| m.count() as f64 / (m.width as f64 * m.height as f64))
        .sum::<f64>()
        / result.masks.len().max(1) as f64;
    let seconds = start.elapsed().as_secs_f64();
    if args.json {
        println!(
            "{}",
            serde_json::json!({"masks": written, "bbox": [result.bbox.0, result.bbox.1],
                "points_kept": result.points_kept, "points_total": result.points_total,
                "surface": format!("{:?}", result.surface), "mesh_faces": result.mesh.faces.len(),
                "mean_coverage": coverage, "seconds": seconds})
        );
    } else {
        println!(
            "{written} masks ({:.0} % of the pixels on average) from {} of {} sparse points, {:?} mesh of {} faces, in {seconds:.1} s -> {}",
            100.0 * coverage,
            result.points_kept,
            result.points_total,
            result.surface,
            result.mesh.faces.len(),
            args.output.display()
        );
    }
    Ok(())
}
