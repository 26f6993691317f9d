//! Null vectors of the small minimal-solver systems by Gaussian elimination (a fraction of the
//! cost of an SVD, the same vectors up to rounding when the sample is non-degenerate).

use nalgebra::SMatrix;

/// The null vectors of the first `R` rows of `a` (`R < 9`), by forward elimination with partial
/// pivoting on columns `0..R` and back substitution: one vector per column `free[k]` (in
/// `R..9`), with that entry 1 and the other free entries 0. `None` when a pivot is negligible
/// (about `1e-10` of the largest entry: a degenerate sample, or a null space without such
/// members) or a vector is not finite; callers then fall back to the SVD.
pub(crate) fn null_vectors<const R: usize, const C: usize, const F: usize>(
    a: &SMatrix<f64, C, 9>,
    free: [usize; F],
) -> Option<[[f64; 9]; F]> {
    let mut m = [[0.0; 9]; R];
    let mut scale = 0.0f64;
    for (r, row) in m.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = a[(r, c)];
            scale = scale.max(v.abs());
        }
    }
    if !(scale > 0.0 && scale.is_finite()) {
        return None;
    }
    let tiny = 1e-10 * scale;
    for col in 0..R {
        let mut pivot = col;
        for r in col + 1..R {
            if m[r][col].abs() > m[pivot][col].abs() {
                pivot = r;
            }
        }
        if m[pivot][col].abs() <= tiny {
            return None;
        }
        m.swap(col, pivot);
        let p = m[col];
        for row in m.iter_mut().skip(col + 1) {
            let f = row[col] / p[col];
            if f != 0.0 {
                for c in col..9 {
                    row[c] -= f * p[c];
                }
            }
        }
    }
    let mut out = [[0.0; 9]; F];
    for (v, &f) in out.iter_mut().zip(&free) {
        v[f] = 1.0;
        for col in (0..R).rev() {
            let mut s = m[col][f];
            for c in col + 1..R {
                s += m[col][c] * v[c];
            }
            v[col] = -s / m[col][col];
        }
    }
    out.iter().flatten().all(|v| v.is_finite()).then_some(out)
}
