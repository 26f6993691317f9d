//! The principal point's last refinement, once every image is registered
//! ([`PrincipalPointRefinement::Final`] and its guarded form, `Auto`).
//!
//! `Auto` frees the principal point of each camera that can constrain it (two or more
//! registered images, intrinsics refined at all) and keeps the result only if it pays:
//!
//! 1. A probe over the model's current observations: a global BA with the principal points
//!    held (cost `C0`, the sum of squared reprojection errors), then one freeing them from
//!    there (`C1`). The models are nested, so with Gaussian pixel noise of variance `s2` the
//!    drop `(C0 - C1) / s2` is chi-square with `q` degrees of freedom (two per freed camera)
//!    when the principal points were right all along. `s2` is estimated from the freed fit,
//!    `C1 / (residuals - free parameters)`. The drop must exceed
//!    [`MapperOptions::pp_min_drop_per_parameter`] `* s2 * q` (default 10 per parameter: for
//!    one camera, noise alone gets there with probability `e^-10`, about 5e-5).
//! 2. Every freed principal point must stay inside its image and within
//!    [`MapperOptions::pp_max_shift_rel_diagonal`] (default 5 %) of the image diagonal of where
//!    it started: real lenses sit within a few percent of the centre, and a point that runs
//!    further is trading off against the poses and the distortion rather than being measured.
//!    Checked on the probe and again after the refinement itself.
//! 3. At least one freed principal point must move by more than
//!    [`MapperOptions::pp_min_shift_deg`] (default 0.05 deg) seen from the camera centre,
//!    `atan(shift / focal)`, also checked on both: a shift that small changes no ray by more
//!    than the poses already absorb, while the systematic part of real residuals (resampling,
//!    SIFT's own bias) can make it significant on thousands of observations and it then trades
//!    off against the rotations. On the synthetic 12 MP turntable (true point centred) the
//!    probe kept a 1.6 px (0.02 deg) move whose drop passed the first test, and the rotation
//!    error against the truth went from 0.006 / 0.013 to 0.023 / 0.033 deg (mean / max).
//!    Real principal points that matter sit 0.3-2 deg off the centre (temple 0.47, fountain
//!    0.54 deg from the start).
//! 4. The refinement itself is then exactly `Final`'s: COLMAP's iterated global refinement
//!    (BA, filtering, retriangulation) with the freed principal points, from the model as it
//!    was before the probe.
//!
//! Whenever a test fails (or a solve fails) the model goes back to what it was before the
//! probe, poses, points and intrinsics alike: exactly the model of `Fixed`.

use super::{MapperOptions, PrincipalPointRefinement, State, TrackPoint};
use crate::ba::{BaError, BundleSummary};
use sherd_geometry::{Camera, Rigid3};

/// Default of [`MapperOptions::pp_min_drop_per_parameter`].
pub(super) const MIN_DROP_PER_PARAMETER: f64 = 10.0;
/// Default of [`MapperOptions::pp_max_shift_rel_diagonal`].
pub(super) const MAX_SHIFT_REL_DIAGONAL: f64 = 0.05;
/// Default of [`MapperOptions::pp_min_shift_deg`].
pub(super) const MIN_SHIFT_DEG: f64 = 0.05;
/// Iterations of each BA of the last refinement (as the mapper's last global refinement).
const MAX_ITERATIONS: usize = 100;

/// What the guarded refinement decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrincipalPointOutcome {
    /// The refined principal points (and the refinement's poses and points) were kept.
    Kept,
    /// Reverted: the cost did not drop by more than noise alone would give.
    NotSignificant,
    /// Reverted: a principal point left its image or moved further than allowed.
    Implausible,
    /// Reverted: no principal point moved by more than [`MapperOptions::pp_min_shift_deg`].
    Negligible,
    /// Reverted: a bundle adjustment of the refinement failed.
    Failed,
    /// Nothing to refine: no camera with two or more registered images whose intrinsics are
    /// refined.
    NoCamera,
}

/// Where one freed principal point started and where the refinement took it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrincipalPointShift {
    /// The camera (index into the mapper input's cameras).
    pub camera: usize,
    /// The principal point before the refinement, pixels.
    pub start: [f64; 2],
    /// Where the refinement took it (the probe's value when the probe decided), pixels.
    pub refined: [f64; 2],
    /// The largest shift allowed, pixels ([`MapperOptions::pp_max_shift_rel_diagonal`] times
    /// the image diagonal).
    pub max_shift: f64,
    /// The camera's mean focal length at the start, pixels (for the shift's angle).
    pub focal: f64,
}

impl PrincipalPointShift {
    /// Distance from `start` to `refined`, pixels.
    pub fn shift(&self) -> f64 {
        (self.refined[0] - self.start[0]).hypot(self.refined[1] - self.start[1])
    }

    /// The shift's angle seen from the camera centre, `atan(shift / focal)`, degrees.
    pub fn shift_deg(&self) -> f64 {
        (self.shift() / self.focal).atan().to_degrees()
    }
}

/// The numbers behind [`PrincipalPointRefinement::Auto`]'s decision (module docs: the rule).
#[derive(Debug, Clone, PartialEq)]
pub struct PrincipalPointReport {
    /// Kept, or why reverted.
    pub outcome: PrincipalPointOutcome,
    /// Sum of squared reprojection errors (px^2) after the probe's BA with the principal
    /// points held.
    pub cost_held: f64,
    /// ... and after the one freeing them (the same observations).
    pub cost_refined: f64,
    /// Noise variance per residual (px^2) estimated from the freed fit.
    pub sigma2: f64,
    /// The drop `cost_held - cost_refined` had to exceed (px^2).
    pub min_drop: f64,
    /// The freed cameras.
    pub cameras: Vec<PrincipalPointShift>,
}

impl std::fmt::Display for PrincipalPointReport {
    /// One line: the decision, the cost drop against the least that counts, and each freed
    /// principal point (`principal point kept: drop 1.2e3 px^2 > 41 px^2; camera 1 (320.0,
    /// 240.0) -> (309.2, 246.1)`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let word =
            match self.outcome {
                PrincipalPointOutcome::Kept => "kept",
                PrincipalPointOutcome::NotSignificant => "reverted (cost drop not significant)",
                PrincipalPointOutcome::Implausible => "reverted (moved implausibly far)",
                PrincipalPointOutcome::Negligible => "reverted (moved too little to matter)",
                PrincipalPointOutcome::Failed => "reverted (bundle adjustment failed)",
                PrincipalPointOutcome::NoCamera => return f.write_str(
                    "principal point held (no camera with two or more images and free intrinsics)",
                ),
            };
        write!(
            f,
            "principal point {word}: drop {:.3e} px^2 (least {:.3e} px^2)",
            self.cost_held - self.cost_refined,
            self.min_drop
        )?;
        for s in &self.cameras {
            write!(
                f,
                "; camera {} ({:.1}, {:.1}) -> ({:.1}, {:.1}), {:.3} deg",
                s.camera + 1,
                s.start[0],
                s.start[1],
                s.refined[0],
                s.refined[1],
                s.shift_deg()
            )?;
        }
        Ok(())
    }
}

/// The mapper state a refinement may have to be undone to.
type Snapshot = (
    Vec<Camera>,
    Vec<Option<Rigid3>>,
    Vec<Option<TrackPoint>>,
    Vec<usize>,
);

fn snapshot(state: &State) -> Snapshot {
    (
        state.cameras.clone(),
        state.poses.clone(),
        state.points.clone(),
        state.attempted_views.clone(),
    )
}

fn restore(state: &mut State, snapshot: Snapshot) {
    (
        state.cameras,
        state.poses,
        state.points,
        state.attempted_views,
    ) = snapshot;
}

/// The principal point's last refinement as `options` ask for it (none for `Fixed` and
/// `Always`); a report for `Auto`.
pub(super) fn refine_last(
    state: &mut State,
    options: &MapperOptions,
) -> Result<Option<PrincipalPointReport>, BaError> {
    match options.ba_refine_principal_point {
        PrincipalPointRefinement::Final => {
            refine_final(state, options)?;
            Ok(None)
        }
        PrincipalPointRefinement::Auto => Ok(Some(refine_auto(state, options))),
        PrincipalPointRefinement::Fixed | PrincipalPointRefinement::Always => Ok(None),
    }
}

/// `Final`: every principal point refined, reverted only when one leaves its image.
fn refine_final(state: &mut State, options: &MapperOptions) -> Result<(), BaError> {
    let before = snapshot(state);
    state.refine_pp_now = true;
    let refined = state.global_refinement(options, MAX_ITERATIONS);
    state.refine_pp_now = false;
    refined?;
    // A principal point driven off the image is not constrained by these views: the model as
    // it was with the point held is the better answer.
    if state.cameras.iter().any(|c| !principal_point_inside(c)) {
        restore(state, before);
    }
    Ok(())
}

/// `Auto`: the guarded refinement (module docs). Never fails: a failed solve reverts.
fn refine_auto(state: &mut State, options: &MapperOptions) -> PrincipalPointReport {
    let freed = freeable_cameras(state, options);
    let mut report = PrincipalPointReport {
        outcome: PrincipalPointOutcome::NoCamera,
        cost_held: 0.0,
        cost_refined: 0.0,
        sigma2: 0.0,
        min_drop: 0.0,
        cameras: freed
            .iter()
            .map(|&c| {
                let camera = &state.cameras[c];
                let start = principal_point(camera).unwrap_or_default();
                let diagonal = (camera.width as f64).hypot(camera.height as f64);
                let (fx, fy) = camera.focal_lengths();
                PrincipalPointShift {
                    camera: c,
                    start,
                    refined: start,
                    max_shift: options.pp_max_shift_rel_diagonal * diagonal,
                    focal: 0.5 * (fx + fy),
                }
            })
            .collect(),
    };
    if freed.is_empty() {
        return report;
    }
    let before = snapshot(state);
    state.pp_held = (0..state.cameras.len())
        .filter(|c| !freed.contains(c))
        .collect();
    let decided = decide(state, options, &mut report);
    state.refine_pp_now = false;
    state.pp_held.clear();
    report.outcome = match decided {
        Ok(outcome) => outcome,
        Err(_) => PrincipalPointOutcome::Failed,
    };
    if report.outcome != PrincipalPointOutcome::Kept {
        restore(state, before);
    }
    report
}

/// The probe, the tests and the refinement (module docs); fills `report`. The caller reverts
/// unless the outcome is `Kept`.
fn decide(
    state: &mut State,
    options: &MapperOptions,
    report: &mut PrincipalPointReport,
) -> Result<PrincipalPointOutcome, BaError> {
    let before = snapshot(state);
    state.refine_pp_now = false;
    let held = state.bundle_adjust(options, MAX_ITERATIONS)?;
    state.refine_pp_now = true;
    let freed = state.bundle_adjust(options, MAX_ITERATIONS)?;
    let freed_parameters: usize = report
        .cameras
        .iter()
        .map(|s| {
            state.cameras[s.camera]
                .model
                .principal_point_indices()
                .len()
        })
        .sum();
    fill_costs(report, &held, &freed, freed_parameters, options);
    record_refined(state, report);
    // Written as `>`: a NaN cost counts as no drop.
    let significant = report.cost_held - report.cost_refined > report.min_drop;
    if !significant {
        return Ok(PrincipalPointOutcome::NotSignificant);
    }
    if !plausible(state, report) {
        return Ok(PrincipalPointOutcome::Implausible);
    }
    if negligible(report, options) {
        return Ok(PrincipalPointOutcome::Negligible);
    }
    // The refinement proper starts from the model before the probe, as `Final` does.
    restore(state, before);
    state.global_refinement(options, MAX_ITERATIONS)?;
    record_refined(state, report);
    if !plausible(state, report) {
        return Ok(PrincipalPointOutcome::Implausible);
    }
    if negligible(report, options) {
        return Ok(PrincipalPointOutcome::Negligible);
    }
    Ok(PrincipalPointOutcome::Kept)
}

/// The probe's costs (sums of squares: twice the solver's `0.5 * sum`), the noise variance and
/// the least drop that counts.
fn fill_costs(
    report: &mut PrincipalPointReport,
    held: &BundleSummary,
    freed: &BundleSummary,
    freed_parameters: usize,
    options: &MapperOptions,
) {
    report.cost_held = 2.0 * held.final_cost;
    report.cost_refined = 2.0 * freed.final_cost;
    let dof = freed.num_residuals.saturating_sub(freed.num_parameters);
    report.sigma2 = if dof > 0 {
        report.cost_refined / dof as f64
    } else {
        f64::INFINITY
    };
    report.min_drop = options.pp_min_drop_per_parameter * report.sigma2 * freed_parameters as f64;
}

fn record_refined(state: &State, report: &mut PrincipalPointReport) {
    for shift in &mut report.cameras {
        if let Some(pp) = principal_point(&state.cameras[shift.camera]) {
            shift.refined = pp;
        }
    }
}

/// Every freed principal point inside its image and within its allowed shift.
fn plausible(state: &State, report: &PrincipalPointReport) -> bool {
    report
        .cameras
        .iter()
        .all(|s| principal_point_inside(&state.cameras[s.camera]) && s.shift() <= s.max_shift)
}

/// No freed principal point moved by more than the least shift that matters. Written so that a
/// NaN shift counts as negligible.
fn negligible(report: &PrincipalPointReport, options: &MapperOptions) -> bool {
    !report
        .cameras
        .iter()
        .any(|s| s.shift_deg() > options.pp_min_shift_deg)
}

/// Cameras whose principal point `Auto` frees: a principal point in the model, two or more
/// registered images (one view cannot tell the point from its pose), and intrinsics that BA
/// refines at all (held intrinsics are known ones).
fn freeable_cameras(state: &State, options: &MapperOptions) -> Vec<usize> {
    if !(options.ba_refine_focal_length || options.ba_refine_extra_params) {
        return Vec::new();
    }
    let mut views = vec![0usize; state.cameras.len()];
    for (i, pose) in state.poses.iter().enumerate() {
        if pose.is_some() {
            if let Some(v) = views.get_mut(state.input.images[i].camera) {
                *v += 1;
            }
        }
    }
    (0..state.cameras.len())
        .filter(|&c| views[c] >= 2 && principal_point(&state.cameras[c]).is_some())
        .collect()
}

/// The camera's principal point, `None` for a model without one.
fn principal_point(camera: &Camera) -> Option<[f64; 2]> {
    match camera.model.principal_point_indices() {
        [x, y] => Some([*camera.params.get(*x)?, *camera.params.get(*y)?]),
        _ => None,
    }
}

/// Whether the camera's principal point (if its model has one) lies inside the image.
fn principal_point_inside(camera: &Camera) -> bool {
    match camera.model.principal_point_indices() {
        [_, _] => principal_point(camera).is_some_and(|[cx, cy]| {
            (0.0..=camera.width as f64).contains(&cx) && (0.0..=camera.height as f64).contains(&cy)
        }),
        _ => true,
    }
}
