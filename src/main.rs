//! The `sherd` command line. Each subcommand group lives in its own module under `cli/`.

use clap::{Parser, Subcommand};

mod cli;

/// sherd: photographs and a hyperspectral capture in, an enriched 3D model out.
#[derive(Parser)]
#[command(name = "sherd", version, about, long_about = None)]
struct Cli {
    /// Worker threads (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    /// Largest image (width x height, pixels) any stage decodes or allocates; default
    /// 200000000 (also SHERD_MAX_IMAGE_PIXELS).
    #[arg(long, global = true, value_name = "PIXELS")]
    max_image_pixels: Option<u64>,
    /// Largest single buffer, bytes; default 8589934592 (8 GiB; also SHERD_MAX_ALLOC_BYTES).
    #[arg(long, global = true, value_name = "BYTES")]
    max_alloc_bytes: Option<u64>,
    /// More logging (-v info, -vv debug, -vvv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Ray-cast per-pixel buffers (depth, mask, face ids) of a mesh seen by cameras.
    #[command(subcommand)]
    Raster(cli::raster::RasterCommand),
    /// Inspect, convert and compare reconstruction models (COLMAP text/binary, ground truth).
    #[command(subcommand)]
    Model(cli::model::ModelCommand),
    /// Detect SIFT features in a folder of images and store them in a database.
    Features(cli::features::FeaturesArgs),
    /// Match the features of a database (exhaustive, sequential or from a pair list).
    Match(cli::features::MatchArgs),
    /// Images in, COLMAP model out: features, matching, verification and incremental mapping.
    Sparse(cli::sparse::SparseArgs),
    /// Incremental mapping from a COLMAP database with verified matches.
    Sfm(cli::sparse::SfmArgs),
    /// Hyperspectral cubes: header info, pseudo-RGB, clustering.
    #[command(subcommand)]
    Hsi(cli::hsi::HsiCommand),
    /// Dense point cloud from a COLMAP model by PatchMatch stereo and fusion.
    Densify(cli::mvs::DensifyArgs),
    /// Undistort images and model to PINHOLE (as COLMAP's image_undistorter).
    Undistort(cli::prep::UndistortArgs),
    /// Per-image masks from a coarse mesh of the (cropped) sparse cloud.
    Masks(cli::prep::MasksArgs),
    /// Surface mesh from a dense oriented point cloud.
    Mesh(cli::mesh::MeshArgs),
    /// Texture a mesh from the model's photos into a textured GLB.
    Texture(cli::texture::TextureArgs),
    /// Refine a mesh photometrically from the model's photos (vertices along their normals).
    RefineMesh(cli::refine::RefineArgs),
    /// Densify, mesh and texture in one go.
    Dense(cli::run::DenseArgs),
    /// An artefact folder (photos, HSI capture) to the enriched model, with resume.
    Run(cli::run::RunArgs),
    /// Grow the sparse model while the photos arrive, then run the other stages.
    Watch(cli::watch::WatchArgs),
    /// Pipeline options (sherd.toml).
    #[command(subcommand)]
    Config(cli::run::ConfigCommand),
    /// Evaluate results against references (point clouds).
    #[command(subcommand)]
    Eval(cli::mvs::EvalCommand),
    /// Select pXRF and Raman targets on a mesh seen by the HSI camera.
    Targets(cli::targets::TargetsArgs),
    /// Build a synthetic scene, run every stage on it and report how close each is to the truth.
    Demo(cli::demo::DemoArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    cli::init_logging(cli.verbose);
    for (flag, value) in [
        ("--max-image-pixels", cli.max_image_pixels),
        ("--max-alloc-bytes", cli.max_alloc_bytes),
    ] {
        if value == Some(0) {
            eprintln!("error: {flag} must be at least 1");
            return std::process::ExitCode::FAILURE;
        }
    }
    sherd_io::limits::set_max_image_pixels(cli.max_image_pixels.unwrap_or(0));
    sherd_io::limits::set_max_alloc_bytes(cli.max_alloc_bytes.unwrap_or(0));
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("error: cannot set up {n} threads: {e}");
            return std::process::ExitCode::FAILURE;
        }
    }
    let result = match cli.command {
        Command::Raster(c) => cli::raster::run(c),
        Command::Model(c) => cli::model::run(c),
        Command::Features(a) => cli::features::run_features(a),
        Command::Match(a) => cli::features::run_match(a),
        Command::Sparse(a) => cli::sparse::run_sparse_cmd(a),
        Command::Sfm(a) => cli::sparse::run_sfm_cmd(a),
        Command::Hsi(c) => cli::hsi::run(c),
        Command::Densify(a) => cli::mvs::run_densify(a),
        Command::Undistort(a) => cli::prep::run_undistort(a),
        Command::Masks(a) => cli::prep::run_masks(a),
        Command::Mesh(a) => cli::mesh::run_mesh(a),
        Command::Texture(a) => cli::texture::run_texture(a),
        Command::RefineMesh(a) => cli::refine::run_refine(a),
        Command::Dense(a) => cli::run::run_dense(a),
        Command::Run(a) => cli::run::run_run(a),
        Command::Watch(a) => cli::watch::run_watch(a),
        Command::Config(c) => cli::run::run_config(c),
        Command::Eval(c) => cli::mvs::run_eval(c),
        Command::Targets(a) => cli::targets::run(a),
        Command::Demo(a) => cli::demo::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
