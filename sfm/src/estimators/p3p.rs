//! P3P after Grunert (as reviewed by Haralick et al. 1994): distances along the three bearing
//! rays from a quartic, then the pose by absolute orientation. Also the shared reprojection
//! residual of the absolute-pose estimators.

use super::ransac::Estimator;
use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};

/// Absolute orientation (Kabsch): `R, t` minimising `sum |cam_i - (R world_i + t)|^2`.
pub fn rigid_from_correspondences(
    world: &[Vector3<f64>],
    cam: &[Vector3<f64>],
) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let n = world.len().min(cam.len());
    if n < 3 {
        return None;
    }
    let cw = world.iter().fold(Vector3::zeros(), |s, p| s + p) / n as f64;
    let cc = cam.iter().fold(Vector3::zeros(), |s, p| s + p) / n as f64;
    let mut cov = Matrix3::zeros();
    for (w, c) in world.iter().zip(cam) {
        cov += (c - cc) * (w - cw).transpose();
    }
    let svd = cov.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * v_t;
    let t = cc - r * cw;
    (r.iter().all(|v| v.is_finite()) && t.iter().all(|v| v.is_finite())).then_some((r, t))
}

pub(crate) fn pose_matrix(r: &Matrix3<f64>, t: &Vector3<f64>) -> Matrix3x4<f64> {
    let mut p = Matrix3x4::zeros();
    p.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    p.set_column(3, t);
    p
}

fn poly_mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    // Coefficients in increasing powers.
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

fn poly_add(a: &[f64], b: &[f64], scale_b: f64) -> Vec<f64> {
    let mut out = vec![0.0; a.len().max(b.len())];
    for (i, x) in a.iter().enumerate() {
        out[i] += x;
    }
    for (i, y) in b.iter().enumerate() {
        out[i] += scale_b * y;
    }
    out
}

/// All poses `cam_from_world` consistent with three bearing/point pairs (up to four).
pub fn p3p(points2d: &[Vector2<f64>], points3d: &[Vector3<f64>]) -> Vec<Matrix3x4<f64>> {
    if points2d.len() < 3 || points3d.len() < 3 {
        return Vec::new();
    }
    let j: Vec<Vector3<f64>> = points2d[..3]
        .iter()
        .map(|p| p.push(1.0).normalize())
        .collect();
    let p = &points3d[..3];
    let a2 = (p[1] - p[2]).norm_squared();
    let b2 = (p[0] - p[2]).norm_squared();
    let c2 = (p[0] - p[1]).norm_squared();
    if a2 < 1e-20 || b2 < 1e-20 || c2 < 1e-20 {
        return Vec::new();
    }
    let cos_alpha = j[1].dot(&j[2]);
    let cos_beta = j[0].dot(&j[2]);
    let cos_gamma = j[0].dot(&j[1]);
    // With s2 = u s1, s3 = v s1: u = N(v) / D(v), and substituting into
    // 1 + u^2 - 2 u cos(gamma) = c^2/b^2 (1 + v^2 - 2 v cos(beta)) gives a quartic in v.
    let k = (a2 - c2) / b2;
    let num = [1.0 + k, -2.0 * k * cos_beta, k - 1.0];
    let den = [2.0 * cos_gamma, -2.0 * cos_alpha];
    let ring = [1.0, -2.0 * cos_beta, 1.0];
    let d2 = poly_mul(&den, &den);
    let mut quartic = poly_add(&d2, &poly_mul(&num, &num), 1.0);
    quartic = poly_add(&quartic, &poly_mul(&num, &den), -2.0 * cos_gamma);
    quartic = poly_add(&quartic, &poly_mul(&ring, &d2), -c2 / b2);
    let descending: Vec<f64> = quartic.iter().rev().copied().collect();
    let mut out = Vec::new();
    for v in crate::geometry::poly::real_roots(&descending) {
        if v <= 0.0 {
            continue;
        }
        let d = den[0] + den[1] * v;
        if d.abs() < 1e-12 {
            continue;
        }
        let u = (num[0] + num[1] * v + num[2] * v * v) / d;
        if u <= 0.0 {
            continue;
        }
        let ring_v = 1.0 + v * v - 2.0 * v * cos_beta;
        if ring_v <= 0.0 {
            continue;
        }
        let s1 = (b2 / ring_v).sqrt();
        let cam = [j[0] * s1, j[1] * (u * s1), j[2] * (v * s1)];
        if let Some((r, t)) = rigid_from_correspondences(p, &cam) {
            out.push(pose_matrix(&r, &t));
        }
    }
    out
}

/// Squared reprojection errors in normalised coordinates; `f64::MAX` behind the camera.
pub fn absolute_pose_residuals(
    points2d: &[Vector2<f64>],
    points3d: &[Vector3<f64>],
    cam_from_world: &Matrix3x4<f64>,
    residuals: &mut Vec<f64>,
) {
    residuals.clear();
    residuals.extend(points2d.iter().zip(points3d).map(|(x, p)| {
        let q = cam_from_world * p.push(1.0);
        if q.z <= f64::EPSILON {
            f64::MAX
        } else {
            (Vector2::new(q.x / q.z, q.y / q.z) - x).norm_squared()
        }
    }));
}

/// The P3P minimal solver as a RANSAC estimator (X: normalised point, Y: world point).
#[derive(Debug, Clone, Copy, Default)]
pub struct P3pEstimator;

impl Estimator for P3pEstimator {
    type X = Vector2<f64>;
    type Y = Vector3<f64>;
    type Model = Matrix3x4<f64>;
    fn min_samples(&self) -> usize {
        3
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        models.extend(p3p(x, y));
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        absolute_pose_residuals(x, y, m, r);
    }
}
