//! Per-image object masks from a coarse mesh (D5.3 §3.4): crop the sparse points by a bounding
//! box (given, or estimated robustly), build a coarse mesh of the kept points (screened Poisson
//! at a low depth, or their convex hull), render it into every registered image with
//! `sherd_raster`'s ray caster, and dilate by a safety margin. `write_masks` stores them as
//! `<dir>/<image name>.png` (8-bit, 255 = object), the layout `densify --masks` reads.

use std::path::Path;

use nalgebra::{Point3, Vector3};
use sherd_raster::raycast::{MaskBuffer, PerspectiveView, RayCaster};
use sherd_raster::{Camera, CameraModelId, Mesh, Rigid3};
use sherd_sfm::model::Reconstruction;

use crate::mesh::{estimate_normals, reconstruct_surface, MeshOptions, Trim};
use crate::{MvsError, PointCloud, PointViews, Scene};

/// An axis-aligned box (min corner, max corner) in the model frame.
pub type Bbox = ([f64; 3], [f64; 3]);

/// Which coarse surface the masks are rendered from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CoarseSurface {
    /// Screened Poisson of the cropped points (normals from their neighbours, oriented towards
    /// the cameras that see them), at `poisson_depth`; falls back to the hull if it fails.
    Poisson,
    /// The convex hull of the cropped points: a superset of the object's silhouette, so no
    /// object pixel is lost (the default; Poisson of sparse points can miss parts).
    ConvexHull,
}

/// Options of coarse-mesh masks.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskOptions {
    /// Keep the sparse points inside this box; `None`: estimate it (see `estimate_bbox`).
    pub bbox: Option<Bbox>,
    /// Dilation radius in pixels of the full-size image (D5.3's safety margin). Default 20.
    pub dilate_px: u32,
    /// Points seen by fewer images are ignored (spurious triangulations). Default 3.
    pub min_track_length: usize,
    /// Estimated box: per-axis quantiles `[q, 1 - q]` of the points ... Default 0.02.
    pub bbox_quantile: f64,
    /// ... grown by this share of its size on every side. Default 0.05.
    pub bbox_margin: f64,
    /// Coarse surface the masks are rendered from. Default the convex hull.
    pub surface: CoarseSurface,
    /// Poisson depth of the coarse mesh (2^depth cells across). Default 6.
    pub poisson_depth: u32,
    /// Neighbours for the normals of the sparse points. Default 12.
    pub normal_neighbours: usize,
}

impl Default for MaskOptions {
    fn default() -> Self {
        Self {
            bbox: None,
            dilate_px: 20,
            min_track_length: 3,
            bbox_quantile: 0.02,
            bbox_margin: 0.05,
            surface: CoarseSurface::ConvexHull,
            poisson_depth: 6,
            normal_neighbours: 12,
        }
    }
}

impl MaskOptions {
    /// Checks a finite, non-empty box, the quantile in [0, 0.5), a non-negative margin and at
    /// least 3 normal neighbours.
    pub fn validate(&self) -> Result<(), MvsError> {
        if let Some((lo, hi)) = &self.bbox {
            if !(0..3).all(|k| lo[k].is_finite() && hi[k].is_finite() && lo[k] < hi[k]) {
                return Err(MvsError::InvalidOption(format!(
                    "bounding box {lo:?}..{hi:?} must have finite min < max on every axis"
                )));
            }
        }
        if !(0.0..0.5).contains(&self.bbox_quantile) {
            return Err(MvsError::InvalidOption(format!(
                "bbox quantile {} must be in [0, 0.5)",
                self.bbox_quantile
            )));
        }
        if !(self.bbox_margin.is_finite() && self.bbox_margin >= 0.0) {
            return Err(MvsError::InvalidOption(format!(
                "bbox margin {} must be >= 0",
                self.bbox_margin
            )));
        }
        if self.normal_neighbours < 3 {
            return Err(MvsError::InvalidOption(
                "normal_neighbours must be at least 3".into(),
            ));
        }
        Ok(())
    }
}

/// One posed camera to render a mask for.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskView {
    /// Image name.
    pub name: String,
    /// The camera (any COLMAP model).
    pub camera: Camera,
    /// The pose.
    pub cam_from_world: Rigid3,
}

/// Sparse points with the views (indices into the view list) that see them.
#[derive(Debug, Clone, PartialEq)]
pub struct MaskInput {
    /// The views.
    pub views: Vec<MaskView>,
    /// Sparse points (world frame) with the views that see them.
    pub points: Vec<(Point3<f64>, Vec<u32>)>,
}

impl MaskInput {
    /// The registered images of a COLMAP model (any camera model: the masks follow the
    /// distorted images) and its 3D points.
    pub fn from_reconstruction(rec: &Reconstruction) -> Result<Self, MvsError> {
        let mut views = Vec::new();
        let mut index = std::collections::HashMap::new();
        for image in rec.registered_images() {
            let camera = rec.camera_of(image).ok_or_else(|| {
                MvsError::InvalidScene(format!(
                    "image {} uses unknown camera {}",
                    image.name, image.camera_id
                ))
            })?;
            index.insert(image.id, views.len() as u32);
            views.push(MaskView {
                name: image.name.clone(),
                camera: camera.clone(),
                cam_from_world: image.cam_from_world,
            });
        }
        let points = crate::scene::tracks_in_views(rec, &index);
        Ok(Self { views, points })
    }

    /// The pinhole views and sparse points of a densification scene.
    pub fn from_scene(scene: &Scene) -> Result<Self, MvsError> {
        let views = scene
            .views
            .iter()
            .map(|v| {
                let c = &v.camera;
                let camera = Camera::new(
                    CameraModelId::Pinhole,
                    c.width,
                    c.height,
                    vec![c.fx, c.fy, c.cx, c.cy],
                )
                .map_err(|e| MvsError::InvalidScene(format!("image {}: {e}", v.name)))?;
                let rotation = sherd_raster::pose::rotation_from_matrix(&v.rotation_cam_from_world)
                    .ok_or_else(|| {
                        MvsError::InvalidScene(format!("image {}: pose is not a rotation", v.name))
                    })?;
                Ok(MaskView {
                    name: v.name.clone(),
                    camera,
                    cam_from_world: Rigid3::new(rotation, v.translation_cam_from_world),
                })
            })
            .collect::<Result<Vec<_>, MvsError>>()?;
        let points = scene
            .points
            .iter()
            .map(|p| (Point3::from(p.position_in_world), p.views.clone()))
            .collect();
        Ok(Self { views, points })
    }
}

/// Masks and what they were made from.
#[derive(Debug, Clone)]
pub struct CoarseMasks {
    /// The box the points were kept in.
    pub bbox: Bbox,
    /// Sparse points kept by the box (and the track-length filter).
    pub points_kept: usize,
    /// Sparse points in all.
    pub points_total: usize,
    /// The coarse mesh the masks were rendered from.
    pub mesh: Mesh,
    /// Which surface was used in the end (Poisson may fall back to the hull).
    pub surface: CoarseSurface,
    /// One mask per view, in view order: (image name, mask at the image's size).
    pub masks: Vec<(String, MaskBuffer)>,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// A robust box of points: per-axis quantiles `[q, 1 - q]` grown by `margin` of its size on
/// each side (a few stray triangulations far away do not inflate it).
pub fn estimate_bbox(points: &[Point3<f64>], q: f64, margin: f64) -> Result<Bbox, MvsError> {
    if points.is_empty() {
        return Err(MvsError::InvalidScene(
            "no sparse points to estimate a bounding box from".into(),
        ));
    }
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    for k in 0..3 {
        let mut v: Vec<f64> = points.iter().map(|p| p[k]).collect();
        v.sort_by(f64::total_cmp);
        let (a, b) = (quantile(&v, q), quantile(&v, 1.0 - q));
        let grow = (b - a) * margin;
        lo[k] = a - grow;
        hi[k] = b + grow;
    }
    Ok((lo, hi))
}

fn inside(bbox: &Bbox, p: &Point3<f64>) -> bool {
    (0..3).all(|k| p[k] >= bbox.0[k] && p[k] <= bbox.1[k])
}

/// The convex hull of points as a mesh (outward winding).
pub fn convex_hull_mesh(points: &[Point3<f64>]) -> Result<Mesh, MvsError> {
    use parry3d::math::Vector3 as V;
    if points.len() < 4 {
        return Err(MvsError::InvalidScene(format!(
            "{} point(s) in the bounding box; a coarse mesh needs at least 4",
            points.len()
        )));
    }
    let pts: Vec<V> = points
        .iter()
        .map(|p| V::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let (vertices, faces) = parry3d::transformation::try_convex_hull(&pts).map_err(|e| {
        MvsError::InvalidScene(format!(
            "the points in the bounding box have no 3D convex hull (flat or degenerate): {e:?}"
        ))
    })?;
    Ok(Mesh {
        positions: vertices
            .iter()
            .map(|v| Point3::new(v.x, v.y, v.z))
            .collect(),
        faces,
        ..Default::default()
    })
}

fn poisson_mesh(
    input: &MaskInput,
    kept: &[usize],
    options: &MaskOptions,
) -> Result<Mesh, MvsError> {
    let mut offsets = vec![0u32];
    let mut indices = Vec::new();
    for &i in kept {
        indices.extend_from_slice(&input.points[i].1);
        offsets.push(indices.len() as u32);
    }
    let mut cloud = PointCloud {
        positions: kept
            .iter()
            .map(|&i| input.points[i].0.cast::<f32>())
            .collect(),
        views: Some(PointViews {
            offsets,
            indices,
            weights: Vec::new(),
        }),
        ..Default::default()
    };
    let centres: Vec<Vector3<f64>> = input
        .views
        .iter()
        .map(|v| v.cam_from_world.centre().coords)
        .collect();
    estimate_normals(&mut cloud, options.normal_neighbours, &centres)?;
    let mesh = reconstruct_surface(
        &cloud,
        &MeshOptions {
            depth: options.poisson_depth,
            trim: Trim::Distance { max_cells: 2.0 },
            ..Default::default()
        },
    )?;
    if mesh.faces.is_empty() {
        return Err(MvsError::InvalidScene(
            "the coarse Poisson mesh is empty".into(),
        ));
    }
    Ok(mesh)
}

/// Coarse-mesh masks of every view (see the module docs).
pub fn coarse_masks(input: &MaskInput, options: &MaskOptions) -> Result<CoarseMasks, MvsError> {
    let mut coarse = coarse_mesh(input, options)?;
    let mut masks = Vec::with_capacity(input.views.len());
    render_masks(
        input,
        &coarse.mesh,
        options.dilate_px,
        |v| (v.camera.width, v.camera.height),
        |name, mask| {
            masks.push((name.to_string(), mask));
            Ok(())
        },
    )?;
    coarse.masks = masks;
    Ok(coarse)
}

/// The box crop and coarse mesh of [`coarse_masks`], without the masks (`masks` is empty):
/// render them with [`render_masks`] at the size they are needed.
pub fn coarse_mesh(input: &MaskInput, options: &MaskOptions) -> Result<CoarseMasks, MvsError> {
    options.validate()?;
    if input.views.is_empty() {
        return Err(MvsError::InvalidScene(
            "the model has no registered images".into(),
        ));
    }
    if input.points.is_empty() {
        return Err(MvsError::InvalidScene(
            "the model has no sparse points; masks need them for the coarse mesh".into(),
        ));
    }
    let n = input.views.len() as u32;
    if input.points.iter().any(|(_, t)| t.iter().any(|&v| v >= n)) {
        return Err(MvsError::InvalidScene(
            "a sparse point refers to a view that does not exist".into(),
        ));
    }
    // Short tracks are ignored unless that leaves too few points.
    let mut candidates: Vec<usize> = (0..input.points.len())
        .filter(|&i| input.points[i].1.len() >= options.min_track_length)
        .collect();
    if candidates.len() < 4 {
        candidates = (0..input.points.len()).collect();
    }
    let bbox = match options.bbox {
        Some(b) => b,
        None => {
            let pts: Vec<Point3<f64>> = candidates.iter().map(|&i| input.points[i].0).collect();
            estimate_bbox(&pts, options.bbox_quantile, options.bbox_margin)?
        }
    };
    let kept: Vec<usize> = candidates
        .into_iter()
        .filter(|&i| inside(&bbox, &input.points[i].0))
        .collect();
    let kept_points: Vec<Point3<f64>> = kept.iter().map(|&i| input.points[i].0).collect();
    let (mesh, surface) = match options.surface {
        CoarseSurface::ConvexHull => (convex_hull_mesh(&kept_points)?, CoarseSurface::ConvexHull),
        CoarseSurface::Poisson => match poisson_mesh(input, &kept, options) {
            Ok(mesh) => (mesh, CoarseSurface::Poisson),
            Err(_) => (convex_hull_mesh(&kept_points)?, CoarseSurface::ConvexHull),
        },
    };
    Ok(CoarseMasks {
        bbox,
        points_kept: kept.len(),
        points_total: input.points.len(),
        mesh,
        surface,
        masks: Vec::new(),
    })
}

/// Ray-casts the coarse mesh into every view at the size `size_of(view)` gives (e.g. the
/// densification's working size; the camera is rescaled to it and the dilation scaled with
/// it), handing each mask to `sink` as it is made: one mask in memory at a time.
pub fn render_masks(
    input: &MaskInput,
    mesh: &Mesh,
    dilate_px: u32,
    size_of: impl Fn(&MaskView) -> (u32, u32),
    mut sink: impl FnMut(&str, MaskBuffer) -> Result<(), MvsError>,
) -> Result<(), MvsError> {
    let caster =
        RayCaster::new(mesh).map_err(|e| MvsError::InvalidScene(format!("coarse mesh: {e}")))?;
    for view in &input.views {
        let (w, h) = size_of(view);
        let camera = if (w, h) == (view.camera.width, view.camera.height) {
            view.camera.clone()
        } else {
            view.camera
                .rescaled_to(w, h)
                .map_err(|e| MvsError::InvalidScene(format!("image {}: {e}", view.name)))?
        };
        let scale = w as f64 / view.camera.width as f64;
        let dilate = if dilate_px == 0 {
            0
        } else {
            ((dilate_px as f64 * scale).round() as u32).max(1)
        };
        let perspective = PerspectiveView::new(&camera, view.cam_from_world)
            .map_err(|e| MvsError::InvalidScene(format!("image {}: {e}", view.name)))?;
        sink(&view.name, caster.mask(&perspective, dilate))?;
    }
    Ok(())
}

/// Coarse-mesh masks of the registered images of a COLMAP model.
pub fn coarse_masks_of_model(
    rec: &Reconstruction,
    options: &MaskOptions,
) -> Result<CoarseMasks, MvsError> {
    coarse_masks(&MaskInput::from_reconstruction(rec)?, options)
}

/// The path of an image's mask: `<dir>/<image name>.png` (the name may contain folders).
pub fn mask_path(dir: &Path, image_name: &str) -> std::path::PathBuf {
    dir.join(format!("{image_name}.png"))
}

/// Writes each mask as `<dir>/<image name>.png` (8-bit grey, 255 = object), each under a
/// temporary name renamed into place. Returns the number written.
pub fn write_masks(dir: &Path, masks: &[(String, MaskBuffer)]) -> Result<usize, MvsError> {
    for (name, mask) in masks {
        write_mask(dir, name, mask)?;
    }
    Ok(masks.len())
}

/// Writes one mask as `<dir>/<image name>.png` (8-bit grey, 255 = object) under a temporary
/// name renamed into place.
pub fn write_mask(dir: &Path, name: &str, mask: &MaskBuffer) -> Result<(), MvsError> {
    let path = mask_path(dir, name);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).map_err(|e| MvsError::io(parent, e))?;
    }
    let img = image::GrayImage::from_raw(mask.width, mask.height, mask.data.clone())
        .ok_or_else(|| MvsError::bad_file(&path, "mask buffer does not match its size"))?;
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| MvsError::bad_file(&path, format!("cannot encode mask: {e}")))?;
    crate::undistort::write_atomic(&path, &bytes)
}
