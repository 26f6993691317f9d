//! The densification pipeline: images at the working size, view selection, PatchMatch
//! (coarse-to-fine, then a geometric-consistency pass), fusion.
//!
//! Memory model: nothing is held for every view at once but the used-pixel flags of fusion
//! (one bit per depth-map pixel) and the cloud itself. Each image is decoded once into the
//! scratch folder at the working size (the `store` module); each reference view's run loads its
//! own and its sources' grey images (and, in the geometric pass, their depths) through a cache
//! bounded by [`DensifyOptions::cache_mb`] (on AVX-512 it packs each source's 2x2 pixel blocks
//! for the run, 8 bytes a pixel, taken out of the cache's budget), and writes its depth map to the scratch folder when
//! it ends. The coarse level only seeds its own view, so it runs just before the view's
//! photometric pass and is never stored. Fusion walks the references in order and holds the
//! maps and colours of one reference and its [`DensifyOptions::max_fusion_neighbors`]
//! neighbours. So memory grows with the working size and the number of sources and threads,
//! not with the number of views; [`densify_from`] estimates it first and refuses a run that
//! cannot fit in the memory the system has left.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;

use crate::fusion::fuse_views;
use crate::patchmatch::{patch_match_until, DepthMap, PatchMatchOptions, StereoInput, MAX_COST};
use crate::select::{depth_range_from_points, select_sources, ViewSelectionOptions};
use crate::store::{Key, Pass, Store};
use crate::{
    capture_working_sizes, working_size, FusionOptions, MvsError, PointCloud, Scene, View,
    ViewImage,
};

/// Options of densification. Defaults mirror OpenMVS DensifyPointCloud's.
#[derive(Debug, Clone, PartialEq)]
pub struct DensifyOptions {
    /// Depth maps at 1 / 2^level of the image size (OpenMVS `--resolution-level`, default 1).
    pub resolution_level: u32,
    /// Larger image side at most this (OpenMVS `--max-resolution`, default 3200).
    pub max_resolution: u32,
    /// ... and at least this, unless the image is smaller (OpenMVS `--min-resolution`, 640).
    pub min_resolution: u32,
    /// Source-view selection.
    pub view_selection: ViewSelectionOptions,
    /// PatchMatch (default: 2 iterations at the working size).
    pub patch_match: PatchMatchOptions,
    /// Photometric iterations at half the working size before the working size (0: none).
    pub coarse_iterations: u32,
    /// Fusion of the depth maps.
    pub fusion: FusionOptions,
    /// Depth range for every view; otherwise taken from the sparse points each view sees.
    pub depth_range: Option<(f64, f64)>,
    /// Megabytes of images and depth maps kept in memory between their uses (the rest is
    /// read back from the scratch folder). Default 1024.
    pub cache_mb: usize,
    /// Views fusion checks each reference pixel against: all others up to this many, else the
    /// ones sharing the most sparse points with the reference (COLMAP fuses over each image's
    /// overlapping images likewise). Default 24.
    pub max_fusion_neighbors: usize,
    /// Megapixels of all depth maps together at most (0: no limit); a capture over it gets all
    /// its working sizes scaled down by one factor ([`capture_working_sizes`]). Default 120:
    /// 66 photos of 12 MP at level 1 are scaled by 0.78, 216 of 45 MP get 915 x 610 maps.
    pub max_megapixels: f64,
}

impl Default for DensifyOptions {
    fn default() -> Self {
        Self {
            resolution_level: 1,
            max_resolution: 3200,
            min_resolution: 640,
            view_selection: ViewSelectionOptions::default(),
            patch_match: PatchMatchOptions {
                iterations: 2,
                ..PatchMatchOptions::default()
            },
            coarse_iterations: 4,
            fusion: FusionOptions::default(),
            depth_range: None,
            cache_mb: 1024,
            max_fusion_neighbors: 24,
            max_megapixels: 120.0,
        }
    }
}

impl DensifyOptions {
    /// The working size of each image of a capture whose full sizes are `sizes`.
    pub fn working_sizes(&self, sizes: &[(u32, u32)]) -> Vec<(u32, u32)> {
        capture_working_sizes(
            sizes,
            self.resolution_level,
            self.max_resolution,
            self.min_resolution,
            (self.max_megapixels.max(0.0) * 1e6) as u64,
        )
    }

    /// Checks the options' ranges (depth range, limits, PatchMatch and fusion options).
    pub fn validate(&self) -> Result<(), MvsError> {
        if !(self.max_megapixels.is_finite() && self.max_megapixels >= 0.0) {
            return Err(MvsError::InvalidOption(format!(
                "max_megapixels {} is not a number >= 0",
                self.max_megapixels
            )));
        }
        self.patch_match.validate()?;
        self.fusion.validate()?;
        if self.view_selection.num_sources == 0 {
            return Err(MvsError::InvalidOption(
                "num_sources must be at least 1".into(),
            ));
        }
        if let Some((lo, hi)) = self.depth_range {
            if !(lo > 0.0 && hi > lo && hi.is_finite()) {
                return Err(MvsError::InvalidOption(format!(
                    "depth range ({lo}, {hi}) is not 0 < min < max"
                )));
            }
        }
        if self.max_fusion_neighbors == 0 {
            return Err(MvsError::InvalidOption(
                "max_fusion_neighbors must be at least 1".into(),
            ));
        }
        if self.max_resolution == 0 {
            return Err(MvsError::InvalidOption(
                "max_resolution must be positive".into(),
            ));
        }
        Ok(())
    }
}

/// What densification produces: the views at the working size, their sources, the fused
/// cloud, and the final depth maps (kept on disk, read back one at a time).
#[derive(Debug)]
pub struct DenseResult {
    /// The views at their working sizes.
    pub views: Vec<View>,
    /// Source views of each view (indices into `views`).
    pub sources: Vec<Vec<usize>>,
    /// The final depth maps.
    pub depth_maps: DepthMaps,
    /// The fused cloud.
    pub cloud: PointCloud,
    /// Largest number of bytes the image and depth-map cache held at once.
    pub cache_peak_bytes: usize,
}

/// The final depth maps of a densification, stored in its scratch folder (removed when this
/// is dropped).
#[derive(Debug)]
pub struct DepthMaps {
    store: Arc<Store>,
    pass: Pass,
    len: usize,
}

impl DepthMaps {
    /// Number of maps (one per view).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no maps.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The depth map of view `view`, read from the scratch folder.
    pub fn get(&self, view: usize) -> Result<DepthMap, MvsError> {
        if view >= self.len {
            return Err(MvsError::InvalidOption(format!(
                "depth map {view} of {}",
                self.len
            )));
        }
        Ok((*self.store.map(self.pass, view)?).clone())
    }
}

/// Progress of a long densification, reported per view and step.
pub trait Progress: Sync {
    /// A step of `total` items begins (`"depth maps"`, `"geometric"`, `"fusion"`, ...).
    fn begin(&self, _step: &str, _total: usize) {}
    /// One item of the step is done.
    fn tick(&self, _step: &str) {}
    /// True when the caller wants the densification stopped: checked before each view's work
    /// and before each row of its PatchMatch sweeps, which then returns [`MvsError::Cancelled`].
    fn should_stop(&self) -> bool {
        false
    }
}

/// The library-wide control ([`sherd_io::Control`]): events as ("densify", step, done, total),
/// stopped by [`sherd_io::Control::cancel`].
pub struct ControlProgress {
    control: sherd_io::Control,
    done: std::sync::Mutex<(String, usize, usize)>,
}

impl ControlProgress {
    /// Reports to `control`.
    pub fn new(control: &sherd_io::Control) -> Self {
        Self {
            control: control.clone(),
            done: std::sync::Mutex::new((String::new(), 0, 0)),
        }
    }
}

impl Progress for ControlProgress {
    fn begin(&self, step: &str, total: usize) {
        if let Ok(mut d) = self.done.lock() {
            *d = (step.to_string(), 0, total);
        }
        self.control.progress("densify", step, 0, total);
    }
    fn tick(&self, step: &str) {
        let Ok(mut d) = self.done.lock() else {
            return;
        };
        if d.0 == step {
            d.1 += 1;
            let (done, total) = (d.1, d.2);
            drop(d);
            self.control.progress("densify", step, done, total);
        }
    }
    fn should_stop(&self) -> bool {
        self.control.is_cancelled()
    }
}

/// `Err(Cancelled)` when `progress` asks to stop.
fn check_stop(progress: &dyn Progress) -> Result<(), MvsError> {
    if progress.should_stop() {
        return Err(sherd_io::Cancelled.into());
    }
    Ok(())
}

/// Progress that reports nothing.
pub struct NoProgress;

impl Progress for NoProgress {}

/// Where densification reads the views' images from, at the working size.
pub trait ImageSource: Sync {
    /// The image (and mask) of view `view`, resampled to `size`.
    fn load(&self, view: usize, size: (u32, u32)) -> Result<ViewImage, MvsError>;
    /// The working size of view `view`.
    fn size(&self, view: usize) -> (u32, u32);
}

/// The images of a model's folder (and its masks, `mask_dir/<image name>.png`), resampled to
/// the sizes a stage works at.
pub struct FolderImages<'a> {
    /// The views and sparse points.
    pub scene: &'a Scene,
    /// Folder of the images (the views' names are relative to it).
    pub image_dir: &'a Path,
    /// Folder of the masks, if any.
    pub mask_dir: Option<&'a Path>,
    /// Working size per view.
    pub sizes: Vec<(u32, u32)>,
    /// Accept masks of any size (resampled to the working size), not only of the image's full
    /// or working size.
    pub any_mask_size: bool,
}

impl<'a> FolderImages<'a> {
    /// The images as densification with `options` reads them ([`DensifyOptions::working_sizes`]).
    pub fn for_densify(
        scene: &'a Scene,
        image_dir: &'a Path,
        mask_dir: Option<&'a Path>,
        options: &DensifyOptions,
    ) -> Self {
        let full: Vec<(u32, u32)> = scene
            .views
            .iter()
            .map(|v| (v.camera.width, v.camera.height))
            .collect();
        Self {
            scene,
            image_dir,
            mask_dir,
            sizes: options.working_sizes(&full),
            any_mask_size: false,
        }
    }

    /// The images as texturing with `options` reads them (no masks, no size limit).
    pub fn for_texture(
        scene: &'a Scene,
        image_dir: &'a Path,
        options: &crate::texture::TextureOptions,
    ) -> Self {
        let sizes = scene
            .views
            .iter()
            .map(|v| {
                let c = &v.camera;
                working_size(c.width, c.height, options.resolution_level, u32::MAX, 0)
            })
            .collect();
        Self {
            scene,
            image_dir,
            mask_dir: None,
            sizes,
            any_mask_size: false,
        }
    }

    /// The images (and masks) as mesh refinement with `options` reads them
    /// ([`RefineOptions::working_sizes`](crate::refine::RefineOptions::working_sizes)); masks
    /// of any size (those of the masks stage are at the densification size) are resampled.
    pub fn for_refine(
        scene: &'a Scene,
        image_dir: &'a Path,
        mask_dir: Option<&'a Path>,
        options: &crate::refine::RefineOptions,
    ) -> Self {
        let full: Vec<(u32, u32)> = scene
            .views
            .iter()
            .map(|v| (v.camera.width, v.camera.height))
            .collect();
        Self {
            scene,
            image_dir,
            mask_dir,
            sizes: options.working_sizes(&full),
            any_mask_size: true,
        }
    }
}

impl ImageSource for FolderImages<'_> {
    fn load(&self, view: usize, size: (u32, u32)) -> Result<ViewImage, MvsError> {
        let view = &self.scene.views[view];
        let c = &view.camera;
        let path = self.image_dir.join(&view.name);
        if !path.is_file() {
            return Err(MvsError::bad_file(&path, "image of the model is missing"));
        }
        let mask = self.mask_dir.map(|d| d.join(format!("{}.png", view.name)));
        if let Some(m) = &mask {
            if !m.is_file() {
                return Err(MvsError::bad_file(m, "mask of the image is missing"));
            }
        }
        crate::images::load_view_image_with(
            &path,
            (c.width, c.height),
            size,
            mask.as_deref(),
            self.any_mask_size,
        )
    }

    fn size(&self, view: usize) -> (u32, u32) {
        self.sizes[view]
    }
}

/// Images already in memory at the working size (`images[i]` belongs to view `i`).
pub struct MemoryImages<'a>(pub &'a [ViewImage]);

impl ImageSource for MemoryImages<'_> {
    fn load(&self, view: usize, _size: (u32, u32)) -> Result<ViewImage, MvsError> {
        Ok(self.0[view].clone())
    }

    fn size(&self, view: usize) -> (u32, u32) {
        (self.0[view].width, self.0[view].height)
    }
}

/// Loads every view's image (and mask, `mask_dir/<image name>.png`) at the working size.
/// This holds them all: for small scenes and benchmarks; [`densify`] streams instead.
pub fn load_images(
    scene: &Scene,
    image_dir: &Path,
    mask_dir: Option<&Path>,
    options: &DensifyOptions,
) -> Result<Vec<ViewImage>, MvsError> {
    let source = FolderImages::for_densify(scene, image_dir, mask_dir, options);
    (0..scene.views.len())
        .into_par_iter()
        .map(|v| source.load(v, source.size(v)))
        .collect()
}

/// Reads the images and densifies, with a scratch folder in the system's temporary folder.
pub fn densify(
    scene: &Scene,
    image_dir: &Path,
    mask_dir: Option<&Path>,
    options: &DensifyOptions,
) -> Result<DenseResult, MvsError> {
    let source = FolderImages::for_densify(scene, image_dir, mask_dir, options);
    densify_from(scene, &source, options, &temp_scratch(), &NoProgress)
}

/// Densifies with images already at the working size (`images[i]` belongs to `scene.views[i]`).
pub fn densify_images(
    scene: &Scene,
    images: &[ViewImage],
    options: &DensifyOptions,
) -> Result<DenseResult, MvsError> {
    crate::images::check_view_images(&scene.views, images, true)?;
    densify_from(
        scene,
        &MemoryImages(images),
        options,
        &temp_scratch(),
        &NoProgress,
    )
}

/// A fresh scratch folder name in the system's temporary folder.
fn temp_scratch() -> PathBuf {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    std::env::temp_dir().join(format!(
        "sherd-densify-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ))
}

fn check_depth_source(scene: &Scene, options: &DensifyOptions) -> Result<(), MvsError> {
    if options.depth_range.is_none() && scene.points.is_empty() {
        return Err(MvsError::InvalidScene(
            "the model has no sparse points and no depth range was given".into(),
        ));
    }
    Ok(())
}

/// Halves an image (2x2 box filter on grey levels; mask by its top-left pixel).
fn half_image(img: &ViewImage) -> ViewImage {
    let (w, h) = (
        (img.width / 2).max(1) as usize,
        (img.height / 2).max(1) as usize,
    );
    let sw = img.width as usize;
    let mut gray = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let x1 = (2 * x + 1).min(sw - 1);
            let y1 = (2 * y + 1).min(img.height as usize - 1);
            gray[y * w + x] = 0.25
                * (img.gray[2 * y * sw + 2 * x]
                    + img.gray[2 * y * sw + x1]
                    + img.gray[y1 * sw + 2 * x]
                    + img.gray[y1 * sw + x1]);
        }
    }
    let mask = img.mask.as_ref().map(|m| {
        (0..w * h)
            .map(|i| m[2 * (i / w) * sw + 2 * (i % w)])
            .collect()
    });
    ViewImage {
        width: w as u32,
        height: h as u32,
        gray,
        rgb: Vec::new(),
        mask,
    }
}

fn empty_map(w: u32, h: u32) -> DepthMap {
    let n = (w * h) as usize;
    DepthMap {
        width: w,
        height: h,
        depth: vec![0.0; n],
        normal: vec![[0.0, 0.0, -1.0]; n],
        cost: vec![MAX_COST; n],
    }
}

/// Bytes one PatchMatch run holds besides the cache, at `pixels` per view with `sources`
/// sources: its reference and source grey images and half-size copies, the prior map, the
/// sources' depths and its own output (the packed blocks count against the cache).
fn run_working_set(pixels: usize, sources: usize) -> usize {
    let grey = pixels * 5; // f32 grey + mask
    let map = pixels * 20; // depth, cost, 3 normal floats
    (1 + sources) * grey * 5 / 4 + 2 * map + sources * pixels * 4
}

/// The sizes the working sets grow with: the largest view's pixels, the most sources of a
/// view, and the PatchMatch runs at once.
struct RunShape {
    pixels: usize,
    max_sources: usize,
    threads: usize,
}

impl RunShape {
    fn of(views: &[View], sources: &[Vec<usize>]) -> Self {
        Self {
            pixels: views
                .iter()
                .map(|v| v.camera.width as usize * v.camera.height as usize)
                .max()
                .unwrap_or(0),
            max_sources: sources.iter().map(Vec::len).max().unwrap_or(0),
            threads: rayon::current_num_threads().min(views.len()).max(1),
        }
    }

    /// Bytes of the sources' packed 2x2 blocks the concurrent runs hold (8 a pixel).
    fn packed_bytes(&self) -> usize {
        self.threads * self.max_sources * self.pixels * 8
    }
}

/// Bytes fusion holds besides the cache: the maps and colours of a reference and its
/// neighbours, and the used flags of every view.
fn fusion_working_set(pixels: usize, neighbours: usize, views: usize) -> usize {
    (1 + neighbours) * pixels * 23 + views * pixels / 8
}

/// Memory the system can still give this process, from `/proc/meminfo` (`None` elsewhere).
fn available_memory() -> Option<usize> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: usize = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuses, before any work, a densification whose working set cannot fit in memory.
fn check_memory(
    views: &[View],
    sources: &[Vec<usize>],
    options: &DensifyOptions,
) -> Result<usize, MvsError> {
    let RunShape {
        pixels,
        max_sources,
        threads,
    } = RunShape::of(views, sources);
    let neighbours = options
        .max_fusion_neighbors
        .min(views.len().saturating_sub(1));
    let working = (threads * run_working_set(pixels, max_sources)).max(fusion_working_set(
        pixels,
        neighbours,
        views.len(),
    ));
    let need = working.saturating_add(options.cache_mb.saturating_mul(1 << 20));
    if let Some(available) = available_memory() {
        if need > available {
            let gib = |b: usize| b as f64 / (1u64 << 30) as f64;
            return Err(MvsError::InsufficientMemory(format!(
                "densify needs about {:.1} GiB ({} views of up to {} pixels, {threads} threads, \
                 {max_sources} sources, a {} MB cache) but {:.1} GiB are available; lower \
                 densify.max_resolution, raise densify.resolution_level or lower densify.cache_mb",
                gib(need),
                views.len(),
                pixels,
                options.cache_mb,
                gib(available)
            )));
        }
    }
    Ok(need)
}

/// Views whose depth maps fusion checks a reference's pixels against: every other view when
/// there are at most `max` of them, else the `max` that share the most sparse points with it
/// (in view order, as the full search visits them).
fn fusion_neighbours(scene: &Scene, max: usize) -> Vec<Vec<usize>> {
    let n = scene.views.len();
    if n <= max + 1 {
        return (0..n)
            .map(|r| (0..n).filter(|&j| j != r).collect())
            .collect();
    }
    let mut shared = vec![0u32; n * n];
    for p in &scene.points {
        for &a in &p.views {
            for &b in &p.views {
                if a != b {
                    shared[a as usize * n + b as usize] += 1;
                }
            }
        }
    }
    (0..n)
        .map(|r| {
            let row = &shared[r * n..(r + 1) * n];
            let mut order: Vec<usize> = (0..n).filter(|&j| j != r && row[j] > 0).collect();
            order.sort_by(|&a, &b| row[b].cmp(&row[a]).then(a.cmp(&b)));
            order.truncate(max);
            order.sort_unstable();
            order
        })
        .collect()
}

/// Densifies the images of `source`, keeping working data in `scratch` (created, and removed
/// when the result is dropped). See the module docs for what is held in memory.
pub fn densify_from(
    scene: &Scene,
    source: &dyn ImageSource,
    options: &DensifyOptions,
    scratch: &Path,
    progress: &dyn Progress,
) -> Result<DenseResult, MvsError> {
    options.validate()?;
    scene.validate()?;
    check_depth_source(scene, options)?;
    let n = scene.views.len();
    let views: Vec<View> = (0..n)
        .map(|v| {
            let (w, h) = source.size(v);
            scene.views[v].resized(w, h)
        })
        .collect();
    let sources: Vec<Vec<usize>> = (0..n)
        .map(|r| select_sources(scene, r, &options.view_selection))
        .collect();
    let ranges: Vec<Option<(f64, f64)>> = (0..n)
        .map(|r| {
            options
                .depth_range
                .or_else(|| depth_range_from_points(scene, r))
        })
        .collect();
    check_memory(&views, &sources, options)?;
    // The runs' packed source blocks come out of the cache's budget, so that `cache_mb`
    // still bounds what densification holds beyond its working images and maps.
    let store = Arc::new(Store::new(
        scratch.to_path_buf(),
        options
            .cache_mb
            .saturating_mul(1 << 20)
            .saturating_sub(RunShape::of(&views, &sources).packed_bytes()),
    )?);

    // Each image decoded once, at the working size, into the scratch folder.
    progress.begin("images", n);
    (0..n).into_par_iter().try_for_each(|v| {
        check_stop(progress)?;
        let size = (views[v].camera.width, views[v].camera.height);
        let img = source.load(v, size)?;
        if (img.width, img.height) != size
            || img.gray.len() != (img.width * img.height) as usize
            || img.mask.as_ref().is_some_and(|m| m.len() != img.gray.len())
        {
            return Err(MvsError::InvalidScene(format!(
                "image {}: buffers do not match its size",
                views[v].name
            )));
        }
        store.put_image(v, &img)?;
        progress.tick("images");
        Ok::<_, MvsError>(())
    })?;

    let pm = &options.patch_match;
    // One PatchMatch run on reference `r` with its sources' images (and, for the geometric
    // pass, their depths from `geometric`), starting from `init`.
    let run = |r: usize,
               half: bool,
               init: Option<&DepthMap>,
               geometric: Option<Pass>,
               iterations: u32|
     -> Result<DepthMap, MvsError> {
        let image = |v: usize| {
            if half {
                store.half_grey(v, half_image)
            } else {
                store.grey(v)
            }
        };
        let reference_image = image(r)?;
        let (w, h) = (reference_image.width, reference_image.height);
        let (Some(range), false) = (ranges[r], sources[r].is_empty()) else {
            return Ok(empty_map(w, h));
        };
        let view_at = |v: usize, img: &ViewImage| views[v].resized(img.width, img.height);
        let reference = view_at(r, &reference_image);
        let mut source_data = Vec::with_capacity(sources[r].len());
        for &s in &sources[r] {
            let img = image(s)?;
            let depth = geometric.map(|pass| store.depth(pass, s)).transpose()?;
            source_data.push((view_at(s, &img), img, depth));
        }
        let input = StereoInput {
            reference: &reference,
            reference_image: &reference_image,
            sources: source_data
                .iter()
                .map(|(v, img, d)| (v, &**img, d.as_deref()))
                .collect(),
            depth_range: range,
            init,
        };
        patch_match_until(
            &input,
            pm,
            iterations,
            geometric.is_some(),
            r as u64,
            &|| progress.should_stop(),
        )
        .ok_or_else(|| sherd_io::Cancelled.into())
    };

    // Coarse level and photometric pass per reference: the coarse map only seeds its own view.
    progress.begin("depth maps", n);
    (0..n).into_par_iter().try_for_each(|r| {
        check_stop(progress)?;
        let coarse = if options.coarse_iterations > 0 {
            Some(run(r, true, None, None, options.coarse_iterations)?)
        } else {
            None
        };
        let map = run(r, false, coarse.as_ref(), None, pm.iterations)?;
        store.put_map(Pass::Photometric, r, &map)?;
        progress.tick("depth maps");
        Ok::<_, MvsError>(())
    })?;
    store.forget(|k| !matches!(k, Key::HalfGrey(_)));
    let final_pass = if pm.geometric_iterations > 0 {
        progress.begin("geometric", n);
        (0..n).into_par_iter().try_for_each(|r| {
            check_stop(progress)?;
            let prior = store.map(Pass::Photometric, r)?;
            let map = run(
                r,
                false,
                Some(&prior),
                Some(Pass::Photometric),
                pm.geometric_iterations,
            )?;
            store.put_map(Pass::Geometric, r, &map)?;
            progress.tick("geometric");
            Ok::<_, MvsError>(())
        })?;
        store.remove_maps(Pass::Photometric, n);
        Pass::Geometric
    } else {
        Pass::Photometric
    };
    store.forget(|k| matches!(k, Key::Map(..)));

    check_stop(progress)?;
    let neighbours = fusion_neighbours(scene, options.max_fusion_neighbors);
    progress.begin("fusion", n);
    let cloud = fuse_views(
        &views,
        &neighbours,
        |v| store.map(final_pass, v),
        |v| store.rgb(v),
        &options.fusion,
        &|| progress.tick("fusion"),
    )?;
    let cache_peak_bytes = store.peak_bytes();
    Ok(DenseResult {
        views,
        sources,
        depth_maps: DepthMaps {
            store,
            pass: final_pass,
            len: n,
        },
        cloud,
        cache_peak_bytes,
    })
}
