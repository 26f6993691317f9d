//! `sherd demo`: a synthetic artefact through every stage that exists, each result compared with
//! the ground truth the generator knows.
//!
//! Each stage returns [`Check`]s: a measured figure, the bar it must meet and whether it does.
//!
//! # Capture presets
//!
//! `--capture d53` writes a capture at the size of D5.3's (§2.2): 8 rings x 27 azimuths = 216
//! photos of 8256 x 5504 px (JPEG quality 90 with an EXIF focal length, rendered at half size
//! and upsampled: see [`sherd_synth::capture`]), the rings from -45 to +45 degrees (four below
//! the object, four above), and the Specim IQ capture (512 x 512 x 204). `--capture 12mp` is a
//! 66-photo turntable capture at 4272 x 2848 (3 rings x 22, JPEG, rendered at full size), like
//! a real skull capture. `--capture-only` writes the artefact folder and stops, for `sherd run`.
//!
//! The synthetic scene has no support: the object floats, and rings below it see its underside
//! unoccluded (D5.3's PMMA disc is transparent; its coded targets are not modelled).
//!
//! # Memory model
//!
//! The scene is generated without its photos ([`SyntheticArtefact`]: mesh, texture pyramid,
//! cameras, HSI cubes); the photos are rendered, written and dropped a few at a time
//! ([`SyntheticArtefact::write_artefact`]), keeping each view's silhouette (runs per row).
//! The checks read photos back from the artefact folder: `sift` a bounded subset of the lowest
//! ring (at most 24 views and 200 Mpx), `raster` ray-casts 4 views, the true-track statistics
//! use the silhouettes. The standalone SfM stage (`--no-pipeline`) and the pipeline (`sherd run`)
//! read the photos from the folder as they need them (their own memory models).
//! Each stage's time, resident memory after it and the process's peak so far are in the table.

mod pipeline_checks;
mod stages;
mod truth_tracks;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use nalgebra::Vector3;
use sherd_synth::{ArtefactSpec, HsiSpec, PhotoFormat, PhotoOptions, SceneSpec, SyntheticArtefact};

use crate::pipeline::progress::{format_seconds, line, StepLog};

pub use pipeline_checks::{mesh_accuracy, MeshAccuracy};
pub use stages::ground_truth_model;

/// A capture at the size users have (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapturePreset {
    /// D5.3's: 8 rings (-45..45 deg) x 27 azimuths, 8256 x 5504 JPEG, rendered at half size.
    D53,
    /// 3 rings (25..60 deg) x 22 azimuths, 4272 x 2848 JPEG (12 MP), rendered at full size.
    Turntable12Mp,
}

/// Options of the demo.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// The output folder: the artefact goes to `OUTPUT/artefact`, the checks and the run beside it.
    pub output: PathBuf,
    /// Random seed of the synthetic scene and of the HSI capture's noise.
    pub seed: u64,
    /// A capture preset instead of the demo's default scene (`small` is ignored with one).
    pub capture: Option<CapturePreset>,
    /// Only write the artefact folder (photos, HSI capture, truth); no checks, no pipeline.
    pub capture_only: bool,
    /// Scene size: `false` is the turntable ring used by default, `true` a tiny scene for tests.
    pub small: bool,
    /// Turntable rings and views per ring (`None`: the demo's default).
    pub elevations: Option<u32>,
    /// Views per ring (`None`: the demo's default).
    pub azimuths: Option<u32>,
    /// Elevation range of the rings, degrees (`None`: the demo's default).
    pub elevation_range_deg: Option<(f64, f64)>,
    /// Image width in pixels (height is 3/4 of it; `None`: the demo's default).
    pub width: Option<u32>,
    /// Distance of the cameras from the object centre (`None`: the demo's default).
    pub camera_distance: Option<f64>,
    /// Light fixed to the object (world) instead of the camera rig.
    pub world_light: bool,
    /// Give SfM the true intrinsics as a known, fixed camera (as with a calibrated camera);
    /// otherwise only the focal length, as from EXIF, with focal and distortion refined.
    pub known_intrinsics: bool,
    /// HSI image size (samples = lines; `None`: the demo's default).
    pub hsi_size: Option<u32>,
    /// Run the whole pipeline (`sherd run`) on the artefact and check it against the truth;
    /// otherwise the standalone SfM stage.
    pub pipeline: bool,
    /// Worker threads of the pipeline (0: all cores).
    pub threads: usize,
    /// The artefact's surface finish (texture contrast, highlights, background).
    pub finish: sherd_synth::Finish,
}

impl DemoOptions {
    /// The defaults with this output folder.
    pub fn new(output: impl Into<PathBuf>) -> Self {
        Self {
            output: output.into(),
            seed: 1,
            capture: None,
            capture_only: false,
            small: false,
            elevations: None,
            azimuths: None,
            elevation_range_deg: None,
            width: None,
            camera_distance: None,
            world_light: false,
            known_intrinsics: true,
            hsi_size: None,
            pipeline: true,
            threads: 0,
            finish: sherd_synth::Finish::default(),
        }
    }
}

/// One measured figure against its bar.
#[derive(Debug, Clone)]
pub struct Check {
    /// The stage that measured it.
    pub stage: &'static str,
    /// What was measured.
    pub what: String,
    /// The measured value.
    pub value: f64,
    /// The bar it is held to, in words (`<= 0.5`, `>= 100`).
    pub bar: String,
    /// Whether the value meets the bar.
    pub ok: bool,
}

impl Check {
    /// A check that passes when `value <= max`.
    pub fn at_most(stage: &'static str, what: impl Into<String>, value: f64, max: f64) -> Self {
        Self {
            stage,
            what: what.into(),
            value,
            bar: format!("<= {max}"),
            ok: value <= max,
        }
    }

    /// A check that passes when `value >= min`.
    pub fn at_least(stage: &'static str, what: impl Into<String>, value: f64, min: f64) -> Self {
        Self {
            stage,
            what: what.into(),
            value,
            bar: format!(">= {min}"),
            ok: value >= min,
        }
    }
}

/// Timing and memory of one stage.
#[derive(Debug, Clone)]
pub struct StageTime {
    /// The stage's name.
    pub stage: &'static str,
    /// Wall-clock time of the stage, in seconds.
    pub seconds: f64,
    /// Resident memory after the stage, MiB (Linux; `None` elsewhere).
    pub rss_mib: Option<f64>,
    /// The process's peak resident memory so far, MiB (Linux; `None` elsewhere).
    pub peak_mib: Option<f64>,
}

/// A field of /proc/self/status in MiB (`VmRSS`, `VmHWM`); `None` where there is none.
fn proc_status_mib(key: &str) -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let rest = status.lines().find_map(|l| l.strip_prefix(key))?;
    let kb: f64 = rest
        .trim_start_matches(':')
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// Everything the demo measured.
#[derive(Debug, Clone, Default)]
pub struct DemoReport {
    /// Every check, in the order measured.
    pub checks: Vec<Check>,
    /// Timing and memory per stage, in the order run.
    pub times: Vec<StageTime>,
    /// The pipeline's stage table, when it ran.
    pub run_table: Option<String>,
}

impl DemoReport {
    /// Whether every check passed.
    pub fn all_ok(&self) -> bool {
        self.checks.iter().all(|c| c.ok)
    }

    /// A plain-text table of the checks and the stage times.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "{:<9} {:<58} {:>14} {:>12}  ok\n",
            "stage", "measure", "value", "bar"
        ));
        for c in &self.checks {
            s.push_str(&format!(
                "{:<9} {:<58} {:>14.6} {:>12}  {}\n",
                c.stage,
                c.what,
                c.value,
                c.bar,
                if c.ok { "yes" } else { "NO" }
            ));
        }
        if let Some(t) = &self.run_table {
            s.push_str("\nsherd run stages:\n");
            s.push_str(t);
        }
        s.push_str("\nstage times (resident memory after the stage, peak so far):\n");
        let mib = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0} MiB"));
        for t in &self.times {
            s.push_str(&format!(
                "  {:<9} {:>8.2} s  {:>10}  {:>10}\n",
                t.stage,
                t.seconds,
                mib(t.rss_mib),
                mib(t.peak_mib)
            ));
        }
        s
    }

    fn timed<T>(
        &mut self,
        stage: &'static str,
        f: impl FnOnce(&mut Vec<Check>) -> anyhow::Result<T>,
    ) -> anyhow::Result<T> {
        let start = Instant::now();
        line(&format!("demo: {stage} started"));
        let out = f(&mut self.checks).with_context(|| format!("demo stage {stage}"))?;
        let seconds = start.elapsed().as_secs_f64();
        let (rss_mib, peak_mib) = (proc_status_mib("VmRSS"), proc_status_mib("VmHWM"));
        line(&format!(
            "demo: {stage} done in {} (resident {}, peak {})",
            format_seconds(seconds),
            rss_mib.map_or("-".into(), |v| format!("{v:.0} MiB")),
            peak_mib.map_or("-".into(), |v| format!("{v:.0} MiB")),
        ));
        self.times.push(StageTime {
            stage,
            seconds,
            rss_mib,
            peak_mib,
        });
        Ok(out)
    }
}

/// The demo's default scene: two rings of 24 views at 1024 x 768.
fn default_scene_spec() -> SceneSpec {
    // Two rings of 24 views at 1024 x 768, the object filling most of the frame: the
    // sparse and dense stages fit the 5-minute budget on 2 cores (D5.3's 8 x 24 is
    // `--elevations 8`). What the pose errors (SfM alone, seed 1) measured, before -> after:
    // the 800 x 600 scene with 1024-texel texture had max 0.224 / mean 0.073 deg; a
    // 2048-texel texture with grain down to a few pixels (7 octaves) 0.130 / 0.067;
    // supersampling x2 did not help (0.355 / 0.071, the texture is already mip-filtered);
    // a third ring 0.137 / 0.063; 1024 px wide 0.102 / 0.044; and rings at 35 and 60
    // instead of 25 and 50 deg 0.083 / 0.045 (with the pigment-coloured regions below,
    // in `sherd run`: 0.082 / 0.041). The remaining error is a per-view rotation
    // coupled with a sideways shift of the centre (the shallow sherd constrains it
    // weakly), so pixels and less oblique rings are what help.
    let mut s = SceneSpec::turntable_default();
    s.turntable.elevations = 2;
    s.turntable.azimuths = 24;
    s.turntable.min_elevation_deg = 35.0;
    s.turntable.max_elevation_deg = 60.0;
    s.turntable.radius = 0.22;
    s.texture.width = 2048;
    s.texture.height = 2048;
    s.texture.octaves = 7;
    // The painted decoration on the face the rings and the HSI camera see.
    // Its photo colours are the pigments' (random tints would contradict the HSI
    // capture, whose pseudo-RGB image SfM matches to the photos).
    s.region_area = sherd_synth::RegionArea {
        tints: Some(sherd_synth::pigment_tints(s.num_regions)),
        ..sherd_synth::RegionArea::shell_inner_face()
    };
    let cam = &mut s.turntable.camera;
    cam.focal_px *= 1024.0 / cam.width as f64;
    cam.width = 1024;
    cam.height = 768;
    s
}

/// `--small`: the demo's scene with 2 rings of 12 views at 480 x 360 and a 1024-texel texture,
/// for a run of seconds. `SceneSpec::tiny`'s 160 x 120 views, used before, gave SIFT too few
/// keypoints: SfM registered none of its 13 images.
fn small_scene_spec() -> SceneSpec {
    let mut s = default_scene_spec();
    s.turntable.azimuths = 12;
    s.texture.width = 1024;
    s.texture.height = 1024;
    s.texture.octaves = 6;
    let cam = &mut s.turntable.camera;
    cam.focal_px *= 480.0 / cam.width as f64;
    cam.width = 480;
    cam.height = 360;
    s
}

/// The scene the demo uses.
pub fn demo_scene_spec(opts: &DemoOptions) -> SceneSpec {
    let mut spec = if let Some(preset) = opts.capture {
        preset_scene_spec(preset)
    } else if opts.small {
        small_scene_spec()
    } else {
        default_scene_spec()
    };
    spec.seed = opts.seed;
    opts.finish.apply(&mut spec);
    if let Some(e) = opts.elevations {
        spec.turntable.elevations = e;
    }
    if let Some(a) = opts.azimuths {
        spec.turntable.azimuths = a;
    }
    if let Some((lo, hi)) = opts.elevation_range_deg {
        spec.turntable.min_elevation_deg = lo;
        spec.turntable.max_elevation_deg = hi;
    }
    if let Some(d) = opts.camera_distance {
        spec.turntable.radius = d;
    }
    if opts.world_light {
        if let sherd_synth::Light::CameraFixed(l) = spec.render.light {
            spec.render.light = sherd_synth::Light::World(Vector3::new(l.x, l.y, -l.z));
        }
    }
    if let Some(w) = opts.width {
        let cam = &mut spec.turntable.camera;
        let scale = w as f64 / cam.width as f64;
        cam.focal_px *= scale;
        // The demo's 4:3, or the preset's aspect; even sizes for a half-size render.
        cam.height = match opts.capture {
            None => (w * 3).div_ceil(4),
            Some(_) => ((cam.height as f64 * scale / 2.0).round() as u32 * 2).max(2),
        };
        cam.width = w;
    }
    spec
}

/// The scene of a capture preset: the demo's sherd, texture and lighting, the preset's rings
/// and camera (a 50 degree horizontal field of view, as the demo's: about a 38.6 mm lens on
/// D5.3's 35.9 mm wide sensor).
fn preset_scene_spec(preset: CapturePreset) -> SceneSpec {
    let mut s = SceneSpec::turntable_default();
    s.turntable.radius = 0.22;
    // Texture detail at the photo scale: the sherd's visible face spans about half the texture
    // and some 2000-3000 px of a half-size D5.3 render, so 4096 texels keep about a texel per
    // pixel (the demo's 2048 would be magnified 3x and blur).
    s.texture.width = 4096;
    s.texture.height = 4096;
    s.texture.octaves = 8;
    s.region_area = sherd_synth::RegionArea {
        tints: Some(sherd_synth::pigment_tints(s.num_regions)),
        ..sherd_synth::RegionArea::shell_inner_face()
    };
    let (elevations, azimuths, lo, hi, width, height) = match preset {
        CapturePreset::D53 => (8, 27, -45.0, 45.0, 8256, 5504),
        CapturePreset::Turntable12Mp => (3, 22, 25.0, 60.0, 4272, 2848),
    };
    s.turntable.elevations = elevations;
    s.turntable.azimuths = azimuths;
    s.turntable.min_elevation_deg = lo;
    s.turntable.max_elevation_deg = hi;
    let cam = &mut s.turntable.camera;
    cam.focal_px *= width as f64 / cam.width as f64;
    cam.width = width;
    cam.height = height;
    s
}

/// The photo options of a preset (the demo's: PNG at full size).
fn preset_photo_options(preset: Option<CapturePreset>) -> PhotoOptions {
    match preset {
        None => PhotoOptions::default(),
        Some(p) => PhotoOptions {
            format: PhotoFormat::Jpeg { quality: 90 },
            render_scale: match p {
                CapturePreset::D53 => 2,
                CapturePreset::Turntable12Mp => 1,
            },
            ..PhotoOptions::default()
        },
    }
}

/// The artefact the demo uses: the scene, and an HSI camera near the upper photo ring (D5.3
/// asks for a photo close to the HSI viewpoint).
pub fn demo_artefact_spec(opts: &DemoOptions) -> ArtefactSpec {
    let scene = demo_scene_spec(opts);
    // The Specim IQ's own 512 x 512 (at 256 the HSI image had 133 keypoints, 65 in tracks, and
    // its pose was off by 0.6 deg).
    let small = opts.small && opts.capture.is_none();
    let size = opts.hsi_size.unwrap_or(if small { 192 } else { 512 });
    let hsi = HsiSpec {
        samples: size,
        lines: size,
        bands: if small { 60 } else { 204 },
        distance: scene.turntable.radius * 1.6,
        elevation_deg: scene.turntable.max_elevation_deg.clamp(10.0, 60.0) + 5.0,
        azimuth_deg: 360.0 / scene.turntable.azimuths.max(1) as f64 * 0.5,
        seed: opts.seed,
        ..HsiSpec::default()
    };
    let mut photos = preset_photo_options(opts.capture);
    if let Some(w) = opts.width {
        // A half-size render needs even photo sizes; an odd width renders at full size.
        if !w.is_multiple_of(photos.render_scale) {
            photos.render_scale = 1;
        }
    }
    ArtefactSpec {
        name: "synthetic_sherd".into(),
        scene,
        hsi,
        photos,
    }
}

/// Reports the pipeline's stages as progress lines (`demo run: STAGE ...`).
pub(crate) struct StageLines;

impl crate::pipeline::run::Progress for StageLines {
    fn stage_started(&self, artefact: &str, stage: &str) {
        line(&format!("{artefact}: {stage} started"));
    }
    fn stage_finished(&self, artefact: &str, report: &crate::pipeline::run::StageReport) {
        line(&format!(
            "{artefact}: {} {} in {}",
            report.name,
            report.status.label(),
            format_seconds(report.seconds)
        ));
    }
}

/// Runs the demo: builds and writes the artefact (`OUTPUT/artefact`), checks the stages on it,
/// then runs the pipeline (`OUTPUT/run`) and compares its result with the truth.
pub fn run(opts: &DemoOptions) -> anyhow::Result<DemoReport> {
    std::fs::create_dir_all(&opts.output)
        .with_context(|| format!("cannot create {}", opts.output.display()))?;
    let mut report = DemoReport::default();
    let spec = demo_artefact_spec(opts);
    let artefact = report.timed("scene", |_| {
        SyntheticArtefact::generate(&spec).context("synthetic artefact generation")
    })?;
    let out: &Path = &opts.output;
    let artefact_dir = out.join("artefact");
    let written = report.timed("artefact", |_| {
        let cam = &spec.scene.turntable.camera;
        let log = StepLog::new(
            "demo",
            &format!(
                "rendering {}x{} photos ({} views in flight)",
                cam.width,
                cam.height,
                spec.photos.views_in_flight()
            ),
            artefact.views.len(),
        );
        artefact
            .write_artefact(&artefact_dir, &|_| log.tick(1))
            .with_context(|| format!("cannot write the artefact to {}", artefact_dir.display()))
    })?;
    if opts.capture_only {
        return Ok(report);
    }
    report.timed("truth", |checks| {
        stages::write_truth(&artefact, &out.join("checks"), checks)
    })?;
    report.timed("raster", |checks| stages::raster(&artefact, checks))?;
    report.timed("sift", |checks| stages::sift(&artefact, &written, checks))?;
    let true_mask_labels = report.timed("hsi", |checks| stages::hsi(&artefact, checks))?;
    if !opts.pipeline {
        let sparse = report.timed("sfm", |checks| {
            stages::sfm(&artefact, &written, opts.known_intrinsics, checks)
        })?;
        let sparse_dir = out.join("sparse");
        std::fs::create_dir_all(&sparse_dir)
            .with_context(|| format!("cannot create {}", sparse_dir.display()))?;
        sherd_sfm::model::write_model(&sparse, &sparse_dir, sherd_sfm::model::ModelFormat::Binary)?;
        return Ok(report);
    }
    let mut config = pipeline_checks::demo_run_config(&artefact, opts.threads);
    let run_dir = out.join("run");
    let mut summary = report.timed("run", |_| {
        pipeline_checks::run_pipeline(&artefact_dir, &run_dir, &config, &StageLines)
    })?;
    let truth_from_model = report.timed("compare", |checks| {
        pipeline_checks::check_poses(&artefact, &summary, checks)
    })?;
    if let Some(truth_from_model) = truth_from_model {
        if summary.target_jsons.is_empty() && truth_from_model.scale > 0.0 {
            // Targets need the model's scale: the truth's unit is a metre, so a robot's
            // calibration would give this. The rerun resumes: only the targets and the report
            // are computed again.
            config.targets.units_per_cm = 0.01 / truth_from_model.scale;
            summary = report.timed("targets", |_| {
                pipeline_checks::run_pipeline(&artefact_dir, &run_dir, &config, &StageLines)
            })?;
        }
        report.timed("compare", |checks| {
            pipeline_checks::check_mesh(&artefact, &summary, &truth_from_model, checks)?;
            pipeline_checks::check_hsi_mask(&artefact, &summary, &true_mask_labels, checks)?;
            pipeline_checks::check_targets(&artefact, &summary, &truth_from_model, checks)
        })?;
        report.timed("mask", |checks| {
            pipeline_checks::check_supplied_mask_targets(
                &artefact_dir,
                &run_dir,
                &summary,
                &config,
                &truth_from_model,
                checks,
            )
        })?;
    }
    report.run_table = Some(summary.table());
    Ok(report)
}
