//! Fundamental matrix: seven-point and normalised eight-point solvers (`x2^T F x1 = 0`).

use super::normalize::normalize_points;
use super::poly::real_roots;
use nalgebra::{DMatrix, Matrix3, Vector2};

fn epipolar_rows(x1: &[Vector2<f64>], x2: &[Vector2<f64>], rows: usize) -> DMatrix<f64> {
    let mut a = DMatrix::<f64>::zeros(rows.max(x1.len()), 9);
    for (i, (p, q)) in x1.iter().zip(x2).enumerate() {
        let (p, q) = (p.push(1.0), q.push(1.0));
        for r in 0..3 {
            for c in 0..3 {
                a[(i, 3 * r + c)] = q[r] * p[c];
            }
        }
    }
    a
}

fn matrix_from_row(v: &[f64]) -> Matrix3<f64> {
    Matrix3::from_row_slice(v)
}

/// Fundamental matrices from exactly seven correspondences (1 or 3 solutions).
pub fn fundamental_seven_point(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Vec<Matrix3<f64>> {
    if x1.len() < 7 || x2.len() < 7 {
        return Vec::new();
    }
    let (n1, t1) = normalize_points(&x1[..7]);
    let (n2, t2) = normalize_points(&x2[..7]);
    let a = epipolar_rows(&n1, &n2, 9);
    let svd = a.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Vec::new();
    };
    let f1 = matrix_from_row(&v_t.row(7).iter().copied().collect::<Vec<_>>());
    let f2 = matrix_from_row(&v_t.row(8).iter().copied().collect::<Vec<_>>());
    // det(f2 + a (f1 - f2)) is a cubic in a: recover it from four samples.
    let d = |alpha: f64| (f2 + (f1 - f2) * alpha).determinant();
    let (d0, d1, dm1, d2) = (d(0.0), d(1.0), d(-1.0), d(2.0));
    // p(a) = c3 a^3 + c2 a^2 + c1 a + c0.
    let c0 = d0;
    let c2 = (d1 + dm1) / 2.0 - c0;
    let c3 = (d2 - 2.0 * d1 + d0 - 2.0 * c2) / 6.0;
    let c1 = d1 - c0 - c2 - c3;
    let mut out = Vec::new();
    for alpha in real_roots(&[c3, c2, c1, c0]) {
        let f = f2 + (f1 - f2) * alpha;
        let f = t2.transpose() * f * t1;
        let norm = f.norm();
        if norm > 0.0 && norm.is_finite() {
            out.push(f / norm);
        }
    }
    out
}

/// Least-squares fundamental matrix from `>= 8` correspondences (Hartley-normalised, rank 2).
pub fn fundamental_eight_point(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Vec<Matrix3<f64>> {
    let n = x1.len().min(x2.len());
    if n < 8 {
        return Vec::new();
    }
    let (n1, t1) = normalize_points(&x1[..n]);
    let (n2, t2) = normalize_points(&x2[..n]);
    let a = epipolar_rows(&n1, &n2, 9);
    let svd = a.svd(false, true);
    let Some(v_t) = svd.v_t else {
        return Vec::new();
    };
    let f = matrix_from_row(&v_t.row(8).iter().copied().collect::<Vec<_>>());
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
