//! Incremental mapper (a compact version of COLMAP's): feature tracks from verified matches,
//! initial pair by inliers and triangulation angle, next-best-view by COLMAP's visibility
//! pyramid score, registration by P3P LO-RANSAC + refinement (with a focal length search for
//! the first image of a camera without a known focal), multi-view triangulation and
//! retriangulation, COLMAP's BA schedule (soft-L1 local BA around each new image with the shared
//! intrinsics held, global BA when the model grew by 10%, both iterated with filtering and
//! retriangulation until they change little), filtering by reprojection error and triangulation
//! angle, and several models when the view graph falls apart.
//!
//! Simplifications against COLMAP (honest list): tracks are fixed up front (union-find over all
//! verified matches; features that would put two keypoints of one image in a track are dropped
//! from it); no track merging/completion beyond re-checking every track after each change; an
//! image belongs to at most one model; no image filtering by bogus camera parameters.

mod input;
mod principal_point;
mod resume;
mod tracks;

pub use input::{input_from_database, MapperImage, MapperInput, MapperPair};
pub use principal_point::{PrincipalPointOutcome, PrincipalPointReport};
pub use resume::{continue_model, ContinuedModel, ModelGrowth};

use crate::ba::{
    estimate_and_refine_absolute_pose, solve_bundle, BaError, BundleObservation, BundleOptions,
    BundleProblem, BundleSummary, LossFunction, PoseRefinementOptions,
};
use crate::estimators::ransac::{lo_ransac, RansacOptions};
use crate::estimators::two_view::EssentialFivePoint;
use crate::estimators::AbsolutePoseOptions;
use crate::geometry::camera_model::unproject;
use crate::geometry::relative_pose::pose_from_essential;
use crate::geometry::triangulation::{
    camera_center, projection_matrix, some_pair_at_least, triangulate_multi_view,
    triangulation_angle,
};
use crate::model::{CameraId, Image, Point2d, Point3d, Point3dId, Reconstruction, TrackElement};
use nalgebra::{Point2, Point3, Vector2, Vector3};
use sherd_geometry::Rigid3;
use sherd_io::Control;
use tracks::build_tracks;

/// Mapper options: COLMAP's `IncrementalMapperOptions` defaults where they exist, plus two
/// sherd-only extras that [`MapperOptions::colmap`] turns off (the relaxed registration round
/// and the principal point's last refinement, [`PrincipalPointRefinement::Auto`]).
#[derive(Debug, Clone)]
pub struct MapperOptions {
    /// Verified matches an initial pair needs at least (COLMAP: 100).
    pub init_min_num_inliers: usize,
    /// Median triangulation angle of the initial pair's points at least, degrees (COLMAP: 16;
    /// relaxed to a quarter when no pair reaches it).
    pub init_min_tri_angle_deg: f64,
    /// RANSAC threshold of the initial pair's essential matrix, pixels.
    pub init_max_error_px: f64,
    /// 2D-3D inliers a new image needs to register (COLMAP: 30).
    pub abs_pose_min_num_inliers: usize,
    /// When no image reaches `abs_pose_min_num_inliers`, images are tried once more with this
    /// lower count (0 disables), provided that at least `relaxed_min_inlier_ratio` of their
    /// 2D-3D correspondences are inliers. This registers views that join only by weak links
    /// (COLMAP loses three of temple's 16 for lack of it).
    pub abs_pose_relaxed_min_num_inliers: usize,
    /// Inlier share of a registration at the relaxed count (see above).
    pub relaxed_min_inlier_ratio: f64,
    /// RANSAC's minimum inlier ratio of the absolute pose (COLMAP: 0.25).
    pub abs_pose_min_inlier_ratio: f64,
    /// RANSAC threshold of the absolute pose, pixels (COLMAP: 12).
    pub abs_pose_max_error_px: f64,
    /// A new point needs some pair of its views this far apart, degrees (COLMAP: 1.5).
    pub tri_min_angle_deg: f64,
    /// Do not triangulate tracks seen by only two images in the whole view graph, except those
    /// of the initial pair (COLMAP's `tri_ignore_two_view_tracks`: they add little and pull the
    /// shared intrinsics towards their noise).
    pub tri_ignore_two_view_tracks: bool,
    /// Largest reprojection error of an observation a point is triangulated with, pixels.
    pub tri_max_error_px: f64,
    /// Observations beyond this reprojection error are dropped after BA, pixels (COLMAP: 4).
    pub filter_max_reproj_error_px: f64,
    /// Points whose views are all closer than this angle are dropped after BA, degrees.
    pub filter_min_tri_angle_deg: f64,
    /// Refine focal lengths in BA (COLMAP: yes).
    pub ba_refine_focal_length: bool,
    /// Refine the principal point too, and in which bundle adjustments (see
    /// [`PrincipalPointRefinement`]; COLMAP: never; sherd: `Auto`, a last refinement kept only
    /// when it pays: fountain_p11's and temple's true principal points are 15-19 px off the
    /// centre, and holding them there costs 0.4-0.8 deg of rotation).
    pub ba_refine_principal_point: PrincipalPointRefinement,
    /// `Auto`: the refined principal points are kept only if the sum of squared reprojection
    /// errors drops by more than this many times the noise variance per freed parameter (two
    /// per refined camera); see [`PrincipalPointReport`].
    pub pp_min_drop_per_parameter: f64,
    /// `Auto`: ... and if each moved at most this fraction of its image's diagonal from where
    /// it started (and stayed inside the image).
    pub pp_max_shift_rel_diagonal: f64,
    /// `Auto`: ... and if at least one moved by more than this angle seen from its camera
    /// centre, `atan(shift / focal)` in degrees (default 0.05: smaller shifts only trade off
    /// against the rotations).
    pub pp_min_shift_deg: f64,
    /// Refine the distortion parameters in BA (COLMAP: yes).
    pub ba_refine_extra_params: bool,
    /// Iterations of each global BA.
    pub ba_max_iterations: usize,
    /// Iterations of each local BA (COLMAP: 25).
    pub ba_local_max_iterations: usize,
    /// Loss of the local BA (COLMAP: soft L1 with a 1 px scale); global BA is least squares.
    pub ba_local_loss: LossFunction,
    /// Global BA is repeated (with filtering and retriangulation in between) up to this many
    /// times while the fraction of changed observations exceeds `ba_global_max_refinement_change`
    /// (COLMAP: 5 and 0.0005).
    pub ba_global_max_refinements: usize,
    /// See `ba_global_max_refinements`.
    pub ba_global_max_refinement_change: f64,
    /// The same for local BA (COLMAP: 2 and 0.001).
    pub ba_local_max_refinements: usize,
    /// See `ba_local_max_refinements`.
    pub ba_local_max_refinement_change: f64,
    /// Images in a local BA window (the new image and its best-connected neighbours).
    pub ba_local_num_images: usize,
    /// Global BA when the images (or points) grew by this factor since the last one.
    pub ba_global_images_ratio: f64,
    /// See `ba_global_images_ratio`.
    pub ba_global_points_ratio: f64,
    /// Start new models from the images left over when a model stops growing (COLMAP: true).
    pub multiple_models: bool,
    /// Models at most (COLMAP: 50).
    pub max_num_models: usize,
    /// Models with fewer images (capped at 80% of the images) are dropped, except the largest
    /// (COLMAP: 10, and it keeps the first model whatever its size).
    pub min_model_size: usize,
    /// Seed of every RANSAC (results are deterministic for a seed and thread count).
    pub seed: u64,
}

impl Default for MapperOptions {
    fn default() -> Self {
        Self {
            init_min_num_inliers: 100,
            init_min_tri_angle_deg: 16.0,
            init_max_error_px: 4.0,
            abs_pose_min_num_inliers: 30,
            abs_pose_relaxed_min_num_inliers: 15,
            relaxed_min_inlier_ratio: 0.5,
            abs_pose_min_inlier_ratio: 0.25,
            abs_pose_max_error_px: 12.0,
            tri_min_angle_deg: 1.5,
            tri_ignore_two_view_tracks: true,
            tri_max_error_px: 4.0,
            filter_max_reproj_error_px: 4.0,
            filter_min_tri_angle_deg: 1.5,
            ba_refine_focal_length: true,
            ba_refine_principal_point: PrincipalPointRefinement::Auto,
            pp_min_drop_per_parameter: principal_point::MIN_DROP_PER_PARAMETER,
            pp_max_shift_rel_diagonal: principal_point::MAX_SHIFT_REL_DIAGONAL,
            pp_min_shift_deg: principal_point::MIN_SHIFT_DEG,
            ba_refine_extra_params: true,
            ba_max_iterations: 50,
            ba_local_max_iterations: 25,
            ba_local_loss: LossFunction::SoftL1(1.0),
            ba_global_max_refinements: 5,
            ba_global_max_refinement_change: 0.0005,
            ba_local_max_refinements: 2,
            ba_local_max_refinement_change: 0.001,
            ba_local_num_images: 6,
            ba_global_images_ratio: 1.1,
            ba_global_points_ratio: 1.1,
            multiple_models: true,
            max_num_models: 50,
            min_model_size: 10,
            seed: 0,
        }
    }
}

impl MapperOptions {
    /// COLMAP's mapper (`IncrementalMapperOptions` defaults): the principal point held at its
    /// initial value and no relaxed registration round (COLMAP so loses three of temple's 16
    /// images). For cross-validation against COLMAP; everything else is as the default.
    pub fn colmap() -> Self {
        Self {
            ba_refine_principal_point: PrincipalPointRefinement::Fixed,
            abs_pose_relaxed_min_num_inliers: 0,
            ..Self::default()
        }
    }

    /// Checks every option (finite, in range) before any work.
    pub fn validate(&self) -> Result<(), BaError> {
        let positive = [
            ("init_max_error_px", self.init_max_error_px),
            ("abs_pose_max_error_px", self.abs_pose_max_error_px),
            ("tri_max_error_px", self.tri_max_error_px),
            (
                "filter_max_reproj_error_px",
                self.filter_max_reproj_error_px,
            ),
            ("ba_global_images_ratio", self.ba_global_images_ratio),
            ("ba_global_points_ratio", self.ba_global_points_ratio),
            ("pp_max_shift_rel_diagonal", self.pp_max_shift_rel_diagonal),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(BaError::InvalidOptions(format!(
                    "mapper option {name} must be finite and > 0, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("init_min_tri_angle_deg", self.init_min_tri_angle_deg),
            ("tri_min_angle_deg", self.tri_min_angle_deg),
            ("filter_min_tri_angle_deg", self.filter_min_tri_angle_deg),
            ("relaxed_min_inlier_ratio", self.relaxed_min_inlier_ratio),
            ("abs_pose_min_inlier_ratio", self.abs_pose_min_inlier_ratio),
            ("pp_min_drop_per_parameter", self.pp_min_drop_per_parameter),
            ("pp_min_shift_deg", self.pp_min_shift_deg),
            (
                "ba_global_max_refinement_change",
                self.ba_global_max_refinement_change,
            ),
            (
                "ba_local_max_refinement_change",
                self.ba_local_max_refinement_change,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(BaError::InvalidOptions(format!(
                    "mapper option {name} must be finite and >= 0, got {v}"
                )));
            }
        }
        if self.init_min_num_inliers < 5 || self.abs_pose_min_num_inliers < 4 {
            return Err(BaError::InvalidOptions(
                "mapper needs init_min_num_inliers >= 5 and abs_pose_min_num_inliers >= 4".into(),
            ));
        }
        self.ba_local_loss
            .validate()
            .map_err(BaError::InvalidOptions)
    }
}

/// In which bundle adjustments the principal point is refined.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PrincipalPointRefinement {
    /// `Final` with safeguards (the default): the last refinement frees the principal point of
    /// every camera with two or more registered images whose intrinsics are refined at all,
    /// and the whole refinement (poses, points, intrinsics) is reverted unless the cost drops
    /// significantly and every point stays plausible and one moves enough to matter
    /// ([`MapperOptions::pp_min_drop_per_parameter`], [`MapperOptions::pp_max_shift_rel_diagonal`],
    /// [`MapperOptions::pp_min_shift_deg`]; see [`PrincipalPointReport`]). Reverted,
    /// the model is exactly that of `Fixed`.
    #[default]
    Auto,
    /// Held where the initial camera puts it (COLMAP's default).
    Fixed,
    /// Refined in every BA, local ones included (on temple_sparse_ring it runs off with the
    /// radial distortion while the ring is still open: (251, 252) for the true (302, 247)).
    Always,
    /// Refined only in a last global refinement once every image is registered, from the
    /// model built with it held (temple_sparse_ring: (309, 246); rotation error 0.83 -> 0.39
    /// deg). Reverted if it leaves the image.
    Final,
}

/// A triangulated track: the point and the observations `(image, keypoint)` it uses.
type TrackPoint = (Vector3<f64>, Vec<(usize, u32)>);

struct State<'a> {
    input: &'a MapperInput,
    cameras: Vec<sherd_geometry::Camera>,
    poses: Vec<Option<Rigid3>>,
    /// Per track: observations `(image, keypoint)`.
    tracks: Vec<Vec<(usize, u32)>>,
    /// Per track: the 3D point and the observations it currently uses.
    points: Vec<Option<TrackPoint>>,
    /// Per image and keypoint: its track.
    feature_track: Vec<Vec<Option<u32>>>,
    /// Per untriangulated track: how many registered views it had at the last failed attempt
    /// (retrying only pays off once a new view joins).
    attempted_views: Vec<usize>,
    gauge: (usize, usize),
    /// Per image: registered in an earlier model (not available to this one).
    taken: Vec<bool>,
    /// Refine the principal point in the next BAs (local BAs still follow the options).
    refine_pp_now: bool,
    /// Cameras whose principal point stays held when `refine_pp_now` is set.
    pp_held: Vec<usize>,
}

impl<'a> State<'a> {
    fn new(
        input: &'a MapperInput,
        tracks: Vec<Vec<(usize, u32)>>,
        feature_track: Vec<Vec<Option<u32>>>,
        taken: Vec<bool>,
    ) -> Self {
        Self {
            input,
            cameras: input.cameras.clone(),
            poses: vec![None; input.images.len()],
            points: vec![None; tracks.len()],
            attempted_views: vec![0; tracks.len()],
            tracks,
            feature_track,
            gauge: (0, 0),
            taken,
            refine_pp_now: false,
            pp_held: Vec::new(),
        }
    }

    fn pixel(&self, image: usize, kp: u32) -> Vector2<f64> {
        self.input.images[image].keypoints[kp as usize]
    }

    fn reprojection_error(&self, image: usize, kp: u32, point: &Vector3<f64>) -> f64 {
        let Some(pose) = &self.poses[image] else {
            return f64::INFINITY;
        };
        let camera = &self.cameras[self.input.images[image].camera];
        let p = pose.rotation * point + pose.translation;
        if p.z <= 0.0 {
            return f64::INFINITY;
        }
        match crate::geometry::camera_model::project(camera.model, &camera.params, &p) {
            Some(proj) => (proj.pixel - self.pixel(image, kp)).norm(),
            None => f64::INFINITY,
        }
    }

    /// Whether some pair of the views in `obs` sees `point` at least `min_angle` (radians)
    /// apart. Only the threshold matters to triangulation and filtering: the maximum over all
    /// pairs of the long tracks of 216 turntable photos (an acos per pair) took a fifth of
    /// mapping.
    fn tri_angle_at_least(
        &self,
        obs: &[(usize, u32)],
        point: &Vector3<f64>,
        min_angle: f64,
    ) -> bool {
        let centres: Vec<Vector3<f64>> = obs
            .iter()
            .filter_map(|(i, _)| self.poses[*i].as_ref().map(camera_center))
            .collect();
        some_pair_at_least(&centres, point, min_angle)
    }

    /// Triangulates every untriangulated track with >= 2 registered views, and extends the
    /// triangulated ones with newly registered views. Returns the observations added.
    fn triangulate(&mut self, options: &MapperOptions) -> usize {
        let min_angle = options.tri_min_angle_deg.to_radians();
        let mut added = 0;
        for t in 0..self.tracks.len() {
            let registered: Vec<(usize, u32)> = self.tracks[t]
                .iter()
                .copied()
                .filter(|(i, _)| self.poses[*i].is_some())
                .collect();
            if registered.len() < 2 {
                continue;
            }
            if options.tri_ignore_two_view_tracks
                && self.tracks[t].len() == 2
                && self.points[t].is_none()
                && !self.tracks[t]
                    .iter()
                    .all(|(i, _)| *i == self.gauge.0 || *i == self.gauge.1)
            {
                continue;
            }
            if let Some((point, used)) = &self.points[t] {
                let point = *point;
                let mut used = used.clone();
                for &(i, k) in &registered {
                    if !used.contains(&(i, k))
                        && self.reprojection_error(i, k, &point) <= options.tri_max_error_px
                    {
                        used.push((i, k));
                        added += 1;
                    }
                }
                self.points[t] = Some((point, used));
                continue;
            }
            if self.attempted_views[t] == registered.len() {
                continue;
            }
            self.attempted_views[t] = registered.len();
            let mut cams = Vec::with_capacity(registered.len());
            let mut normalized = Vec::with_capacity(registered.len());
            for &(i, k) in &registered {
                let Some(pose) = &self.poses[i] else { continue };
                let camera = &self.cameras[self.input.images[i].camera];
                cams.push(projection_matrix(pose));
                normalized.push(unproject(camera.model, &camera.params, &self.pixel(i, k)));
            }
            let Some(point) = triangulate_multi_view(&cams, &normalized) else {
                continue;
            };
            let used: Vec<(usize, u32)> = registered
                .iter()
                .copied()
                .filter(|&(i, k)| self.reprojection_error(i, k, &point) <= options.tri_max_error_px)
                .collect();
            if used.len() < 2 || !self.tri_angle_at_least(&used, &point, min_angle) {
                continue;
            }
            added += used.len();
            self.points[t] = Some((point, used));
        }
        added
    }

    /// Drops observations with a large reprojection error and points that are left with fewer
    /// than two views or too small a triangulation angle. Returns the observations removed.
    fn filter(&mut self, options: &MapperOptions) -> usize {
        let min_angle = options.filter_min_tri_angle_deg.to_radians();
        let mut removed = 0;
        for t in 0..self.points.len() {
            let Some((point, used)) = self.points[t].take() else {
                continue;
            };
            let used_len = used.len();
            let kept: Vec<(usize, u32)> = used
                .into_iter()
                .filter(|&(i, k)| {
                    self.reprojection_error(i, k, &point) <= options.filter_max_reproj_error_px
                })
                .collect();
            let before = used_len;
            if kept.len() >= 2 && self.tri_angle_at_least(&kept, &point, min_angle) {
                removed += before - kept.len();
                self.points[t] = Some((point, kept));
            } else {
                // Allow a fresh triangulation from the current poses.
                self.attempted_views[t] = 0;
                removed += before;
            }
        }
        removed
    }

    fn num_observations(&self) -> usize {
        self.points
            .iter()
            .flatten()
            .map(|(_, used)| used.len())
            .sum()
    }

    /// COLMAP's iterative global refinement: global BA, then filtering and retriangulation,
    /// repeated while they still change more than a small fraction of the observations.
    fn global_refinement(
        &mut self,
        options: &MapperOptions,
        max_iterations: usize,
    ) -> Result<(), BaError> {
        for _ in 0..options.ba_global_max_refinements.max(1) {
            let before = self.num_observations();
            self.bundle_adjust(options, max_iterations)?;
            let changed = self.filter(options) + self.triangulate(options);
            if (changed as f64) < options.ba_global_max_refinement_change * before as f64 {
                break;
            }
        }
        Ok(())
    }

    /// COLMAP's iterative local refinement around a new image.
    fn local_refinement(&mut self, options: &MapperOptions, image: usize) -> Result<(), BaError> {
        for _ in 0..options.ba_local_max_refinements.max(1) {
            let before = self.num_observations();
            let window = self.local_window(image, options.ba_local_num_images);
            self.bundle_adjust_window(options, options.ba_local_max_iterations, Some(&window))?;
            let changed = self.filter(options) + self.triangulate(options);
            if (changed as f64) < options.ba_local_max_refinement_change * before as f64 {
                break;
            }
        }
        Ok(())
    }

    /// The image and the registered images sharing the most points with it (COLMAP's local
    /// BA window), `count` images in all.
    fn local_window(&self, image: usize, count: usize) -> Vec<usize> {
        let mut shared = vec![0usize; self.poses.len()];
        for (_, used) in self.points.iter().flatten() {
            if used.iter().any(|(i, _)| *i == image) {
                for (i, _) in used {
                    shared[*i] += 1;
                }
            }
        }
        let mut others: Vec<usize> = (0..self.poses.len())
            .filter(|&i| i != image && self.poses[i].is_some() && shared[i] > 0)
            .collect();
        others.sort_by_key(|&i| (std::cmp::Reverse(shared[i]), i));
        let mut window = vec![image];
        window.extend(others.into_iter().take(count.saturating_sub(1)));
        window
    }

    /// Global BA (`local = None`), or local BA: the points seen by the window images are
    /// refined with the window poses; other poses observing them are held fixed.
    fn bundle_adjust(
        &mut self,
        options: &MapperOptions,
        max_iterations: usize,
    ) -> Result<BundleSummary, BaError> {
        self.bundle_adjust_window(options, max_iterations, None)
    }

    fn bundle_adjust_window(
        &mut self,
        options: &MapperOptions,
        max_iterations: usize,
        local: Option<&[usize]>,
    ) -> Result<BundleSummary, BaError> {
        let mut pose_index = vec![None; self.poses.len()];
        let mut problem = BundleProblem {
            cameras: self.cameras.clone(),
            ..Default::default()
        };
        let mut image_of_pose = Vec::new();
        for (i, pose) in self.poses.iter().enumerate() {
            if let Some(p) = pose {
                pose_index[i] = Some(problem.poses.len());
                problem.poses.push(*p);
                image_of_pose.push(i);
            }
        }
        let mut track_of_point = Vec::new();
        for (t, entry) in self.points.iter().enumerate() {
            let Some((point, used)) = entry else { continue };
            if let Some(window) = local {
                if !used.iter().any(|(i, _)| window.contains(i)) {
                    continue;
                }
            }
            let index = problem.points.len();
            for &(i, k) in used {
                if let Some(pose) = pose_index[i] {
                    problem.observations.push(BundleObservation {
                        camera: self.input.images[i].camera,
                        pose,
                        point: index,
                        pixel: self.pixel(i, k),
                    });
                }
            }
            problem.points.push(*point);
            track_of_point.push(t);
        }
        let mut ba_options = BundleOptions {
            max_iterations,
            refine_focal_length: options.ba_refine_focal_length,
            refine_principal_point: match options.ba_refine_principal_point {
                PrincipalPointRefinement::Fixed => false,
                PrincipalPointRefinement::Always => true,
                PrincipalPointRefinement::Final | PrincipalPointRefinement::Auto => {
                    local.is_none() && self.refine_pp_now
                }
            },
            constant_principal_points: self.pp_held.clone(),
            refine_extra_params: options.ba_refine_extra_params,
            ..Default::default()
        };
        if local.is_some() {
            ba_options.loss = options.ba_local_loss;
        }
        match local {
            None => {
                if let (Some(a), Some(b)) = (pose_index[self.gauge.0], pose_index[self.gauge.1]) {
                    ba_options.fix_gauge(&problem, a, b);
                }
            }
            Some(window) => {
                // As COLMAP: a camera with registered images outside the window keeps its
                // intrinsics (a few images would otherwise pull the shared camera their way).
                for c in 0..problem.cameras.len() {
                    let outside = image_of_pose
                        .iter()
                        .any(|&i| self.input.images[i].camera == c && !window.contains(&i));
                    if outside {
                        ba_options.constant_cameras.push(c);
                    }
                }
                // Poses outside the window fix the gauge; the gauge pair stays fixed too.
                for (p, &i) in image_of_pose.iter().enumerate() {
                    if !window.contains(&i) || i == self.gauge.0 {
                        ba_options.constant_poses.push(p);
                    }
                }
                if window.contains(&self.gauge.1) {
                    if let (Some(a), Some(b)) = (pose_index[self.gauge.0], pose_index[self.gauge.1])
                    {
                        let mut gauge = BundleOptions::default();
                        gauge.fix_gauge(&problem, a, b);
                        ba_options
                            .constant_pose_coordinates
                            .extend(gauge.constant_pose_coordinates);
                    }
                }
            }
        }
        let summary = solve_bundle(&mut problem, &ba_options)?;
        self.cameras = problem.cameras;
        for (p, &i) in image_of_pose.iter().enumerate() {
            self.poses[i] = Some(problem.poses[p]);
        }
        for (k, &t) in track_of_point.iter().enumerate() {
            if let Some((point, _)) = &mut self.points[t] {
                *point = problem.points[k];
            }
        }
        Ok(summary)
    }

    /// COLMAP's visibility pyramid score of the triangulated keypoints of an image (6 levels).
    fn visibility_score(&self, image: usize) -> (usize, usize) {
        const LEVELS: u32 = 6;
        let camera = &self.cameras[self.input.images[image].camera];
        let (w, h) = (camera.width.max(1) as f64, camera.height.max(1) as f64);
        let mut cells: Vec<std::collections::HashSet<(u32, u32)>> =
            (0..LEVELS).map(|_| Default::default()).collect();
        let mut count = 0;
        for (k, track) in self.feature_track[image].iter().enumerate() {
            let Some(t) = track else { continue };
            if self.points[*t as usize].is_none() {
                continue;
            }
            count += 1;
            let p = self.pixel(image, k as u32);
            for (level, set) in cells.iter_mut().enumerate() {
                let dim = 1u32 << (level + 1);
                let cx = ((p.x / w * dim as f64) as u32).min(dim - 1);
                let cy = ((p.y / h * dim as f64) as u32).min(dim - 1);
                set.insert((cx, cy));
            }
        }
        let score = cells
            .iter()
            .enumerate()
            .map(|(level, set)| set.len() << (level + 1))
            .sum();
        (score, count)
    }
}

/// Result of the mapper.
#[derive(Debug, Clone)]
pub struct MapperResult {
    /// The model (every input image listed, registered or not).
    pub reconstruction: Reconstruction,
    /// Input image indices in registration order.
    pub registration_order: Vec<usize>,
    /// What [`PrincipalPointRefinement::Auto`] decided (`None` for the other settings).
    pub principal_point: Option<PrincipalPointReport>,
}

/// Runs incremental reconstruction and returns the largest model (see [`run_mapper_models`]).
/// Errors only for invalid input or a failing BA; a scene that cannot be initialised gives an
/// empty reconstruction (all images unregistered).
pub fn run_mapper(input: &MapperInput, options: &MapperOptions) -> Result<MapperResult, BaError> {
    let mut models = run_mapper_models(input, options)?;
    if models.is_empty() {
        return Ok(MapperResult {
            reconstruction: unregistered_reconstruction(input),
            registration_order: Vec::new(),
            principal_point: None,
        });
    }
    Ok(models.swap_remove(0))
}

/// The input's cameras and images, none registered, no points: the valid model of a scene that
/// could not be initialised.
pub fn unregistered_reconstruction(input: &MapperInput) -> Reconstruction {
    let state = State::new(
        input,
        Vec::new(),
        Vec::new(),
        vec![false; input.images.len()],
    );
    to_reconstruction(&state)
}

/// Runs incremental reconstruction as COLMAP does with `multiple_models`: when a model stops
/// growing, a new one starts from the images no model has taken, until no initial pair is
/// left. Models are returned largest first; each lists every input image (those of other
/// models unregistered). Models with fewer than `min(min_model_size, 0.8 * images)` images are
/// dropped, except the largest. An empty vector: no initial pair at all.
pub fn run_mapper_models(
    input: &MapperInput,
    options: &MapperOptions,
) -> Result<Vec<MapperResult>, BaError> {
    run_mapper_models_with(input, options, &Control::default())
}

/// As [`run_mapper_models`], reporting each registration to `control` ("sparse", "mapping",
/// images registered of all) and returning [`BaError::Cancelled`] at the next registration or
/// bundle adjustment once it is cancelled.
pub fn run_mapper_models_with(
    input: &MapperInput,
    options: &MapperOptions,
    control: &Control,
) -> Result<Vec<MapperResult>, BaError> {
    input.validate()?;
    options.validate()?;
    let (tracks, feature_track) = build_tracks(input);
    let mut taken = vec![false; input.images.len()];
    let mut models: Vec<MapperResult> = Vec::new();
    let min_size = (options.min_model_size as f64)
        .min(0.8 * input.images.len() as f64)
        .max(2.0);
    loop {
        let mut state = State::new(input, tracks.clone(), feature_track.clone(), taken.clone());
        let grown = grow_model(&mut state, options, control);
        let (order, principal_point) = match grown {
            Ok(grown) => grown,
            Err(e @ BaError::Cancelled(_)) => return Err(e),
            // A failing BA in a later model leaves the earlier ones as they are.
            Err(_) if !models.is_empty() => break,
            Err(e) => return Err(e),
        };
        if order.is_empty() {
            break;
        }
        for &i in &order {
            taken[i] = true;
        }
        models.push(MapperResult {
            reconstruction: to_reconstruction(&state),
            registration_order: order,
            principal_point,
        });
        let kept = models
            .iter()
            .filter(|m| m.registration_order.len() as f64 >= min_size)
            .count();
        if !options.multiple_models || kept >= options.max_num_models {
            break;
        }
    }
    // Largest first; ties keep the order of discovery.
    models.sort_by_key(|m| std::cmp::Reverse(m.registration_order.len()));
    // Small models go, except the largest when nothing else is left.
    let mut rank = 0;
    models.retain(|m| {
        rank += 1;
        rank == 1 || m.registration_order.len() as f64 >= min_size
    });
    Ok(models)
}

/// Grows one model from the best initial pair among the images not taken by earlier models.
/// Returns the registration order (empty: no initial pair) and what the principal point's
/// last refinement decided.
fn grow_model(
    state: &mut State,
    options: &MapperOptions,
    control: &Control,
) -> Result<(Vec<usize>, Option<PrincipalPointReport>), BaError> {
    let Some(mut growth) = initialise(state, options, true)? else {
        return Ok((Vec::new(), None));
    };
    extend(state, &mut growth, options, control)?;
    control.check()?;
    let report = finish(state, options)?;
    Ok((growth.order, report))
}

/// How far a model has grown: its registration order and its size at the last global BA
/// (COLMAP's growth schedule).
#[derive(Debug, Clone)]
struct Growth {
    order: Vec<usize>,
    last_global: (usize, usize),
}

/// Starts a model from the best initial pair: both poses, the first points, one global BA.
/// `None` when no pair qualifies; `allow_fallback`: accept a pair below the triangulation
/// angle (COLMAP's relaxation) when none reaches it.
fn initialise(
    state: &mut State,
    options: &MapperOptions,
    allow_fallback: bool,
) -> Result<Option<Growth>, BaError> {
    let Some((a, b, pose)) = initial_pair(state, options, allow_fallback) else {
        return Ok(None);
    };
    state.poses[a] = Some(Rigid3::identity());
    state.poses[b] = Some(pose);
    state.gauge = (a, b);
    state.triangulate(options);
    state.bundle_adjust(options, options.ba_max_iterations)?;
    state.filter(options);
    Ok(Some(Growth {
        order: vec![a, b],
        last_global: (2, state.points.iter().flatten().count()),
    }))
}

/// Registers every image it can, next-best-view first, each followed by triangulation and
/// the local or global refinement COLMAP's schedule asks for.
fn extend(
    state: &mut State,
    growth: &mut Growth,
    options: &MapperOptions,
    control: &Control,
) -> Result<(), BaError> {
    let input = state.input;
    let order = &mut growth.order;
    let mut failed = vec![false; input.images.len()];
    let strict = Threshold {
        min_num_inliers: options.abs_pose_min_num_inliers,
        min_inlier_ratio: 0.0,
    };
    let relaxed = (options.abs_pose_relaxed_min_num_inliers > 0
        && options.abs_pose_relaxed_min_num_inliers < options.abs_pose_min_num_inliers)
        .then_some(Threshold {
            min_num_inliers: options.abs_pose_relaxed_min_num_inliers,
            min_inlier_ratio: options.relaxed_min_inlier_ratio,
        });
    let mut threshold = strict;
    loop {
        let mut candidates: Vec<(usize, usize, usize)> = (0..input.images.len())
            .filter(|&i| state.poses[i].is_none() && !state.taken[i] && !failed[i])
            .map(|i| {
                let (score, count) = state.visibility_score(i);
                (score, count, i)
            })
            .filter(|(_, count, _)| *count >= threshold.min_num_inliers)
            .collect();
        candidates.sort_by(|x, y| y.0.cmp(&x.0).then(x.2.cmp(&y.2)));
        let mut registered_any = false;
        for &(_, _, image) in &candidates {
            control.check()?;
            if register(state, image, options, threshold)? {
                order.push(image);
                registered_any = true;
                // A new view may make failed images registrable again.
                failed.iter_mut().for_each(|f| *f = false);
                break;
            }
            failed[image] = true;
        }
        if !registered_any {
            match relaxed {
                // Nothing reaches the strict count: one more round at the relaxed one.
                Some(r) if threshold == strict => {
                    threshold = r;
                    failed.iter_mut().for_each(|f| *f = false);
                    continue;
                }
                _ => break,
            }
        }
        threshold = strict;
        control.progress("sparse", "mapping", order.len(), input.images.len());
        state.triangulate(options);
        control.check()?;
        // COLMAP's schedule: global BA once the model has grown by 10% in images or
        // points since the last one, local BA around the new image otherwise.
        let num_images = order.len();
        let num_points = state.points.iter().flatten().count();
        let last_global = growth.last_global;
        if num_images as f64 >= options.ba_global_images_ratio * last_global.0 as f64
            || num_points as f64 >= options.ba_global_points_ratio * last_global.1 as f64
        {
            state.global_refinement(options, options.ba_max_iterations)?;
            growth.last_global = (num_images, state.points.iter().flatten().count());
        } else {
            state.local_refinement(options, order[order.len() - 1])?;
        }
    }
    Ok(())
}

/// The last global refinement once every image is in, then the principal point's when the
/// options ask for it (see [`principal_point`]).
fn finish(
    state: &mut State,
    options: &MapperOptions,
) -> Result<Option<PrincipalPointReport>, BaError> {
    state.global_refinement(options, 100)?;
    principal_point::refine_last(state, options)
}

/// The acceptance rule of an image registration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Threshold {
    min_num_inliers: usize,
    min_inlier_ratio: f64,
}

fn register(
    state: &mut State,
    image: usize,
    options: &MapperOptions,
    threshold: Threshold,
) -> Result<bool, BaError> {
    let mut pixels = Vec::new();
    let mut points = Vec::new();
    let mut refs = Vec::new();
    for (k, track) in state.feature_track[image].iter().enumerate() {
        let Some(t) = track else { continue };
        if let Some((p, _)) = &state.points[*t as usize] {
            pixels.push(state.pixel(image, k as u32));
            points.push(*p);
            refs.push((*t as usize, k as u32));
        }
    }
    let camera_index = state.input.images[image].camera;
    let camera = &state.cameras[camera_index];
    // As COLMAP: the first image of a camera without a known focal length searches it, and
    // refines it with the distortion; later images of that camera keep the camera as is.
    let first_of_camera = !state
        .poses
        .iter()
        .enumerate()
        .any(|(i, p)| p.is_some() && state.input.images[i].camera == camera_index);
    let new_camera = first_of_camera && !state.input.has_prior_focal_length(camera_index);
    let abs_options = AbsolutePoseOptions {
        ransac: RansacOptions {
            max_error: options.abs_pose_max_error_px,
            min_inlier_ratio: options.abs_pose_min_inlier_ratio,
            confidence: 0.99999,
            seed: options.seed ^ image as u64,
            ..Default::default()
        },
        estimate_focal_length: new_camera,
        ..Default::default()
    };
    let mut refinement = PoseRefinementOptions::default();
    if first_of_camera {
        refinement.refine_focal_length = new_camera && options.ba_refine_focal_length;
        refinement.refine_extra_params = options.ba_refine_extra_params;
    }
    let Some(result) =
        estimate_and_refine_absolute_pose(camera, &pixels, &points, &abs_options, &refinement)?
    else {
        return Ok(false);
    };
    if result.num_inliers < threshold.min_num_inliers
        || (result.num_inliers as f64) < threshold.min_inlier_ratio * pixels.len() as f64
    {
        return Ok(false);
    }
    if first_of_camera {
        state.cameras[camera_index] = result.camera.clone();
    }
    state.poses[image] = Some(result.cam_from_world);
    for (m, (t, k)) in result.inlier_mask.iter().zip(refs) {
        if *m {
            if let Some((_, used)) = &mut state.points[t] {
                used.push((image, k));
            }
        }
    }
    Ok(true)
}

fn initial_pair(
    state: &State,
    options: &MapperOptions,
    allow_fallback: bool,
) -> Option<(usize, usize, Rigid3)> {
    let input = state.input;
    let mut pairs: Vec<&MapperPair> = input
        .pairs
        .iter()
        .filter(|p| {
            p.matches.len() >= options.init_min_num_inliers
                && !state.taken[p.image1]
                && !state.taken[p.image2]
        })
        .collect();
    pairs.sort_by_key(|p| std::cmp::Reverse(p.matches.len()));
    let mut fallback: Option<(f64, usize, usize, Rigid3)> = None;
    for pair in pairs.iter().take(30) {
        let (i1, i2) = (pair.image1, pair.image2);
        let c1 = &state.cameras[input.images[i1].camera];
        let c2 = &state.cameras[input.images[i2].camera];
        let x1: Vec<Vector2<f64>> = pair
            .matches
            .iter()
            .map(|m| {
                unproject(
                    c1.model,
                    &c1.params,
                    &input.images[i1].keypoints[m.0 as usize],
                )
            })
            .collect();
        let x2: Vec<Vector2<f64>> = pair
            .matches
            .iter()
            .map(|m| {
                unproject(
                    c2.model,
                    &c2.params,
                    &input.images[i2].keypoints[m.1 as usize],
                )
            })
            .collect();
        let focal = 0.5 * (c1.params[0] + c2.params[0]);
        let ransac = RansacOptions {
            max_error: options.init_max_error_px / focal,
            confidence: 0.9999,
            min_num_trials: 100,
            seed: options.seed,
            ..Default::default()
        };
        let report = lo_ransac(
            &EssentialFivePoint,
            Some(&EssentialFivePoint),
            &x1,
            &x2,
            &ransac,
        );
        let Some(e) = report
            .model
            .filter(|_| report.num_inliers >= options.init_min_num_inliers)
        else {
            continue;
        };
        let (in1, in2): (Vec<_>, Vec<_>) = report
            .inlier_mask
            .iter()
            .enumerate()
            .filter(|(_, m)| **m)
            .map(|(k, _)| (x1[k], x2[k]))
            .unzip();
        let Some(pose) = pose_from_essential(&e, &in1, &in2) else {
            continue;
        };
        if pose.points_in_cam1.len() < options.init_min_num_inliers {
            continue;
        }
        let c2_centre = camera_center(&pose.cam2_from_cam1);
        let mut angles: Vec<f64> = pose
            .points_in_cam1
            .iter()
            .map(|p| triangulation_angle(&Vector3::zeros(), &c2_centre, p))
            .collect();
        angles.sort_by(f64::total_cmp);
        let median = angles[angles.len() / 2].to_degrees();
        if median >= options.init_min_tri_angle_deg {
            return Some((i1, i2, pose.cam2_from_cam1));
        }
        // COLMAP relaxes the angle at most twice by half; below that the pair is degenerate
        // (e.g. duplicate images).
        if median >= options.init_min_tri_angle_deg / 4.0
            && fallback.as_ref().is_none_or(|f| median > f.0)
        {
            fallback = Some((median, i1, i2, pose.cam2_from_cam1));
        }
    }
    fallback
        .filter(|_| allow_fallback)
        .map(|(_, a, b, p)| (a, b, p))
}

fn to_reconstruction(state: &State) -> Reconstruction {
    let input = state.input;
    let mut rec = Reconstruction::new();
    // Ids 1, 2, ... in the order of the input's cameras.
    for camera in &state.cameras {
        rec.add_camera(camera.clone());
    }
    for (i, image) in input.images.iter().enumerate() {
        rec.images.insert(
            image.id,
            Image {
                id: image.id,
                name: image.name.clone(),
                camera_id: CameraId(image.camera as u32 + 1),
                cam_from_world: state.poses[i].unwrap_or_else(Rigid3::identity),
                registered: state.poses[i].is_some(),
                points2d: image
                    .keypoints
                    .iter()
                    .map(|p| Point2d {
                        xy: Point2::new(p.x, p.y),
                        point3d_id: None,
                    })
                    .collect(),
            },
        );
    }
    for (next, (point, used)) in (1u64..).zip(state.points.iter().flatten()) {
        let id = Point3dId(next);
        let mut track = Vec::with_capacity(used.len());
        let mut error = 0.0;
        for &(i, k) in used {
            let image_id = input.images[i].id;
            if let Some(image) = rec.images.get_mut(&image_id) {
                if let Some(p2d) = image.points2d.get_mut(k as usize) {
                    p2d.point3d_id = Some(id);
                }
            }
            error += state.reprojection_error(i, k, point);
            track.push(TrackElement {
                image_id,
                point2d_idx: k,
            });
        }
        rec.points3d.insert(
            id,
            Point3d {
                xyz: Point3::from(*point),
                color: [0, 0, 0],
                error: error / used.len().max(1) as f64,
                track,
            },
        );
    }
    rec
}
