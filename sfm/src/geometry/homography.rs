//! Homography by the normalised DLT (`x2 ~ H x1`) and its transfer residual.

use super::normalize::normalize_points;
use nalgebra::{DMatrix, Matrix3, Vector2};

/// Least-squares homography from `>= 4` correspondences.
pub fn homography_dlt(x1: &[Vector2<f64>], x2: &[Vector2<f64>]) -> Option<Matrix3<f64>> {
    let n = x1.len().min(x2.len());
    if n < 4 {
        return None;
    }
    let (n1, t1) = normalize_points(&x1[..n]);
    let (n2, t2) = normalize_points(&x2[..n]);
    let mut a = DMatrix::<f64>::zeros((2 * n).max(9), 9);
    for i in 0..n {
        let (x, y) = (n1[i].x, n1[i].y);
        let (u, v) = (n2[i].x, n2[i].y);
        let r = 2 * i;
        a.row_mut(r)
            .copy_from_slice(&[0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v]);
        a.row_mut(r + 1)
            .copy_from_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u]);
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let h: Vec<f64> = v_t.row(8).iter().copied().collect();
    let h = Matrix3::from_row_slice(&h);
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
pub fn transfer_error_squared(h: &Matrix3<f64>, x1: &Vector2<f64>, x2: &Vector2<f64>) -> f64 {
    let p = h * x1.push(1.0);
    if p.z.abs() < 1e-300 {
        return f64::MAX;
    }
    let d = Vector2::new(p.x / p.z, p.y / p.z) - x2;
    d.norm_squared()
}
