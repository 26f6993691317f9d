//! Patch alignment of the HSI camera: the final, dense step of its registration.
//!
//! Keypoint matches leave the HSI pose with the HSI keypoints' localisation error (about
//! 0.7 px rms on a dim, noisy pseudo-RGB image; 0.13 deg of rotation with 290 of them on the
//! demo at the D5.3 photo count). Here the sparse model's points (triangulated from the photos,
//! far more precise than the HSI image) are located in the HSI image directly: for each point
//! the HSI camera sees, a small patch of the photo that sees it best is warped into the HSI
//! image through the surface's tangent plane at the current pose, and the HSI image is
//! searched around the predicted position for the shift of best zero-mean normalised
//! cross-correlation (integer search, then a parabola through the neighbouring scores). Each
//! point then gives an HSI pixel for a photo-precise 3D point; thousands of them (one per small
//! cell of the HSI image) refine the pose with a Cauchy loss and tightening gates, and the
//! patches are warped again at the refined pose. ZNCC is invariant to the gain and offset
//! between the pseudo-RGB bands and the photos' luma. Only the model's geometry is used.
//!
//! Measured against the truth (`examples/hsi_diagnose.rs`), rotation error of the HSI camera
//! after keypoints -> after patches: the demo 0.038 -> 0.013 deg; the demo at the D5.3 count
//! (216 photos of 2064 px) 0.128 -> 0.014 deg (919 patch inliers at 0.22 px rms, 0.23 px at
//! the true pose); the D5.3 capture (8256 px photos) 0.082 -> 0.017 deg.
//!
//! Memory: the HSI image and the few photos used, each decoded at about the HSI image's
//! resolution (JPEG DCT scaling for large photos).

use nalgebra::{Point2, Point3, Vector2, Vector3};
use rayon::prelude::*;
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Camera, Mesh, Rigid3};

use super::hsi_register::{refine_pose_weighted, reprojection_errors};

/// Options of [`align_patches`].
#[derive(Debug, Clone, PartialEq)]
pub struct PatchOptions {
    /// Patches of `2 half_size + 1` HSI pixels square.
    pub half_size: usize,
    /// Shifts searched around the predicted position, HSI pixels each way.
    pub search_px: usize,
    /// One model point per cell of this many HSI pixels (the best-observed one).
    pub cell_px: f64,
    /// Best correlation at least this.
    pub min_ncc: f64,
    /// Standard deviation of the warped photo patch at least this (grey levels over 255):
    /// flat patches correlate with noise.
    pub min_contrast: f64,
    /// Inlier gates of the successive pose refinements, HSI pixels.
    pub gates_px: Vec<f64>,
    /// Rounds of warp-search-refine.
    pub rounds: usize,
    /// Fewer inliers than this: keep the input pose.
    pub min_inliers: usize,
}

impl Default for PatchOptions {
    fn default() -> Self {
        Self {
            half_size: 5,
            search_px: 4,
            cell_px: 4.0,
            min_ncc: 0.8,
            min_contrast: 0.02,
            gates_px: vec![2.0, 1.0, 0.75],
            rounds: 2,
            min_inliers: 100,
        }
    }
}

/// A grey image as floats in 0..=1, sampled bilinearly in COLMAP's pixel frame (pixel centres
/// at half-integers).
pub struct GreyF {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Grey values in 0..=1, row-major, `width * height`.
    pub data: Vec<f32>,
}

impl GreyF {
    /// From 8-bit grey levels.
    pub fn from_grey(g: &sherd_sift::GreyImage) -> Self {
        Self {
            width: g.width,
            height: g.height,
            data: g.data.iter().map(|&v| f32::from(v) / 255.0).collect(),
        }
    }

    /// The value at `p` (pixel frame), `None` outside the pixel centres' hull.
    fn sample(&self, p: Vector2<f64>) -> Option<f32> {
        let (x, y) = (p.x - 0.5, p.y - 0.5);
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let (x0, y0) = (x.floor() as usize, y.floor() as usize);
        if x0 + 1 >= self.width || y0 + 1 >= self.height {
            return None;
        }
        let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
        let i = y0 * self.width + x0;
        let d = &self.data;
        let top = d[i] + fx * (d[i + 1] - d[i]);
        let bottom = d[i + self.width] + fx * (d[i + self.width + 1] - d[i + self.width]);
        Some(top + fy * (bottom - top))
    }
}

/// A photo with a fixed pose and its grey image at `scale` (grey pixels per photo pixel).
pub struct PatchPhoto<'a> {
    /// The photo's camera (intrinsics, photo pixels).
    pub camera: &'a Camera,
    /// The photo's pose: `cam_from_world` maps model (world) points into its camera frame.
    pub cam_from_world: Rigid3,
    /// The photo's grey image, at `scale` of the photo's size.
    pub grey: GreyF,
    /// Grey-image pixels per photo pixel, in x and y.
    pub scale: Vector2<f64>,
}

/// A model point and the photos (indices into the photo list) whose tracks include it.
pub struct ModelPoint {
    /// The point in the model (world) frame.
    pub xyz: Vector3<f64>,
    /// Indices into the photo list of the photos whose tracks include it.
    pub photos: Vec<usize>,
}

/// What the alignment did.
#[derive(Debug, Clone)]
pub struct PatchAlignment {
    /// The refined HSI camera pose, `cam_from_world` (model frame to HSI camera frame).
    pub cam_from_world: Rigid3,
    /// Model points seen by the HSI camera (one per cell), those whose patch correlated, the
    /// final inliers, and their RMS reprojection error (HSI px).
    pub candidates: usize,
    /// Candidate points whose patch correlated (located in the HSI image).
    pub matched: usize,
    /// Final inliers of the pose refinement.
    pub inliers: usize,
    /// RMS reprojection error of the final inliers, in HSI pixels.
    pub rms_px: f64,
    /// The final inliers: HSI pixel and model point.
    pub correspondences: Vec<(Vector2<f64>, Vector3<f64>)>,
}

/// Zero-mean normalised cross-correlation of two equally long patches.
fn zncc(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len() as f64;
    let (sa, sb) = (
        a.iter().map(|&v| v as f64).sum::<f64>(),
        b.iter().map(|&v| v as f64).sum::<f64>(),
    );
    let (ma, mb) = (sa / n, sb / n);
    let (mut ab, mut aa, mut bb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (dx, dy) = (x as f64 - ma, y as f64 - mb);
        ab += dx * dy;
        aa += dx * dx;
        bb += dy * dy;
    }
    if aa <= 0.0 || bb <= 0.0 {
        return -1.0;
    }
    ab / (aa * bb).sqrt()
}

fn std_dev(a: &[f32]) -> f64 {
    let n = a.len() as f64;
    let m = a.iter().map(|&v| v as f64).sum::<f64>() / n;
    (a.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / n).sqrt()
}

/// Vertex of the parabola through (-1, a), (0, b), (1, c), clamped to half a step.
fn parabola_peak(a: f64, b: f64, c: f64) -> f64 {
    let den = a - 2.0 * b + c;
    if den >= 0.0 {
        return 0.0;
    }
    (0.5 * (a - c) / den).clamp(-0.5, 0.5)
}

/// A model point the HSI camera sees: its index, predicted HSI pixel, and the mesh's unit
/// normal there (facing the camera).
type Candidate = (usize, Vector2<f64>, Vector3<f64>);

/// Model points the HSI camera sees at `hsi_from_world`, one per cell.
fn visible_points(
    hsi_camera: &Camera,
    hsi_from_world: &Rigid3,
    points: &[ModelPoint],
    mesh: &Mesh,
    caster: &RayCaster,
    opts: &PatchOptions,
) -> Vec<Candidate> {
    let margin = (opts.half_size + opts.search_px + 2) as f64;
    let (w, h) = (hsi_camera.width as f64, hsi_camera.height as f64);
    let centre = hsi_from_world.centre();
    let cols = (w / opts.cell_px).ceil().max(1.0) as usize;
    let found: Vec<Option<(usize, Candidate)>> = points
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let x = Point3::from(p.xyz);
            let in_cam = hsi_from_world.transform_point(&x);
            if in_cam.z <= 0.0 {
                return None;
            }
            let q = hsi_camera.project(&in_cam.coords)?.coords;
            if q.x < margin || q.y < margin || q.x > w - margin || q.y > h - margin {
                return None;
            }
            let ray = x - centre;
            let hit = caster.closest_hit(&centre, &ray, 0.0, f64::INFINITY)?;
            // The ray reaches the point at t = 1: nothing of the mesh well in front of it.
            if hit.t < 1.0 - 5e-3 {
                return None;
            }
            let f = mesh.faces.get(hit.face as usize)?;
            let v = |k: usize| mesh.positions[f[k] as usize].cast::<f64>();
            let mut n = (v(1) - v(0)).cross(&(v(2) - v(0)));
            if n.norm() == 0.0 {
                return None;
            }
            n.normalize_mut();
            if n.dot(&ray) > 0.0 {
                n = -n;
            }
            let cell = (q.y / opts.cell_px) as usize * cols + (q.x / opts.cell_px) as usize;
            Some((cell, (i, q, n)))
        })
        .collect();
    // One point per cell: the one seen by the most photos, then the first.
    let mut best: std::collections::HashMap<usize, Candidate> = std::collections::HashMap::new();
    for (cell, (i, q, n)) in found.into_iter().flatten() {
        let better = best
            .get(&cell)
            .is_none_or(|(j, _, _)| points[i].photos.len() > points[*j].photos.len());
        if better {
            best.insert(cell, (i, q, n));
        }
    }
    let mut out: Vec<_> = best.into_values().collect();
    out.sort_by_key(|(i, _, _)| *i);
    out
}

/// The HSI pixel of model point `x` (predicted at `predicted`, surface normal `normal`) by
/// patch correlation with the photo that sees it most head-on.
#[allow(clippy::too_many_arguments)]
fn locate(
    hsi_camera: &Camera,
    hsi_from_world: &Rigid3,
    hsi: &GreyF,
    x: &Vector3<f64>,
    photo_ids: &[usize],
    photos: &[PatchPhoto],
    predicted: Vector2<f64>,
    normal: Vector3<f64>,
    opts: &PatchOptions,
) -> Option<Vector2<f64>> {
    let hsi_centre = hsi_from_world.centre().coords;
    let to_hsi = (hsi_centre - x).normalize();
    let photo = photo_ids
        .iter()
        .filter_map(|&p| photos.get(p))
        .max_by(|a, b| {
            let cos = |ph: &PatchPhoto| {
                (ph.cam_from_world.centre().coords - x)
                    .normalize()
                    .dot(&to_hsi)
            };
            cos(a).total_cmp(&cos(b))
        })?;
    let world_from_hsi = hsi_from_world.inverse();
    let half = opts.half_size as i64;
    let side = (2 * half + 1) as usize;
    // The photo patch warped into the HSI image through the tangent plane at `x`.
    let mut warped = Vec::with_capacity(side * side);
    for dy in -half..=half {
        for dx in -half..=half {
            let u = predicted + Vector2::new(dx as f64, dy as f64);
            let ray = world_from_hsi
                .rotation
                .transform_vector(&hsi_camera.cam_from_img(Point2::from(u)).coords.push(1.0));
            let den = normal.dot(&ray);
            if den.abs() < 1e-9 {
                return None;
            }
            let t = normal.dot(&(x - hsi_centre)) / den;
            let y = Point3::from(hsi_centre + ray * t);
            let in_photo = photo.cam_from_world.transform_point(&y);
            if in_photo.z <= 0.0 {
                return None;
            }
            let q = photo.camera.project(&in_photo.coords)?.coords;
            warped.push(photo.grey.sample(q.component_mul(&photo.scale))?);
        }
    }
    if std_dev(&warped) < opts.min_contrast {
        return None;
    }
    let s = opts.search_px as i64;
    let width = (2 * s + 1) as usize;
    let mut scores = vec![-1.0f64; width * width];
    let mut hsi_patch = vec![0f32; side * side];
    for sy in -s..=s {
        for sx in -s..=s {
            let mut k = 0;
            let mut inside = true;
            for dy in -half..=half {
                for dx in -half..=half {
                    let u = predicted + Vector2::new((sx + dx) as f64, (sy + dy) as f64);
                    match hsi.sample(u) {
                        Some(v) => hsi_patch[k] = v,
                        None => inside = false,
                    }
                    k += 1;
                }
            }
            if inside {
                scores[((sy + s) as usize) * width + (sx + s) as usize] = zncc(&warped, &hsi_patch);
            }
        }
    }
    let (best, &score) = scores
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))?;
    let (bx, by) = (best % width, best / width);
    if score < opts.min_ncc || bx == 0 || by == 0 || bx + 1 == width || by + 1 == width {
        return None;
    }
    let at = |x: usize, y: usize| scores[y * width + x];
    let ox = parabola_peak(at(bx - 1, by), score, at(bx + 1, by));
    let oy = parabola_peak(at(bx, by - 1), score, at(bx, by + 1));
    Some(predicted + Vector2::new(bx as f64 - s as f64 + ox, by as f64 - s as f64 + oy))
}

fn rms_of(errors: &[f64], mask: &[bool]) -> f64 {
    let (sum, n) = errors
        .iter()
        .zip(mask)
        .filter(|(_, m)| **m)
        .fold((0.0, 0usize), |(s, n), (e, _)| (s + e * e, n + 1));
    (sum / n.max(1) as f64).sqrt()
}

/// Refines the HSI camera's pose by patch alignment of the model's points; `None` when fewer
/// than `min_inliers` survive (the input pose is then kept). `caster` casts rays on `mesh`.
#[allow(clippy::too_many_arguments)]
pub fn align_patches(
    hsi_camera: &Camera,
    hsi_from_world: &Rigid3,
    hsi: &GreyF,
    points: &[ModelPoint],
    photos: &[PatchPhoto],
    mesh: &Mesh,
    caster: &RayCaster,
    opts: &PatchOptions,
) -> Option<PatchAlignment> {
    let mut pose = *hsi_from_world;
    let mut last = None;
    for _ in 0..opts.rounds.max(1) {
        let candidates = visible_points(hsi_camera, &pose, points, mesh, caster, opts);
        let located: Vec<(Vector2<f64>, Vector3<f64>)> = candidates
            .par_iter()
            .filter_map(|(i, q, n)| {
                let p = &points[*i];
                locate(
                    hsi_camera, &pose, hsi, &p.xyz, &p.photos, photos, *q, *n, opts,
                )
                .map(|px| (px, p.xyz))
            })
            .collect();
        let (pixels, xyz): (Vec<_>, Vec<_>) = located.into_iter().unzip();
        let sigmas = vec![1.0; pixels.len()];
        for &gate in &opts.gates_px {
            let errors = reprojection_errors(hsi_camera, &pose, &pixels, &xyz);
            let mask: Vec<bool> = errors.iter().map(|e| *e <= gate).collect();
            if mask.iter().filter(|m| **m).count() < opts.min_inliers {
                return None;
            }
            pose = refine_pose_weighted(hsi_camera, &pose, &pixels, &xyz, &sigmas, &mask, 0.5);
        }
        last = Some((candidates.len(), pixels, xyz));
    }
    let (candidates, pixels, xyz) = last?;
    let gate = opts.gates_px.last().copied().unwrap_or(1.0);
    let errors = reprojection_errors(hsi_camera, &pose, &pixels, &xyz);
    let mask: Vec<bool> = errors.iter().map(|e| *e <= gate).collect();
    let inliers = mask.iter().filter(|m| **m).count();
    (inliers >= opts.min_inliers).then(|| PatchAlignment {
        cam_from_world: pose,
        candidates,
        matched: pixels.len(),
        inliers,
        rms_px: rms_of(&errors, &mask),
        correspondences: pixels
            .iter()
            .zip(&xyz)
            .zip(&mask)
            .filter(|(_, m)| **m)
            .map(|((p, x), _)| (*p, *x))
            .collect(),
    })
}
