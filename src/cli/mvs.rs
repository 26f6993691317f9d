//! `sherd densify` and `sherd eval`.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use clap::{Args, Subcommand};

#[derive(Args)]
pub struct DensifyArgs {
    /// COLMAP model folder (undistorted PINHOLE model, text or binary).
    #[arg(long)]
    pub model: PathBuf,
    /// Folder of the model's images.
    #[arg(long)]
    pub images: PathBuf,
    /// Output PLY cloud (xyz, normals, colours, view lists).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Optional masks: `<DIR>/<image name>.png`, non-zero = densify; the image's full size.
    #[arg(long)]
    pub masks: Option<PathBuf>,
    /// Also write depth, normal and cost maps (.npy) and depth previews (.png) here.
    #[arg(long)]
    pub depth_maps: Option<PathBuf>,
    /// Depth maps at 1/2^LEVEL of the image size (OpenMVS default 1).
    #[arg(long, default_value_t = 1)]
    pub resolution_level: u32,
    /// Larger side of the depth maps at most this many pixels.
    #[arg(long, default_value_t = 3200, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub max_resolution: u32,
    /// ... and at least this many (unless the image is smaller).
    #[arg(long, default_value_t = 640)]
    pub min_resolution: u32,
    /// Source views per reference view.
    #[arg(long, default_value_t = 5, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub num_views: usize,
    /// Photometric PatchMatch iterations at the working size.
    #[arg(long, default_value_t = 2, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub iterations: u32,
    /// Photometric iterations at half the working size first (0: none).
    #[arg(long, default_value_t = 4)]
    pub coarse_iterations: u32,
    /// Iterations with geometric consistency (0: none).
    #[arg(long, default_value_t = 1)]
    pub geometric_iterations: u32,
    /// Depth range MIN,MAX for every view (default: from the sparse points).
    #[arg(long, value_delimiter = ',', value_parser = super::num::positive, allow_hyphen_values = true)]
    pub depth_range: Option<Vec<f64>>,
    /// Fusion: views that must agree, reference included.
    #[arg(long, default_value_t = 3, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub min_views: usize,
    /// Random seed of PatchMatch.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Megabytes of working images and depth maps kept in memory between uses (the rest is
    /// read back from a scratch folder beside the output).
    #[arg(long, default_value_t = 1024)]
    pub cache_mb: usize,
    /// Fusion: views each reference pixel is checked against, at most.
    #[arg(long, default_value_t = 24, value_parser = super::num::at_least_one, allow_hyphen_values = true)]
    pub max_fusion_neighbors: usize,
    /// Megapixels of all depth maps together at most (0: no limit); a larger capture gets its
    /// working sizes scaled down by one factor.
    #[arg(long, default_value_t = 120.0, value_parser = super::num::non_negative, allow_hyphen_values = true)]
    pub max_megapixels: f64,
    /// Matching window: `grid` (OpenMVS's 25 samples of a 9x9 window) or `sparse` (16 of
    /// them, about 0.8 of the time, slightly less accurate).
    #[arg(long, default_value = "grid", value_parser = ["grid", "sparse"])]
    pub window: String,
    /// Print a JSON summary on stdout.
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand)]
pub enum EvalCommand {
    /// Accuracy, completeness and F-score of cloud A against reference cloud B.
    Cloud {
        a: PathBuf,
        b: PathBuf,
        /// Distance thresholds, in scene units.
        #[arg(long, value_delimiter = ',', default_value = "0.02,0.05", value_parser = super::num::positive, allow_hyphen_values = true)]
        tau: Vec<f64>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Surface accuracy of a mesh against a true mesh (e.g. `sherd run` on a synthetic capture
    /// written by `sherd demo --capture-only`): the mesh is brought into the truth's frame by the
    /// similarity that aligns its model's camera centres with the true ones.
    Mesh {
        /// The mesh to evaluate (PLY, OBJ or GLB), in its model's frame.
        mesh: PathBuf,
        /// The true mesh.
        truth: PathBuf,
        /// The model the mesh was made from (e.g. OUT/02_sparse/model).
        #[arg(long)]
        model: PathBuf,
        /// The true cameras (e.g. ARTEFACT/truth/sparse).
        #[arg(long)]
        truth_model: PathBuf,
        /// Tolerance as a share of the true mesh's largest bounding-box side.
        #[arg(long, default_value_t = 0.01, value_parser = super::num::positive, allow_hyphen_values = true)]
        tolerance: f64,
    },
}

/// The scratch folder of a densification writing `output`: beside it, so that it is on the
/// disk the user chose (and removed when densification ends).
pub fn scratch_dir(output: &std::path::Path) -> std::path::PathBuf {
    let name = output
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "dense".into());
    output.with_file_name(format!(".{name}.scratch-{}", std::process::id()))
}

pub fn run_densify(args: DensifyArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    let scene = sherd_mvs::read_scene(&args.model)?;
    let mut options = sherd_mvs::DensifyOptions {
        resolution_level: args.resolution_level,
        max_resolution: args.max_resolution,
        min_resolution: args.min_resolution,
        coarse_iterations: args.coarse_iterations,
        // `num_args = 2` would count the comma-separated pair as one value: checked here.
        depth_range: match args.depth_range.as_deref() {
            None => None,
            Some(&[lo, hi]) => Some((lo, hi)),
            Some(other) => anyhow::bail!(
                "--depth-range takes MIN,MAX (two numbers), got {} values",
                other.len()
            ),
        },
        ..Default::default()
    };
    options.view_selection.num_sources = args.num_views;
    options.patch_match.iterations = args.iterations;
    options.patch_match.geometric_iterations = args.geometric_iterations;
    options.patch_match.seed = args.seed;
    options.fusion.min_views = args.min_views;
    options.cache_mb = args.cache_mb;
    options.max_fusion_neighbors = args.max_fusion_neighbors;
    options.max_megapixels = args.max_megapixels;
    options.patch_match.window_pattern = sherd_mvs::WindowPattern::from_name(&args.window)
        .ok_or_else(|| anyhow::anyhow!("--window {:?} is not grid or sparse", args.window))?;
    options.validate()?;
    if let Some(dir) = &args.depth_maps {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let source =
        sherd_mvs::FolderImages::for_densify(&scene, &args.images, args.masks.as_deref(), &options);
    let dense = sherd_mvs::densify_from(
        &scene,
        &source,
        &options,
        &scratch_dir(&args.output),
        &sherd::pipeline::progress::StageProgress::new("densify"),
    )?;
    if let Some(dir) = &args.depth_maps {
        for (i, view) in dense.views.iter().enumerate() {
            // Image names may contain folders; keep the maps flat.
            let stem = view.name.replace(['/', '\\'], "_");
            sherd_mvs::write_depth_map(dir, &stem, &dense.depth_maps.get(i)?)?;
        }
    }
    sherd_raster::io::ply::write_point_cloud_ply(
        &args.output,
        &dense.cloud,
        sherd_raster::io::ply::PlyFormat::BinaryLittleEndian,
    )?;
    let seconds = start.elapsed().as_secs_f64();
    if args.json {
        let summary = serde_json::json!({
            "points": dense.cloud.len(),
            "views": dense.views.len(),
            "seconds": seconds,
            "output": args.output.display().to_string(),
        });
        println!("{summary}");
    } else {
        println!(
            "{} points from {} views in {seconds:.1} s -> {}",
            dense.cloud.len(),
            dense.views.len(),
            args.output.display()
        );
    }
    Ok(())
}

pub fn run_eval(cmd: EvalCommand) -> anyhow::Result<()> {
    match cmd {
        EvalCommand::Cloud { a, b, tau, json } => {
            let cloud_a = sherd_raster::io::ply::read_point_cloud(&a)?;
            let cloud_b = sherd_raster::io::ply::read_point_cloud(&b)?;
            let scores = sherd_mvs::evaluate_clouds(&cloud_a.positions, &cloud_b.positions, &tau)?;
            if json {
                let rows: Vec<_> = scores
                    .iter()
                    .map(|s| {
                        serde_json::json!({"tau": s.tau, "accuracy": s.accuracy,
                            "completeness": s.completeness, "f_score": s.f_score})
                    })
                    .collect();
                println!(
                    "{}",
                    serde_json::json!({"a_points": cloud_a.len(), "b_points": cloud_b.len(), "scores": rows})
                );
            } else {
                println!("A: {} points, B: {} points", cloud_a.len(), cloud_b.len());
                println!(
                    "{:>8} {:>9} {:>12} {:>8}",
                    "tau", "accuracy", "completeness", "F"
                );
                for s in scores {
                    println!(
                        "{:>8} {:>9.4} {:>12.4} {:>8.4}",
                        s.tau, s.accuracy, s.completeness, s.f_score
                    );
                }
            }
            Ok(())
        }
        EvalCommand::Mesh {
            mesh,
            truth,
            model,
            truth_model,
            tolerance,
        } => {
            use sherd_sfm::model::{compare, read_model, CompareOptions};
            // Every input is read before the alignment, so that a missing one is named.
            let mut ours_mesh = sherd_raster::io::read_mesh(&mesh)?;
            let truth_mesh = sherd_raster::io::read_mesh(&truth)?;
            let truth_cameras = read_model(&truth_model)?;
            let ours = read_model(&model)?;
            let cmp =
                compare(&truth_cameras, &ours, &CompareOptions::default()).with_context(|| {
                    format!(
                        "aligning {} with {}",
                        model.display(),
                        truth_model.display()
                    )
                })?;
            for p in &mut ours_mesh.positions {
                *p = cmp
                    .alignment
                    .transform_point(&p.cast::<f64>())
                    .cast::<f32>();
            }
            let acc = sherd::demo::mesh_accuracy(&ours_mesh, &truth_mesh, tolerance)?;
            println!(
                "aligned on {} cameras (rotation error mean {:.4} / max {:.4} deg)",
                cmp.common, cmp.rotation_error_deg.mean, cmp.rotation_error_deg.max
            );
            println!(
                "mesh samples within {:.1} % of size ({:.3e}) of the true surface: {:.2} %",
                100.0 * tolerance,
                acc.tolerance,
                100.0 * acc.within
            );
            if let Some(c) = acc.completeness {
                println!(
                    "true surface within the same of the mesh (completeness): {:.2} %",
                    100.0 * c
                );
            }
            Ok(())
        }
    }
}
