//! The densification pipeline: images at the working size, view selection, PatchMatch
//! (coarse-to-fine, then a geometric-consistency pass), fusion.

use std::path::Path;

use rayon::prelude::*;

use crate::patchmatch::{patch_match, DepthMap, PatchMatchOptions, StereoInput, MAX_COST};
use crate::select::{depth_range_from_points, select_sources, ViewSelectionOptions};
use crate::{
    fuse, load_view_image, working_size, FusionOptions, MvsError, PointCloud, Scene, View,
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
    pub view_selection: ViewSelectionOptions,
    pub patch_match: PatchMatchOptions,
    /// Photometric iterations at half the working size before the working size (0: none).
    pub coarse_iterations: u32,
    pub fusion: FusionOptions,
    /// Depth range for every view; otherwise taken from the sparse points each view sees.
    pub depth_range: Option<(f64, f64)>,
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
        }
    }
}

impl DensifyOptions {
    pub fn validate(&self) -> Result<(), MvsError> {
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
        if self.max_resolution == 0 {
            return Err(MvsError::InvalidOption(
                "max_resolution must be positive".into(),
            ));
        }
        Ok(())
    }
}

/// What densification produces: the views at the working size, their sources, depth maps
/// (after the last pass) and the fused cloud.
#[derive(Debug, Clone)]
pub struct DenseResult {
    pub views: Vec<View>,
    pub sources: Vec<Vec<usize>>,
    pub depth_maps: Vec<DepthMap>,
    pub cloud: PointCloud,
}

/// Loads every view's image (and mask, `mask_dir/<image name>.png`) at the working size.
pub fn load_images(
    scene: &Scene,
    image_dir: &Path,
    mask_dir: Option<&Path>,
    options: &DensifyOptions,
) -> Result<Vec<ViewImage>, MvsError> {
    scene
        .views
        .par_iter()
        .map(|view| {
            let c = &view.camera;
            let size = working_size(
                c.width,
                c.height,
                options.resolution_level,
                options.max_resolution,
                options.min_resolution,
            );
            let path = image_dir.join(&view.name);
            if !path.is_file() {
                return Err(MvsError::bad_file(&path, "image of the model is missing"));
            }
            let mask = mask_dir.map(|d| d.join(format!("{}.png", view.name)));
            if let Some(m) = &mask {
                if !m.is_file() {
                    return Err(MvsError::bad_file(m, "mask of the image is missing"));
                }
            }
            load_view_image(&path, (c.width, c.height), size, mask.as_deref())
        })
        .collect()
}

/// Reads the images and densifies.
pub fn densify(
    scene: &Scene,
    image_dir: &Path,
    mask_dir: Option<&Path>,
    options: &DensifyOptions,
) -> Result<DenseResult, MvsError> {
    options.validate()?;
    scene.validate()?;
    check_depth_source(scene, options)?;
    let images = load_images(scene, image_dir, mask_dir, options)?;
    densify_images(scene, &images, options)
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

/// Densifies with images already at the working size (`images[i]` belongs to `scene.views[i]`).
pub fn densify_images(
    scene: &Scene,
    images: &[ViewImage],
    options: &DensifyOptions,
) -> Result<DenseResult, MvsError> {
    options.validate()?;
    scene.validate()?;
    check_depth_source(scene, options)?;
    if images.len() != scene.views.len() {
        return Err(MvsError::InvalidScene(format!(
            "{} images for {} views",
            images.len(),
            scene.views.len()
        )));
    }
    for (view, img) in scene.views.iter().zip(images) {
        if img.gray.len() != (img.width * img.height) as usize
            || img.mask.as_ref().is_some_and(|m| m.len() != img.gray.len())
        {
            return Err(MvsError::InvalidScene(format!(
                "image {}: buffers do not match its size",
                view.name
            )));
        }
    }
    let views: Vec<View> = scene
        .views
        .iter()
        .zip(images)
        .map(|(v, img)| v.resized(img.width, img.height))
        .collect();
    let sources: Vec<Vec<usize>> = (0..views.len())
        .map(|r| select_sources(scene, r, &options.view_selection))
        .collect();
    let ranges: Vec<Option<(f64, f64)>> = (0..views.len())
        .map(|r| {
            options
                .depth_range
                .or_else(|| depth_range_from_points(scene, r))
        })
        .collect();
    let pm = &options.patch_match;
    let run_level = |views: &[View],
                     images: &[ViewImage],
                     prior: Option<&[DepthMap]>,
                     geometric: Option<&[DepthMap]>,
                     iterations: u32|
     -> Vec<DepthMap> {
        (0..views.len())
            .into_par_iter()
            .map(|r| {
                let (w, h) = (images[r].width, images[r].height);
                let Some(range) = ranges[r] else {
                    return empty_map(w, h);
                };
                if sources[r].is_empty() {
                    return empty_map(w, h);
                }
                let input = StereoInput {
                    reference: &views[r],
                    reference_image: &images[r],
                    sources: sources[r]
                        .iter()
                        .map(|&s| (&views[s], &images[s], geometric.map(|g| &g[s])))
                        .collect(),
                    depth_range: range,
                    init: prior.map(|p| &p[r]),
                };
                patch_match(&input, pm, iterations, geometric.is_some(), r as u64)
            })
            .collect()
    };
    let mut maps: Option<Vec<DepthMap>> = None;
    if options.coarse_iterations > 0 {
        let coarse_images: Vec<ViewImage> = images.par_iter().map(half_image).collect();
        let coarse_views: Vec<View> = views
            .iter()
            .zip(&coarse_images)
            .map(|(v, img)| v.resized(img.width, img.height))
            .collect();
        maps = Some(run_level(
            &coarse_views,
            &coarse_images,
            None,
            None,
            options.coarse_iterations,
        ));
    }
    let photometric = run_level(&views, images, maps.as_deref(), None, pm.iterations);
    let depth_maps = if pm.geometric_iterations > 0 {
        run_level(
            &views,
            images,
            Some(&photometric),
            Some(&photometric),
            pm.geometric_iterations,
        )
    } else {
        photometric
    };
    let cloud = fuse(&views, images, &depth_maps, &options.fusion)?;
    Ok(DenseResult {
        views,
        sources,
        depth_maps,
        cloud,
    })
}
