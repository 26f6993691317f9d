//! `sherd watch`: the sparse model grown while the photos arrive, then the rest of `sherd run`.
//!
//! The watcher polls `ARTEFACT/images/` for complete photos ([`arrival`]), and takes each new
//! one into a [`WatchSession`]: features, pairs with the photos it can overlap, and the model
//! grown by the batch mapper's own loop ([`sherd_sfm::mapper::continue_model`]). The capture
//! ends with a `capture.done` file (in `images/` or the artefact folder), after `until` photos,
//! after an idle time without a new photo, or when [`WatchOptions::end_capture`] is set (the
//! CLI's first Ctrl-C). Then the stages of `sherd run` follow, the sparse stage taking the
//! watched model ([`SparseSource`]): it adds what the watch has not seen (the HSI image, a photo
//! that came after the end), runs the batch mapper's last refinements and writes `02_sparse`
//! as the batch run would, with the same fingerprint, so a later `sherd run` reuses it.
//!
//! A restart of `sherd watch` on the same output folder resumes from `OUT/watch/`
//! ([`session`]): photos seen before (same size, time and content) are not read again.

pub mod arrival;
pub mod session;
pub mod status;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use sherd_io::Control;
use sherd_raster::Camera;
use sherd_sfm::model::{ImageId, Reconstruction};

use crate::pipeline::progress::line;
use crate::pipeline::run::{
    hsi_sparse_image, initial_camera_for, run_artefact_using, sparse_options, Progress, RunConfig,
    RunSummary, SparseSource, Stage, HSI_IMAGE_NAME,
};
use crate::pipeline::sparse::{
    run_sparse_with, ImageSource, SparseImage, SparseOptions, SparseResult, SparseTimings,
};
pub use arrival::{Arrivals, END_MARKER};
pub use session::{Added, PhotoTimings, WatchSession};
pub use status::WatchStatus;

/// How a watch runs and when its capture ends.
#[derive(Debug, Clone)]
pub struct WatchOptions {
    /// Time between two looks at the folder.
    pub poll: Duration,
    /// A photo without a `.done` marker is complete once unchanged this long.
    pub settle: Duration,
    /// End the capture after this many photos (taken or failed).
    pub until: Option<usize>,
    /// End the capture when no new photo came for this long.
    pub idle: Option<Duration>,
    /// Stop after this stage (`Some(Stage::Sparse)`: the sparse model only).
    pub last_stage: Option<Stage>,
    /// Set it to end the capture (the CLI's first Ctrl-C).
    pub end_capture: Arc<AtomicBool>,
}

impl Default for WatchOptions {
    fn default() -> Self {
        Self {
            poll: Duration::from_millis(200),
            settle: Duration::from_millis(500),
            until: None,
            idle: None,
            last_stage: None,
            end_capture: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// Why the capture ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CaptureEnd {
    /// A `capture.done` file.
    Marker,
    /// `until` photos.
    Count,
    /// No new photo for the idle time.
    Idle,
    /// [`WatchOptions::end_capture`].
    Ended,
}

/// What a watch did.
pub struct WatchOutcome {
    /// Why the capture ended.
    pub end: CaptureEnd,
    /// Per photo taken: its name and the time of each step.
    pub photos: Vec<(String, PhotoTimings)>,
    /// Seconds from the last photo's arrival to the finished sparse model.
    pub seconds_to_model_after_last_photo: f64,
    /// The stages run after the capture.
    pub summary: RunSummary,
}

/// Watches `artefact_dir/images` into `out_dir` until the capture ends, then runs the stages
/// of `sherd run` (up to [`WatchOptions::last_stage`]). `config` `None`: the artefact's
/// sherd.toml, else the defaults.
pub fn watch_artefact(
    artefact_dir: &Path,
    out_dir: &Path,
    config: Option<&RunConfig>,
    options: &WatchOptions,
    progress: &dyn Progress,
) -> anyhow::Result<WatchOutcome> {
    let start = Instant::now();
    let cfg = match config {
        Some(c) => c.clone(),
        None => {
            let p = artefact_dir.join("sherd.toml");
            if p.exists() {
                RunConfig::read(&p)?
            } else {
                RunConfig::default()
            }
        }
    };
    cfg.validate()?;
    let images_dir = artefact_dir.join("images");
    std::fs::create_dir_all(&images_dir)
        .with_context(|| format!("cannot create {}", images_dir.display()))?;
    let watch_dir = out_dir.join("watch");
    std::fs::create_dir_all(&watch_dir)
        .with_context(|| format!("cannot create {}", watch_dir.display()))?;
    let control = progress.control().unwrap_or_default();
    let pool = (cfg.run.threads > 0)
        .then(|| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(cfg.run.threads)
                .build()
        })
        .transpose()
        .context("cannot start the worker threads")?;
    let capture = || {
        capture_photos(
            artefact_dir,
            out_dir,
            &images_dir,
            &cfg,
            options,
            &control,
            start,
        )
    };
    let captured = match &pool {
        Some(p) => p.install(capture)?,
        None => capture()?,
    };
    let Captured {
        session,
        end,
        photos,
        last_arrival,
    } = captured;
    let Some(session) = session else {
        anyhow::bail!(
            "{}: the capture ended without a usable photo",
            images_dir.display()
        );
    };
    line(&format!(
        "watch: capture ended ({end:?}) with {} photos; finishing",
        session.photos().len()
    ));
    let source = WatchSource {
        session: Mutex::new(session),
        watch_dir: watch_dir.clone(),
        model_done: Mutex::new(None),
    };
    let summary = run_artefact_using(
        artefact_dir,
        out_dir,
        Some(&cfg),
        progress,
        Some(&source),
        options.last_stage,
    )?;
    let model_done = source
        .model_done
        .lock()
        .ok()
        .and_then(|t| *t)
        .unwrap_or_else(Instant::now);
    let seconds = model_done
        .saturating_duration_since(last_arrival.unwrap_or(model_done))
        .as_secs_f64();
    if let Ok(session) = source.session.lock() {
        let mut s = WatchStatus::of(&session, "done");
        s.elapsed_seconds = start.elapsed().as_secs_f64();
        session::write_json(&watch_dir.join("status.json"), &s)?;
    }
    Ok(WatchOutcome {
        end,
        photos,
        seconds_to_model_after_last_photo: seconds,
        summary,
    })
}

struct Captured {
    session: Option<WatchSession>,
    end: CaptureEnd,
    photos: Vec<(String, PhotoTimings)>,
    last_arrival: Option<Instant>,
}

/// The acquisition loop: takes each complete photo as it lands until the capture ends.
fn capture_photos(
    artefact_dir: &Path,
    out_dir: &Path,
    images_dir: &Path,
    cfg: &RunConfig,
    options: &WatchOptions,
    control: &Control,
    start: Instant,
) -> anyhow::Result<Captured> {
    let watch_dir = &out_dir.join("watch");
    let mut hsi = HsiArrival::default();
    let mut arrivals = Arrivals::new(images_dir, options.settle);
    let mut session: Option<WatchSession> = None;
    let mut common: Option<(Camera, &'static str)> = None;
    let mut photos = Vec::new();
    // Photos that failed before a session existed (their quick fingerprint): not re-read.
    let mut unreadable: HashMap<String, (u64, u128)> = HashMap::new();
    let mut last_arrival: Option<Instant> = None;
    let mut last_new = Instant::now();
    let markers = [images_dir.join(END_MARKER), artefact_dir.join(END_MARKER)];
    let mut final_pass = false;
    line(&format!(
        "watch: waiting for photos in {} (end: {END_MARKER}, --until, --idle or Ctrl-C)",
        images_dir.display()
    ));
    let end = loop {
        control.check()?;
        let ended = options.end_capture.load(Ordering::SeqCst);
        if !final_pass && (ended || markers.iter().any(|m| m.exists())) {
            // The capture is over: every photo in the folder is complete, settled or not.
            final_pass = true;
            arrivals = Arrivals::new(images_dir, Duration::ZERO);
        }
        let mut took_any = false;
        for (name, path) in arrivals.complete()? {
            if session.as_ref().is_some_and(|s| s.is_known(&name, &path)) {
                continue;
            }
            let quick = session::Fingerprint::quick(&path).ok();
            if quick.is_some() && unreadable.get(&name) == quick.as_ref() {
                continue;
            }
            let arrived = Instant::now();
            took_any = true;
            let taken = take_photo(
                &mut session,
                &mut common,
                &name,
                &path,
                watch_dir,
                cfg,
                control,
            );
            match taken {
                Ok(Some((added, timings))) => {
                    last_arrival = Some(arrived);
                    photos.push((name.clone(), timings));
                    report_photo(session.as_ref(), &name, &added, start, watch_dir)?;
                }
                Ok(None) => {}
                Err(e) if sherd_io::is_cancelled_error(e.as_ref()) => return Err(e),
                Err(e) => {
                    line(&format!("watch: {name}: skipped: {e:#}"));
                    match session.as_mut() {
                        Some(s) => {
                            // Not read again until the file changes (the session keeps
                            // those `add` itself refused).
                            if !s.failed().any(|(n, _)| n == name) {
                                s.mark_failed(&name, &path, &format!("{e:#}"))?;
                            }
                            write_status(s, "watching", Some(&name), 0.0, start, watch_dir)?;
                        }
                        None => {
                            if let Some(q) = quick {
                                unreadable.insert(name.clone(), q);
                            }
                        }
                    }
                }
            }
        }
        if let Some(s) = session.as_mut() {
            hsi.take_when_complete(s, artefact_dir, out_dir, cfg, options, final_pass, control)?;
        }
        if took_any {
            last_new = Instant::now();
        }
        // Photos of the folder taken or failed (the HSI image is not one).
        let failed = session.as_ref().map_or(0, |s| {
            s.failed().filter(|(n, _)| *n != HSI_IMAGE_NAME).count()
        });
        let taken = photos.len() + failed + unreadable.len();
        if final_pass {
            break if ended_by_flag(options) {
                CaptureEnd::Ended
            } else {
                CaptureEnd::Marker
            };
        }
        if options.until.is_some_and(|n| taken >= n) {
            break CaptureEnd::Count;
        }
        if options.idle.is_some_and(|idle| last_new.elapsed() >= idle) {
            break CaptureEnd::Idle;
        }
        std::thread::sleep(options.poll);
    };
    if let Some(s) = &session {
        write_status(s, "finishing", None, 0.0, start, watch_dir)?;
    }
    Ok(Captured {
        session,
        end,
        photos,
        last_arrival,
    })
}

/// The HSI capture, taken into the session once its files are complete (unchanged for the
/// settle time): stage 01 of `sherd run` makes its pseudo-RGB image, which joins the model with
/// its own camera while the photos still arrive (matched with every photo, as in the batch
/// chain), so that its registration is not left to the end.
/// Files with their sizes and modification times.
type FileStamps = Vec<(PathBuf, u64, u128)>;

#[derive(Default)]
struct HsiArrival {
    /// The files' sizes and times when last seen, and since when unchanged.
    seen: Option<(FileStamps, Instant)>,
    /// The files as last taken (or tried).
    taken: Option<FileStamps>,
}

impl HsiArrival {
    #[allow(clippy::too_many_arguments)]
    fn take_when_complete(
        &mut self,
        session: &mut WatchSession,
        artefact_dir: &Path,
        out_dir: &Path,
        cfg: &RunConfig,
        options: &WatchOptions,
        final_pass: bool,
        control: &Control,
    ) -> anyhow::Result<()> {
        let stamp = hsi_files(artefact_dir);
        if stamp.is_empty() || self.taken.as_ref() == Some(&stamp) {
            return Ok(());
        }
        let settled = match &self.seen {
            Some((s, since)) if *s == stamp => final_pass || since.elapsed() >= options.settle,
            _ => {
                self.seen = Some((stamp.clone(), Instant::now()));
                final_pass
            }
        };
        if !settled {
            return Ok(());
        }
        self.taken = Some(stamp);
        let made = run_artefact_using(
            artefact_dir,
            out_dir,
            Some(cfg),
            &crate::pipeline::run::Quiet,
            None,
            Some(Stage::PseudoRgb),
        );
        let path = out_dir
            .join(Stage::PseudoRgb.folder_name())
            .join(HSI_IMAGE_NAME);
        match made {
            Ok(_) if path.is_file() => {
                let image = hsi_sparse_image(cfg, &path)?;
                match session.add(&image, &path, control) {
                    Ok(Added::New { registered, .. }) => line(&format!(
                        "watch: HSI image {}",
                        if registered.iter().any(|r| r == HSI_IMAGE_NAME) {
                            "registered"
                        } else {
                            "waiting"
                        }
                    )),
                    Ok(Added::Unchanged) => {}
                    Err(e) if sherd_io::is_cancelled_error(e.as_ref()) => return Err(e),
                    Err(e) => line(&format!("watch: HSI image: skipped: {e:#}")),
                }
            }
            Ok(_) => {}
            Err(e) if sherd_io::is_cancelled_error(e.as_ref()) => return Err(e),
            // Not complete or not readable yet: tried again when its files change.
            Err(e) => line(&format!("watch: HSI capture not usable yet: {e:#}")),
        }
        Ok(())
    }
}

/// The files of the artefact's HSI folder (`hsi/` or `HSI/`, two levels deep) with their
/// sizes and times, sorted; empty without one.
fn hsi_files(artefact_dir: &Path) -> FileStamps {
    let mut out = Vec::new();
    let mut stack: Vec<(PathBuf, usize)> = ["hsi", "HSI"]
        .iter()
        .map(|d| (artefact_dir.join(d), 0))
        .filter(|(d, _)| d.is_dir())
        .take(1)
        .collect();
    while let Some((dir, depth)) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in entries.flatten() {
            let path = entry.path();
            match entry.file_type() {
                Ok(t) if t.is_dir() && depth < 2 => stack.push((path, depth + 1)),
                Ok(t) if t.is_file() => {
                    if let Ok((len, time)) = session::Fingerprint::quick(&path) {
                        out.push((path, len, time));
                    }
                }
                _ => {}
            }
        }
    }
    out.sort();
    out
}

fn ended_by_flag(options: &WatchOptions) -> bool {
    options.end_capture.load(Ordering::SeqCst)
}

/// Takes one photo: opens the session at the first one (its camera from the photo and the
/// `[camera]` section), gives a photo of other intrinsics its own camera. `None`: the session
/// had it already.
fn take_photo(
    session: &mut Option<WatchSession>,
    common: &mut Option<(Camera, &'static str)>,
    name: &str,
    path: &Path,
    watch_dir: &Path,
    cfg: &RunConfig,
    control: &Control,
) -> anyhow::Result<Option<(Added, PhotoTimings)>> {
    let (w, h) = sherd_sift::grey::image_dimensions(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let (own_camera, known, source) = initial_camera_for(&cfg.camera, path, w, h)?;
    if session.is_none() {
        let opts = sparse_options(cfg, known);
        *session = Some(WatchSession::open(watch_dir, &own_camera, &opts, control)?);
        *common = Some((own_camera.clone(), source));
    }
    let (Some(s), Some((camera, _))) = (session.as_mut(), common.as_ref()) else {
        return Ok(None);
    };
    let mut image = SparseImage::from_path(path);
    image.name = name.to_string();
    // Another size or another EXIF focal length: another camera, with its own intrinsics.
    if own_camera != *camera {
        image = image.with_camera(own_camera);
    }
    match s.add(&image, path, control)? {
        Added::Unchanged => Ok(None),
        added @ Added::New { timings, .. } => Ok(Some((added, timings))),
    }
}

/// A line for the operator and the status file after a photo.
fn report_photo(
    session: Option<&WatchSession>,
    name: &str,
    added: &Added,
    start: Instant,
    watch_dir: &Path,
) -> anyhow::Result<()> {
    let (
        Some(s),
        Added::New {
            tested,
            verified,
            registered,
            timings,
        },
    ) = (session, added)
    else {
        return Ok(());
    };
    let model = s.model();
    let registered_now = registered.iter().any(|r| r == name);
    let state = if registered_now || model.image_by_name(name).is_some_and(|i| i.registered) {
        "registered"
    } else {
        "waiting"
    };
    let others: Vec<&str> = registered
        .iter()
        .filter(|r| *r != name)
        .map(String::as_str)
        .collect();
    let mut text = format!(
        "watch: {name}: {state}; {}/{} registered, {} points, {:.2} px; {verified}/{tested} pairs; {:.2} s (features {:.2}, matching {:.2}, mapping {:.2}, saving {:.2})",
        model.num_registered_images(),
        s.photos().len(),
        model.points3d.len(),
        s.mean_reprojection_error(),
        timings.total(),
        timings.features,
        timings.matching,
        timings.mapping,
        timings.saving,
    );
    if !others.is_empty() {
        text.push_str(&format!("; also registered: {}", others.join(", ")));
    }
    line(&text);
    let status = write_status(s, "watching", Some(name), timings.total(), start, watch_dir)?;
    let waiting: usize = status.rings.iter().map(|r| r.waiting.len()).sum();
    if waiting > 0 {
        line(&format!("watch: rings: {}", status.ring_lines().join("; ")));
    }
    Ok(())
}

fn write_status(
    session: &WatchSession,
    state: &str,
    last: Option<&str>,
    seconds: f64,
    start: Instant,
    watch_dir: &Path,
) -> anyhow::Result<WatchStatus> {
    let mut status = WatchStatus::of(session, state);
    status.last_photo = last.map(str::to_string);
    status.last_photo_seconds = seconds;
    status.elapsed_seconds = start.elapsed().as_secs_f64();
    session::write_json(&watch_dir.join("status.json"), &status)?;
    Ok(status)
}

/// The sparse stage's source: the watched session, finished.
struct WatchSource {
    session: Mutex<WatchSession>,
    watch_dir: PathBuf,
    /// When the finished model was ready.
    model_done: Mutex<Option<Instant>>,
}

impl SparseSource for WatchSource {
    fn sparse(
        &self,
        images: &[SparseImage],
        camera: &Camera,
        opts: &SparseOptions,
        control: &Control,
    ) -> anyhow::Result<SparseResult> {
        let mut session = self
            .session
            .lock()
            .map_err(|_| anyhow::anyhow!("the watch session was poisoned by a panic"))?;
        if session.common_camera() != camera || session.options_text() != format!("{opts:?}") {
            line("watch: the run's camera or options differ from the watch's; the sparse model is computed from scratch");
            return Ok(run_sparse_with(images, camera, opts, control)?);
        }
        let start = Instant::now();
        for image in images {
            if session.features(&image.name).is_some() {
                continue;
            }
            let ImageSource::Path(path) = &image.source else {
                anyhow::bail!("{}: an in-memory image cannot join a watch", image.name);
            };
            // A photo the watch could not read is skipped (as during the capture), named.
            match session.add(image, path, control) {
                Ok(_) => {}
                Err(e) if sherd_io::is_cancelled_error(e.as_ref()) => return Err(e),
                Err(e) => line(&format!("watch: {}: skipped: {e:#}", image.name)),
            }
        }
        let model = session.finish(control)?;
        let names: Vec<&str> = images.iter().map(|i| i.name.as_str()).collect();
        let reconstruction = renumbered(&model, &names);
        if let Ok(mut t) = self.model_done.lock() {
            *t = Some(Instant::now());
        }
        let (tested, verified) = session.pair_counts();
        let features = images
            .iter()
            .map(|i| session.features(&i.name).cloned().unwrap_or_default())
            .collect();
        line(&format!(
            "watch: finished the model: {}/{} registered, {} points ({:.2} s); state in {}",
            reconstruction.num_registered_images(),
            reconstruction.images.len(),
            reconstruction.points3d.len(),
            start.elapsed().as_secs_f64(),
            self.watch_dir.display()
        ));
        Ok(SparseResult {
            reconstruction,
            other_models: Vec::new(),
            features,
            num_matched_pairs: tested,
            num_verified_pairs: verified,
            pair_selection: format!(
                "watch: {} previous photos, track rounds, {} view neighbours",
                session::SEQUENTIAL_OVERLAP,
                session::VIEW_NEIGHBOURS
            ),
            timings: SparseTimings {
                mapping: start.elapsed().as_secs_f64(),
                ..Default::default()
            },
        })
    }
}

/// The model with only the images named in `names`, numbered 1.. in that order (as the batch
/// chain numbers its input); observations of other images are dropped, and points left with
/// fewer than two.
pub fn renumbered(model: &Reconstruction, names: &[&str]) -> Reconstruction {
    let new_id: HashMap<ImageId, ImageId> = names
        .iter()
        .enumerate()
        .filter_map(|(k, n)| Some((model.image_by_name(n)?.id, ImageId(k as u32 + 1))))
        .collect();
    let mut out = Reconstruction::new();
    out.cameras = model.cameras.clone();
    let mut points = model.points3d.clone();
    for point in points.values_mut() {
        point.track.retain(|e| new_id.contains_key(&e.image_id));
        for e in &mut point.track {
            e.image_id = new_id[&e.image_id];
        }
    }
    points.retain(|_, p| p.track.len() >= 2);
    for image in model.images.values() {
        let Some(&id) = new_id.get(&image.id) else {
            continue;
        };
        let mut image = image.clone();
        image.id = id;
        for p in &mut image.points2d {
            if p.point3d_id.is_some_and(|pid| !points.contains_key(&pid)) {
                p.point3d_id = None;
            }
        }
        out.images.insert(id, image);
    }
    out.points3d = points;
    out
}
