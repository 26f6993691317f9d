//! Photometric refinement of a triangle mesh from calibrated views: each vertex moves along its
//! normal to where its surroundings look most alike in the views that see it, the moves are
//! regularised over the mesh, coarse to fine over image scales.
//!
//! The method (chosen over the gradient flow of Vu et al. 2012 / OpenMVS RefineMesh, which it
//! approximates with less machinery and no step size to tune against the image contrast): per
//! vertex, offsets along its normal within a few pixels of the current level (at most
//! `max_move_edges` local edge lengths) are scored by the mean zero-mean NCC between the
//! reference view's and the other views' samples of the vertex's tangent-plane patch
//! (`search`); the best offset is refined by a parabola. The views of a vertex are those that
//! see it unoccluded (ray casting), inside their masks, at a cosine of at least
//! `min_view_cosine`, ranked by resolution (`visibility`). Moves are averaged over the one-ring
//! by confidence and damped, then a Taubin umbrella pass smooths the surface without shrinking
//! it (`smooth`). Scales run from 1/2^(scales-1) of the working size to the working size.
//!
//! Measured (README): on meshes that are already close (the demo's Poisson mesh, OpenMVS's
//! ReconstructMesh mesh of Sceaux) the defaults gain a little (demo 88.8 -> 89.4 % of samples
//! within 0.1 % of the size; Sceaux F at 0.02 against RefineMesh's result 0.972 -> 0.976);
//! coarser scales and more iterations drift away (the moves do not settle: the per-vertex
//! score has a bias of about 0.15 px on the synthetic test, larger on real photos). On a mesh
//! pushed off by 1.7 px (the test) the mean distance to the truth falls 6.5-fold.
//!
//! Memory: every view's 8-bit grey pyramid at its working size (4/3 byte per working pixel,
//! plus 1 byte per pixel of mask when masks are given), the colour images being decoded one
//! per thread at a time and dropped once converted; working sizes are capped in all by
//! `max_megapixels` (200 MP: about 270 MB), so the 216 photos of 45 MP of a real capture are
//! decoded at a fraction of their size. Besides, the mesh in f64 and its BVH (about 200 bytes
//! per face).

mod pyramid;
mod search;
mod smooth;
mod topology;
mod visibility;

use std::time::{Duration, Instant};

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use sherd_io::Control;
use sherd_raster::raycast::RayCaster;
use sherd_raster::Mesh;

use crate::{ImageSource, MemoryImages, MvsError, Scene, View, ViewImage};
use pyramid::{level_camera, ViewPyramid};
use search::{Found, LevelView, Scratch, Search};
use topology::{mean_edge_lengths, vertex_normals, Topology};

/// Options of [`refine_mesh_controlled`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOptions {
    /// Image scales, coarse to fine: the last is the working size, each one before it half the
    /// next. Default 1 (the working size only: on Sceaux the coarser scales moved the mesh away
    /// from OpenMVS's refined one, F at 0.02 0.972 -> 0.698 with 3 scales of 3 iterations).
    pub scales: u32,
    /// Iterations per scale. Default 2 (Sceaux, F at 0.02: 0.976 after 2, 0.965 after 4: the
    /// moves do not settle, see the README).
    pub iterations: u32,
    /// Patch radius r in samples: (2r+1)^2 samples one reference pixel apart. Default 5 (the
    /// demo, one scale: 3 gave 79.3 % of the samples within 0.1 % of the size, 5 gave 83.6 %).
    pub patch_radius: u32,
    /// Offsets on each side of a vertex along its normal. Default 4.
    pub steps: u32,
    /// Search range on each side, in pixels of the reference view at the current scale.
    /// Default 2.
    pub search_pixels: f64,
    /// ... but at most this many local edge lengths (larger moves fold triangles). Default 1.
    pub max_move_edges: f64,
    /// Share of the regularised move a vertex makes per iteration. Default 0.3.
    pub damping: f64,
    /// Taubin lambda of the smoothing pass after each iteration (0: none). Default 0.3.
    pub smoothness: f64,
    /// A vertex whose best mean NCC is below this does not move by itself. Default 0.8 (with
    /// damping 0.3: the demo's 0.1 % share 79.3 -> 85.0 % against 0.3 and 0.5).
    pub min_score: f64,
    /// Views seeing a vertex at a cosine below this are not used for it. Default 0.3.
    pub min_view_cosine: f64,
    /// Views per vertex at most (the best resolved). Default 5.
    pub max_views: u32,
    /// Images at 1/2^level of their size before the size limits below. Default 0.
    pub resolution_level: u32,
    /// Larger image side at most, pixels. Default 3200.
    pub max_resolution: u32,
    /// All working images together at most this many megapixels (scaled down by one factor to
    /// fit; 0: no limit). Default 200.
    pub max_megapixels: f64,
}

impl Default for RefineOptions {
    fn default() -> Self {
        Self {
            scales: 1,
            iterations: 2,
            patch_radius: 5,
            steps: 4,
            search_pixels: 2.0,
            max_move_edges: 1.0,
            damping: 0.3,
            smoothness: 0.3,
            min_score: 0.8,
            min_view_cosine: 0.3,
            max_views: 5,
            resolution_level: 0,
            max_resolution: 3200,
            max_megapixels: 200.0,
        }
    }
}

impl RefineOptions {
    /// Checks the ranges of the options.
    pub fn validate(&self) -> Result<(), MvsError> {
        let bad = |m: String| Err(MvsError::InvalidOption(m));
        let finite_in = |x: f64, lo: f64, hi: f64| x.is_finite() && x >= lo && x <= hi;
        if !(1..=6).contains(&self.scales) {
            return bad(format!("refine scales {} must be in 1..=6", self.scales));
        }
        if !(1..=20).contains(&self.iterations) {
            return bad(format!(
                "refine iterations {} must be in 1..=20",
                self.iterations
            ));
        }
        if !(1..=7).contains(&self.patch_radius) {
            return bad(format!(
                "patch radius {} must be in 1..=7",
                self.patch_radius
            ));
        }
        if !(1..=16).contains(&self.steps) {
            return bad(format!("search steps {} must be in 1..=16", self.steps));
        }
        if !finite_in(self.search_pixels, 0.1, 50.0) {
            return bad(format!(
                "search pixels {} must be in [0.1, 50]",
                self.search_pixels
            ));
        }
        if !finite_in(self.max_move_edges, 0.01, 5.0) {
            return bad(format!(
                "max move {} edges must be in [0.01, 5]",
                self.max_move_edges
            ));
        }
        if !finite_in(self.damping, 0.01, 1.0) {
            return bad(format!("damping {} must be in [0.01, 1]", self.damping));
        }
        if !finite_in(self.smoothness, 0.0, 0.9) {
            return bad(format!(
                "smoothness {} must be in [0, 0.9]",
                self.smoothness
            ));
        }
        if !finite_in(self.min_score, -1.0, 0.99) {
            return bad(format!(
                "min score {} must be in [-1, 0.99]",
                self.min_score
            ));
        }
        if !finite_in(self.min_view_cosine, 0.0, 0.99) {
            return bad(format!(
                "min view cosine {} must be in [0, 0.99]",
                self.min_view_cosine
            ));
        }
        if !(2..=32).contains(&self.max_views) {
            return bad(format!("max views {} must be in 2..=32", self.max_views));
        }
        if self.resolution_level > 8 {
            return bad(format!(
                "resolution level {} is above 8",
                self.resolution_level
            ));
        }
        if self.max_resolution < 64 {
            return bad(format!(
                "max resolution {} is below 64",
                self.max_resolution
            ));
        }
        if !finite_in(self.max_megapixels, 0.0, 1e5) {
            return bad(format!(
                "max megapixels {} must be in [0, 1e5]",
                self.max_megapixels
            ));
        }
        Ok(())
    }

    /// The working sizes of images of `full` sizes.
    pub fn working_sizes(&self, full: &[(u32, u32)]) -> Vec<(u32, u32)> {
        crate::capture_working_sizes(
            full,
            self.resolution_level,
            self.max_resolution,
            0,
            (self.max_megapixels * 1e6) as u64,
        )
    }
}

/// One iteration's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct IterationReport {
    /// Pyramid level (0: the working size).
    pub level: u32,
    /// Vertices seen by two views or more with a textured reference patch.
    pub scored_vertices: usize,
    /// Vertices that found a best score of at least `min_score`.
    pub confident_vertices: usize,
    /// Mean score (NCC) at the vertices' positions before the iteration's move.
    pub mean_score: f64,
    /// Mean absolute move along the normals, world units.
    pub mean_move: f64,
}

/// What the refinement did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RefineReport {
    /// Per iteration, coarse to fine.
    pub iterations: Vec<IterationReport>,
    /// Working size of each view's images.
    pub working_sizes: Vec<(u32, u32)>,
    /// Bytes of the grey pyramids and masks held.
    pub image_bytes: usize,
    /// Time to load the images and build the pyramids.
    pub load_time: Duration,
    /// Time of the visibility ray casting.
    pub visibility_time: Duration,
    /// Time of the photo-consistency search and the moves.
    pub search_time: Duration,
    /// Why the mesh was left unchanged, if it was.
    pub note: Option<String>,
}

/// Vertices handled between two checks of the control.
const CHUNK: usize = 1024;

/// Refines `mesh` with images in memory (`images[i]` belongs to `scene.views[i]`, at any size:
/// the intrinsics are rescaled to it).
pub fn refine_mesh(
    mesh: &Mesh,
    scene: &Scene,
    images: &[ViewImage],
    options: &RefineOptions,
) -> Result<(Mesh, RefineReport), MvsError> {
    crate::images::check_view_images(&scene.views, images, false)?;
    refine_mesh_controlled(
        mesh,
        scene,
        &MemoryImages(images),
        options,
        &Control::default(),
    )
}

/// Refines `mesh` (in the scene's frame) from the images of `source` at the sizes it gives
/// (masks respected where it gives them). The result has the same faces and vertex order;
/// positions move, vertex normals (if any) are recomputed. Stops with [`MvsError::Cancelled`]
/// once `control` is cancelled (checked per view loaded and every thousand vertices) and
/// reports ("refine", "load" / "level L", done, total) to it. A mesh that no two views see
/// comes back unchanged, with a note in the report.
pub fn refine_mesh_controlled(
    mesh: &Mesh,
    scene: &Scene,
    source: &dyn ImageSource,
    options: &RefineOptions,
    control: &Control,
) -> Result<(Mesh, RefineReport), MvsError> {
    options.validate()?;
    mesh.validate()
        .map_err(|e| MvsError::InvalidScene(format!("mesh to refine: {e}")))?;
    if mesh.faces.is_empty() {
        return Err(MvsError::InvalidScene("mesh to refine has no faces".into()));
    }
    for view in &scene.views {
        view.camera
            .validate()
            .map_err(|e| MvsError::InvalidScene(format!("image {}: {e}", view.name)))?;
    }
    let mut report = RefineReport::default();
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
    report.working_sizes = sizes.clone();

    let start = Instant::now();
    let pyramids = load_pyramids(source, &views, &sizes, options.scales as usize, control)?;
    report.image_bytes = pyramids.iter().map(ViewPyramid::bytes).sum();
    report.load_time = start.elapsed();

    let mut positions: Vec<Vector3<f64>> = mesh
        .positions
        .iter()
        .map(|p| p.coords.cast::<f64>())
        .collect();
    let topology = Topology::new(positions.len(), &mesh.faces);
    let total = (options.scales * options.iterations) as usize;
    let mut done = 0;
    for level in (0..options.scales as usize).rev() {
        let level_views: Vec<LevelView> = views
            .iter()
            .zip(&pyramids)
            .map(|(view, pyramid)| {
                let image = &pyramid.levels[level];
                LevelView {
                    camera: level_camera(&view.camera, level, (image.width, image.height)),
                    rotation_cam_from_world: view.rotation_cam_from_world,
                    translation_cam_from_world: view.translation_cam_from_world,
                    image,
                }
            })
            .collect();
        let search = Search {
            views: &level_views,
            patch_radius: options.patch_radius as i32,
            steps: options.steps as i32,
            search_pixels: options.search_pixels,
            max_move_edges: options.max_move_edges,
            min_score: options.min_score,
        };
        let mut seen = None;
        for _ in 0..options.iterations {
            control.check()?;
            control.progress("refine", &format!("level {level}"), done, total);
            let normals = vertex_normals(&positions, &mesh.faces);
            let edges = mean_edge_lengths(&positions, &topology.ring);
            if seen.is_none() {
                // Visibility once per scale: the mesh moves by a fraction of a pixel per
                // iteration.
                let start = Instant::now();
                let current = with_positions(mesh, &positions);
                let caster = RayCaster::new(&current)
                    .map_err(|e| MvsError::InvalidScene(format!("mesh to refine: {e}")))?;
                let vv = visibility::vertex_views(
                    &positions,
                    &normals,
                    &edges,
                    &views,
                    &pyramids,
                    &caster,
                    options.min_view_cosine,
                    options.max_views as usize,
                    control,
                )?;
                report.visibility_time += start.elapsed();
                let seen_twice = (0..positions.len())
                    .filter(|&v| vv.of(v).len() >= 2)
                    .count();
                if seen_twice == 0 && report.iterations.is_empty() {
                    report.note = Some("no vertex is seen by two views: mesh unchanged".into());
                    return Ok((mesh.clone(), report));
                }
                seen = Some(vv);
            }
            let Some(vv) = seen.as_ref() else {
                unreachable!("visibility is computed at the first iteration of each scale");
            };
            let start = Instant::now();
            let found = search_all(&search, &positions, &normals, &edges, vv, control)?;
            let moves: Vec<f64> = found.iter().map(|f| f.offset).collect();
            let confidence: Vec<f64> = found.iter().map(|f| f.confidence).collect();
            let filtered = smooth::filter_moves(&moves, &confidence, &topology);
            let mut moved = 0.0;
            for ((p, n), m) in positions.iter_mut().zip(&normals).zip(&filtered) {
                let step = options.damping * m;
                *p += n * step;
                moved += step.abs();
            }
            smooth::taubin(&mut positions, &topology, options.smoothness);
            report.search_time += start.elapsed();
            let scored: Vec<f64> = found
                .iter()
                .map(|f| f.score_here)
                .filter(|s| s.is_finite())
                .collect();
            report.iterations.push(IterationReport {
                level: level as u32,
                scored_vertices: scored.len(),
                confident_vertices: found.iter().filter(|f| f.confidence > 0.0).count(),
                mean_score: scored.iter().sum::<f64>() / scored.len().max(1) as f64,
                mean_move: moved / positions.len() as f64,
            });
            done += 1;
        }
    }
    control.progress("refine", "level 0", done, total);
    Ok((with_positions(mesh, &positions), report))
}

/// The views' grey pyramids, one view per thread loaded at a time.
fn load_pyramids(
    source: &dyn ImageSource,
    views: &[View],
    sizes: &[(u32, u32)],
    levels: usize,
    control: &Control,
) -> Result<Vec<ViewPyramid>, MvsError> {
    let loaded = std::sync::atomic::AtomicUsize::new(0);
    (0..views.len())
        .into_par_iter()
        .map(|v| {
            control.check()?;
            let image = source.load(v, sizes[v])?;
            let n = image.width as usize * image.height as usize;
            if (image.width, image.height) != sizes[v]
                || image.rgb.len() != n
                || image.mask.as_ref().is_some_and(|m| m.len() != n)
            {
                return Err(MvsError::InvalidScene(format!(
                    "image {}: {}x{} with {} pixels, expected {}x{}",
                    views[v].name,
                    image.width,
                    image.height,
                    image.rgb.len(),
                    sizes[v].0,
                    sizes[v].1
                )));
            }
            let pyramid = ViewPyramid::new(&image, levels);
            let k = loaded.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            control.progress("refine", "load", k, views.len());
            Ok(pyramid)
        })
        .collect()
}

/// The search at every vertex, in parallel, checking the control per chunk.
fn search_all(
    search: &Search,
    positions: &[Vector3<f64>],
    normals: &[Vector3<f64>],
    edges: &[f64],
    seen: &visibility::VertexViews,
    control: &Control,
) -> Result<Vec<Found>, MvsError> {
    let chunks: Vec<Vec<Found>> = (0..positions.len().div_ceil(CHUNK))
        .into_par_iter()
        .map_init(Scratch::default, |scratch, c| {
            control.check()?;
            let range = c * CHUNK..((c + 1) * CHUNK).min(positions.len());
            Ok(range
                .map(|v| {
                    if normals[v] == Vector3::zeros() {
                        return Found {
                            score_here: f64::NAN,
                            ..Found::default()
                        };
                    }
                    search.vertex(&positions[v], &normals[v], edges[v], seen.of(v), scratch)
                })
                .collect())
        })
        .collect::<Result<_, MvsError>>()?;
    Ok(chunks.into_iter().flatten().collect())
}

/// `mesh` with new positions (and recomputed normals, if it had normals).
fn with_positions(mesh: &Mesh, positions: &[Vector3<f64>]) -> Mesh {
    let mut out = mesh.clone();
    for (p, q) in out.positions.iter_mut().zip(positions) {
        if q.iter().all(|c| c.is_finite()) {
            *p = Point3::from(q.cast::<f32>());
        }
    }
    if !out.normals.is_empty() {
        out.normals = vertex_normals(positions, &mesh.faces)
            .iter()
            .map(|n| n.cast::<f32>())
            .collect();
    }
    out
}
