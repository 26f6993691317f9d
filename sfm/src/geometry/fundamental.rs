//! Fundamental matrix: seven-point and normalised eight-point solvers (`x2^T F x1 = 0`).
//!
//! The minimal (seven-point) solver works on fixed-size matrices and allocates nothing but its
//! output; the eight-point solver's constraint matrix has one row per correspondence.

use super::elimination::null_vectors;
use super::normalize::normalization;
use super::poly::real_roots;
use nalgebra::{DMatrix, Matrix3, SMatrix, Vector2};

/// Writes the epipolar constraint of normalised `(p, q)` into row `i` of `a`.
#[inline]
fn set_epipolar_row<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::StorageMut<f64, R, C>>(
    a: &mut nalgebra::Matrix<f64, R, C, S>,
    i: usize,
    p: &Vector2<f64>,
    q: &Vector2<f64>,
) {
    let (p, q) = (p.push(1.0), q.push(1.0));
    for r in 0..3 {
        for c in 0..3 {
            a[(i, 3 * r + c)] = q[r] * p[c];
        }
    }
}

/// Row `k` of `v_t` as a row-major 3x3 matrix.
fn matrix_from_row<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::Storage<f64, R, C>>(
    v_t: &nalgebra::Matrix<f64, R, C, S>,
    k: usize,
) -> Matrix3<f64> {
    Matrix3::from_fn(|r, c| v_t[(k, 3 * r + c)])
}

/// A basis of the null space of the first seven rows of `a` by Gaussian elimination with partial
/// pivoting on columns 0..7: the vectors with (entry 7, entry 8) = (1, 0) and (0, 1), as
/// row-major 3x3 matrices. `None` when a pivot is negligible (a degenerate sample or a null
/// space without such members).
fn null_space_7x9(a: &SMatrix<f64, 9, 9>) -> Option<(Matrix3<f64>, Matrix3<f64>)> {
    let [v1, v2] = null_vectors::<7, 9, 2>(a, [7, 8])?;
    Some((
        Matrix3::from_fn(|r, c| v1[3 * r + c]),
        Matrix3::from_fn(|r, c| v2[3 * r + c]),
    ))
}

/// Fundamental matrices from exactly seven correspondences (1 or 3 solutions).
pub fn fundamental_seven_point(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Vec<Matrix3<f64>> {
    let mut out = Vec::with_capacity(3);
    fundamental_seven_point_into(x1, x2, &mut out);
    out
}

/// [`fundamental_seven_point`] appending to `out` (no other allocation).
pub fn fundamental_seven_point_into(
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
    out: &mut Vec<Matrix3<f64>>,
) {
    if x1.len() < 7 || x2.len() < 7 {
        return;
    }
    let (c1, s1, t1) = normalization(&x1[..7]);
    let (c2, s2, t2) = normalization(&x2[..7]);
    // Seven constraint rows padded with two zero rows (the SVD wants a square matrix).
    let mut a = SMatrix::<f64, 9, 9>::zeros();
    for i in 0..7 {
        set_epipolar_row(&mut a, i, &((x1[i] - c1) * s1), &((x2[i] - c2) * s2));
    }
    // Two independent members of the null space: by elimination (the same pencil as the SVD's
    // up to rounding, at a fraction of the cost), by the SVD when a pivot is negligible.
    let (f1, f2) = match null_space_7x9(&a) {
        Some(pair) => pair,
        None => {
            let svd = a.svd(false, true);
            let Some(v_t) = svd.v_t else {
                return;
            };
            (matrix_from_row(&v_t, 7), matrix_from_row(&v_t, 8))
        }
    };
    // det(f2 + a (f1 - f2)) is a cubic in a: recover it from four samples.
    let d = |alpha: f64| (f2 + (f1 - f2) * alpha).determinant();
    let (d0, d1, dm1, d2) = (d(0.0), d(1.0), d(-1.0), d(2.0));
    // p(a) = c3 a^3 + c2 a^2 + c1 a + c0.
    let c0 = d0;
    let c2 = (d1 + dm1) / 2.0 - c0;
    let c3 = (d2 - 2.0 * d1 + d0 - 2.0 * c2) / 6.0;
    let c1 = d1 - c0 - c2 - c3;
    for alpha in real_roots(&[c3, c2, c1, c0]) {
        let f = f2 + (f1 - f2) * alpha;
        let f = t2.transpose() * f * t1;
        let norm = f.norm();
        if norm > 0.0 && norm.is_finite() {
            out.push(f / norm);
        }
    }
}

/// Least-squares fundamental matrix from `>= 8` correspondences (Hartley-normalised, rank 2).
pub fn fundamental_eight_point(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Vec<Matrix3<f64>> {
    let n = x1.len().min(x2.len());
    if n < 8 {
        return Vec::new();
    }
    let (c1, s1, t1) = normalization(&x1[..n]);
    let (c2, s2, t2) = normalization(&x2[..n]);
    let mut a = DMatrix::<f64>::zeros(n.max(9), 9);
    for i in 0..n {
        set_epipolar_row(&mut a, i, &((x1[i] - c1) * s1), &((x2[i] - c2) * s2));
    }
    let svd = a.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Vec::new();
    };
    let f = matrix_from_row(&v_t, 8);
    let svd = f.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Vec::new();
    };
    let mut s = svd.singular_values;
    s[2] = 0.0;
    let f = u * Matrix3::from_diagonal(&s) * v_t;
    let f = t2.transpose() * f * t1;
    let norm = f.norm();
    if norm > 0.0 && norm.is_finite() {
        vec![f / norm]
    } else {
        Vec::new()
    }
}
