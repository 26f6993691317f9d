//! HSI-to-mesh registration from silhouettes when no SfM camera is known (reference spec §3.2-3.6,
//! improved as §11.8 suggests): perspective silhouettes from the mesh's PCA viewpoints, an
//! in-plane similarity from image moments, a ±180° and mirror check, a finer rotation search,
//! then a local refinement of the view direction and distance, and a Nelder-Mead search of the
//! pose on the full-resolution IoU, at each focal length of a scan when the focal length is
//! unknown (silhouettes are projected triangles, see `silhouette`). The result is a full camera
//! (pose + intrinsics) in the mesh's cm frame, so the transform is saved, not only the IoU.

use nalgebra::{Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;
use sherd_geometry::Rigid3;
use sherd_raster::raycast::RayCaster;

use crate::camera::HsiCamera;
use crate::descriptors::MeshDescriptors;
use crate::facebuffer::ray_caster;
use crate::labels::Mask;
use crate::TargetsError;

/// Registration options.
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationOptions {
    /// Try mirrored images too (a flipped HSI image).
    pub allow_mirror: bool,
    /// A mirrored fit must beat the best direct fit by this much IoU to be chosen.
    pub mirror_margin: f64,
    /// Refine view direction, distance and rotation locally after the coarse search.
    pub refine: bool,
    /// Pixel stride of the IoU evaluation during the search (the final IoU uses every pixel).
    pub iou_stride: usize,
    /// Finish with a continuous search over the full pose and the focal length (principal point
    /// at the image centre) on the full-resolution IoU.
    pub refine_pose: bool,
    /// Silhouette evaluations of that search with the focal length known; with it unknown,
    /// each of the about 16 pose fits of the focal search gets a quarter of this.
    pub max_pose_evaluations: usize,
    /// The HSI camera's focal length in pixels when known (fixed optics, e.g. the Specim IQ):
    /// it fixes the distance, which the silhouette alone barely constrains.
    pub known_focal_px: Option<f64>,
}

impl Default for RegistrationOptions {
    fn default() -> Self {
        Self {
            allow_mirror: true,
            mirror_margin: 0.02,
            refine: true,
            iou_stride: 2,
            refine_pose: true,
            max_pose_evaluations: 600,
            known_focal_px: None,
        }
    }
}

/// The registered camera and how it was found.
#[derive(Debug, Clone)]
pub struct Registration {
    /// The registered camera (mesh frame, cm).
    pub camera: HsiCamera,
    /// IoU of its silhouette with the target, over every pixel.
    pub iou: f64,
    /// Unit direction from the mesh centre to the camera (mesh frame).
    pub view_dir: Vector3<f64>,
    /// Distance from the mesh centre along `view_dir`, in units of the mesh's half extent
    /// (before the final pose search).
    pub distance_norm: f64,
    /// In-plane rotation of the similarity fit (degrees).
    pub rotation_deg: f64,
    /// Scale of the similarity fit.
    pub scale: f64,
    /// Whether the fit is mirrored.
    pub mirrored: bool,
    /// Index of the coarse viewpoint chosen.
    pub coarse_view: usize,
    /// IoU of the coarse fit (strided).
    pub coarse_iou: f64,
}

/// Image moments of a mask.
#[derive(Debug, Clone, Copy)]
#[allow(dead_code)]
pub struct Moments {
    /// Area: number of pixels set.
    pub m00: f64,
    /// Centroid column (pixel centres at +0.5).
    pub cx: f64,
    /// Centroid row (pixel centres at +0.5).
    pub cy: f64,
    /// Orientation of the major axis in radians (0 for a round blob).
    pub angle: f64,
}

/// The moments of `m`; `None` when it is empty.
pub fn moments(m: &Mask) -> Option<Moments> {
    let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for r in 0..m.height {
        for c in 0..m.width {
            if m.data[r * m.width + c] {
                n += 1.0;
                sx += c as f64 + 0.5;
                sy += r as f64 + 0.5;
            }
        }
    }
    if n < 1.0 {
        return None;
    }
    let (cx, cy) = (sx / n, sy / n);
    let (mut a, mut b, mut cc) = (0.0, 0.0, 0.0);
    for r in 0..m.height {
        for c in 0..m.width {
            if m.data[r * m.width + c] {
                let (dx, dy) = (c as f64 + 0.5 - cx, r as f64 + 0.5 - cy);
                a += dx * dx;
                b += dy * dy;
                cc += dx * dy;
            }
        }
    }
    let angle = if (a - b).abs() < 1e-10 && cc.abs() < 1e-10 {
        0.0
    } else {
        0.5 * (2.0 * cc).atan2(a - b)
    };
    Some(Moments {
        m00: n,
        cx,
        cy,
        angle,
    })
}

/// 2D similarity render -> target: x_t = s·R(θ)·D·(x_r - c_r) + c_t, D = diag(-1, 1) if mirrored.
#[derive(Debug, Clone, Copy)]
pub struct Sim2 {
    s: f64,
    theta: f64,
    mirror: bool,
    cr: (f64, f64),
    ct: (f64, f64),
}

impl Sim2 {
    fn inverse_apply(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = ((x - self.ct.0) / self.s, (y - self.ct.1) / self.s);
        let (c, s) = (self.theta.cos(), self.theta.sin());
        let (mut rx, ry) = (c * dx + s * dy, -s * dx + c * dy);
        if self.mirror {
            rx = -rx;
        }
        (rx + self.cr.0, ry + self.cr.1)
    }
}

fn iou(target: &Mask, render: &Mask, m: &Sim2, stride: usize) -> f64 {
    let (mut inter, mut uni) = (0usize, 0usize);
    for r in (0..target.height).step_by(stride) {
        for c in (0..target.width).step_by(stride) {
            let t = target.data[r * target.width + c];
            let (x, y) = m.inverse_apply(c as f64 + 0.5, r as f64 + 0.5);
            let rv = x >= 0.0
                && y >= 0.0
                && (x as usize) < render.width
                && (y as usize) < render.height
                && render.data[y as usize * render.width + x as usize];
            inter += (t && rv) as usize;
            uni += (t || rv) as usize;
        }
    }
    inter as f64 / (uni as f64 + 1e-8)
}

struct Frame {
    centre: Vector3<f64>,
    half: f64,
}

/// A render camera on the sphere of radius `dist` (normalised units) looking at the centre, with
/// world up (0, 1, 0) as the reference's look_at; converted to the cm frame.
fn render_camera(frame: &Frame, dir: &Vector3<f64>, dist: f64, w: u32, h: u32) -> HsiCamera {
    let z_gl = dir.normalize();
    let mut x = Vector3::y().cross(&z_gl);
    if x.norm() < 1e-8 {
        x = Vector3::x().cross(&z_gl);
    }
    let x = x.normalize();
    let y = z_gl.cross(&x);
    // Computer-vision axes: x right, y down, z forward.
    let rot = Matrix3::from_rows(&[x.transpose(), (-y).transpose(), (-z_gl).transpose()]);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rot));
    let eye_cm = frame.centre + frame.half * dist * z_gl;
    let t = -(rot * eye_cm);
    // Focal so that the bounding cube's circumsphere (radius sqrt 3) stays inside the image.
    let half_angle = (3f64.sqrt() / dist).min(0.99).asin();
    let f = 0.45 * w.max(h) as f64 / half_angle.tan();
    HsiCamera::pinhole(
        w,
        h,
        [f, f],
        [w as f64 / 2.0, h as f64 / 2.0],
        Rigid3 {
            rotation: rot,
            translation: t,
        },
    )
}

/// The mesh and its BVH, for silhouettes from any camera.
pub struct Renderer<'a> {
    /// The BVH ray caster of the mesh.
    pub caster: RayCaster,
    /// Vertex positions (cm).
    pub positions: &'a [Point3<f64>],
    /// Triangles (vertex indices).
    pub faces: &'a [[u32; 3]],
}

impl Renderer<'_> {
    /// Where the mesh covers the image of `cam`: projected triangles for a pinhole camera with the
    /// mesh in front of it, ray casting otherwise (the same pixel-centre coverage).
    pub fn silhouette(&self, cam: &HsiCamera) -> Result<Mask, TargetsError> {
        match crate::silhouette::project_silhouette(self.positions, self.faces, cam) {
            Some(m) => Ok(m),
            None => silhouette(&self.caster, cam),
        }
    }
}

/// Where the mesh of `caster` covers the image of `cam`.
pub fn silhouette(caster: &RayCaster, cam: &HsiCamera) -> Result<Mask, TargetsError> {
    let mask = caster.mask(&cam.view()?, 0);
    Ok(Mask {
        width: mask.width as usize,
        height: mask.height as usize,
        data: mask.data.iter().map(|&m| m != 0).collect(),
    })
}

/// The reference's PCA viewpoints: ±thin, then tilts 15° and 30° towards the other axes at four
/// azimuths; duplicates (to 2 decimals) dropped.
fn pca_viewpoints(positions: &[Point3<f64>]) -> Vec<Vector3<f64>> {
    let n = positions.len() as f64;
    let mean = positions.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
    let mut cov = Matrix3::zeros();
    for p in positions {
        let d = p.coords - mean;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (maj, mid, thin) = (
        eig.eigenvectors.column(idx[0]).into_owned(),
        eig.eigenvectors.column(idx[1]).into_owned(),
        eig.eigenvectors.column(idx[2]).into_owned(),
    );
    let mut dirs = vec![thin, -thin];
    for tilt in [15f64, 30.0] {
        for az in [0f64, 90.0, 180.0, 270.0] {
            let (t, a) = (tilt.to_radians(), az.to_radians());
            let perp = a.cos() * maj + a.sin() * mid;
            let e = t.cos() * thin + t.sin() * perp;
            dirs.push(e);
            dirs.push(-e);
        }
    }
    let mut seen: Vec<[i64; 3]> = Vec::new();
    dirs.into_iter()
        .map(|d| d.normalize())
        .filter(|d| {
            let key = [
                (d.x * 100.0).round() as i64,
                (d.y * 100.0).round() as i64,
                (d.z * 100.0).round() as i64,
            ];
            if seen.contains(&key) {
                false
            } else {
                seen.push(key);
                true
            }
        })
        .collect()
}

/// A similarity fit of a render to the target silhouette.
#[derive(Debug, Clone, Copy)]
pub struct Fit {
    /// Its IoU.
    pub iou: f64,
    sim: Sim2,
}

/// Best similarity for one render: moments give scale and translation; the rotation starts from
/// the moment angles (θ and θ + π, direct and mirrored) and is searched on `deltas` around them.
pub fn fit_render(
    target: &Mask,
    tm: &Moments,
    render: &Mask,
    mirror: Option<bool>,
    deltas: &[f64],
    stride: usize,
) -> Option<Fit> {
    let rm = moments(render)?;
    let s = (tm.m00 / rm.m00).sqrt();
    let mut best: Option<Fit> = None;
    let mirrors: &[bool] = match mirror {
        Some(true) => &[true],
        Some(false) => &[false],
        None => &[false, true],
    };
    for &mir in mirrors {
        let base = if mir {
            tm.angle + rm.angle
        } else {
            tm.angle - rm.angle
        };
        for flip in [0.0, std::f64::consts::PI] {
            for &d in deltas {
                let sim = Sim2 {
                    s,
                    theta: base + flip + d,
                    mirror: mir,
                    cr: (rm.cx, rm.cy),
                    ct: (tm.cx, tm.cy),
                };
                let v = iou(target, render, &sim, stride);
                if best.is_none_or(|b| v > b.iou) {
                    best = Some(Fit { iou: v, sim });
                }
            }
        }
    }
    best
}

fn degs(lo: f64, hi: f64, step: f64) -> Vec<f64> {
    let n = ((hi - lo) / step).round() as i64;
    (0..=n)
        .map(|i| (lo + i as f64 * step).to_radians())
        .collect()
}

/// Registers the mesh to a target silhouette (the non-zero pixels of the HSI label image or an
/// ROI mask), returning the camera that reproduces it.
pub fn register(
    desc: &MeshDescriptors,
    target: &Mask,
    options: &RegistrationOptions,
) -> Result<Registration, TargetsError> {
    let tm = moments(target)
        .ok_or_else(|| TargetsError::Registration("the target silhouette is empty".into()))?;
    if tm.m00 < 100.0 {
        return Err(TargetsError::Registration(format!(
            "the target silhouette has only {} pixels",
            tm.m00
        )));
    }
    let pos = &desc.positions_cm;
    // One BVH for the hundreds of renders below.
    let renderer = Renderer {
        caster: ray_caster(pos, &desc.faces)?,
        positions: pos,
        faces: &desc.faces,
    };
    let (lo, hi) = pos.iter().fold(
        (
            Vector3::repeat(f64::INFINITY),
            Vector3::repeat(f64::NEG_INFINITY),
        ),
        |(l, h), p| (l.inf(&p.coords), h.sup(&p.coords)),
    );
    let frame = Frame {
        centre: 0.5 * (lo + hi),
        half: 0.5 * (hi - lo).max(),
    };
    if frame.half.is_nan() || frame.half <= 0.0 {
        return Err(TargetsError::Registration("the mesh has no extent".into()));
    }
    let norm: Vec<Point3<f64>> = pos
        .iter()
        .map(|p| Point3::from((p.coords - frame.centre) / frame.half))
        .collect();
    let views = pca_viewpoints(&norm);
    let (w, h) = (target.width as u32, target.height as u32);
    let stride = options.iou_stride.max(1);
    // The reference renders from distance 2 (half-extents); farther renders have the weak
    // perspective of a real HSI camera a few object sizes away.
    let dist0 = 4.0;
    let direct_only = if options.allow_mirror {
        None
    } else {
        Some(false)
    };
    // Coarse: every view, both moment hypotheses (and mirrors), then ±30° in 3° steps.
    let coarse: Vec<(usize, Fit, Fit)> = views
        .par_iter()
        .enumerate()
        .filter_map(|(i, d)| {
            let r = renderer
                .silhouette(&render_camera(&frame, d, dist0, w, h))
                .ok()?;
            let direct = fit_render(
                target,
                &tm,
                &r,
                Some(false),
                &degs(-30.0, 30.0, 3.0),
                stride,
            )?;
            let mirrored = match direct_only {
                Some(_) => direct,
                None => fit_render(target, &tm, &r, Some(true), &degs(-30.0, 30.0, 3.0), stride)?,
            };
            Some((i, direct, mirrored))
        })
        .collect();
    let best_direct = coarse
        .iter()
        .max_by(|a, b| a.1.iou.total_cmp(&b.1.iou).then(b.0.cmp(&a.0)));
    let best_mirror = coarse
        .iter()
        .max_by(|a, b| a.2.iou.total_cmp(&b.2.iou).then(b.0.cmp(&a.0)));
    let (Some(bd), Some(bm)) = (best_direct, best_mirror) else {
        return Err(TargetsError::Registration(
            "no viewpoint renders any silhouette".into(),
        ));
    };
    let mirrored = options.allow_mirror && bm.2.iou > bd.1.iou + options.mirror_margin;
    let (view_idx, fit0) = if mirrored { (bm.0, bm.2) } else { (bd.0, bd.1) };
    let mut dir = views[view_idx];
    let mut dist = dist0;
    let mut fit = fit0;
    let eval = |dir: &Vector3<f64>, dist: f64, theta: f64, span: f64, step: f64| -> Option<Fit> {
        let r = renderer
            .silhouette(&render_camera(&frame, dir, dist, w, h))
            .ok()?;
        let rm = moments(&r)?;
        let s = (tm.m00 / rm.m00).sqrt();
        let mut best: Option<Fit> = None;
        for d in degs(-span, span, step) {
            let sim = Sim2 {
                s,
                theta: theta + d,
                mirror: mirrored,
                cr: (rm.cx, rm.cy),
                ct: (tm.cx, tm.cy),
            };
            let v = iou(target, &r, &sim, stride);
            if best.is_none_or(|b| v > b.iou) {
                best = Some(Fit { iou: v, sim });
            }
        }
        best
    };
    if let Some(f) = eval(&dir, dist, fit.sim.theta, 3.0, 0.5) {
        fit = f;
    }
    if options.refine {
        // Local search on the view direction (two tangent axes) and the distance, steps halving.
        let mut step = 8f64;
        while step >= 0.5 {
            let mut improved = true;
            while improved {
                improved = false;
                let (ta, tb) = {
                    let a = if dir.x.abs() < 0.9 {
                        Vector3::x()
                    } else {
                        Vector3::y()
                    };
                    let ta = dir.cross(&a).normalize();
                    (ta, dir.cross(&ta))
                };
                let mut trials: Vec<(Vector3<f64>, f64)> = Vec::new();
                for axis in [ta, tb] {
                    for sgn in [-1.0, 1.0] {
                        let rot = Rotation3::from_axis_angle(
                            &nalgebra::Unit::new_normalize(axis),
                            sgn * step.to_radians(),
                        );
                        trials.push((rot * dir, dist));
                    }
                }
                let f = (step / 8.0).max(0.1);
                for k in [1.0 + f, 1.0 / (1.0 + f)] {
                    trials.push((dir, (dist * k).max(1.9)));
                }
                let results: Vec<Option<Fit>> = trials
                    .par_iter()
                    .map(|(d, di)| {
                        eval(
                            d,
                            *di,
                            fit.sim.theta,
                            (step / 2.0).max(1.0),
                            (step / 4.0).max(0.25),
                        )
                    })
                    .collect();
                for ((d, di), r) in trials.iter().zip(results) {
                    if let Some(r) = r {
                        if r.iou > fit.iou + 1e-6 {
                            fit = r;
                            dir = *d;
                            dist = *di;
                            improved = true;
                        }
                    }
                }
            }
            step /= 2.0;
        }
    }
    // Final IoU on every pixel and the camera that reproduces the fit exactly.
    let rc = render_camera(&frame, &dir, dist, w, h);
    let mut camera = compose(&rc, &fit.sim);
    // The IoU of the camera actually returned, over every pixel.
    let mut iou_full = camera_iou(&renderer, target, &camera)?;
    if options.refine_pose {
        let centred = recentre(&camera);
        let (refined, v) = refine_pose(
            &renderer,
            target,
            &centred,
            &frame.centre,
            options.max_pose_evaluations,
            options.known_focal_px,
        )?;
        if v >= iou_full {
            camera = refined;
            iou_full = v;
        }
    }
    Ok(Registration {
        camera,
        iou: iou_full,
        view_dir: dir,
        distance_norm: dist,
        rotation_deg: fit.sim.theta.to_degrees(),
        scale: fit.sim.s,
        mirrored,
        coarse_view: view_idx,
        coarse_iou: fit0.iou,
    })
}

/// IoU of the target with the silhouette `camera` renders, over every pixel.
fn camera_iou(renderer: &Renderer, target: &Mask, camera: &HsiCamera) -> Result<f64, TargetsError> {
    let r = renderer.silhouette(camera)?;
    if (r.width, r.height) != (target.width, target.height) {
        return Err(TargetsError::Registration(format!(
            "render is {}x{} but the target is {}x{}",
            r.width, r.height, target.width, target.height
        )));
    }
    let (mut inter, mut uni) = (0usize, 0usize);
    for (&a, &b) in target.data.iter().zip(&r.data) {
        inter += (a && b) as usize;
        uni += (a || b) as usize;
    }
    Ok(inter as f64 / (uni as f64 + 1e-8))
}

/// `camera` moved in the parameters a silhouette responds to separately: an orbit about the object
/// centre `x[0..2]` (rad, about the camera's x and y axes), roll and pan `x[2..5]` (rad, about the
/// camera's own centre), a dolly zoom `x[5]` (distance scaled by `exp(x[5])` and the focal length
/// with it, so the object keeps its size) and a zoom `exp(x[6])`.
fn perturbed(camera: &HsiCamera, x: &[f64; 7], object_centre: &Vector3<f64>) -> HsiCamera {
    let rot = camera.cam_from_world.rotation;
    let (ax, ay) = (rot.inverse() * Vector3::x(), rot.inverse() * Vector3::y());
    let orbit = UnitQuaternion::from_scaled_axis(x[0] * ax + x[1] * ay);
    let centre =
        object_centre + x[5].exp() * (orbit * (camera.centre_in_world().coords - object_centre));
    let turn = UnitQuaternion::from_scaled_axis(Vector3::new(x[3], x[4], x[2]));
    let rotation = turn * rot * orbit.inverse();
    let translation = -(rotation * centre);
    let (fx, fy) = camera.camera.focal_lengths();
    let pp = camera.camera.principal_point();
    let k = (x[5] + x[6]).exp();
    HsiCamera::pinhole(
        camera.width(),
        camera.height(),
        [fx * k, fy * k],
        [pp.x, pp.y],
        Rigid3 {
            rotation,
            translation,
        },
    )
}

/// Nelder-Mead on 1 - IoU over the pose (and the focal length when it is unknown). The
/// silhouette constrains the tilt of a shallow artefact only through perspective, which the
/// similarity search above ignores, and perspective is what separates the distance from the
/// focal length (a dolly zoom keeps the size): with the focal length unknown, the pose is
/// searched at each focal length of a coarse geometric scan, then on a golden-section search
/// of the best bracket, and the best fit over all of them wins.
fn refine_pose(
    renderer: &Renderer,
    target: &Mask,
    start: &HsiCamera,
    object_centre: &Vector3<f64>,
    max_evaluations: usize,
    known_focal_px: Option<f64>,
) -> Result<(HsiCamera, f64), TargetsError> {
    let f0 = start.camera.focal_lengths().0.abs();
    let budget = (max_evaluations / 4).max(40);
    // The pose at a fixed focal length `f0 * exp(log_k)`, reached by a dolly zoom from `start`.
    let pose_at = |log_k: f64, evaluations: usize| -> (HsiCamera, f64) {
        let mut x0 = [0.0; 7];
        x0[5] = log_k;
        let c0 = perturbed(start, &x0, object_centre);
        polish_pinned(renderer, target, c0, object_centre, evaluations)
    };
    let (camera, best) = match known_focal_px {
        Some(f) => pose_at((f / f0).ln(), 3 * budget),
        None => {
            // Coarse scan of the focal length over a factor of 16, ratio sqrt 2.
            let scan: Vec<f64> = (0..9).map(|i| (i as f64 - 3.0) * 0.5 * 2f64.ln()).collect();
            let fits: Vec<(f64, HsiCamera, f64)> = scan
                .par_iter()
                .map(|&lk| {
                    let (c, v) = pose_at(lk, budget);
                    (lk, c, v)
                })
                .collect();
            let Some(i_best) = (0..fits.len()).max_by(|&a, &b| fits[a].2.total_cmp(&fits[b].2))
            else {
                return Ok((start.clone(), 0.0));
            };
            // Golden-section search on log focal inside the best bracket, each point a pose fit.
            let step = 0.5 * 2f64.ln();
            let (mut lo, mut hi) = (fits[i_best].0 - step, fits[i_best].0 + step);
            let mut best = (fits[i_best].1.clone(), fits[i_best].2);
            let g = 0.5 * (5f64.sqrt() - 1.0);
            let probe = |lk: f64, best: &mut (HsiCamera, f64)| -> f64 {
                let (c, v) = pose_at(lk, budget);
                if v > best.1 {
                    *best = (c, v);
                }
                v
            };
            let (mut a, mut b) = (hi - g * (hi - lo), lo + g * (hi - lo));
            let (mut va, mut vb) = (probe(a, &mut best), probe(b, &mut best));
            for _ in 0..4 {
                if va >= vb {
                    hi = b;
                    b = a;
                    vb = va;
                    a = hi - g * (hi - lo);
                    va = probe(a, &mut best);
                } else {
                    lo = a;
                    a = b;
                    va = vb;
                    b = lo + g * (hi - lo);
                    vb = probe(b, &mut best);
                }
            }
            let (c, v) = polish_pinned(renderer, target, best.0.clone(), object_centre, budget);
            let (mut camera, mut best_v) = if v > best.1 { (c, v) } else { best };
            // A last free-focal polish from there.
            let cost = |x: &[f64; 7]| -> f64 {
                camera_iou(renderer, target, &perturbed(&camera, x, object_centre))
                    .map_or(1.0, |v| 1.0 - v)
            };
            let d = 0.25f64.to_radians();
            let (x, v) = nelder_mead(
                cost,
                [d, d, 0.25 * d, 0.1 * d, 0.1 * d, 0.02, 0.005],
                budget,
            );
            if 1.0 - v > best_v {
                best_v = 1.0 - v;
                camera = perturbed(&camera, &x, object_centre);
            }
            (camera, best_v)
        }
    };
    Ok((camera, best))
}

/// Pose-only Nelder-Mead (the focal length kept: the dolly axis moves the camera only), restarted
/// from the best point with a halved simplex.
fn polish_pinned(
    renderer: &Renderer,
    target: &Mask,
    start: HsiCamera,
    object_centre: &Vector3<f64>,
    evaluations: usize,
) -> (HsiCamera, f64) {
    let pin = |x: &[f64; 7]| -> [f64; 7] {
        let mut y = *x;
        y[6] = -y[5];
        y
    };
    let mut camera = start;
    let mut best = camera_iou(renderer, target, &camera).unwrap_or(0.0);
    let mut scale = 1.0;
    for _ in 0..3 {
        let cost = |x: &[f64; 7]| -> f64 {
            camera_iou(
                renderer,
                target,
                &perturbed(&camera, &pin(x), object_centre),
            )
            .map_or(1.0, |v| 1.0 - v)
        };
        let d = scale * 1f64.to_radians();
        let steps = [4.0 * d, 4.0 * d, d, 0.5 * d, 0.5 * d, 0.1 * scale, 0.0];
        let (x, v) = nelder_mead(cost, steps, evaluations / 3);
        if 1.0 - v > best {
            best = 1.0 - v;
            camera = perturbed(&camera, &pin(&x), object_centre);
        }
        scale *= 0.5;
    }
    (camera, best)
}

/// A plain Nelder-Mead minimiser from the origin (standard coefficients), parallel over the
/// shrink step only; returns the best point and its value.
fn nelder_mead<F: Fn(&[f64; 7]) -> f64 + Sync>(
    f: F,
    steps: [f64; 7],
    max_evaluations: usize,
) -> ([f64; 7], f64) {
    const N: usize = 7;
    let mut simplex: Vec<([f64; N], f64)> = (0..=N)
        .into_par_iter()
        .map(|i| {
            let mut x = [0.0; N];
            if i > 0 {
                x[i - 1] = steps[i - 1];
            }
            let v = f(&x);
            (x, v)
        })
        .collect();
    let mut evaluations = N + 1;
    let lerp = |a: &[f64; N], b: &[f64; N], t: f64| -> [f64; N] {
        std::array::from_fn(|k| a[k] + t * (b[k] - a[k]))
    };
    while evaluations < max_evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        if simplex[N].1 - simplex[0].1 < 1e-7 && evaluations > 4 * N {
            break;
        }
        let centroid: [f64; N] =
            std::array::from_fn(|k| simplex[..N].iter().map(|p| p.0[k]).sum::<f64>() / N as f64);
        let worst = simplex[N];
        let reflected = lerp(&centroid, &worst.0, -1.0);
        let fr = f(&reflected);
        evaluations += 1;
        if fr < simplex[0].1 {
            let expanded = lerp(&centroid, &worst.0, -2.0);
            let fe = f(&expanded);
            evaluations += 1;
            simplex[N] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[N - 1].1 {
            simplex[N] = (reflected, fr);
        } else {
            let contracted = if fr < worst.1 {
                lerp(&centroid, &reflected, 0.5)
            } else {
                lerp(&centroid, &worst.0, 0.5)
            };
            let fc = f(&contracted);
            evaluations += 1;
            if fc < worst.1.min(fr) {
                simplex[N] = (contracted, fc);
            } else {
                let best = simplex[0].0;
                let shrunk: Vec<([f64; N], f64)> = simplex[1..]
                    .par_iter()
                    .map(|p| {
                        let x = lerp(&best, &p.0, 0.5);
                        let v = f(&x);
                        (x, v)
                    })
                    .collect();
                evaluations += N;
                simplex.splice(1.., shrunk);
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    simplex[0]
}

/// The pinhole camera whose image is the render followed by the similarity: x_t = s f R(θ) D p +
/// pp, with R(θ) D = D R(-θ). Rotating the camera about its axis rotates normalised coordinates.
fn compose(rc: &HsiCamera, sim: &Sim2) -> HsiCamera {
    let th = if sim.mirror { -sim.theta } else { sim.theta };
    let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), th);
    let (c, s) = (sim.theta.cos(), sim.theta.sin());
    // Principal point: where the render's principal point lands.
    let (fx, fy) = rc.camera.focal_lengths();
    let centre = rc.camera.principal_point();
    let (dx, dy) = (centre.x - sim.cr.0, centre.y - sim.cr.1);
    let dx = if sim.mirror { -dx } else { dx };
    let pp = (
        sim.ct.0 + sim.s * (c * dx - s * dy),
        sim.ct.1 + sim.s * (s * dx + c * dy),
    );
    let fx = sim.s * fx * if sim.mirror { -1.0 } else { 1.0 };
    let pose = Rigid3 {
        rotation: rz * rc.cam_from_world.rotation,
        translation: rz * rc.cam_from_world.translation,
    };
    HsiCamera::pinhole(
        rc.width(),
        rc.height(),
        [fx, sim.s * fy],
        [pp.0, pp.1],
        pose,
    )
}

/// The start of the pose refinement. Turns the camera so that its principal point is the image
/// centre (the usual assumption for an uncalibrated camera): a principal-point shift and a small pan/tilt give nearly the same
/// silhouette, and only the second is a property of the pose.
fn recentre(c: &HsiCamera) -> HsiCamera {
    let (cx, cy) = (c.width() as f64 / 2.0, c.height() as f64 / 2.0);
    let (fx, fy) = c.camera.focal_lengths();
    let pp = c.camera.principal_point();
    let d = Vector3::new((cx - pp.x) / fx, (cy - pp.y) / fy, 1.0).normalize();
    let Some(turn) = UnitQuaternion::rotation_between(&d, &Vector3::z()) else {
        return c.clone();
    };
    let pose = Rigid3 {
        rotation: turn * c.cam_from_world.rotation,
        translation: turn * c.cam_from_world.translation,
    };
    HsiCamera::pinhole(c.width(), c.height(), [fx, fy], [cx, cy], pose)
}

/// Silhouette of a label image: every labelled pixel.
pub fn label_silhouette(labels: &crate::LabelImage) -> Mask {
    Mask {
        width: labels.width as usize,
        height: labels.height as usize,
        data: labels.labels.iter().map(|&l| l != 0).collect(),
    }
}
