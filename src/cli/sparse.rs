//! `sherd sparse` (images in, COLMAP model out) and `sherd sfm` (database in, model out).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use sherd::pipeline::sparse::{
    default_camera, run_sparse, PairStrategy, SparseImage, SparseOptions,
};
use sherd_sfm::model::{write_model, ModelFormat, Reconstruction};

#[derive(Clone, Copy, ValueEnum)]
pub enum PairsArg {
    Exhaustive,
    Sequential,
    Retrieval,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum FormatArg {
    Bin,
    Txt,
}

#[derive(Args)]
pub struct SparseArgs {
    /// Folder of images (JPEG, PNG, TIFF); all share one camera.
    #[arg(long)]
    pub images: PathBuf,
    /// Output folder for the COLMAP model.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Initial focal length in pixels (as from EXIF); treated as known for verification.
    #[arg(long)]
    pub focal: Option<f64>,
    /// Camera model of the initial camera (COLMAP name), with --camera-params.
    #[arg(long, requires = "camera_params")]
    pub camera_model: Option<String>,
    /// Initial camera parameters in COLMAP's order, comma-separated (e.g. fx,fy,cx,cy for PINHOLE).
    #[arg(long, value_delimiter = ',', requires = "camera_model")]
    pub camera_params: Option<Vec<f64>>,
    /// Keep the intrinsics fixed in bundle adjustment (known calibration).
    #[arg(long)]
    pub fix_intrinsics: bool,
    /// Pair selection.
    #[arg(long, value_enum, default_value = "exhaustive")]
    pub pairs: PairsArg,
    /// Neighbours for sequential matching.
    #[arg(long, default_value_t = 10)]
    pub overlap: usize,
    /// Mapper: minimum inliers to register an image (COLMAP: 30).
    #[arg(long, default_value_t = 30)]
    pub abs_pose_min_num_inliers: usize,
    /// Output format.
    #[arg(long, value_enum, default_value = "bin")]
    pub output_type: FormatArg,
}

#[derive(Args)]
pub struct SfmArgs {
    /// COLMAP database with features and verified matches (two_view_geometries).
    #[arg(long)]
    pub database: PathBuf,
    /// Output folder for the COLMAP model.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Mapper: minimum inliers to register an image (COLMAP: 30).
    #[arg(long, default_value_t = 30)]
    pub abs_pose_min_num_inliers: usize,
    #[arg(long, value_enum, default_value = "bin")]
    pub output_type: FormatArg,
}

fn image_paths(dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the image folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension()
                .and_then(|x| x.to_str())
                .map(|x| {
                    matches!(
                        x.to_ascii_lowercase().as_str(),
                        "jpg" | "jpeg" | "png" | "tif" | "tiff"
                    )
                })
                .unwrap_or(false)
        })
        .collect();
    paths.sort();
    if paths.is_empty() {
        anyhow::bail!("{}: no JPEG, PNG or TIFF images", dir.display());
    }
    Ok(paths)
}

fn write(rec: &Reconstruction, dir: &Path, format: FormatArg) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let format = match format {
        FormatArg::Bin => ModelFormat::Binary,
        FormatArg::Txt => ModelFormat::Text,
    };
    write_model(rec, dir, format)?;
    Ok(())
}

fn summary(rec: &Reconstruction) {
    let stats = rec.reprojection_stats();
    println!(
        "registered {}/{} images, {} points, mean track length {:.2}, mean reprojection error {:.3} px",
        rec.num_registered_images(),
        rec.images.len(),
        rec.points3d.len(),
        rec.mean_track_length(),
        stats.mean
    );
}

pub fn run_sparse_cmd(args: SparseArgs) -> anyhow::Result<()> {
    let paths = image_paths(&args.images)?;
    let bar = super::progress(paths.len() as u64, "decoding");
    let mut images = Vec::new();
    for path in &paths {
        // One bad image is reported and skipped; the others go on.
        match sherd_sift::grey::read_grey(path) {
            Ok(grey) => images.push(SparseImage {
                name: path
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                grey,
                own_camera: None,
            }),
            Err(e) => eprintln!("warning: skipping {}: {e}", path.display()),
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let Some(first) = images.first() else {
        anyhow::bail!("{}: no readable image", args.images.display());
    };
    let (w, h) = (first.grey.width as u32, first.grey.height as u32);
    if let Some(bad) = images
        .iter()
        .find(|i| i.grey.width as u32 != w || i.grey.height as u32 != h)
    {
        anyhow::bail!(
            "{}: size {}x{} differs from {}x{}; sherd sparse needs one camera for all images",
            bad.name,
            bad.grey.width,
            bad.grey.height,
            w,
            h
        );
    }
    let mut camera = default_camera(w, h);
    if let (Some(name), Some(params)) = (&args.camera_model, &args.camera_params) {
        let model = sherd_raster::CameraModelId::from_name(name)
            .with_context(|| format!("unknown camera model {name}"))?;
        camera = sherd_raster::Camera::new(model, w, h, params.clone())?;
        camera.validate()?;
    }
    if let Some(f) = args.focal {
        camera.params[0] = f;
    }
    let known = args.focal.is_some() || args.camera_params.is_some();
    let opts = SparseOptions {
        pairs: match args.pairs {
            PairsArg::Exhaustive => PairStrategy::Exhaustive,
            PairsArg::Sequential => PairStrategy::Sequential {
                overlap: args.overlap,
            },
            PairsArg::Retrieval => PairStrategy::Retrieval(Default::default()),
        },
        calibrated: known,
        mapper: sherd_sfm::mapper::MapperOptions {
            abs_pose_min_num_inliers: args.abs_pose_min_num_inliers,
            ba_refine_focal_length: !args.fix_intrinsics,
            ba_refine_extra_params: !args.fix_intrinsics,
            ..Default::default()
        },
        ..Default::default()
    };
    let result = run_sparse(&images, &camera, &opts)?;
    write(&result.reconstruction, &args.output, args.output_type)?;
    summary(&result.reconstruction);
    let t = result.timings;
    println!(
        "stages: extraction {:.2} s, matching {:.2} s ({} pairs), verification {:.2} s ({} verified), mapping {:.2} s",
        t.extraction, t.matching, result.num_matched_pairs, t.verification, result.num_verified_pairs, t.mapping
    );
    println!("model written to {}", args.output.display());
    Ok(())
}

pub fn run_sfm_cmd(args: SfmArgs) -> anyhow::Result<()> {
    let db = sherd_sfm::database::Database::open_read_only(&args.database)?;
    let input = sherd_sfm::mapper::input_from_database(&db)?;
    let options = sherd_sfm::mapper::MapperOptions {
        abs_pose_min_num_inliers: args.abs_pose_min_num_inliers,
        ..Default::default()
    };
    let result = sherd_sfm::mapper::run_mapper(&input, &options)?;
    write(&result.reconstruction, &args.output, args.output_type)?;
    summary(&result.reconstruction);
    println!("model written to {}", args.output.display());
    Ok(())
}
