//! Multigrid solver of the screened Poisson system on a regular node grid:
//! `c * sum_{j ~ i} (x_i - x_j) + s_i x_i = b_i`, the 7-point graph Laplacian with Neumann
//! boundaries (missing neighbours are dropped) plus a non-negative diagonal screening term.
//!
//! Vertex-centred hierarchy (coarse node I = fine node 2I), trilinear prolongation `P`,
//! restriction `P^T / 8`, coarse operator `L_H / 4 + P^T S P / 8` with the screening lumped to
//! its diagonal, red-black Gauss-Seidel smoothing (parallel within a colour). A full-multigrid
//! pass gives the start, then conjugate gradients preconditioned by one V(2,2) cycle.

use rayon::prelude::*;

/// One level of the hierarchy.
struct Level {
    dims: [usize; 3],
    /// Coefficient of the graph Laplacian (1 at the finest level, 1/4 per coarsening).
    lap: f32,
    s: Vec<f32>,
    b: Vec<f32>,
    x: Vec<f32>,
    r: Vec<f32>,
}

/// Convergence report of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SolveReport {
    /// Conjugate-gradient iterations (one V-cycle each).
    pub cycles: usize,
    /// `|b - A x| / |b|` at the end.
    pub relative_residual: f64,
}

/// Solver options.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SolveOptions {
    pub max_cycles: usize,
    pub tolerance: f64,
}

/// A raw pointer that may be shared across threads. Red-black ordering guarantees that, within
/// one colour, each node is written by exactly one task and only opposite-colour nodes are read.
#[derive(Clone, Copy)]
struct SharedMut(*mut f32);
// SAFETY: see the type's comment; all accesses stay in bounds of the owning Vec.
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}
impl SharedMut {
    fn get(self) -> *mut f32 {
        self.0
    }
}

fn len(d: [usize; 3]) -> usize {
    d[0] * d[1] * d[2]
}

/// Solves `(lap * L + diag(s)) x = b` in place of `x` (its content is the initial guess).
/// Asks `stop` before each V-cycle of the start and each CG cycle; `None` once it says true.
pub(crate) fn solve(
    dims: [usize; 3],
    s: Vec<f32>,
    b: Vec<f32>,
    x: Vec<f32>,
    options: SolveOptions,
    stop: &dyn Fn() -> bool,
) -> Option<(Vec<f32>, SolveReport)> {
    let mut levels = vec![Level {
        dims,
        lap: 1.0,
        r: vec![0.0; len(dims)],
        s,
        b,
        x,
    }];
    // Coarsen while every axis has an even number of cells and at least 2 of them remain.
    loop {
        let d = levels[levels.len() - 1].dims;
        if d.iter().any(|&n| (n - 1) % 2 != 0 || (n - 1) / 2 < 2) {
            break;
        }
        let coarse = [(d[0] - 1) / 2 + 1, (d[1] - 1) / 2 + 1, (d[2] - 1) / 2 + 1];
        let fine = &levels[levels.len() - 1];
        let mut s_coarse = vec![0.0; len(coarse)];
        restrict(&fine.s, d, &mut s_coarse, coarse);
        let lap = fine.lap * 0.25;
        levels.push(Level {
            dims: coarse,
            lap,
            s: s_coarse,
            b: vec![0.0; len(coarse)],
            x: vec![0.0; len(coarse)],
            r: vec![0.0; len(coarse)],
        });
    }
    // Full multigrid start: the right-hand side on every level, solved coarsest first, each
    // solution interpolated as the next finer level's initial guess and improved by one V-cycle.
    for l in 1..levels.len() {
        let (fine, coarse) = levels.split_at_mut(l);
        let (f, c) = (&fine[l - 1], &mut coarse[0]);
        restrict(&f.b, f.dims, &mut c.b, c.dims);
    }
    let b_norm = norm(&levels[0].b).max(f64::MIN_POSITIVE);
    // Coarse levels first; a V-cycle at level l only overwrites the right-hand sides of the
    // coarser levels, which are done by then.
    for l in (1..levels.len()).rev() {
        if stop() {
            return None;
        }
        v_cycle(&mut levels, l);
        let (fine, coarse) = levels.split_at_mut(l);
        prolong_add(
            &coarse[0].x,
            coarse[0].dims,
            &mut fine[l - 1].x,
            fine[l - 1].dims,
        );
    }
    let mut report = SolveReport {
        cycles: 0,
        relative_residual: 1.0,
    };
    // Conjugate gradients preconditioned by one V-cycle (symmetric: the post-smoother is the
    // adjoint of the pre-smoother). Plain V-cycles converge slowly where the screening weights
    // jump from sample to sample; CG removes the few slow modes.
    let n = len(dims);
    let mut x = std::mem::take(&mut levels[0].x);
    let b = std::mem::take(&mut levels[0].b);
    let mut r = vec![0f32; n];
    apply(&levels[0], &x, &mut r);
    r.par_iter_mut().zip(&b).for_each(|(r, b)| *r = b - *r);
    drop(b);
    levels[0].x = vec![0f32; n];
    levels[0].b = vec![0f32; n];
    let mut z = vec![0f32; n];
    precondition(&mut levels, &r, &mut z);
    let mut p = z.clone();
    let mut ap = vec![0f32; n];
    let mut rz = dot(&r, &z);
    for cycle in 0..options.max_cycles {
        if stop() {
            return None;
        }
        apply(&levels[0], &p, &mut ap);
        let pap = dot(&p, &ap);
        if pap.is_nan() || pap <= 0.0 {
            break;
        }
        let alpha = (rz / pap) as f32;
        x.par_iter_mut().zip(&p).for_each(|(x, p)| *x += alpha * p);
        r.par_iter_mut()
            .zip(&ap)
            .for_each(|(r, ap)| *r -= alpha * ap);
        report = SolveReport {
            cycles: cycle + 1,
            relative_residual: norm(&r) / b_norm,
        };
        if report.relative_residual < options.tolerance {
            break;
        }
        precondition(&mut levels, &r, &mut z);
        let rz_next = dot(&r, &z);
        let beta = (rz_next / rz) as f32;
        rz = rz_next;
        p.par_iter_mut()
            .zip(&z)
            .for_each(|(p, z)| *p = z + beta * *p);
    }
    Some((x, report))
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.par_iter()
        .zip(b)
        .map(|(&a, &b)| a as f64 * b as f64)
        .sum()
}

/// `z = V-cycle(r)` starting from zero.
fn precondition(levels: &mut [Level], r: &[f32], z: &mut [f32]) {
    levels[0].b.copy_from_slice(r);
    levels[0].x.iter_mut().for_each(|v| *v = 0.0);
    v_cycle(levels, 0);
    z.copy_from_slice(&levels[0].x);
}

fn norm(v: &[f32]) -> f64 {
    v.par_iter()
        .map(|&a| (a as f64) * (a as f64))
        .sum::<f64>()
        .sqrt()
}

fn v_cycle(levels: &mut [Level], l: usize) {
    if l + 1 == levels.len() {
        // Coarsest level: a few hundred nodes at most; smooth to convergence.
        for _ in 0..100 {
            smooth(&mut levels[l], false);
            smooth(&mut levels[l], true);
        }
        return;
    }
    for _ in 0..2 {
        smooth(&mut levels[l], false);
    }
    residual(&mut levels[l]);
    {
        let (fine, coarse) = levels.split_at_mut(l + 1);
        let (f, c) = (&fine[l], &mut coarse[0]);
        restrict(&f.r, f.dims, &mut c.b, c.dims);
        c.x.iter_mut().for_each(|v| *v = 0.0);
    }
    v_cycle(levels, l + 1);
    {
        let (fine, coarse) = levels.split_at_mut(l + 1);
        prolong_add(&coarse[0].x, coarse[0].dims, &mut fine[l].x, fine[l].dims);
    }
    for _ in 0..2 {
        smooth(&mut levels[l], true);
    }
}

/// Sum of the in-range neighbours of node (i, j, k) and their count.
#[inline]
fn neighbours(x: *const f32, d: [usize; 3], i: usize, j: usize, k: usize) -> (f32, f32) {
    let idx = i + d[0] * (j + d[1] * k);
    let sx = 1;
    let sy = d[0];
    let sz = d[0] * d[1];
    let mut sum = 0.0;
    let mut deg = 0.0;
    // SAFETY: every offset is guarded by the bounds test before it.
    unsafe {
        if i > 0 {
            sum += *x.add(idx - sx);
            deg += 1.0;
        }
        if i + 1 < d[0] {
            sum += *x.add(idx + sx);
            deg += 1.0;
        }
        if j > 0 {
            sum += *x.add(idx - sy);
            deg += 1.0;
        }
        if j + 1 < d[1] {
            sum += *x.add(idx + sy);
            deg += 1.0;
        }
        if k > 0 {
            sum += *x.add(idx - sz);
            deg += 1.0;
        }
        if k + 1 < d[2] {
            sum += *x.add(idx + sz);
            deg += 1.0;
        }
    }
    (sum, deg)
}

/// Sum of the 6 neighbours of an interior node (no bounds tests: the caller checked).
#[inline]
fn interior_sum(x: *const f32, idx: usize, sy: usize, sz: usize) -> f32 {
    // SAFETY: idx is an interior node, so all six neighbours are inside the grid.
    unsafe {
        *x.add(idx - 1)
            + *x.add(idx + 1)
            + *x.add(idx - sy)
            + *x.add(idx + sy)
            + *x.add(idx - sz)
            + *x.add(idx + sz)
    }
}

/// One red-black Gauss-Seidel sweep (both colours; `reverse` visits black first).
fn smooth(level: &mut Level, reverse: bool) {
    let d = level.dims;
    let lap = level.lap;
    let (s, b) = (&level.s, &level.b);
    let x = SharedMut(level.x.as_mut_ptr());
    let (sy, sz) = (d[0], d[0] * d[1]);
    let colours: [usize; 2] = if reverse { [1, 0] } else { [0, 1] };
    for colour in colours {
        (0..d[2]).into_par_iter().for_each(|k| {
            let xp = x.get();
            for j in 0..d[1] {
                let start = (colour + j + k) % 2;
                let row = d[0] * (j + d[1] * k);
                let interior_row = j > 0 && j + 1 < d[1] && k > 0 && k + 1 < d[2];
                for i in (start..d[0]).step_by(2) {
                    let idx = row + i;
                    let (sum, deg) = if interior_row && i > 0 && i + 1 < d[0] {
                        (interior_sum(xp, idx, sy, sz), 6.0)
                    } else {
                        neighbours(xp, d, i, j, k)
                    };
                    let diag = lap * deg + s[idx];
                    // SAFETY: idx is in range and has this colour (written by this task only).
                    unsafe {
                        *xp.add(idx) = (b[idx] + lap * sum) / diag;
                    }
                }
            }
        });
    }
}

fn residual(level: &mut Level) {
    let mut r = std::mem::take(&mut level.r);
    apply(level, &level.x, &mut r);
    r.par_iter_mut()
        .zip(&level.b)
        .for_each(|(r, b)| *r = b - *r);
    level.r = r;
}

/// `out = A x` with the operator of `level`.
fn apply(level: &Level, x: &[f32], out: &mut [f32]) {
    let d = level.dims;
    let lap = level.lap;
    let s = &level.s;
    let plane = d[0] * d[1];
    out.par_chunks_mut(plane)
        .enumerate()
        .for_each(|(k, o_plane)| {
            for j in 0..d[1] {
                let interior_row = j > 0 && j + 1 < d[1] && k > 0 && k + 1 < d[2];
                for i in 0..d[0] {
                    let idx = i + d[0] * (j + d[1] * k);
                    let (sum, deg) = if interior_row && i > 0 && i + 1 < d[0] {
                        (interior_sum(x.as_ptr(), idx, d[0], d[0] * d[1]), 6.0)
                    } else {
                        neighbours(x.as_ptr(), d, i, j, k)
                    };
                    o_plane[i + d[0] * j] = (lap * deg + s[idx]) * x[idx] - lap * sum;
                }
            }
        });
}

/// `coarse = P^T fine / 8` (full weighting).
fn restrict(fine: &[f32], fd: [usize; 3], coarse: &mut [f32], cd: [usize; 3]) {
    let plane = cd[0] * cd[1];
    coarse
        .par_chunks_mut(plane)
        .enumerate()
        .for_each(|(kc, c_plane)| {
            for jc in 0..cd[1] {
                for ic in 0..cd[0] {
                    let mut acc = 0.0f32;
                    for dk in -1i64..=1 {
                        let k = 2 * kc as i64 + dk;
                        if k < 0 || k >= fd[2] as i64 {
                            continue;
                        }
                        let wk = if dk == 0 { 1.0 } else { 0.5 };
                        for dj in -1i64..=1 {
                            let j = 2 * jc as i64 + dj;
                            if j < 0 || j >= fd[1] as i64 {
                                continue;
                            }
                            let wj = if dj == 0 { wk } else { 0.5 * wk };
                            let row = fd[0] * (j as usize + fd[1] * k as usize);
                            for di in -1i64..=1 {
                                let i = 2 * ic as i64 + di;
                                if i < 0 || i >= fd[0] as i64 {
                                    continue;
                                }
                                let w = if di == 0 { wj } else { 0.5 * wj };
                                acc += w * fine[row + i as usize];
                            }
                        }
                    }
                    c_plane[ic + cd[0] * jc] = acc * 0.125;
                }
            }
        });
}

/// `fine += P coarse` (trilinear interpolation).
fn prolong_add(coarse: &[f32], cd: [usize; 3], fine: &mut [f32], fd: [usize; 3]) {
    let plane = fd[0] * fd[1];
    // Per axis: the two coarse indices a fine index interpolates between (equal when even).
    let pairs =
        |n: usize| -> Vec<(usize, usize)> { (0..n).map(|i| (i / 2, i.div_ceil(2))).collect() };
    let (px, py, pz) = (pairs(fd[0]), pairs(fd[1]), pairs(fd[2]));
    fine.par_chunks_mut(plane)
        .enumerate()
        .for_each(|(k, f_plane)| {
            let (k0, k1) = pz[k];
            for (j, &(j0, j1)) in py.iter().enumerate() {
                for (i, &(i0, i1)) in px.iter().enumerate() {
                    let at = |i: usize, j: usize, k: usize| coarse[i + cd[0] * (j + cd[1] * k)];
                    let v = 0.125
                        * (at(i0, j0, k0)
                            + at(i1, j0, k0)
                            + at(i0, j1, k0)
                            + at(i1, j1, k0)
                            + at(i0, j0, k1)
                            + at(i1, j0, k1)
                            + at(i0, j1, k1)
                            + at(i1, j1, k1));
                    f_plane[i + fd[0] * j] += v;
                }
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dense reference: Gauss-Seidel run to full convergence on a small grid.
    fn apply(d: [usize; 3], s: &[f32], x: &[f32]) -> Vec<f32> {
        let mut out = vec![0.0; len(d)];
        for k in 0..d[2] {
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let idx = i + d[0] * (j + d[1] * k);
                    let (sum, deg) = neighbours(x.as_ptr(), d, i, j, k);
                    out[idx] = (deg + s[idx]) * x[idx] - sum;
                }
            }
        }
        out
    }

    #[test]
    fn multigrid_solves_a_screened_system() {
        let d = [33, 17, 25];
        let n = len(d);
        // Screening on a few scattered nodes, a smooth-ish known solution.
        let s: Vec<f32> = (0..n)
            .map(|i| if i % 37 == 0 { 4.0 } else { 0.0 })
            .collect();
        let truth: Vec<f32> = (0..n)
            .map(|i| {
                let (x, y, z) = (i % d[0], (i / d[0]) % d[1], i / (d[0] * d[1]));
                ((x as f32) * 0.2).sin() + ((y as f32) * 0.3).cos() * ((z as f32) * 0.1)
            })
            .collect();
        let b = apply(d, &s, &truth);
        let (x, report) = solve(
            d,
            s,
            b,
            vec![0.0; n],
            SolveOptions {
                max_cycles: 40,
                tolerance: 1e-5,
            },
            &|| false,
        )
        .unwrap();
        assert!(report.relative_residual < 1e-5, "{report:?}");
        assert!(
            report.cycles < 25,
            "multigrid should converge fast: {report:?}"
        );
        let max_err = x
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(max_err < 1e-2, "max error {max_err}");
    }
}
