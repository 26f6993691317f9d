//! Guided re-registration of the HSI camera once the mesh exists.
//!
//! SfM registers the HSI pseudo-RGB image from the few hundred tracks that descriptor matching
//! over all photos finds (the pseudo-RGB's colours and resolution differ from the photos').
//! With a narrow field of view and a shallow object, the rotation is then weakly separated from
//! a sideways shift of the centre: keypoint noise moves the pose along that direction. This
//! step adds correspondences: every HSI keypoint is back-projected with the current pose onto
//! the mesh, predicted in the photos that see that surface point, and matched to the photo
//! keypoints within a few pixels of the prediction by descriptor distance with a loose ratio
//! test. Points matched in at least two photos are triangulated from the photos alone (fixed
//! poses and intrinsics, more precise than the HSI image), and the HSI pose is refined on all
//! of them (Cauchy loss, an inlier gate that tightens). The HSI image is searched with a lower
//! SIFT peak threshold (a pseudo-RGB image has little contrast: COLMAP's threshold leaves a few
//! hundred keypoints), and each keypoint is weighted by its SIFT scale (the localisation error
//! grows with it: on the demo 0.6 px rms below scale 2, 1.3 px at scale 3-5). The intrinsics
//! stay SfM's. Only the model's geometry is used, nothing of a synthetic truth.
//!
//! On the demo (seed 1): SfM's HSI pose is 0.187 deg off the truth (222 tracks); PnP of the
//! same observations on their true 3-D points would be 0.093 deg, and a Monte-Carlo of 222
//! points at 0.61 px gives 0.092 deg rms (888 points: 0.050; `examples/hsi_pose_noise.rs`).
//! This registration: 319 inliers, 0.038 deg (`examples/hsi_diagnose.rs`); then the patch
//! alignment of [`super::hsi_patch`] from there: 0.013 deg.

use nalgebra::{Matrix3x4, Point2, Point3, Vector2, Vector3};
use rayon::prelude::*;
use sherd_raster::raycast::RayCaster;
use sherd_raster::{Camera, Rigid3};
use sherd_sfm::ba::{refine_absolute_pose, PoseRefinementOptions};
use sherd_sfm::geometry::triangulation::{refine_point, triangulate_multi_view};
use sherd_sift::{Descriptor, Features};

use super::hsi_patch::{
    align_patches, GreyF, ModelPoint, PatchAlignment, PatchOptions, PatchPhoto,
};

/// Options of [`guided_registration`].
#[derive(Debug, Clone, PartialEq)]
pub struct GuidedOptions {
    /// Photos used: the ones whose optical axis is closest to the HSI camera's.
    pub photos: usize,
    /// Photos whose optical axis is farther than this from the HSI camera's are not used
    /// (degrees): descriptors do not survive wide viewpoint changes.
    pub max_view_angle_deg: f64,
    /// Search radius around the predicted position in a photo, in HSI pixels: each photo's
    /// radius is this times its pixels per HSI pixel at the predicted surface point (focal
    /// over depth, photo to HSI), as the prediction error is the HSI pose's error carried
    /// into the photo. A radius fixed in photo pixels shrank with the photos' resolution: 2.6
    /// HSI pixels on the demo's 1024-pixel photos, 1.3 on 2064-pixel ones, 0.3 at 8256, where
    /// SfM's HSI pose is about 3 HSI pixels off and the guided matches thinned out (94
    /// correspondences at 8256 against 319 at 1024).
    pub radius_hsi_px: f64,
    /// Descriptor distance (COLMAP's acos of the normalised dot product) at most this.
    pub max_distance: f32,
    /// Ratio of best to second-best distance among the candidates within the radius.
    pub max_ratio: f32,
    /// Photos that must agree on a point.
    pub min_views: usize,
    /// Reprojection error of a triangulated point in each of its photos at most this (px).
    pub max_photo_error_px: f64,
    /// Triangulation angle of the widest photo pair at least this (degrees).
    pub min_triangulation_angle_deg: f64,
    /// Inlier gates of the successive pose refinements, HSI pixels.
    pub gates_px: Vec<f64>,
    /// Fewer inliers than this: keep the input pose.
    pub min_inliers: usize,
    /// Rounds of predict-match-refine (the second predicts with the refined pose).
    pub rounds: usize,
    /// SIFT peak threshold of the HSI image as a fraction of the default: a pseudo-RGB image
    /// is dim and of low contrast (few keypoints pass COLMAP's threshold), and the guided
    /// search tolerates the extra weak keypoints that a lower one gives.
    pub hsi_peak_threshold_factor: f64,
    /// Weigh each HSI keypoint by its SIFT scale (error grows with the scale).
    pub scale_weighting: bool,
    /// Then align patches of the model's points in the HSI image ([`super::hsi_patch`]; `None`:
    /// keypoints only).
    pub patches: Option<PatchOptions>,
}

impl Default for GuidedOptions {
    fn default() -> Self {
        Self {
            photos: 8,
            max_view_angle_deg: 50.0,
            radius_hsi_px: 2.6,
            max_distance: 0.7,
            max_ratio: 0.9,
            min_views: 2,
            max_photo_error_px: 2.0,
            min_triangulation_angle_deg: 2.0,
            gates_px: vec![4.0, 2.0, 1.5],
            min_inliers: 50,
            rounds: 2,
            hsi_peak_threshold_factor: 0.25,
            scale_weighting: true,
            patches: Some(PatchOptions::default()),
        }
    }
}

/// A photo with a fixed pose, its camera and its features.
pub struct Photo<'a> {
    /// The photo's camera (intrinsics, photo pixels).
    pub camera: &'a Camera,
    /// The photo's pose: `cam_from_world` maps model (world) points into its camera frame.
    pub cam_from_world: Rigid3,
    /// The photo's SIFT features (keypoints in its camera's pixel frame).
    pub features: &'a Features,
}

/// What the registration did.
#[derive(Debug, Clone)]
pub struct GuidedRegistration {
    /// The refined HSI camera pose, `cam_from_world` (model frame to HSI camera frame).
    pub cam_from_world: Rigid3,
    /// HSI keypoints (distinct positions), those whose ray hits the mesh, those matched and
    /// triangulated from the photos, and the final inliers.
    pub keypoints: usize,
    /// HSI keypoints whose ray hits the mesh.
    pub on_mesh: usize,
    /// Keypoints matched in the photos and triangulated from them.
    pub triangulated: usize,
    /// Final inliers of the pose refinement.
    pub inliers: usize,
    /// RMS reprojection error of the inliers at the input and at the refined pose (HSI px).
    pub rms_px_before: f64,
    /// RMS reprojection error of the inliers at the refined pose, in HSI pixels.
    pub rms_px_after: f64,
    /// Rotation and centre change from the input pose.
    pub rotation_change_deg: f64,
    /// Distance the camera centre moved from the input pose, in model units.
    pub centre_change: f64,
    /// The final inliers: HSI pixel, photo-triangulated point, SIFT scale of the keypoint.
    pub correspondences: Vec<(Vector2<f64>, Vector3<f64>, f64)>,
    /// The patch alignment that refined the pose further, when it ran and succeeded.
    pub patches: Option<PatchAlignment>,
}

/// Indices of the photos to use: nearest optical axes to the HSI camera's, within the angle.
pub fn select_photos(
    hsi_from_world: &Rigid3,
    photos_from_world: &[Rigid3],
    opts: &GuidedOptions,
) -> Vec<usize> {
    let axis = |p: &Rigid3| p.rotation.inverse() * Vector3::z();
    let a = axis(hsi_from_world);
    let mut by_angle: Vec<(f64, usize)> = photos_from_world
        .iter()
        .enumerate()
        .map(|(i, p)| (a.angle(&axis(p)).to_degrees(), i))
        .filter(|(angle, _)| *angle <= opts.max_view_angle_deg)
        .collect();
    by_angle.sort_by(|x, y| x.0.total_cmp(&y.0));
    by_angle.truncate(opts.photos);
    by_angle.into_iter().map(|(_, i)| i).collect()
}

/// Keypoints of a photo in a grid of square cells, for radius queries.
struct Grid {
    cell: f64,
    cols: usize,
    rows: usize,
    cells: Vec<Vec<u32>>,
}

impl Grid {
    fn new(points: &[Vector2<f64>], width: u32, height: u32, cell: f64) -> Self {
        let cols = (width as f64 / cell).ceil().max(1.0) as usize;
        let rows = (height as f64 / cell).ceil().max(1.0) as usize;
        let mut cells = vec![Vec::new(); cols * rows];
        for (i, p) in points.iter().enumerate() {
            if let Some(c) = Self::index(cell, cols, rows, p) {
                cells[c].push(i as u32);
            }
        }
        Self {
            cell,
            cols,
            rows,
            cells,
        }
    }

    fn index(cell: f64, cols: usize, rows: usize, p: &Vector2<f64>) -> Option<usize> {
        let (c, r) = ((p.x / cell).floor(), (p.y / cell).floor());
        (c >= 0.0 && r >= 0.0 && (c as usize) < cols && (r as usize) < rows)
            .then(|| r as usize * cols + c as usize)
    }

    /// Indices of the points in the cells that a disc of `radius` around `p` touches.
    fn near(&self, p: &Vector2<f64>, radius: f64) -> impl Iterator<Item = u32> + '_ {
        let lo = |v: f64| ((v - radius) / self.cell).floor().max(0.0) as usize;
        let hi =
            |v: f64, n: usize| (((v + radius) / self.cell).floor().max(0.0) as usize).min(n - 1);
        let (c0, c1, r0, r1) = (lo(p.x), hi(p.x, self.cols), lo(p.y), hi(p.y, self.rows));
        (r0..=r1.max(r0)).flat_map(move |r| {
            (c0..=c1.max(c0)).flat_map(move |c| {
                self.cells
                    .get(r * self.cols + c)
                    .into_iter()
                    .flatten()
                    .copied()
            })
        })
    }
}

/// COLMAP's descriptor distance: acos of the dot product of the u8 descriptors over 512^2.
fn descriptor_distance(a: &Descriptor, b: &Descriptor) -> f32 {
    let dot: i32 = a.iter().zip(b).map(|(&x, &y)| x as i32 * y as i32).sum();
    (dot as f32 / (512.0 * 512.0)).min(1.0).acos()
}

/// The photo keypoint that matches `descriptor` near `predicted`: the nearest in descriptor
/// space within `radius` (photo pixels), if it passes the distance test and the ratio test against the
/// best candidate at another position (SIFT repeats a keypoint per orientation).
fn guided_match(
    descriptor: &Descriptor,
    predicted: &Vector2<f64>,
    grid: &Grid,
    positions: &[Vector2<f64>],
    features: &Features,
    radius: f64,
    opts: &GuidedOptions,
) -> Option<u32> {
    let r2 = radius * radius;
    let mut cands: Vec<(f32, u32)> = grid
        .near(predicted, radius)
        .filter(|&j| (positions[j as usize] - predicted).norm_squared() <= r2)
        .map(|j| {
            (
                descriptor_distance(descriptor, &features.descriptors[j as usize]),
                j,
            )
        })
        .collect();
    cands.sort_by(|a, b| a.0.total_cmp(&b.0));
    let &(best, j) = cands.first()?;
    if best > opts.max_distance {
        return None;
    }
    let at = positions[j as usize];
    let second = cands
        .iter()
        .skip(1)
        .find(|(_, k)| (positions[*k as usize] - at).norm_squared() > 0.25)
        .map(|c| c.0);
    match second {
        Some(s) if best >= opts.max_ratio * s => None,
        _ => Some(j),
    }
}

/// One HSI keypoint's 3D point from its photo matches, if they agree.
fn triangulate(
    photos: &[Photo],
    matches: &[(usize, Vector2<f64>)],
    opts: &GuidedOptions,
) -> Option<Vector3<f64>> {
    let mut views: Vec<(usize, Vector2<f64>)> = matches.to_vec();
    while views.len() >= opts.min_views.max(2) {
        let projections: Vec<Matrix3x4<f64>> = views
            .iter()
            .map(|(p, _)| photos[*p].cam_from_world.to_matrix3x4())
            .collect();
        let normalised: Vec<Vector2<f64>> = views
            .iter()
            .map(|(p, px)| photos[*p].camera.cam_from_img(Point2::from(*px)).coords)
            .collect();
        let x = triangulate_multi_view(&projections, &normalised)?;
        let x = refine_point(&projections, &normalised, &x, 10);
        let errors: Vec<f64> = views
            .iter()
            .map(|(p, px)| {
                let photo = &photos[*p];
                let in_cam = photo.cam_from_world.transform_point(&Point3::from(x));
                photo
                    .camera
                    .project(&in_cam.coords)
                    .filter(|_| in_cam.z > 0.0)
                    .map_or(f64::INFINITY, |q| (q.coords - px).norm())
            })
            .collect();
        let (worst, &worst_err) = errors
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))?;
        if worst_err <= opts.max_photo_error_px {
            let centres: Vec<Vector3<f64>> = views
                .iter()
                .map(|(p, _)| photos[*p].cam_from_world.centre().coords)
                .collect();
            let mut widest = 0.0f64;
            for i in 0..centres.len() {
                for j in i + 1..centres.len() {
                    let a = (centres[i] - x).angle(&(centres[j] - x));
                    widest = widest.max(a);
                }
            }
            return (widest.to_degrees() >= opts.min_triangulation_angle_deg).then_some(x);
        }
        views.remove(worst);
    }
    None
}

pub(crate) fn reprojection_errors(
    camera: &Camera,
    cam_from_world: &Rigid3,
    pixels: &[Vector2<f64>],
    points: &[Vector3<f64>],
) -> Vec<f64> {
    pixels
        .iter()
        .zip(points)
        .map(|(px, x)| {
            let in_cam = cam_from_world.transform_point(&Point3::from(*x));
            camera
                .project(&in_cam.coords)
                .filter(|_| in_cam.z > 0.0)
                .map_or(f64::INFINITY, |q| (q.coords - px).norm())
        })
        .collect()
}

/// Correspondences of one round: HSI pixels and their photo-triangulated points.
struct Correspondences {
    keypoints: usize,
    on_mesh: usize,
    pixels: Vec<Vector2<f64>>,
    points: Vec<Vector3<f64>>,
    /// SIFT scale of each HSI keypoint (pixels).
    scales: Vec<f64>,
}

fn correspondences(
    hsi_camera: &Camera,
    hsi_from_world: &Rigid3,
    hsi: &Features,
    photos: &[Photo],
    caster: &RayCaster,
    opts: &GuidedOptions,
) -> Correspondences {
    // One keypoint per position (SIFT repeats a keypoint per orientation): the first.
    let mut seen = std::collections::HashSet::new();
    let unique: Vec<usize> = (0..hsi.keypoints.len())
        .filter(|&i| {
            let k = &hsi.keypoints[i];
            seen.insert((k.x.to_bits(), k.y.to_bits()))
        })
        .collect();
    let positions: Vec<Vec<Vector2<f64>>> = photos
        .iter()
        .map(|p| {
            p.features
                .keypoints
                .iter()
                .map(|k| Vector2::new(k.x as f64, k.y as f64))
                .collect()
        })
        .collect();
    let grids: Vec<Grid> = photos
        .iter()
        .zip(&positions)
        .map(|(p, pos)| Grid::new(pos, p.camera.width, p.camera.height, 8.0))
        .collect();
    let hsi_centre = hsi_from_world.centre();
    let world_from_hsi = hsi_from_world.inverse();
    let focal = |c: &Camera| {
        let (fx, fy) = c.focal_lengths();
        0.5 * (fx + fy)
    };
    let hsi_focal = focal(hsi_camera);
    type Found = (Vector2<f64>, f64, Option<Vector3<f64>>);
    let results: Vec<Option<Found>> = unique
        .par_iter()
        .map(|&i| {
            let k = &hsi.keypoints[i];
            let px = Vector2::new(k.x as f64, k.y as f64);
            let ray = world_from_hsi
                .rotation
                .transform_vector(&hsi_camera.cam_from_img(Point2::from(px)).coords.push(1.0));
            let hit = caster.closest_hit(&hsi_centre, &ray, 0.0, f64::INFINITY)?;
            let on_mesh = hsi_centre + ray * hit.t;
            // The ray is (x, y, 1) in the HSI frame, so `t` is the point's HSI depth.
            let hsi_px_per_unit = hsi_focal / hit.t.max(1e-12);
            let mut matches = Vec::new();
            for (p, photo) in photos.iter().enumerate() {
                let centre = photo.cam_from_world.centre();
                let to_point = on_mesh - centre;
                // Seen by this photo: nothing of the mesh in front of the point.
                let visible = caster
                    .closest_hit(&centre, &to_point, 0.0, f64::INFINITY)
                    .is_some_and(|h| (1.0 - h.t) * to_point.norm() <= 1e-3 * to_point.norm());
                if !visible {
                    continue;
                }
                let in_cam = photo.cam_from_world.transform_point(&on_mesh);
                let Some(q) = photo
                    .camera
                    .project(&in_cam.coords)
                    .filter(|_| in_cam.z > 0.0)
                else {
                    continue;
                };
                let photo_px_per_hsi_px = focal(photo.camera) / in_cam.z / hsi_px_per_unit;
                if let Some(j) = guided_match(
                    &hsi.descriptors[i],
                    &q.coords,
                    &grids[p],
                    &positions[p],
                    photo.features,
                    opts.radius_hsi_px * photo_px_per_hsi_px,
                    opts,
                ) {
                    matches.push((p, positions[p][j as usize]));
                }
            }
            let x = (matches.len() >= opts.min_views.max(2))
                .then(|| triangulate(photos, &matches, opts))
                .flatten();
            Some((px, k.scale() as f64, x))
        })
        .collect();
    let on_mesh = results.iter().flatten().count();
    let (mut pixels, mut points, mut scales) = (Vec::new(), Vec::new(), Vec::new());
    for (px, scale, x) in results.into_iter().flatten() {
        if let Some(x) = x {
            pixels.push(px);
            points.push(x);
            scales.push(scale);
        }
    }
    Correspondences {
        keypoints: unique.len(),
        on_mesh,
        pixels,
        points,
        scales,
    }
}

/// Gauss-Newton on the pose (left rotation increment, translation) with the residuals divided
/// by each observation's `sigmas` and a Cauchy loss of `loss_scale` on the normalised residual
/// (iteratively reweighted); observations with `mask` false are left out.
pub fn refine_pose_weighted(
    camera: &Camera,
    cam_from_world: &Rigid3,
    pixels: &[Vector2<f64>],
    points: &[Vector3<f64>],
    sigmas: &[f64],
    mask: &[bool],
    loss_scale: f64,
) -> Rigid3 {
    use nalgebra::{Matrix6, UnitQuaternion, Vector6};
    let apply = |pose: &Rigid3, d: &Vector6<f64>| {
        let r = UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2]));
        Rigid3 {
            rotation: r * pose.rotation,
            translation: r * pose.translation + Vector3::new(d[3], d[4], d[5]),
        }
    };
    let residual = |pose: &Rigid3, i: usize| -> Option<Vector2<f64>> {
        let in_cam = pose.transform_point(&Point3::from(points[i]));
        (in_cam.z > 0.0)
            .then(|| camera.project(&in_cam.coords))
            .flatten()
            .map(|q| (q.coords - pixels[i]) / sigmas[i])
    };
    let used: Vec<usize> = (0..pixels.len()).filter(|&i| mask[i]).collect();
    let c2 = loss_scale * loss_scale;
    let cost = |pose: &Rigid3| -> f64 {
        used.iter()
            .map(|&i| residual(pose, i).map_or(1e6, |r| c2 * (1.0 + r.norm_squared() / c2).ln()))
            .sum()
    };
    let mut pose = *cam_from_world;
    let mut current = cost(&pose);
    let mut lambda = 1e-4;
    for _ in 0..30 {
        let mut h = Matrix6::<f64>::zeros();
        let mut g = Vector6::<f64>::zeros();
        for &i in &used {
            let Some(r) = residual(&pose, i) else {
                continue;
            };
            let w = 1.0 / (1.0 + r.norm_squared() / c2);
            // Central differences: 6 parameters, a few hundred points.
            let mut j = nalgebra::Matrix2x6::<f64>::zeros();
            for k in 0..6 {
                let step = if k < 3 {
                    1e-6
                } else {
                    1e-6 * (1.0 + pose.translation.norm())
                };
                let mut d = Vector6::zeros();
                d[k] = step;
                let (Some(a), Some(b)) = (
                    residual(&apply(&pose, &d), i),
                    residual(&apply(&pose, &-d), i),
                ) else {
                    continue;
                };
                j.set_column(k, &((a - b) / (2.0 * step)));
            }
            h += w * j.transpose() * j;
            g += w * j.transpose() * r;
        }
        let mut improved = false;
        for _ in 0..8 {
            let damped = h + Matrix6::from_diagonal(&h.diagonal()) * lambda;
            let Some(step) = damped.cholesky().map(|c| -c.solve(&g)) else {
                lambda *= 10.0;
                continue;
            };
            let candidate = apply(&pose, &step);
            let next = cost(&candidate);
            if next < current {
                let small = step.norm() < 1e-12;
                pose = candidate;
                current = next;
                lambda = (lambda * 0.3).max(1e-9);
                improved = !small;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    pose
}

/// Observation sigmas (relative): SIFT localises a keypoint to a fraction of its scale, so the
/// error of a keypoint grows with it; scaled so that the median keypoint has 1.
fn sigmas(scales: &[f64], weighting: bool) -> Vec<f64> {
    if !weighting || scales.is_empty() {
        return vec![1.0; scales.len()];
    }
    let mut sorted = scales.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2].max(1e-6);
    scales.iter().map(|s| (s / median).max(0.5)).collect()
}

/// Refines the HSI camera's pose against the photos (fixed) through the mesh. `Ok(None)` when
/// too few correspondences survive (the input pose is then the best there is).
pub fn guided_registration(
    hsi_camera: &Camera,
    hsi_from_world: &Rigid3,
    hsi: &Features,
    photos: &[Photo],
    caster: &RayCaster,
    opts: &GuidedOptions,
) -> Result<Option<GuidedRegistration>, sherd_sfm::ba::BaError> {
    let mut pose = *hsi_from_world;
    let mut last = None;
    for _ in 0..opts.rounds.max(1) {
        let c = correspondences(hsi_camera, &pose, hsi, photos, caster, opts);
        let sig = sigmas(&c.scales, opts.scale_weighting);
        for &gate in &opts.gates_px {
            let errors = reprojection_errors(hsi_camera, &pose, &c.pixels, &c.points);
            let mask: Vec<bool> = errors
                .iter()
                .zip(&sig)
                .map(|(e, s)| *e <= gate * s)
                .collect();
            if mask.iter().filter(|m| **m).count() < opts.min_inliers {
                return Ok(None);
            }
            pose = if opts.scale_weighting {
                refine_pose_weighted(hsi_camera, &pose, &c.pixels, &c.points, &sig, &mask, 1.0)
            } else {
                refine_absolute_pose(
                    hsi_camera,
                    &pose,
                    &c.pixels,
                    &c.points,
                    &mask,
                    &PoseRefinementOptions::default(),
                )?
                .cam_from_world
            };
        }
        last = Some((c, sig));
    }
    let Some((c, sig)) = last else {
        return Ok(None);
    };
    // Final inliers at the refined pose, and their error at the input pose.
    let gate = opts.gates_px.last().copied().unwrap_or(2.0);
    let after = reprojection_errors(hsi_camera, &pose, &c.pixels, &c.points);
    let before = reprojection_errors(hsi_camera, hsi_from_world, &c.pixels, &c.points);
    let inliers: Vec<usize> = (0..after.len())
        .filter(|&i| after[i] <= gate * sig[i])
        .collect();
    if inliers.len() < opts.min_inliers {
        return Ok(None);
    }
    let rms = |e: &[f64]| {
        (inliers.iter().map(|&i| e[i] * e[i]).sum::<f64>() / inliers.len() as f64).sqrt()
    };
    Ok(Some(GuidedRegistration {
        cam_from_world: pose,
        keypoints: c.keypoints,
        on_mesh: c.on_mesh,
        triangulated: c.pixels.len(),
        inliers: inliers.len(),
        rms_px_before: rms(&before),
        rms_px_after: rms(&after),
        rotation_change_deg: sherd_raster::pose::rotation_angle(
            &pose.rotation,
            &hsi_from_world.rotation,
        )
        .to_degrees(),
        centre_change: (pose.centre() - hsi_from_world.centre()).norm(),
        correspondences: inliers
            .iter()
            .map(|&i| (c.pixels[i], c.points[i], c.scales[i]))
            .collect(),
        patches: None,
    }))
}

/// SIFT options of the HSI image: COLMAP's with the peak threshold scaled.
pub fn hsi_extraction(opts: &GuidedOptions) -> sherd_sift::SiftExtractionOptions {
    let mut sift = sherd_sift::SiftExtractionOptions::default();
    sift.peak_threshold *= opts.hsi_peak_threshold_factor;
    sift
}

/// The pipeline's use: refines the HSI image's pose in `model` (the sparse model: photos and
/// the HSI image) against the photos at `photo_paths` through `mesh`. Returns the refined
/// pose with what the registration did and the photos it used, or `None` (pose kept).
pub fn refine_in_model(
    model: &sherd_sfm::model::Reconstruction,
    hsi_name: &str,
    hsi_image: &std::path::Path,
    photo_paths: &[std::path::PathBuf],
    mesh: &sherd_raster::Mesh,
    opts: &GuidedOptions,
) -> anyhow::Result<Option<(GuidedRegistration, Vec<String>)>> {
    use anyhow::Context;
    let Some(hsi) = model
        .images
        .values()
        .find(|i| i.name == hsi_name && i.registered)
    else {
        return Ok(None);
    };
    let hsi_camera = &model
        .cameras
        .get(&hsi.camera_id)
        .context("the HSI image has no camera")?
        .camera;
    let path_of: std::collections::HashMap<String, &std::path::PathBuf> = photo_paths
        .iter()
        .filter_map(|p| Some((p.file_name()?.to_string_lossy().into_owned(), p)))
        .collect();
    let candidates: Vec<(&sherd_sfm::model::Image, &std::path::PathBuf, &Camera)> = model
        .images
        .values()
        .filter(|i| i.registered && i.name != hsi_name)
        .filter_map(|i| {
            let path = path_of.get(&i.name)?;
            Some((i, *path, &model.cameras.get(&i.camera_id)?.camera))
        })
        .collect();
    let poses: Vec<Rigid3> = candidates.iter().map(|c| c.0.cam_from_world).collect();
    let chosen = select_photos(&hsi.cam_from_world, &poses, opts);
    if chosen.len() < opts.min_views.max(2) {
        return Ok(None);
    }
    let photo_sift = sherd_sift::SiftExtractionOptions::default();
    let hsi_sift = hsi_extraction(opts);
    let read = |path: &std::path::Path| {
        sherd_sift::grey::read_grey(path)
            .with_context(|| format!("cannot decode {}", path.display()))
    };
    let features_of = |grey: &sherd_sift::GreyImage,
                       path: &std::path::Path,
                       sift: &sherd_sift::SiftExtractionOptions|
     -> anyhow::Result<Features> {
        sherd_sift::extract_grey(grey, sift)
            .with_context(|| format!("features of {}", path.display()))
    };
    // Decoded once: its keypoints, then its patches.
    let hsi_grey = read(hsi_image)?;
    let hsi_features = features_of(&hsi_grey, hsi_image, &hsi_sift)?;
    let features: Vec<Features> = chosen
        .par_iter()
        .map(|&c| {
            let path = candidates[c].1;
            features_of(&read(path)?, path, &photo_sift)
        })
        .collect::<anyhow::Result<_>>()?;
    let photos: Vec<Photo> = chosen
        .iter()
        .zip(&features)
        .map(|(&c, f)| Photo {
            camera: candidates[c].2,
            cam_from_world: candidates[c].0.cam_from_world,
            features: f,
        })
        .collect();
    let caster = RayCaster::new(mesh)?;
    let mut result = guided_registration(
        hsi_camera,
        &hsi.cam_from_world,
        &hsi_features,
        &photos,
        &caster,
        opts,
    )?;
    if let (Some(r), Some(patch_opts)) = (&mut result, &opts.patches) {
        let chosen_photos: Vec<(&sherd_sfm::model::Image, &std::path::Path, &Camera)> = chosen
            .iter()
            .map(|&c| (candidates[c].0, candidates[c].1.as_path(), candidates[c].2))
            .collect();
        let aligned = patch_registration(
            model,
            hsi_camera,
            &r.cam_from_world,
            &GreyF::from_grey(&hsi_grey),
            &chosen_photos,
            mesh,
            &caster,
            patch_opts,
        )?;
        if let Some(a) = aligned {
            r.cam_from_world = a.cam_from_world;
            r.patches = Some(a);
        }
    }
    let names = chosen
        .iter()
        .map(|&c| candidates[c].0.name.clone())
        .collect();
    Ok(result.map(|r| (r, names)))
}

/// The patch alignment of [`super::hsi_patch`] in a model: its points seen by `photos`, the
/// photos decoded at about the HSI image's resolution.
#[allow(clippy::too_many_arguments)]
fn patch_registration(
    model: &sherd_sfm::model::Reconstruction,
    hsi_camera: &Camera,
    hsi_from_world: &Rigid3,
    hsi: &GreyF,
    photos: &[(&sherd_sfm::model::Image, &std::path::Path, &Camera)],
    mesh: &sherd_raster::Mesh,
    caster: &RayCaster,
    opts: &PatchOptions,
) -> anyhow::Result<Option<PatchAlignment>> {
    use anyhow::Context;
    let index: std::collections::HashMap<sherd_sfm::model::ImageId, usize> = photos
        .iter()
        .enumerate()
        .map(|(k, (image, _, _))| (image.id, k))
        .collect();
    let points: Vec<ModelPoint> = model
        .points3d
        .values()
        .filter_map(|p| {
            let seen: Vec<usize> = p
                .track
                .iter()
                .filter_map(|e| index.get(&e.image_id).copied())
                .collect();
            (!seen.is_empty()).then_some(ModelPoint {
                xyz: p.xyz.coords,
                photos: seen,
            })
        })
        .collect();
    // Photo pixels per HSI pixel at the mesh's centroid: decode each photo no finer than that.
    let n = mesh.positions.len().max(1) as f64;
    let centroid = Point3::from(
        mesh.positions
            .iter()
            .fold(Vector3::zeros(), |s, p| s + p.coords.cast::<f64>())
            / n,
    );
    let px_per_unit = |camera: &Camera, pose: &Rigid3| {
        let (fx, fy) = camera.focal_lengths();
        0.5 * (fx + fy) / pose.transform_point(&centroid).z.max(1e-12)
    };
    let hsi_px = px_per_unit(hsi_camera, hsi_from_world);
    let patch_photos: Vec<PatchPhoto> = photos
        .par_iter()
        .map(|(image, path, camera)| {
            let ratio = (px_per_unit(camera, &image.cam_from_world) / hsi_px).max(1.0);
            let side = camera.width.max(camera.height);
            let max_size = ((side as f64 / ratio).ceil() as u32).clamp(1, side);
            let g = sherd_sift::grey::read_grey_for_sift(path, max_size)
                .with_context(|| format!("cannot decode {}", path.display()))?;
            Ok(PatchPhoto {
                camera,
                cam_from_world: image.cam_from_world,
                grey: GreyF::from_grey(&g.grey),
                scale: Vector2::new(g.scale_x, g.scale_y),
            })
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(align_patches(
        hsi_camera,
        hsi_from_world,
        hsi,
        &points,
        &patch_photos,
        mesh,
        caster,
        opts,
    ))
}
