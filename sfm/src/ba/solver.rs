//! Levenberg-Marquardt bundle adjustment with analytic Jacobians and the Schur complement on
//! points. Jacobians are evaluated once per accepted step; a rejected step only re-damps and
//! re-eliminates.

// Index loops mirror the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use super::error::BaError;
use super::linear::{solve_dense, solve_pcg, BlockMatrix, SparseCholesky};
use super::problem::{BundleOptions, BundleProblem, LinearSolverKind};
use crate::geometry::camera_model::{project, MAX_PARAMS};
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Observations / points per parallel task. Fixed sizes (not the thread count) decide how
/// sums are split, so results are the same for any number of threads.
const OBS_CHUNK: usize = 2048;
const POINT_CHUNK: usize = 1024;
/// At most this many partial reduced systems are summed in the point elimination, and at
/// most 2^24 values of them are held.
const MAX_SCHUR_PARTS: usize = 8;
const SCHUR_PART_VALUES: usize = 1 << 24;

/// Wall-clock time spent in each phase, summed over iterations.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// Residuals, Jacobians and the normal equations.
    pub jacobian: Duration,
    /// Damping and point elimination (the reduced camera system).
    pub schur: Duration,
    /// Solving the reduced system and back-substituting the points.
    pub solve: Duration,
    /// Applying the step and evaluating the new cost.
    pub update: Duration,
}

/// One LM iteration (one linear solve).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationSummary {
    /// Iteration number (1-based).
    pub iteration: usize,
    /// Cost after the iteration (unchanged if the step was rejected).
    pub cost: f64,
    /// Levenberg-Marquardt damping after the iteration (for the next step).
    pub damping: f64,
    /// Whether the step was accepted (it decreased the cost enough).
    pub step_accepted: bool,
    /// Iterations of the linear solver (1 for Cholesky).
    pub linear_iterations: usize,
    /// Time of the iteration.
    pub time: Duration,
}

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    /// The relative cost decrease fell below `function_tolerance`.
    FunctionTolerance,
    /// The gradient fell below `gradient_tolerance`.
    GradientTolerance,
    /// The step fell below `parameter_tolerance`.
    ParameterTolerance,
    /// `max_iterations` reached.
    MaxIterations,
    /// The damping grew without bound: no step decreases the cost.
    NoProgress,
    /// Nothing to optimise.
    NoParameters,
}

/// Result of a bundle adjustment.
#[derive(Debug, Clone)]
pub struct BundleSummary {
    /// `0.5 * sum rho(|r|^2)` before and after.
    pub initial_cost: f64,
    /// Cost after the adjustment.
    pub final_cost: f64,
    /// Residuals: two per observation.
    pub num_residuals: usize,
    /// Free scalar parameters (cameras, poses and points).
    pub num_parameters: usize,
    /// Dimension of the reduced camera system.
    pub reduced_size: usize,
    /// The linear solver used (`Auto` resolved).
    pub linear_solver: LinearSolverKind,
    /// Per-iteration details.
    pub iterations: Vec<IterationSummary>,
    /// Iterations whose step was accepted.
    pub num_successful_steps: usize,
    /// Why the solver stopped.
    pub termination: Termination,
    /// Time per phase, summed over the iterations.
    pub times: PhaseTimes,
    /// Total time.
    pub total_time: Duration,
}

/// Parameter layout: which blocks are free and where they sit in the reduced system.
struct Layout {
    pose_block: Vec<Option<usize>>,
    camera_block: Vec<Option<usize>>,
    camera_free: Vec<Vec<usize>>,
    /// Per pose block, the translation coordinates held fixed.
    pose_fixed_coords: Vec<[bool; 3]>,
    point_free: Vec<bool>,
    /// Observations grouped by point (CSR).
    point_obs_ptr: Vec<usize>,
    point_obs: Vec<usize>,
    /// Observations grouped by pose (CSR).
    pose_obs_ptr: Vec<usize>,
    pose_obs: Vec<usize>,
}

/// Observation indices grouped by `key` (CSR: pointers, indices in observation order).
fn group_by(
    num_keys: usize,
    keys: impl Iterator<Item = usize> + Clone,
) -> (Vec<usize>, Vec<usize>) {
    let mut ptr = vec![0usize; num_keys + 1];
    for k in keys.clone() {
        ptr[k + 1] += 1;
    }
    for i in 0..num_keys {
        ptr[i + 1] += ptr[i];
    }
    let mut fill = ptr.clone();
    let mut items = vec![0usize; ptr[num_keys]];
    for (i, k) in keys.enumerate() {
        items[fill[k]] = i;
        fill[k] += 1;
    }
    (ptr, items)
}

fn build_layout(problem: &BundleProblem, options: &BundleOptions) -> Layout {
    let mut pose_constant = vec![false; problem.poses.len()];
    for &p in &options.constant_poses {
        if let Some(c) = pose_constant.get_mut(p) {
            *c = true;
        }
    }
    let mut camera_constant = vec![false; problem.cameras.len()];
    for &c in &options.constant_cameras {
        if let Some(v) = camera_constant.get_mut(c) {
            *v = true;
        }
    }
    let mut point_free = vec![true; problem.points.len()];
    for &p in &options.constant_points {
        if let Some(v) = point_free.get_mut(p) {
            *v = false;
        }
    }
    // Only parameters that some observation touches are free.
    let mut pose_used = vec![false; problem.poses.len()];
    let mut camera_used = vec![false; problem.cameras.len()];
    let mut point_count = vec![0usize; problem.points.len()];
    for obs in &problem.observations {
        pose_used[obs.pose] = true;
        camera_used[obs.camera] = true;
        point_count[obs.point] += 1;
    }
    for (free, &count) in point_free.iter_mut().zip(&point_count) {
        *free &= count > 0;
    }
    let mut next = 0;
    let mut pose_block = vec![None; problem.poses.len()];
    let mut pose_fixed_coords = Vec::new();
    for p in 0..problem.poses.len() {
        if pose_used[p] && !pose_constant[p] {
            pose_block[p] = Some(next);
            next += 1;
            let mut fixed = [false; 3];
            for &(q, k) in &options.constant_pose_coordinates {
                if q == p && k < 3 {
                    fixed[k] = true;
                }
            }
            pose_fixed_coords.push(fixed);
        }
    }
    let mut camera_block = vec![None; problem.cameras.len()];
    let mut camera_free = vec![Vec::new(); problem.cameras.len()];
    for (c, camera) in problem.cameras.iter().enumerate() {
        if !camera_used[c] || camera_constant[c] {
            continue;
        }
        let mut free = Vec::new();
        if options.refine_focal_length {
            free.extend_from_slice(camera.model.focal_indices());
        }
        if options.refine_principal_point && !options.constant_principal_points.contains(&c) {
            free.extend_from_slice(camera.model.principal_point_indices());
        }
        if options.refine_extra_params {
            free.extend(camera.model.extra_indices());
        }
        free.sort_unstable();
        if !free.is_empty() {
            camera_block[c] = Some(next);
            next += 1;
            camera_free[c] = free;
        }
    }
    let (point_obs_ptr, point_obs) = group_by(
        problem.points.len(),
        problem.observations.iter().map(|o| o.point),
    );
    let (pose_obs_ptr, pose_obs) = group_by(
        problem.poses.len(),
        problem.observations.iter().map(|o| o.pose),
    );
    Layout {
        pose_block,
        camera_block,
        camera_free,
        pose_fixed_coords,
        point_free,
        point_obs_ptr,
        point_obs,
        pose_obs_ptr,
        pose_obs,
    }
}

/// Weighted residual and Jacobians of one observation; the camera block has `NC` columns, at
/// least the most free parameters of any camera (unused columns are zero).
#[derive(Clone, Copy)]
struct ObsJacobian<const NC: usize> {
    residual: Vector2<f64>,
    pose: SMatrix<f64, 2, 6>,
    camera: SMatrix<f64, 2, NC>,
    point: SMatrix<f64, 2, 3>,
}

impl<const NC: usize> Default for ObsJacobian<NC> {
    fn default() -> Self {
        Self {
            residual: Vector2::zeros(),
            pose: SMatrix::zeros(),
            camera: SMatrix::zeros(),
            point: SMatrix::zeros(),
        }
    }
}

fn cost(problem: &BundleProblem, options: &BundleOptions) -> f64 {
    let chunk_sums: Vec<f64> = problem
        .observations
        .par_chunks(OBS_CHUNK)
        .map(|chunk| {
            let mut total = 0.0;
            for obs in chunk {
                let camera = &problem.cameras[obs.camera];
                let pose = &problem.poses[obs.pose];
                let p = pose.rotation * problem.points[obs.point] + pose.translation;
                let s = match project(camera.model, &camera.params, &p) {
                    Some(proj) => (proj.pixel - obs.pixel).norm_squared(),
                    // At the camera centre: a large finite penalty keeps the cost comparable.
                    None => 1e12,
                };
                total += options.loss.evaluate(s).0;
            }
            total
        })
        .collect();
    0.5 * chunk_sums.iter().sum::<f64>()
}

struct Normal<const NC: usize> {
    u: BlockMatrix,
    g_c: Vec<f64>,
    v: Vec<Matrix3<f64>>,
    g_p: Vec<Vector3<f64>>,
    jac: Vec<ObsJacobian<NC>>,
}

fn block_sizes(layout: &Layout) -> Vec<usize> {
    let mut sizes = Vec::new();
    for b in layout.pose_block.iter().flatten() {
        debug_assert_eq!(*b, sizes.len());
        sizes.push(6);
    }
    for (c, b) in layout.camera_block.iter().enumerate() {
        if b.is_some() {
            sizes.push(layout.camera_free[c].len());
        }
    }
    sizes
}

fn block_pattern(problem: &BundleProblem, layout: &Layout) -> Vec<(usize, usize)> {
    let mut pairs = Vec::new();
    let mut blocks = Vec::new();
    for point in 0..problem.points.len() {
        let obs_range = layout.point_obs_ptr[point]..layout.point_obs_ptr[point + 1];
        blocks.clear();
        for &k in &layout.point_obs[obs_range] {
            let obs = &problem.observations[k];
            let local = [layout.pose_block[obs.pose], layout.camera_block[obs.camera]];
            // Direct coupling of one observation's blocks.
            for a in local.iter().flatten() {
                for b in local.iter().flatten() {
                    pairs.push((*a, *b));
                }
            }
            blocks.extend(local.iter().flatten());
        }
        if layout.point_free[point] {
            blocks.sort_unstable();
            blocks.dedup();
            for (x, &a) in blocks.iter().enumerate() {
                for &b in &blocks[x + 1..] {
                    pairs.push((a, b));
                }
            }
        }
    }
    pairs
}

/// Adds the leading `rows x cols` of `block` to block `(i, j)`, transposed if `i > j`.
fn add_block<const R: usize, const C: usize>(
    m: &mut BlockMatrix,
    i: usize,
    j: usize,
    block: &SMatrix<f64, R, C>,
    rows: usize,
    cols: usize,
) {
    let (a, b, transpose) = if i <= j { (i, j, false) } else { (j, i, true) };
    let Some(slot) = m.slot(a, b) else {
        return;
    };
    let sb = m.block_size[b];
    for r in 0..rows {
        for c in 0..cols {
            let at = if transpose { c * sb + r } else { r * sb + c };
            m.values[slot + at] += block[(r, c)];
        }
    }
}

/// Residual and Jacobians of one observation, weighted by the robust loss.
fn obs_jacobian<const NC: usize>(
    problem: &BundleProblem,
    options: &BundleOptions,
    layout: &Layout,
    obs: &super::problem::BundleObservation,
) -> ObsJacobian<NC> {
    let camera = &problem.cameras[obs.camera];
    let pose = &problem.poses[obs.pose];
    let rotated = pose.rotation * problem.points[obs.point];
    let p = rotated + pose.translation;
    let Some(proj) = project(camera.model, &camera.params, &p) else {
        return ObsJacobian::<NC>::default();
    };
    let r = proj.pixel - obs.pixel;
    let (_, d_rho) = options.loss.evaluate(r.norm_squared());
    let w = d_rho.max(0.0).sqrt();
    let d_point = proj.d_point * w;
    let mut jac = ObsJacobian::<NC> {
        residual: r * w,
        ..Default::default()
    };
    if let Some(b) = layout.pose_block[obs.pose] {
        // Left perturbation: d(exp(w) R X + t)/dw = -[R X]x, d/dt = I.
        let skew = -crate::geometry::essential::cross_matrix(&rotated);
        let d_rot = d_point * skew;
        jac.pose.fixed_view_mut::<2, 3>(0, 0).copy_from(&d_rot);
        jac.pose.fixed_view_mut::<2, 3>(0, 3).copy_from(&d_point);
        for (c, fixed) in layout.pose_fixed_coords[b].iter().enumerate() {
            if *fixed {
                jac.pose.column_mut(3 + c).fill(0.0);
            }
        }
    }
    if layout.camera_block[obs.camera].is_some() {
        for (c, &param) in layout.camera_free[obs.camera].iter().enumerate() {
            jac.camera.set_column(c, &(proj.d_params.column(param) * w));
        }
    }
    if layout.point_free[obs.point] {
        let rot = pose.rotation.to_rotation_matrix().into_inner();
        jac.point = d_point * rot;
    }
    jac
}

/// `(camera, J_pose^T J_cam, J_cam^T J_cam, J_cam^T r)` of one camera seen from a pose.
type CameraSums<const NC: usize> = (
    usize,
    SMatrix<f64, 6, NC>,
    SMatrix<f64, NC, NC>,
    SVector<f64, NC>,
);

/// One pose's share of the camera normal equations, summed over its observations in order.
struct PoseSums<const NC: usize> {
    jtj: SMatrix<f64, 6, 6>,
    g: SVector<f64, 6>,
    /// Per camera seen from this pose.
    cameras: Vec<CameraSums<NC>>,
}

fn pose_sums<const NC: usize>(
    problem: &BundleProblem,
    layout: &Layout,
    jac: &[ObsJacobian<NC>],
    pose: usize,
) -> PoseSums<NC> {
    let mut sums = PoseSums {
        jtj: SMatrix::zeros(),
        g: SVector::zeros(),
        cameras: Vec::new(),
    };
    let has_pose = layout.pose_block[pose].is_some();
    for &k in &layout.pose_obs[layout.pose_obs_ptr[pose]..layout.pose_obs_ptr[pose + 1]] {
        let obs = &problem.observations[k];
        let j = &jac[k];
        if has_pose {
            sums.jtj += j.pose.transpose() * j.pose;
            sums.g += j.pose.transpose() * j.residual;
        }
        if layout.camera_block[obs.camera].is_some() {
            let at = match sums.cameras.iter().position(|c| c.0 == obs.camera) {
                Some(at) => at,
                None => {
                    sums.cameras.push((
                        obs.camera,
                        SMatrix::zeros(),
                        SMatrix::zeros(),
                        SVector::zeros(),
                    ));
                    sums.cameras.len() - 1
                }
            };
            let entry = &mut sums.cameras[at];
            if has_pose {
                entry.1 += j.pose.transpose() * j.camera;
            }
            entry.2 += j.camera.transpose() * j.camera;
            entry.3 += j.camera.transpose() * j.residual;
        }
    }
    sums
}

fn linearize<const NC: usize>(
    problem: &BundleProblem,
    options: &BundleOptions,
    layout: &Layout,
    normal: &mut Normal<NC>,
) {
    let Normal {
        u,
        g_c,
        v,
        g_p,
        jac,
    } = normal;
    jac.par_chunks_mut(OBS_CHUNK)
        .zip(problem.observations.par_chunks(OBS_CHUNK))
        .for_each(|(jacs, observations)| {
            for (j, obs) in jacs.iter_mut().zip(observations) {
                *j = obs_jacobian(problem, options, layout, obs);
            }
        });
    let jac: &[ObsJacobian<NC>] = jac;
    v.par_iter_mut()
        .zip(g_p.par_iter_mut())
        .enumerate()
        .for_each(|(point, (v, g))| {
            *v = Matrix3::zeros();
            *g = Vector3::zeros();
            if !layout.point_free[point] {
                return;
            }
            let range = layout.point_obs_ptr[point]..layout.point_obs_ptr[point + 1];
            for &k in &layout.point_obs[range] {
                *v += jac[k].point.transpose() * jac[k].point;
                *g += jac[k].point.transpose() * jac[k].residual;
            }
        });
    let per_pose: Vec<PoseSums<NC>> = (0..problem.poses.len())
        .into_par_iter()
        .map(|pose| pose_sums(problem, layout, jac, pose))
        .collect();
    u.values.iter_mut().for_each(|x| *x = 0.0);
    g_c.iter_mut().for_each(|x| *x = 0.0);
    for (pose, sums) in per_pose.iter().enumerate() {
        let pose_blk = layout.pose_block[pose];
        if let Some(b) = pose_blk {
            add_block(u, b, b, &sums.jtj, 6, 6);
            let o = u.block_offset[b];
            for i in 0..6 {
                g_c[o + i] += sums.g[i];
            }
        }
        for (camera, cross, jtj, g) in &sums.cameras {
            let Some(c) = layout.camera_block[*camera] else {
                continue;
            };
            let nc = layout.camera_free[*camera].len();
            add_block(u, c, c, jtj, nc, nc);
            let o = u.block_offset[c];
            for i in 0..nc {
                g_c[o + i] += g[i];
            }
            if let Some(b) = pose_blk {
                add_block(u, b, c, cross, 6, nc);
            }
        }
    }
}

/// One point's contribution to the Schur complement: `(block, W^T rows)` per observation part.
struct Part<const W: usize> {
    block: usize,
    size: usize,
    /// `W_x = J_x^T J_point` (size x 3) in the leading rows of a W x 3 matrix (W: the widest
    /// block, 6 for a pose).
    w: SMatrix<f64, W, 3>,
}

struct Step {
    delta_c: Vec<f64>,
    delta_p: Vec<Vector3<f64>>,
    /// `0.5 * (-g^T d + lambda d^T D d)`.
    predicted_reduction: f64,
    linear_iterations: usize,
}

enum Solver {
    Dense,
    Sparse(Box<SparseCholesky>),
    Pcg,
}

/// Eliminates one point: stores V^-1 and adds W_x V^-1 W_z^T to `values` (the pattern's
/// layout) and W_x V^-1 g_p to `rhs`.
#[allow(clippy::too_many_arguments)]
fn eliminate_point<const NC: usize, const W: usize>(
    problem: &BundleProblem,
    layout: &Layout,
    normal: &Normal<NC>,
    lambda: f64,
    pattern: &BlockMatrix,
    point: usize,
    v_inv: &mut Matrix3<f64>,
    parts: &mut Vec<Part<W>>,
    values: &mut [f64],
    rhs: &mut [f64],
) {
    if !layout.point_free[point] {
        return;
    }
    let mut v = normal.v[point];
    for a in 0..3 {
        v[(a, a)] += lambda * v[(a, a)].max(1e-6);
    }
    let Some(inv) = v.try_inverse() else {
        return;
    };
    *v_inv = inv;
    parts.clear();
    let range = layout.point_obs_ptr[point]..layout.point_obs_ptr[point + 1];
    for &k in &layout.point_obs[range] {
        let obs = &problem.observations[k];
        let jac = &normal.jac[k];
        if let Some(b) = layout.pose_block[obs.pose] {
            let mut w = SMatrix::<f64, W, 3>::zeros();
            w.rows_mut(0, 6)
                .copy_from(&(jac.pose.transpose() * jac.point));
            parts.push(Part {
                block: b,
                size: 6,
                w,
            });
        }
        if let Some(c) = layout.camera_block[obs.camera] {
            let nc = layout.camera_free[obs.camera].len();
            let mut w = SMatrix::<f64, W, 3>::zeros();
            let wc = jac.camera.transpose() * jac.point;
            w.rows_mut(0, nc).copy_from(&wc.rows(0, nc));
            parts.push(Part {
                block: c,
                size: nc,
                w,
            });
        }
    }
    let v_inv_g = inv * normal.g_p[point];
    for x in parts.iter() {
        let y = x.w * inv; // (size x 3), W_x V^-1
        let o = pattern.block_offset[x.block];
        let wg = x.w * v_inv_g;
        for a in 0..x.size {
            rhs[o + a] += wg[a];
        }
        for z in parts.iter() {
            if x.block > z.block {
                continue;
            }
            let Some(slot) = pattern.slot(x.block, z.block) else {
                continue;
            };
            let prod = y * z.w.transpose(); // W x W, valid (x.size x z.size)
            let sz = pattern.block_size[z.block];
            for a in 0..x.size {
                for b in 0..z.size {
                    values[slot + a * sz + b] += prod[(a, b)];
                }
            }
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn compute_step<const NC: usize, const W: usize>(
    problem: &BundleProblem,
    options: &BundleOptions,
    layout: &Layout,
    normal: &Normal<NC>,
    lambda: f64,
    s: &mut BlockMatrix,
    solver: &mut Solver,
    times: &mut PhaseTimes,
) -> Result<Step, String> {
    let start = Instant::now();
    s.values.copy_from_slice(&normal.u.values);
    let n = s.dim;
    let mut rhs: Vec<f64> = normal.g_c.iter().map(|g| -g).collect();
    let mut diag_c = vec![0.0; n];
    // Damping of the camera blocks; fixed pose coordinates get a unit diagonal.
    for i in 0..s.num_blocks() {
        let (o, size) = (s.block_offset[i], s.block_size[i]);
        let Some(slot) = s.slot(i, i) else { continue };
        for a in 0..size {
            let idx = slot + a * size + a;
            let d = s.values[idx].max(1e-6);
            if s.values[idx] == 0.0 {
                s.values[idx] = 1.0;
                diag_c[o + a] = 0.0;
            } else {
                s.values[idx] += lambda * d;
                diag_c[o + a] = d;
            }
        }
    }
    // Point elimination in a fixed number of parts, each with its own partial system, summed
    // in order: S = U - sum W V^-1 W^T, rhs = -g_c + sum W V^-1 g_p.
    let num_points = problem.points.len();
    let num_parts = (SCHUR_PART_VALUES / s.values.len().max(1))
        .clamp(1, MAX_SCHUR_PARTS)
        .min(num_points.div_ceil(POINT_CHUNK).max(1));
    let part_len = num_points.div_ceil(num_parts).max(1);
    let mut v_inv = vec![Matrix3::zeros(); num_points];
    let pattern: &BlockMatrix = s;
    let partials: Vec<(Vec<f64>, Vec<f64>)> = v_inv
        .par_chunks_mut(part_len)
        .enumerate()
        .map(|(part, v_inv)| {
            let mut values = vec![0.0; pattern.values.len()];
            let mut rhs_part = vec![0.0; n];
            let mut parts: Vec<Part<W>> = Vec::new();
            for (i, v_inv) in v_inv.iter_mut().enumerate() {
                let point = part * part_len + i;
                eliminate_point(
                    problem,
                    layout,
                    normal,
                    lambda,
                    pattern,
                    point,
                    v_inv,
                    &mut parts,
                    &mut values,
                    &mut rhs_part,
                );
            }
            (values, rhs_part)
        })
        .collect();
    for (values, rhs_part) in &partials {
        for (x, p) in s.values.iter_mut().zip(values) {
            *x -= p;
        }
        for (x, p) in rhs.iter_mut().zip(rhs_part) {
            *x += p;
        }
    }
    times.schur += start.elapsed();
    let start = Instant::now();
    let mut delta_c = vec![0.0; n];
    let mut linear_iterations = 1;
    if n > 0 {
        match solver {
            Solver::Dense => {
                delta_c.copy_from_slice(&rhs);
                solve_dense(s, &mut delta_c)?;
            }
            Solver::Sparse(sparse) => {
                delta_c.copy_from_slice(&rhs);
                sparse.solve(s, &mut delta_c)?;
            }
            Solver::Pcg => {
                linear_iterations = solve_pcg(
                    s,
                    &rhs,
                    &mut delta_c,
                    options.pcg_max_iterations,
                    options.pcg_tolerance,
                )?;
            }
        }
    }
    // Back-substitution: d_p = V^-1 (-g_p - sum W_x^T d_c).
    let mut delta_p = vec![Vector3::zeros(); problem.points.len()];
    let chunk_predicted: Vec<f64> = delta_p
        .par_chunks_mut(POINT_CHUNK)
        .enumerate()
        .map(|(chunk, delta_p)| {
            let mut predicted = 0.0;
            for (i, dp_out) in delta_p.iter_mut().enumerate() {
                let point = chunk * POINT_CHUNK + i;
                if !layout.point_free[point] {
                    continue;
                }
                let mut b = -normal.g_p[point];
                let range = layout.point_obs_ptr[point]..layout.point_obs_ptr[point + 1];
                for &k in &layout.point_obs[range] {
                    let obs = &problem.observations[k];
                    let jac = &normal.jac[k];
                    if let Some(blk) = layout.pose_block[obs.pose] {
                        let o = s.block_offset[blk];
                        let d = SMatrix::<f64, 6, 1>::from_column_slice(&delta_c[o..o + 6]);
                        b -= jac.point.transpose() * (jac.pose * d);
                    }
                    if let Some(blk) = layout.camera_block[obs.camera] {
                        let nc = layout.camera_free[obs.camera].len();
                        let o = s.block_offset[blk];
                        let mut d = SMatrix::<f64, NC, 1>::zeros();
                        for a in 0..nc {
                            d[a] = delta_c[o + a];
                        }
                        b -= jac.point.transpose() * (jac.camera * d);
                    }
                }
                let dp = v_inv[point] * b;
                let v = &normal.v[point];
                for a in 0..3 {
                    predicted += -normal.g_p[point][a] * dp[a]
                        + lambda * v[(a, a)].max(1e-6) * dp[a] * dp[a];
                }
                *dp_out = dp;
            }
            predicted
        })
        .collect();
    let mut predicted: f64 = chunk_predicted.iter().sum();
    for i in 0..n {
        predicted += -normal.g_c[i] * delta_c[i] + lambda * diag_c[i] * delta_c[i] * delta_c[i];
    }
    times.solve += start.elapsed();
    Ok(Step {
        delta_c,
        delta_p,
        predicted_reduction: 0.5 * predicted,
        linear_iterations,
    })
}

fn apply_step(problem: &mut BundleProblem, layout: &Layout, offsets: &[usize], step: &Step) {
    for (p, blk) in layout.pose_block.iter().enumerate() {
        let Some(b) = blk else { continue };
        let o = offsets[*b];
        let d = &step.delta_c[o..o + 6];
        let pose = &mut problem.poses[p];
        pose.rotation =
            UnitQuaternion::from_scaled_axis(Vector3::new(d[0], d[1], d[2])) * pose.rotation;
        pose.translation += Vector3::new(d[3], d[4], d[5]);
    }
    for (c, blk) in layout.camera_block.iter().enumerate() {
        let Some(b) = blk else { continue };
        let o = offsets[*b];
        for (k, &param) in layout.camera_free[c].iter().enumerate() {
            problem.cameras[c].params[param] += step.delta_c[o + k];
        }
    }
    for (point, free) in layout.point_free.iter().enumerate() {
        if *free {
            problem.points[point] += step.delta_p[point];
        }
    }
}

/// Runs Levenberg-Marquardt bundle adjustment in place.
pub fn solve_bundle(
    problem: &mut BundleProblem,
    options: &BundleOptions,
) -> Result<BundleSummary, BaError> {
    let total_start = Instant::now();
    problem.validate()?;
    options.validate()?;
    let times = PhaseTimes::default();
    let start = Instant::now();
    let layout = build_layout(problem, options);
    // The per-observation camera Jacobian is as wide as the widest free parameter block:
    // 5 for the pinhole and radial models (the common case, kept compact), 12 for the rest.
    let widest = layout.camera_free.iter().map(Vec::len).max().unwrap_or(0);
    if widest <= 5 {
        solve_with::<5, 6>(problem, options, layout, times, start, total_start)
    } else {
        solve_with::<{ MAX_PARAMS }, { MAX_PARAMS }>(
            problem,
            options,
            layout,
            times,
            start,
            total_start,
        )
    }
}

/// [`solve_bundle`] with the camera Jacobians `NC` columns wide and the Schur parts `W` rows.
fn solve_with<const NC: usize, const W: usize>(
    problem: &mut BundleProblem,
    options: &BundleOptions,
    layout: Layout,
    mut times: PhaseTimes,
    start: Instant,
    total_start: Instant,
) -> Result<BundleSummary, BaError> {
    let sizes = block_sizes(&layout);
    let pairs = block_pattern(problem, &layout);
    let u = BlockMatrix::new(sizes, pairs);
    let n = u.dim;
    let num_pose_blocks = layout.pose_block.iter().flatten().count();
    let num_free_points = layout.point_free.iter().filter(|f| **f).count();
    let linear_solver = match options.linear_solver {
        LinearSolverKind::Auto => {
            if num_pose_blocks <= 50 {
                LinearSolverKind::DenseCholesky
            } else if num_pose_blocks <= 5000 {
                // Measured on the 2,000-camera grid benchmark: sparse Cholesky 0.70 s per
                // iteration against 1.84 s for PCG, so sparse stays the default further than
                // COLMAP's 1,000-image switch.
                LinearSolverKind::SparseCholesky
            } else {
                LinearSolverKind::ConjugateGradients
            }
        }
        other => other,
    };
    let mut solver = match linear_solver {
        LinearSolverKind::SparseCholesky => Solver::Sparse(Box::new(
            SparseCholesky::new(&u).map_err(BaError::LinearSolver)?,
        )),
        LinearSolverKind::ConjugateGradients => Solver::Pcg,
        _ => Solver::Dense,
    };
    let mut s = u.clone();
    let offsets = u.block_offset.clone();
    let mut normal = Normal {
        u,
        g_c: vec![0.0; n],
        v: vec![Matrix3::zeros(); problem.points.len()],
        g_p: vec![Vector3::zeros(); problem.points.len()],
        jac: vec![ObsJacobian::<NC>::default(); problem.observations.len()],
    };
    let initial_cost = cost(problem, options);
    times.jacobian += start.elapsed();
    let mut summary = BundleSummary {
        initial_cost,
        final_cost: initial_cost,
        num_residuals: 2 * problem.observations.len(),
        num_parameters: n + 3 * num_free_points,
        reduced_size: n,
        linear_solver,
        iterations: Vec::new(),
        num_successful_steps: 0,
        termination: Termination::MaxIterations,
        times,
        total_time: Duration::ZERO,
    };
    if summary.num_parameters == 0 {
        summary.termination = Termination::NoParameters;
        summary.total_time = total_start.elapsed();
        return Ok(summary);
    }
    let mut current_cost = initial_cost;
    let mut lambda = options.initial_damping;
    let mut nu = 2.0;
    let mut need_linearize = true;
    let mut trial = problem.clone();
    for iteration in 1..=options.max_iterations {
        let iteration_start = Instant::now();
        if need_linearize {
            let start = Instant::now();
            linearize(problem, options, &layout, &mut normal);
            times.jacobian += start.elapsed();
            let max_gradient = normal
                .g_c
                .iter()
                .copied()
                .chain(normal.g_p.iter().flat_map(|g| g.iter().copied()))
                .fold(0.0f64, |m, g| m.max(g.abs()));
            if max_gradient <= options.gradient_tolerance {
                summary.termination = Termination::GradientTolerance;
                break;
            }
            need_linearize = false;
        }
        let step = compute_step::<NC, W>(
            problem,
            options,
            &layout,
            &normal,
            lambda,
            &mut s,
            &mut solver,
            &mut times,
        );
        let start = Instant::now();
        let mut accepted = false;
        let mut linear_iterations = 0;
        let mut converged = None;
        if let Ok(step) = step {
            linear_iterations = step.linear_iterations;
            let step_norm = step
                .delta_c
                .iter()
                .map(|v| v * v)
                .chain(step.delta_p.iter().map(|v| v.norm_squared()))
                .sum::<f64>()
                .sqrt();
            trial.poses.copy_from_slice(&problem.poses);
            trial.points.copy_from_slice(&problem.points);
            for (t, c) in trial.cameras.iter_mut().zip(&problem.cameras) {
                t.params.copy_from_slice(&c.params);
            }
            apply_step(&mut trial, &layout, &offsets, &step);
            let new_cost = cost(&trial, options);
            let actual = current_cost - new_cost;
            let rho = if step.predicted_reduction > 0.0 {
                actual / step.predicted_reduction
            } else {
                -1.0
            };
            let param_norm = problem
                .points
                .iter()
                .map(|p| p.norm_squared())
                .chain(problem.poses.iter().map(|p| p.translation.norm_squared()))
                .sum::<f64>()
                .sqrt();
            if step_norm <= options.parameter_tolerance * (param_norm + options.parameter_tolerance)
            {
                converged = Some(Termination::ParameterTolerance);
            }
            if rho > 1e-3 && new_cost.is_finite() {
                accepted = true;
                std::mem::swap(problem, &mut trial);
                let relative = actual / current_cost.max(f64::MIN_POSITIVE);
                current_cost = new_cost;
                summary.num_successful_steps += 1;
                lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                lambda = lambda.max(1e-12);
                nu = 2.0;
                need_linearize = true;
                if relative <= options.function_tolerance {
                    converged = Some(Termination::FunctionTolerance);
                }
            }
        }
        if !accepted {
            lambda *= nu;
            nu *= 2.0;
        }
        times.update += start.elapsed();
        summary.iterations.push(IterationSummary {
            iteration,
            cost: current_cost,
            damping: lambda,
            step_accepted: accepted,
            linear_iterations,
            time: iteration_start.elapsed(),
        });
        if let Some(reason) = converged {
            summary.termination = reason;
            break;
        }
        if lambda > 1e16 {
            summary.termination = Termination::NoProgress;
            break;
        }
    }
    summary.final_cost = current_cost;
    summary.times = times;
    summary.total_time = total_start.elapsed();
    Ok(summary)
}
