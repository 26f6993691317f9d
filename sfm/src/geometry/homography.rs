//! Homography by the normalised DLT (`x2 ~ H x1`) and its transfer residual.
//!
//! The minimal case (four correspondences) works on fixed-size matrices and allocates nothing.

use super::elimination::null_vectors;
use super::normalize::normalization;
use nalgebra::{DMatrix, Dim, Matrix, Matrix3, SMatrix, StorageMut, Vector2};

fn set_rows<R: Dim, C: Dim, S: StorageMut<f64, R, C>>(
    a: &mut Matrix<f64, R, C, S>,
    i: usize,
    p: &Vector2<f64>,
    q: &Vector2<f64>,
) {
    let (x, y) = (p.x, p.y);
    let (u, v) = (q.x, q.y);
    let r = 2 * i;
    a.row_mut(r)
        .copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
    a.row_mut(r + 1)
        .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]);
}

/// The null vector of the 8x9 minimal DLT system scaled to `h[8] = 1`, by Gaussian elimination
/// with partial pivoting (a fraction of the cost of the SVD, the same vector up to rounding
/// when the sample is non-degenerate). `None` when a pivot is negligible: then `h[8]` is about
/// zero or the sample is degenerate, and the caller falls back to the SVD.
pub(crate) fn null_vector_8x9(a: &SMatrix<f64, 8, 9>) -> Option<[f64; 9]> {
    null_vectors::<8, 8, 1>(a, [8]).map(|[h]| h)
}

/// Least-squares homography from `>= 4` correspondences.
pub fn homography_dlt(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = x1.len().min(x2.len());
    if n < 4 {
        return None;
    }
    let (c1, s1, t1) = normalization(&x1[..n]);
    let (c2, s2, t2) = normalization(&x2[..n]);
    let h = if n == 4 {
        let mut a = SMatrix::<f64, 8, 9>::zeros();
        for i in 0..n {
            set_rows(&mut a, i, &((x1[i] - c1) * s1), &((x2[i] - c2) * s2));
        }
        match null_vector_8x9(&a) {
            Some(h) => Matrix3::from_fn(|r, c| h[3 * r + c]),
            None => {
                // Near-singular elimination (h33 ~ 0 or a degenerate sample): the SVD's
                // least-squares null vector, with a zero row to make the matrix square.
                let a = a.insert_row(8, 0.0);
                let v_t = a.svd(false, true).v_t?;
                Matrix3::from_fn(|r, c| v_t[(8, 3 * r + c)])
            }
        }
    } else {
        let mut a = DMatrix::<f64>::zeros((2 * n).max(9), 9);
        for i in 0..n {
            set_rows(&mut a, i, &((x1[i] - c1) * s1), &((x2[i] - c2) * s2));
        }
        let v_t = a.svd(false, true).v_t?;
        Matrix3::from_fn(|r, c| v_t[(8, 3 * r + c)])
    };
    let t2_inv = t2.try_inverse()?;
    let h = t2_inv * h * t1;
    let scale = h[(2, 2)];
    let h = if scale.abs() > 1e-12 {
        h / scale
    } else {
        h / h.norm()
    };
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// Squared transfer error `|x2 - H x1|^2` (in the coordinates of the points).
#[inline]
pub fn transfer_error_squared(h: &Matrix3<f64>, x1: &Vector2<f64>, x2: &Vector2<f64>) -> f64 {
    let p = h * x1.push(1.0);
    if p.z.abs() < 1e-300 {
        return f64::MAX;
    }
    let d = Vector2::new(p.x / p.z, p.y / p.z) - x2;
    d.norm_squared()
}
