//! `sherd demo`: a synthetic scene through every stage, compared with its ground truth.

use std::path::PathBuf;

use clap::Args;

#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(short, long, default_value = "sherd-demo")]
    pub output: PathBuf,
    /// Random seed of the synthetic scene.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A tiny scene (seconds), for a quick look.
    #[arg(long)]
    pub small: bool,
    /// Turntable rings (elevations).
    #[arg(long)]
    pub elevations: Option<u32>,
    /// Views per ring (azimuths).
    #[arg(long)]
    pub azimuths: Option<u32>,
    /// Lowest and highest ring elevation, degrees.
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"])]
    pub elevation_range: Option<Vec<f64>>,
    /// Image width in pixels (height 3/4 of it).
    #[arg(long)]
    pub width: Option<u32>,
    /// Camera distance from the object centre (scene units; the sherd is about 0.17 wide).
    #[arg(long)]
    pub distance: Option<f64>,
    /// Light fixed to the object instead of the camera rig.
    #[arg(long)]
    pub world_light: bool,
    /// Give SfM only the focal length (as from EXIF) and refine focal and distortion, instead
    /// of the true intrinsics as a known camera.
    #[arg(long)]
    pub exif_focal_only: bool,
    /// HSI image size in pixels (square).
    #[arg(long)]
    pub hsi_size: Option<u32>,
    /// Skip the full pipeline; run the standalone SfM stage instead.
    #[arg(long)]
    pub no_pipeline: bool,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Exit with an error when a check misses its bar.
    #[arg(long)]
    pub strict: bool,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let report = sherd::demo::run(&sherd::demo::DemoOptions {
        seed: args.seed,
        small: args.small,
        elevations: args.elevations,
        azimuths: args.azimuths,
        width: args.width,
        elevation_range_deg: args.elevation_range.as_deref().map(|r| (r[0], r[1])),
        camera_distance: args.distance,
        world_light: args.world_light,
        known_intrinsics: !args.exif_focal_only,
        hsi_size: args.hsi_size,
        pipeline: !args.no_pipeline,
        threads: args.threads,
        ..sherd::demo::DemoOptions::new(args.output.clone())
    })?;
    print!("{}", report.table());
    println!("outputs in {}", args.output.display());
    let missed = report.checks.iter().filter(|c| !c.ok).count();
    if missed > 0 {
        println!(
            "{missed} of {} checks missed their bar (marked NO above)",
            report.checks.len()
        );
        if args.strict {
            anyhow::bail!("{missed} demo checks missed their bar");
        }
    } else {
        println!("all {} checks met their bar", report.checks.len());
    }
    Ok(())
}
