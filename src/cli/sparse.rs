//! `sherd sparse` (images in, COLMAP model out) and `sherd sfm` (database in, model out).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, ValueEnum};
use sherd::pipeline::sparse::{
    default_camera, photos_from_folder, run_sparse, PairStrategy, SparseImage, SparseOptions,
};
use sherd_sfm::model::{write_model, ModelFormat, Reconstruction};

#[derive(Clone, Copy, ValueEnum)]
pub enum PairsArg {
    /// Exhaustive up to 60 images; above, turntable when the names give the rings
    /// (`el03_az012.jpg`), else retrieval, then `--track-rounds` (default 3).
    Auto,
    Exhaustive,
    Sequential,
    Retrieval,
    /// `--rings` rings sorted ring by ring in azimuth order (`--overlap` in the ring, default 3)
    /// plus `--neighbors` by retrieval; `--extra-image`s pair with every photo.
    Turntable,
}

/// In which bundle adjustments the principal point is refined.
#[derive(Clone, Copy, ValueEnum)]
pub enum PrincipalPointArg {
    /// `final`, kept only when the cost drops significantly and the point stays within 5 % of
    /// the image diagonal of where it started (the default; one-image cameras held).
    Auto,
    /// Held at its initial value (COLMAP's default).
    Fixed,
    /// Every BA, local ones included.
    Always,
    /// A last global refinement once every image is registered.
    Final,
}

impl PrincipalPointArg {
    /// The setting: `--principal-point`, else `--refine-principal-point` (always), else
    /// `--colmap-compatible` (fixed), else auto.
    fn resolve(
        arg: Option<Self>,
        refine_flag: bool,
        colmap_compatible: bool,
    ) -> sherd_sfm::mapper::PrincipalPointRefinement {
        use sherd_sfm::mapper::PrincipalPointRefinement as P;
        match arg {
            Some(Self::Auto) => P::Auto,
            Some(Self::Fixed) => P::Fixed,
            Some(Self::Always) => P::Always,
            Some(Self::Final) => P::Final,
            None if refine_flag => P::Always,
            None if colmap_compatible => P::Fixed,
            None => P::Auto,
        }
    }
}

/// The mapper options a command starts from: COLMAP's with `--colmap-compatible`, else sherd's.
fn base_mapper(colmap_compatible: bool) -> sherd_sfm::mapper::MapperOptions {
    if colmap_compatible {
        sherd_sfm::mapper::MapperOptions::colmap()
    } else {
        sherd_sfm::mapper::MapperOptions::default()
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub enum FormatArg {
    Bin,
    Txt,
}

#[derive(Args)]
pub struct SparseArgs {
    /// Folder of images (JPEG, PNG, TIFF); all share one camera (see --extra-image).
    #[arg(long)]
    pub images: PathBuf,
    /// Output folder for the COLMAP model.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Initial focal length in pixels (as from EXIF); treated as known for verification.
    #[arg(long, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub focal: Option<f64>,
    /// Camera model of the initial camera (COLMAP name), with --camera-params.
    #[arg(long, requires = "camera_params")]
    pub camera_model: Option<String>,
    /// Initial camera parameters in COLMAP's order, comma-separated (e.g. fx,fy,cx,cy for PINHOLE).
    #[arg(long, value_delimiter = ',', requires = "camera_model", value_parser = super::num::finite, allow_hyphen_values = true)]
    pub camera_params: Option<Vec<f64>>,
    /// Keep the intrinsics fixed in bundle adjustment (known calibration).
    #[arg(long)]
    pub fix_intrinsics: bool,
    /// Pair selection.
    #[arg(long, value_enum, default_value = "auto")]
    pub pairs: PairsArg,
    /// `--pairs auto`: images matched exhaustively up to this many.
    #[arg(long, default_value_t = sherd_sift::pairs::AUTO_MAX_EXHAUSTIVE)]
    pub max_exhaustive: usize,
    /// Neighbours for sequential matching (turntable: in the ring; default 10, turntable 3).
    #[arg(long, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub overlap: Option<usize>,
    /// Elevation rings of `--pairs turntable`.
    #[arg(long, default_value_t = 8, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub rings: usize,
    /// Retrieved neighbours per image of `--pairs turntable`.
    #[arg(long, default_value_t = 5)]
    pub neighbors: usize,
    /// Rounds of matching the untested pairs that share at least `--track-min-shared` feature
    /// tracks of the pairs verified so far (finds the weak pairs a neighbourhood misses).
    /// Default: 3 when `--pairs auto` does not match every pair, else 0.
    #[arg(long)]
    pub track_rounds: Option<usize>,
    /// Shared tracks that make a predicted pair (`--track-rounds`; COLMAP verifies a pair from
    /// 15 inliers).
    #[arg(long, default_value_t = 15, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub track_min_shared: usize,
    /// Predicted pairs per image and track round at most, its strongest (0: all).
    #[arg(long, default_value_t = sherd::pipeline::sparse::TRACK_PAIRS_PER_IMAGE)]
    pub track_pairs_per_image: usize,
    /// Mapper: minimum inliers to register an image (COLMAP: 30).
    #[arg(long, default_value_t = 30)]
    pub abs_pose_min_num_inliers: usize,
    /// SIFT doubles (first octave -1) only images whose larger side is at most this (default:
    /// all, as COLMAP; 3200 halves sparse on 12 MP photos at some accuracy).
    #[arg(long, default_value_t = sherd_sift::SiftExtractionOptions::default().max_doubled_size)]
    pub max_doubled_size: u32,
    /// SIFT: an image with fewer keypoints is detected again at halved peak thresholds, down
    /// to a sixteenth, until it has 1000 (plain, dark or glossy surfaces); 0: COLMAP's fixed
    /// threshold. Default 250 (0 with --colmap-compatible).
    #[arg(long)]
    pub min_features: Option<usize>,
    /// Refine the principal point in every bundle adjustment (COLMAP's default: fixed at the
    /// centre); the same as `--principal-point always`.
    #[arg(long, conflicts_with = "principal_point")]
    pub refine_principal_point: bool,
    /// In which bundle adjustments the principal point is refined (default auto; fixed with
    /// --colmap-compatible).
    #[arg(long, value_enum)]
    pub principal_point: Option<PrincipalPointArg>,
    /// COLMAP's behaviour, for cross-validation against COLMAP: the principal point fixed,
    /// COLMAP's mapper thresholds (no relaxed registration round) and COLMAP's fixed SIFT
    /// threshold. --principal-point, --refine-principal-point and --min-features given with it
    /// still apply.
    #[arg(long)]
    pub colmap_compatible: bool,
    /// An image with its own camera (e.g. the HSI pseudo-RGB image), repeatable:
    /// `PATH` (initial camera as for unknown images) or `PATH:MODEL:p1,p2,...` (COLMAP model
    /// name and parameters as its initial estimate).
    #[arg(long, value_name = "PATH[:MODEL:PARAMS]")]
    pub extra_image: Vec<String>,
    /// Further models (when the images fall apart into groups) with fewer images are dropped.
    #[arg(long, default_value_t = 10)]
    pub min_model_size: usize,
    /// Random seed of the estimators (results are reproducible for a seed and thread count).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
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
    /// Refine the principal point in every bundle adjustment (`--principal-point always`).
    #[arg(long, conflicts_with = "principal_point")]
    pub refine_principal_point: bool,
    /// In which bundle adjustments the principal point is refined (default auto; fixed with
    /// --colmap-compatible).
    #[arg(long, value_enum)]
    pub principal_point: Option<PrincipalPointArg>,
    /// COLMAP's mapper, for cross-validation against COLMAP: the principal point fixed and no
    /// relaxed registration round. --principal-point and --refine-principal-point given with it
    /// still apply.
    #[arg(long)]
    pub colmap_compatible: bool,
    /// Further models with fewer images are dropped.
    #[arg(long, default_value_t = 10)]
    pub min_model_size: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, value_enum, default_value = "bin")]
    pub output_type: FormatArg,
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

/// Writes the largest model to `dir` and further ones to `dir/1`, `dir/2`, ... (COLMAP numbers
/// its models 0, 1, ...; model 0 stays at `dir` so that `--model dir` finds it).
fn write_models(
    first: &Reconstruction,
    others: &[Reconstruction],
    dir: &Path,
    format: FormatArg,
) -> anyhow::Result<()> {
    write(first, dir, format)?;
    for (k, rec) in others.iter().enumerate() {
        write(rec, &dir.join((k + 1).to_string()), format)?;
    }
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

fn summaries(first: &Reconstruction, others: &[Reconstruction], dir: &Path) {
    summary(first);
    if first.num_registered_images() == 0 {
        eprintln!(
            "warning: no initial image pair (too few verified matches or too small a baseline); \
             the model written has cameras but no registered image"
        );
    }
    for (k, rec) in others.iter().enumerate() {
        print!(
            "model {} ({}): ",
            k + 1,
            dir.join((k + 1).to_string()).display()
        );
        summary(rec);
    }
}

/// A COLMAP camera model name and its parameters.
type CameraSpec = (String, Vec<f64>);

/// Parses `PATH` or `PATH:MODEL:p1,p2,...` of `--extra-image`.
fn parse_extra_image(spec: &str) -> anyhow::Result<(PathBuf, Option<CameraSpec>)> {
    let parts: Vec<&str> = spec.rsplitn(3, ':').collect();
    if let [params, model, path] = parts[..] {
        if sherd_raster::CameraModelId::from_name(model).is_some() {
            let params = params
                .split(',')
                .map(|p| p.trim().parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .with_context(|| format!("--extra-image {spec}: bad camera parameters"))?;
            return Ok((PathBuf::from(path), Some((model.to_string(), params))));
        }
    }
    Ok((PathBuf::from(spec), None))
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

pub fn run_sparse_cmd(args: SparseArgs) -> anyhow::Result<()> {
    // Only the headers are read here; each photo is decoded when its features are extracted.
    // A photo whose header cannot be read is reported and skipped; the others go on. One that
    // fails to decode later stops the run with its name.
    let folder = photos_from_folder(&args.images)?;
    for (path, reason) in &folder.skipped {
        eprintln!("warning: skipping {}: {reason}", path.display());
    }
    let mut images = folder.images;
    let mut camera = folder.camera;
    let (w, h) = (camera.width, camera.height);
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
    for spec in &args.extra_image {
        let (path, camera_spec) = parse_extra_image(spec)?;
        let (w, h) = sherd_sift::grey::image_dimensions(&path)
            .with_context(|| format!("cannot read --extra-image {}", path.display()))?;
        let name = file_name(&path);
        if images.iter().any(|i| i.name == name) {
            anyhow::bail!(
                "--extra-image {}: an image named {name} is already in --images",
                path.display()
            );
        }
        let own = match camera_spec {
            Some((model, params)) => {
                let model = sherd_raster::CameraModelId::from_name(&model)
                    .with_context(|| format!("unknown camera model {model}"))?;
                let c = sherd_raster::Camera::new(model, w, h, params)
                    .with_context(|| format!("camera of --extra-image {}", path.display()))?;
                c.validate()
                    .with_context(|| format!("camera of --extra-image {}", path.display()))?;
                c
            }
            None => default_camera(w, h),
        };
        images.push(SparseImage::from_path(&path).with_camera(own));
    }
    let opts = SparseOptions {
        pairs: match args.pairs {
            PairsArg::Auto => PairStrategy::Auto {
                max_exhaustive: args.max_exhaustive,
                ring_overlap: args.overlap.unwrap_or(3),
                retrieval_neighbors: args.neighbors,
            },
            PairsArg::Exhaustive => PairStrategy::Exhaustive,
            PairsArg::Sequential => PairStrategy::Sequential {
                overlap: args.overlap.unwrap_or(10),
            },
            PairsArg::Retrieval => PairStrategy::Retrieval(Default::default()),
            PairsArg::Turntable => PairStrategy::Turntable {
                rings: args.rings,
                ring_overlap: args.overlap.unwrap_or(3),
                retrieval_neighbors: args.neighbors,
            },
        },
        track_rounds: args
            .track_rounds
            .unwrap_or(if matches!(args.pairs, PairsArg::Auto) {
                3
            } else {
                0
            }),
        track_min_shared: args.track_min_shared,
        track_pairs_per_image: args.track_pairs_per_image,
        extraction: {
            let base = if args.colmap_compatible {
                sherd_sift::SiftExtractionOptions::colmap()
            } else {
                sherd_sift::SiftExtractionOptions::default()
            };
            sherd_sift::SiftExtractionOptions {
                max_doubled_size: args.max_doubled_size,
                adaptive_min_num_features: args
                    .min_features
                    .unwrap_or(base.adaptive_min_num_features),
                ..base
            }
        },
        calibrated: known,
        mapper: sherd_sfm::mapper::MapperOptions {
            abs_pose_min_num_inliers: args.abs_pose_min_num_inliers,
            ba_refine_focal_length: !args.fix_intrinsics,
            ba_refine_extra_params: !args.fix_intrinsics,
            ba_refine_principal_point: PrincipalPointArg::resolve(
                args.principal_point,
                args.refine_principal_point,
                args.colmap_compatible,
            ),
            min_model_size: args.min_model_size,
            seed: args.seed,
            ..base_mapper(args.colmap_compatible)
        },
        ..Default::default()
    };
    let result = run_sparse(&images, &camera, &opts)?;
    write_models(
        &result.reconstruction,
        &result.other_models,
        &args.output,
        args.output_type,
    )?;
    summaries(&result.reconstruction, &result.other_models, &args.output);
    let t = result.timings;
    println!(
        "stages: extraction {:.2} s, matching {:.2} s ({} pairs, {}), verification {:.2} s ({} verified), mapping {:.2} s",
        t.extraction, t.matching, result.num_matched_pairs, result.pair_selection, t.verification, result.num_verified_pairs, t.mapping
    );
    println!("model written to {}", args.output.display());
    Ok(())
}

pub fn run_sfm_cmd(args: SfmArgs) -> anyhow::Result<()> {
    let db = sherd_sfm::database::Database::open_read_only(&args.database)
        .with_context(|| format!("cannot open the database {}", args.database.display()))?;
    let input = sherd_sfm::mapper::input_from_database(&db)
        .with_context(|| format!("cannot read the database {}", args.database.display()))?;
    let options = sherd_sfm::mapper::MapperOptions {
        abs_pose_min_num_inliers: args.abs_pose_min_num_inliers,
        ba_refine_principal_point: PrincipalPointArg::resolve(
            args.principal_point,
            args.refine_principal_point,
            args.colmap_compatible,
        ),
        min_model_size: args.min_model_size,
        seed: args.seed,
        ..base_mapper(args.colmap_compatible)
    };
    let models = sherd_sfm::mapper::run_mapper_models(&input, &options)?;
    if let Some(report) = models.first().and_then(|m| m.principal_point.as_ref()) {
        println!("{report}");
    }
    let mut models = models.into_iter().map(|m| m.reconstruction);
    let first = models
        .next()
        .unwrap_or_else(|| sherd_sfm::mapper::unregistered_reconstruction(&input));
    let others: Vec<Reconstruction> = models.collect();
    write_models(&first, &others, &args.output, args.output_type)?;
    summaries(&first, &others, &args.output);
    println!("model written to {}", args.output.display());
    Ok(())
}
