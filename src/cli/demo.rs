//! `sherd demo`: a synthetic scene through every stage, compared with its ground truth.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

/// Capture presets at the sizes users have.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Capture {
    /// D5.3's capture: 8 rings from -45 to +45 deg (four below the object, four above) x 27
    /// azimuths = 216 JPEG photos of 8256x5504 (45 MP, EXIF focal length; rendered at half
    /// size and upsampled), plus the Specim IQ HSI capture (512x512x204).
    D53,
    /// A 12 MP turntable capture like a real skull's: 3 rings (25-60 deg) x 22 azimuths = 66
    /// JPEG photos of 4272x2848 (EXIF focal length), plus the HSI capture.
    #[value(name = "12mp")]
    Turntable12mp,
}

/// `--finish`: the synthetic artefact's surface.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum FinishArg {
    /// Matte terracotta with a rich texture (the default).
    Terracotta,
    /// Pale plaster with a few faint marks, on black.
    Plaster,
    /// Black glaze with faint marks and sharp highlights, on black.
    DarkGlaze,
    /// Polished stone: half-contrast texture, strong sharp highlights.
    Polished,
}

impl FinishArg {
    fn finish(self) -> sherd_synth::Finish {
        use sherd_synth::Finish;
        match self {
            Self::Terracotta => Finish::Terracotta,
            Self::Plaster => Finish::Plaster,
            Self::DarkGlaze => Finish::DarkGlaze,
            Self::Polished => Finish::Polished,
        }
    }
}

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
    /// A capture preset at a real capture's size instead of the demo's scene (--elevations,
    /// --azimuths, --elevation-range and --width still override it).
    #[arg(long, value_enum)]
    pub capture: Option<Capture>,
    /// Only write the capture (OUTPUT/artefact: photos, HSI capture, truth) and stop; run
    /// `sherd run OUTPUT/artefact` on it.
    #[arg(long)]
    pub capture_only: bool,
    /// Turntable rings (elevations).
    #[arg(long, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub elevations: Option<u32>,
    /// Views per ring (azimuths).
    #[arg(long, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub azimuths: Option<u32>,
    /// Lowest and highest ring elevation, degrees (negative: below the object, e.g. -45 45).
    #[arg(long, num_args = 2, value_names = ["MIN", "MAX"], allow_negative_numbers = true, value_parser = super::num::finite)]
    pub elevation_range: Option<Vec<f64>>,
    /// Image width in pixels (height 3/4 of it).
    #[arg(long, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub width: Option<u32>,
    /// Camera distance from the object centre (scene units; the sherd is about 0.17 wide).
    #[arg(long, value_parser = super::num::positive, allow_hyphen_values = true)]
    pub distance: Option<f64>,
    /// Light fixed to the object instead of the camera rig.
    #[arg(long)]
    pub world_light: bool,
    /// Give SfM only the focal length (as from EXIF) and refine focal and distortion, instead
    /// of the true intrinsics as a known camera.
    #[arg(long)]
    pub exif_focal_only: bool,
    /// HSI image size in pixels (square).
    #[arg(long, value_parser = super::num::at_least_one_u32, allow_hyphen_values = true)]
    pub hsi_size: Option<u32>,
    /// Skip the full pipeline; run the standalone SfM stage instead.
    #[arg(long)]
    pub no_pipeline: bool,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Surface finish of the artefact: matte terracotta (default); plaster or dark glaze on a
    /// black background (little texture); polished stone (strong moving highlights).
    #[arg(long, value_enum, default_value_t = FinishArg::Terracotta)]
    pub finish: FinishArg,
    /// Exit with an error when a check misses its bar.
    #[arg(long)]
    pub strict: bool,
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let report = sherd::demo::run(&sherd::demo::DemoOptions {
        seed: args.seed,
        capture: args.capture.map(|c| match c {
            Capture::D53 => sherd::demo::CapturePreset::D53,
            Capture::Turntable12mp => sherd::demo::CapturePreset::Turntable12Mp,
        }),
        capture_only: args.capture_only,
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
        finish: args.finish.finish(),
        ..sherd::demo::DemoOptions::new(args.output.clone())
    })?;
    print!("{}", report.table());
    println!("outputs in {}", args.output.display());
    if args.capture_only {
        println!(
            "capture written to {}; run `sherd run {} -o OUT` on it",
            args.output.join("artefact").display(),
            args.output.join("artefact").display()
        );
        return Ok(());
    }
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
