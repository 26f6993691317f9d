//! Texturing of a mesh from calibrated photos, after OpenMVS TextureMesh and Waechter et al.
//! 2014 ("Let there be color!"):
//!
//! 1. per-face visibility by ray casting (frustum, facing, occlusion of the centroid and the
//!    corners) with a data term from the projected area in pixels (resolution and angle at once),
//!    less the views whose colour of the face disagrees with the others' (photo-consistency:
//!    occluders that the mesh lacks);
//! 2. view selection on the face adjacency graph: Potts smoothness, ICM from the best views;
//! 3. charts = connected faces with one view, UVs by projecting into that view;
//! 4. atlas packing of the charts' image rectangles (shelf packing, scaled down to fit the
//!    maximum texture size);
//! 5. global seam levelling: per-vertex colour corrections that agree across seams and vary
//!    smoothly inside charts, interpolated over every texel;
//! 6. baking by bilinear sampling, gutters of real image content around each chart.
//!
//! Faces that no view sees get the mean colour (or their vertex colours' mean).

mod atlas;
mod bake;
mod charts;
mod consistency;
mod labeling;
mod levelling;
mod quality;
mod visibility;

pub use quality::DataTerm;

use std::path::Path;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use sherd_io::Control;
use sherd_raster::raycast::RayCaster;
use sherd_raster::Mesh;

use crate::{FolderImages, ImageSource, MemoryImages, MvsError, Scene, View, ViewImage};

/// Options of texturing. Defaults follow OpenMVS TextureMesh where it has the option.
#[derive(Debug, Clone, PartialEq)]
pub struct TextureOptions {
    /// Images at 1 / 2^level of their size (OpenMVS `--resolution-level`, default 0). Only used
    /// by [`load_texture_images`]; `texture_mesh` takes images of any size.
    pub resolution_level: u32,
    /// Largest atlas side in texels (OpenMVS `--max-texture-size`, default 8192); a larger
    /// atlas is scaled down uniformly.
    pub max_texture_size: u32,
    /// Views that see a face at a cosine below this (between face normal and the ray to the
    /// camera) are not used for it. Default 0.1 (about 84 degrees).
    pub min_view_cosine: f64,
    /// Potts weight of a label change between adjacent faces, relative to the data cost in
    /// [0, 1] (1 - quality / best quality of the face). Larger: fewer, larger charts. Default 0.5.
    pub smoothness: f64,
    /// Sweeps of iterated conditional modes over the faces. Default 10.
    pub smoothness_iterations: u32,
    /// Global seam levelling on or off (OpenMVS `--global-seam-leveling`, default on).
    pub seam_levelling: bool,
    /// Weight of the smoothness of the colour corrections inside a chart against agreement on
    /// seams (1 / lambda of Waechter et al., who use lambda = 0.1). Default 10.
    pub levelling_smoothness: f64,
    /// Gutter around each chart, in texels, filled with the image around the chart (against
    /// bleeding under bilinear filtering and mip-mapping). Default 4.
    pub padding: u32,
    /// Occlusion test tolerance, relative to the distance from the camera. Default 2e-3.
    pub occlusion_tolerance: f64,
    /// What measures how well a view sees a face. Default: the projected area (on Sceaux the
    /// gradient magnitude integral of Waechter et al. and OpenMVS gave a slightly larger colour
    /// error and three times as many charts).
    pub data_term: DataTerm,
    /// The data term is multiplied by cos^k of the viewing angle: frontal views are least
    /// sensitive to geometric error (a depth error shifts the texture by about its size times
    /// the tangent of the angle), and view-dependent shading differs least from a frontal
    /// look. Default 8 (Sceaux, colour error of re-renders in three photos, held out or not:
    /// k = 0, 4, 8 gave 20.9, 17.8, 16.5 in 100_7105).
    pub cosine_exponent: f64,
    /// Photo-consistency: a view whose mean colour of a face has an unnormalised Gaussian
    /// value below this, under the colours of the face's other views, is not used for it (an
    /// occluder the mesh lacks, a reflection). OpenMVS `--outlier-threshold`, default 6e-2;
    /// 0 turns it off.
    pub outlier_threshold: f64,
}

impl Default for TextureOptions {
    fn default() -> Self {
        Self {
            resolution_level: 0,
            max_texture_size: 8192,
            min_view_cosine: 0.1,
            smoothness: 0.5,
            smoothness_iterations: 10,
            seam_levelling: true,
            levelling_smoothness: 10.0,
            padding: 4,
            occlusion_tolerance: 2e-3,
            outlier_threshold: 6e-2,
            data_term: DataTerm::Area,
            cosine_exponent: 8.0,
        }
    }
}

impl TextureOptions {
    /// Checks the ranges of the options (texture size, cosines, smoothness, padding, ...).
    pub fn validate(&self) -> Result<(), MvsError> {
        let bad = |m: String| Err(MvsError::InvalidOption(m));
        if !(64..=32768).contains(&self.max_texture_size) {
            return bad(format!(
                "max_texture_size {} is not in 64..=32768",
                self.max_texture_size
            ));
        }
        if !(self.min_view_cosine.is_finite() && (0.0..1.0).contains(&self.min_view_cosine)) {
            return bad(format!(
                "min_view_cosine {} is not in [0, 1)",
                self.min_view_cosine
            ));
        }
        if !(self.smoothness.is_finite() && self.smoothness >= 0.0) {
            return bad(format!("smoothness {} is negative", self.smoothness));
        }
        if !(self.levelling_smoothness.is_finite() && self.levelling_smoothness > 0.0) {
            return bad(format!(
                "levelling_smoothness {} is not positive",
                self.levelling_smoothness
            ));
        }
        if self.padding > 64 {
            return bad(format!("padding {} is above 64 texels", self.padding));
        }
        if !(self.occlusion_tolerance.is_finite() && (0.0..0.5).contains(&self.occlusion_tolerance))
        {
            return bad(format!(
                "occlusion_tolerance {} is not in [0, 0.5)",
                self.occlusion_tolerance
            ));
        }
        if !(self.outlier_threshold.is_finite() && (0.0..1.0).contains(&self.outlier_threshold)) {
            return bad(format!(
                "outlier_threshold {} is not in [0, 1)",
                self.outlier_threshold
            ));
        }
        if !(self.cosine_exponent.is_finite() && (0.0..=16.0).contains(&self.cosine_exponent)) {
            return bad(format!(
                "cosine_exponent {} is not in [0, 16]",
                self.cosine_exponent
            ));
        }
        if self.resolution_level > 8 {
            return bad(format!(
                "resolution_level {} is above 8",
                self.resolution_level
            ));
        }
        Ok(())
    }
}

/// What texturing did, besides the mesh: per-face view and chart, atlas figures and timings.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TextureReport {
    /// View index per input face, `-1` for faces that no view sees.
    pub face_view: Vec<i32>,
    /// Chart per input face (faces no view sees share one chart, the last one).
    pub face_chart: Vec<u32>,
    /// Number of charts.
    pub num_charts: usize,
    /// Faces that no view sees.
    pub unseen_faces: usize,
    /// Candidate views per input face after the photo-consistency test.
    pub face_candidates: Vec<u8>,
    /// Views per input face dropped by the photo-consistency test.
    pub face_rejected: Vec<u8>,
    /// Atlas width in texels.
    pub atlas_width: u32,
    /// Atlas height in texels.
    pub atlas_height: u32,
    /// Texels per image pixel (1 unless the atlas had to be scaled down).
    pub texel_scale: f64,
    /// Root mean square colour difference across seams before and after levelling (grey levels).
    pub seam_rms_before: f64,
    /// See `seam_rms_before`.
    pub seam_rms_after: f64,
    /// Time of the visibility step.
    pub visibility_time: Duration,
    /// Time of the view selection (labeling).
    pub labeling_time: Duration,
    /// Time of the seam levelling.
    pub levelling_time: Duration,
    /// Time of the baking.
    pub bake_time: Duration,
}

/// Loads every view's colour image at `1 / 2^resolution_level` of its size.
pub fn load_texture_images(
    scene: &Scene,
    image_dir: &Path,
    options: &TextureOptions,
) -> Result<Vec<ViewImage>, MvsError> {
    options.validate()?;
    let source = FolderImages::for_texture(scene, image_dir, options);
    (0..scene.views.len())
        .into_par_iter()
        .map(|v| source.load(v, source.size(v)))
        .collect()
}

/// The views' images as texturing reads them: one view per thread at a time, each loaded for
/// the step that needs it and dropped after (visibility, seam levelling and baking each load
/// the views they use once).
pub(crate) struct ViewImages<'a> {
    source: &'a dyn ImageSource,
    sizes: Vec<(u32, u32)>,
    /// Checked before each view's image is loaded (every phase loads the views it uses).
    control: &'a Control,
}

impl ViewImages<'_> {
    pub(crate) fn len(&self) -> usize {
        self.sizes.len()
    }

    /// `f(image, item)` for items `0..count`, grouped by the view `view_of(item)` sees them in
    /// (`None`: the item is skipped and gets `None`), each needed view's image loaded once.
    pub(crate) fn map_items<T: Send>(
        &self,
        count: usize,
        view_of: impl Fn(usize) -> Option<u32>,
        f: impl Fn(&ViewImage, usize) -> T + Sync,
    ) -> Result<Vec<Option<T>>, MvsError> {
        let mut by_view: Vec<Vec<usize>> = vec![Vec::new(); self.len()];
        for item in 0..count {
            if let Some(view) = view_of(item) {
                by_view[view as usize].push(item);
            }
        }
        let needed: Vec<bool> = by_view.iter().map(|v| !v.is_empty()).collect();
        let per_view = self.map_views(Some(&needed), |view, image| {
            by_view[view]
                .iter()
                .map(|&item| f(image, item))
                .collect::<Vec<T>>()
        })?;
        let mut out: Vec<Option<T>> = (0..count).map(|_| None).collect();
        for (items, results) in by_view.iter().zip(per_view) {
            for (&item, r) in items.iter().zip(results) {
                out[item] = Some(r);
            }
        }
        Ok(out)
    }

    /// `f` on each view's image (only where `needed` is true, when given; `T::default()`
    /// elsewhere), in parallel over views.
    pub(crate) fn map_views<T: Send + Default>(
        &self,
        needed: Option<&[bool]>,
        f: impl Fn(usize, &ViewImage) -> T + Sync,
    ) -> Result<Vec<T>, MvsError> {
        (0..self.sizes.len())
            .into_par_iter()
            .map(|v| {
                if needed.is_some_and(|n| !n[v]) {
                    return Ok(T::default());
                }
                self.control.check()?;
                let image = self.source.load(v, self.sizes[v])?;
                if (image.width, image.height) != self.sizes[v]
                    || image.rgb.len() != image.width as usize * image.height as usize
                {
                    return Err(MvsError::InvalidScene(format!(
                        "image of view {v}: {}x{} with {} pixels, expected {}x{}",
                        image.width,
                        image.height,
                        image.rgb.len(),
                        self.sizes[v].0,
                        self.sizes[v].1
                    )));
                }
                Ok(f(v, &image))
            })
            .collect()
    }
}

/// Textures `mesh` from the scene's images (`images[i]` belongs to `scene.views[i]`, at any
/// size: the intrinsics are rescaled to it). The result has the same faces in the same order;
/// vertices are split where charts meet, and it carries UVs and one atlas texture.
pub fn texture_mesh(
    mesh: &Mesh,
    scene: &Scene,
    images: &[ViewImage],
    options: &TextureOptions,
) -> Result<Mesh, MvsError> {
    texture_mesh_with_report(mesh, scene, images, options).map(|(m, _)| m)
}

/// [`texture_mesh`] with its report.
pub fn texture_mesh_with_report(
    mesh: &Mesh,
    scene: &Scene,
    images: &[ViewImage],
    options: &TextureOptions,
) -> Result<(Mesh, TextureReport), MvsError> {
    crate::images::check_view_images(&scene.views, images, false)?;
    texture_mesh_from(mesh, scene, &MemoryImages(images), options)
}

/// Textures `mesh` from the images of `source` (at the sizes it gives), loading one view per
/// thread at a time: memory does not grow with the number of views.
pub fn texture_mesh_from(
    mesh: &Mesh,
    scene: &Scene,
    source: &dyn ImageSource,
    options: &TextureOptions,
) -> Result<(Mesh, TextureReport), MvsError> {
    texture_mesh_controlled(mesh, scene, source, options, &Control::default())
}

/// As [`texture_mesh_from`], stopping with [`MvsError::Cancelled`] once `control` is cancelled
/// (checked before each view's image is loaded, in every phase) and reporting the phases to it
/// ("texture", "visibility" / "labeling" / "levelling" / "bake", phase, 4).
pub fn texture_mesh_controlled(
    mesh: &Mesh,
    scene: &Scene,
    source: &dyn ImageSource,
    options: &TextureOptions,
    control: &Control,
) -> Result<(Mesh, TextureReport), MvsError> {
    options.validate()?;
    mesh.validate()
        .map_err(|e| MvsError::InvalidScene(format!("mesh to texture: {e}")))?;
    for view in &scene.views {
        view.camera
            .validate()
            .map_err(|e| MvsError::InvalidScene(format!("image {}: {e}", view.name)))?;
    }
    let sizes: Vec<(u32, u32)> = (0..scene.views.len()).map(|v| source.size(v)).collect();
    if let Some((v, _)) = sizes.iter().enumerate().find(|(_, s)| s.0 == 0 || s.1 == 0) {
        return Err(MvsError::InvalidScene(format!(
            "image {}: empty working size",
            scene.views[v].name
        )));
    }
    let views: Vec<View> = scene
        .views
        .iter()
        .zip(&sizes)
        .map(|(v, &(w, h))| v.resized(w, h))
        .collect();
    let images = ViewImages {
        source,
        sizes,
        control,
    };
    let phase = |name: &str, k: usize| control.progress("texture", name, k, 4);
    let mut report = TextureReport::default();

    phase("visibility", 0);
    let start = Instant::now();
    let caster = RayCaster::new(mesh)
        .map_err(|e| MvsError::InvalidScene(format!("mesh to texture: {e}")))?;
    let face_views = visibility::face_views(mesh, &caster, &views, &images, options)?;
    report.visibility_time = start.elapsed();
    report.face_candidates = (0..mesh.faces.len())
        .map(|f| face_views.of(f).len().min(255) as u8)
        .collect();
    report.face_rejected = face_views.rejected.clone();

    control.check()?;
    phase("labeling", 1);
    let start = Instant::now();
    let adjacency = labeling::face_adjacency(&mesh.faces);
    let labels = labeling::select_views(&face_views, &adjacency, options);
    let charts = charts::build_charts(mesh, &views, &labels, &adjacency, options.padding);
    report.labeling_time = start.elapsed();

    control.check()?;
    phase("levelling", 2);
    let start = Instant::now();
    let corrections = if options.seam_levelling {
        levelling::level_seams(&charts, &images, options.levelling_smoothness)?
    } else {
        levelling::Corrections::none(&charts, &images)?
    };
    report.seam_rms_before = corrections.seam_rms_before;
    report.seam_rms_after = corrections.seam_rms_after;
    report.levelling_time = start.elapsed();

    phase("bake", 3);
    let start = Instant::now();
    let baked = bake::bake(mesh, &charts, &images, &corrections, options)?;
    report.bake_time = start.elapsed();
    phase("bake", 4);

    report.face_view = labels.iter().map(|l| l.map_or(-1, |v| v as i32)).collect();
    report.face_chart = charts.face_chart.clone();
    report.num_charts = charts.charts.len();
    report.unseen_faces = labels.iter().filter(|l| l.is_none()).count();
    report.atlas_width = baked.texture_width;
    report.atlas_height = baked.texture_height;
    report.texel_scale = baked.texel_scale;
    Ok((baked.mesh, report))
}
