//! An f32 pre-filter for the exact f64 distance searches: distances from a few queries to
//! a whole leaf as one small matrix product, `|b|^2 - 2 a.b` in f32 (8 lanes and FMA on
//! AVX2), compared against a threshold per query that is provably loose enough: every
//! point whose exact f64 squared distance is at most the query's bound passes. Only the
//! survivors get the exact f64 distance, so results stay bit-identical to the f64 search.
//!
//! Error bound (u = 2^-24, coordinates centred on `centre` before rounding to f32, so that
//! norms stay small for data far from the origin): with a', b' the f32 points and
//! `delta = 1.01 u (|a| + |b|)` (centred norms), `| |a'-b'| - |a-b| | <= delta`; the FMA
//! chain (or a plain multiply-add chain) of `dim + 1` terms errs by at most
//! `(2 dim + 4) u (|a'| + |b'|)^2`. [`threshold`] adds both, with a factor 2 to spare.

use super::kdtree::LANES;

/// f32 unit roundoff.
const U32: f64 = 1.0 / (1u64 << 24) as f64;

/// The f32 threshold `T` such that `|b'|^2 - 2 a'.b' <= T` (computed in f32) holds for every
/// point `b` with exact f64 squared distance to `a` of at most `w`.
/// `na2` is the query's f32 squared norm (as computed into [`Points32`]), `na` and `mb`
/// the f64 Euclidean norms of the centred query and the largest of the reference points.
#[inline]
pub fn threshold(w: f64, na2: f64, na: f64, mb: f64, dim: usize) -> f32 {
    QueryBound::new(w, na2, dim).at(na + mb)
}

/// The part of [`threshold`] that depends on the query only: `T = a + m (b + m c)` with
/// `m = |a| + |b|` the sum of the centred norms. With `delta = 2.02 u m` (twice the
/// rounding bound) the exact f64 bound `w` reaches at most
/// `w (1 + eps64) + 2 sqrt(w) delta + delta^2` between the f32 points, and the product
/// chain adds at most `2 (2 dim + 4) 1.05 u m^2`, minus the query's own `|a'|^2`.
#[derive(Debug, Clone, Copy)]
pub struct QueryBound {
    a: f64,
    b: f64,
    c: f64,
}

impl QueryBound {
    /// The query part of the threshold for squared-distance bound `w`, the query's f32
    /// squared norm `na2` and dimension `dim`.
    #[inline]
    pub fn new(w: f64, na2: f64, dim: usize) -> Self {
        let d = 2.02 * U32;
        let c = d * d + 2.0 * (2 * dim + 4) as f64 * 1.05 * U32 + 1e-12;
        if w == f64::INFINITY {
            return QueryBound {
                a: f64::INFINITY,
                b: 0.0,
                c,
            };
        }
        // Exact f64 distance vs the real one: relative (dim + 2) 2^-53, doubled; then
        // the rounding of this very f64 arithmetic, far below the other terms.
        let eps64 = (dim as f64 + 2.0) * f64::EPSILON;
        QueryBound {
            a: w * (1.0 + eps64) - na2 + 1e-12 * (w + na2.abs()),
            b: 2.0 * d * w.sqrt(),
            c,
        }
    }

    /// The threshold against references whose centred norms are at most `m - |a|`.
    #[inline]
    pub fn at(&self, m: f64) -> f32 {
        let t = self.a + m * (self.b + m * self.c);
        // Rounded to nearest after a relative 2^-23 up: never below t.
        (t + t.abs() * (2.0 * U32) + 1e-37) as f32
    }
}

/// f32 copies of a tree's points for the filter, built by [`super::kdtree::KdTree::build`].
pub struct Points32 {
    /// The centre subtracted before rounding.
    pub centre: Vec<f64>,
    /// Per tree point (row-major): `-2 a'`, the query side of the product.
    pub qm2: Vec<f32>,
    /// Per tree point: f32 squared norm `|a'|^2` (summed in f64), as f64.
    pub norm2: Vec<f64>,
    /// Per tree point: f64 norm of the centred point.
    pub norm: Vec<f64>,
    /// Leaf blocks as `KdTree::soa` (same offsets), f32 centred coordinates.
    pub soa: Vec<f32>,
    /// Per leaf block: `|b'|^2` per padded lane (NaN for padding, which never passes),
    /// at `soa_start[leaf] / dim`.
    pub soa_norm2: Vec<f32>,
    /// Per node: the largest f64 norm of its centred points.
    pub max_norm: Vec<f64>,
}

/// Test of the queries against one leaf block. `qm2`: `rows` x `dim` (rows a multiple of
/// 4), `thr`: `rows` thresholds (-inf for rows to skip), `rb`: the leaf's f32 block with
/// `pl` lanes per dimension, `rn`: its `pl` squared norms. Writes one byte per query and 8
/// lanes into `masks` (`rows * pl / 8`, bit j: lane 8c + j passes) and returns whether any
/// lane passed.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn block_test(
    dim: usize,
    qm2: &[f32],
    thr: &[f32],
    rows: usize,
    rb: &[f32],
    rn: &[f32],
    pl: usize,
    masks: &mut [u8],
) -> bool {
    assert!(rows.is_multiple_of(4) && pl.is_multiple_of(LANES));
    assert!(qm2.len() >= rows * dim && thr.len() >= rows);
    assert!(rb.len() >= pl * dim && rn.len() >= pl && masks.len() >= rows * pl / LANES);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above); the slice
            // lengths were asserted above.
            return unsafe { avx2::block_test(dim, qm2, thr, rows, rb, rn, pl, masks) };
        }
    }
    block_test_scalar(dim, qm2, thr, rows, rb, rn, pl, masks)
}

#[allow(clippy::too_many_arguments)]
fn block_test_scalar(
    dim: usize,
    qm2: &[f32],
    thr: &[f32],
    rows: usize,
    rb: &[f32],
    rn: &[f32],
    pl: usize,
    masks: &mut [u8],
) -> bool {
    let nc = pl / LANES;
    let mut any = false;
    for r in 0..rows {
        let q = &qm2[r * dim..(r + 1) * dim];
        for c in 0..nc {
            let mut m = 0u8;
            for j in 0..LANES {
                let l = c * LANES + j;
                let mut acc = rn[l];
                for (k, &qk) in q.iter().enumerate() {
                    acc += qk * rb[k * pl + l];
                }
                if acc <= thr[r] {
                    m |= 1 << j;
                }
            }
            masks[r * nc + c] = m;
            any |= m != 0;
        }
    }
    any
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    /// Four queries against 8 or 16 lanes at a time, accumulators in registers.
    ///
    /// # Safety
    /// AVX2 and FMA must be available; lengths as asserted by [`super::block_test`].
    #[target_feature(enable = "avx2,fma")]
    #[allow(clippy::too_many_arguments)]
    pub unsafe fn block_test(
        dim: usize,
        qm2: &[f32],
        thr: &[f32],
        rows: usize,
        rb: &[f32],
        rn: &[f32],
        pl: usize,
        masks: &mut [u8],
    ) -> bool {
        let nc = pl / 8;
        let q = qm2.as_ptr();
        let b = rb.as_ptr();
        let n = rn.as_ptr();
        let mut any = 0i32;
        for r0 in (0..rows).step_by(4) {
            let t = [thr[r0], thr[r0 + 1], thr[r0 + 2], thr[r0 + 3]];
            let out = &mut masks[r0 * nc..(r0 + 4) * nc];
            if t.iter().all(|&x| x == f32::NEG_INFINITY) {
                out.fill(0);
                continue;
            }
            let t0 = _mm256_set1_ps(t[0]);
            let t1 = _mm256_set1_ps(t[1]);
            let t2 = _mm256_set1_ps(t[2]);
            let t3 = _mm256_set1_ps(t[3]);
            let (q0, q1, q2, q3) = (
                q.add(r0 * dim),
                q.add((r0 + 1) * dim),
                q.add((r0 + 2) * dim),
                q.add((r0 + 3) * dim),
            );
            let mut c = 0;
            while c + 16 <= pl {
                let mut a00 = _mm256_loadu_ps(n.add(c));
                let mut a01 = _mm256_loadu_ps(n.add(c + 8));
                let (mut a10, mut a11) = (a00, a01);
                let (mut a20, mut a21) = (a00, a01);
                let (mut a30, mut a31) = (a00, a01);
                for k in 0..dim {
                    let row = b.add(k * pl + c);
                    let b0 = _mm256_loadu_ps(row);
                    let b1 = _mm256_loadu_ps(row.add(8));
                    let x0 = _mm256_broadcast_ss(&*q0.add(k));
                    let x1 = _mm256_broadcast_ss(&*q1.add(k));
                    let x2 = _mm256_broadcast_ss(&*q2.add(k));
                    let x3 = _mm256_broadcast_ss(&*q3.add(k));
                    a00 = _mm256_fmadd_ps(x0, b0, a00);
                    a01 = _mm256_fmadd_ps(x0, b1, a01);
                    a10 = _mm256_fmadd_ps(x1, b0, a10);
                    a11 = _mm256_fmadd_ps(x1, b1, a11);
                    a20 = _mm256_fmadd_ps(x2, b0, a20);
                    a21 = _mm256_fmadd_ps(x2, b1, a21);
                    a30 = _mm256_fmadd_ps(x3, b0, a30);
                    a31 = _mm256_fmadd_ps(x3, b1, a31);
                }
                let m00 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a00, t0));
                let m01 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a01, t0));
                let m10 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a10, t1));
                let m11 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a11, t1));
                let m20 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a20, t2));
                let m21 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a21, t2));
                let m30 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a30, t3));
                let m31 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a31, t3));
                let cc = c / 8;
                out[cc] = m00 as u8;
                out[cc + 1] = m01 as u8;
                out[nc + cc] = m10 as u8;
                out[nc + cc + 1] = m11 as u8;
                out[2 * nc + cc] = m20 as u8;
                out[2 * nc + cc + 1] = m21 as u8;
                out[3 * nc + cc] = m30 as u8;
                out[3 * nc + cc + 1] = m31 as u8;
                any |= m00 | m01 | m10 | m11 | m20 | m21 | m30 | m31;
                c += 16;
            }
            if c < pl {
                let mut a0 = _mm256_loadu_ps(n.add(c));
                let (mut a1, mut a2, mut a3) = (a0, a0, a0);
                for k in 0..dim {
                    let b0 = _mm256_loadu_ps(b.add(k * pl + c));
                    a0 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*q0.add(k)), b0, a0);
                    a1 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*q1.add(k)), b0, a1);
                    a2 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*q2.add(k)), b0, a2);
                    a3 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*q3.add(k)), b0, a3);
                }
                let m0 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a0, t0));
                let m1 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a1, t1));
                let m2 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a2, t2));
                let m3 = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a3, t3));
                let cc = c / 8;
                out[cc] = m0 as u8;
                out[nc + cc] = m1 as u8;
                out[2 * nc + cc] = m2 as u8;
                out[3 * nc + cc] = m3 as u8;
                any |= m0 | m1 | m2 | m3;
            }
        }
        any != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The filter never drops a point whose exact distance is within the bound, on points
    /// far from the origin, at tiny and large scales, with near-ties at the bound.
    #[test]
    fn filter_keeps_every_point_within_the_bound() {
        let mut s = 99u64;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64) / (1u64 << 53) as f64
        };
        for (dim, scale, offset) in [(10usize, 1.0, 0.0), (3, 1e-3, 1e3), (17, 50.0, -7.0)] {
            let (nq, nr) = (16usize, 40usize);
            let pl = nr.div_ceil(LANES) * LANES;
            let centre: Vec<f64> = (0..dim).map(|_| offset).collect();
            let q: Vec<Vec<f64>> = (0..nq)
                .map(|_| (0..dim).map(|_| offset + scale * next()).collect())
                .collect();
            let r: Vec<Vec<f64>> = (0..nr)
                .map(|_| (0..dim).map(|_| offset + scale * next()).collect())
                .collect();
            let c32 = |p: &[f64]| -> Vec<f32> {
                p.iter().zip(&centre).map(|(x, m)| (x - m) as f32).collect()
            };
            let norm = |p: &[f64]| -> f64 {
                p.iter()
                    .zip(&centre)
                    .map(|(x, m)| (x - m) * (x - m))
                    .sum::<f64>()
                    .sqrt()
            };
            let n2 = |p: &[f32]| -> f64 { p.iter().map(|&x| x as f64 * x as f64).sum() };
            let mut rb = vec![0f32; pl * dim];
            let mut rn = vec![f32::NAN; pl];
            for (j, p) in r.iter().enumerate() {
                let p32 = c32(p);
                for k in 0..dim {
                    rb[k * pl + j] = p32[k];
                }
                rn[j] = n2(&p32) as f32;
            }
            let mb = r.iter().map(|p| norm(p)).fold(0.0, f64::max);
            let mut qm2 = Vec::new();
            let mut exact = Vec::new();
            for a in &q {
                let a32 = c32(a);
                qm2.extend(a32.iter().map(|&x| -2.0 * x));
                let d: Vec<f64> = r
                    .iter()
                    .map(|b| super::super::kdtree::dist2(a, b))
                    .collect();
                let mut sorted = d.clone();
                sorted.sort_by(f64::total_cmp);
                exact.push((d, sorted, n2(&a32), norm(a)));
            }
            // Every point in turn exactly at each query's bound: it must pass.
            for rank in 0..nr {
                let thr: Vec<f32> = exact
                    .iter()
                    .map(|(_, sorted, na2, na)| threshold(sorted[rank], *na2, *na, mb, dim))
                    .collect();
                let mut masks = vec![0u8; nq * pl / LANES];
                let mut masks_s = masks.clone();
                block_test(dim, &qm2, &thr, nq, &rb, &rn, pl, &mut masks);
                block_test_scalar(dim, &qm2, &thr, nq, &rb, &rn, pl, &mut masks_s);
                for (i, (d, sorted, _, _)) in exact.iter().enumerate() {
                    let w = sorted[rank];
                    let mut passed = 0;
                    for j in 0..pl {
                        let bit = masks[i * pl / LANES + j / LANES] >> (j % LANES) & 1 == 1;
                        let bit_s = masks_s[i * pl / LANES + j / LANES] >> (j % LANES) & 1 == 1;
                        if j >= nr {
                            assert!(!bit && !bit_s, "padding lane passed");
                            continue;
                        }
                        if d[j] <= w {
                            assert!(bit && bit_s, "dim {dim} query {i} point {j} dropped");
                        }
                        passed += bit as usize;
                    }
                    // The filter is tight: barely more than the points within the bound pass.
                    let within = d.iter().filter(|&&x| x <= w).count();
                    assert!(
                        passed <= within + 2,
                        "dim {dim}: {passed} passed, {within} within"
                    );
                }
            }
        }
    }
}
