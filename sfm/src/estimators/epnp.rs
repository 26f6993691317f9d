//! EPnP (Lepetit, Moreno-Noguer, Fua 2009): the camera-frame coordinates of four control points
//! from the null space of a 2n x 12 system, betas by linearisation (N = 1, 2, 3) refined by
//! Gauss-Newton; the pose with the smallest reprojection error wins.

use super::p3p::{absolute_pose_residuals, pose_matrix, rigid_from_correspondences};
use super::ransac::Estimator;
use nalgebra::{
    DMatrix, DVector, Matrix3, Matrix3x4, Matrix4, SMatrix, SVector, Vector2, Vector3, Vector4,
};

type Vector12 = SVector<f64, 12>;

/// Pose `cam_from_world` from `>= 4` correspondences (normalised coordinates).
pub fn epnp(points2d: &[Vector2<f64>], points3d: &[Vector3<f64>]) -> Option<Matrix3x4<f64>> {
    let n = points2d.len().min(points3d.len());
    if n < 4 {
        return None;
    }
    let points3d = &points3d[..n];
    let points2d = &points2d[..n];
    // Control points: the centroid and the principal directions scaled by their spread.
    let centroid = points3d.iter().fold(Vector3::zeros(), |s, p| s + p) / n as f64;
    let mut cov = Matrix3::zeros();
    for p in points3d {
        let d = p - centroid;
        cov += d * d.transpose();
    }
    let eig = cov.symmetric_eigen();
    let mut control = [centroid; 4];
    for k in 0..3 {
        let spread = (eig.eigenvalues[k].max(0.0) / n as f64).sqrt().max(1e-9);
        control[k + 1] = centroid + eig.eigenvectors.column(k) * spread;
    }
    let basis = Matrix3::from_columns(&[
        control[1] - control[0],
        control[2] - control[0],
        control[3] - control[0],
    ]);
    let basis_inv = basis.try_inverse()?;
    let alphas: Vec<Vector4<f64>> = points3d
        .iter()
        .map(|p| {
            let a = basis_inv * (p - control[0]);
            Vector4::new(1.0 - a.x - a.y - a.z, a.x, a.y, a.z)
        })
        .collect();
    // M^T M of the 2n x 12 system in the control points' camera coordinates.
    let mut mtm = SMatrix::<f64, 12, 12>::zeros();
    for (alpha, x) in alphas.iter().zip(points2d) {
        let mut r1 = Vector12::zeros();
        let mut r2 = Vector12::zeros();
        for j in 0..4 {
            r1[3 * j] = alpha[j];
            r1[3 * j + 2] = -alpha[j] * x.x;
            r2[3 * j + 1] = alpha[j];
            r2[3 * j + 2] = -alpha[j] * x.y;
        }
        mtm += r1 * r1.transpose() + r2 * r2.transpose();
    }
    let eig = mtm.symmetric_eigen();
    let mut order: Vec<usize> = (0..12).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    // v[k]: the k-th smallest eigenvector.
    let v: Vec<Vector12> = order[..4]
        .iter()
        .map(|&i| eig.eigenvectors.column(i).into_owned())
        .collect();
    let pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
    let mut l = SMatrix::<f64, 6, 10>::zeros();
    let mut rho = SVector::<f64, 6>::zeros();
    for (row, &(a, b)) in pairs.iter().enumerate() {
        let dv: Vec<Vector3<f64>> = v
            .iter()
            .map(|vk| {
                Vector3::new(
                    vk[3 * a] - vk[3 * b],
                    vk[3 * a + 1] - vk[3 * b + 1],
                    vk[3 * a + 2] - vk[3 * b + 2],
                )
            })
            .collect();
        // Order: b11 b12 b22 b13 b23 b33 b14 b24 b34 b44.
        let entries = [
            dv[0].dot(&dv[0]),
            2.0 * dv[0].dot(&dv[1]),
            dv[1].dot(&dv[1]),
            2.0 * dv[0].dot(&dv[2]),
            2.0 * dv[1].dot(&dv[2]),
            dv[2].dot(&dv[2]),
            2.0 * dv[0].dot(&dv[3]),
            2.0 * dv[1].dot(&dv[3]),
            2.0 * dv[2].dot(&dv[3]),
            dv[3].dot(&dv[3]),
        ];
        for (c, e) in entries.iter().enumerate() {
            l[(row, c)] = *e;
        }
        rho[row] = (control[a] - control[b]).norm_squared();
    }
    let mut best: Option<(f64, Matrix3x4<f64>)> = None;
    let mut residuals = Vec::new();
    for approx in 1..=3 {
        let Some(mut betas) = initial_betas(&l, &rho, approx) else {
            continue;
        };
        gauss_newton_betas(&l, &rho, &mut betas);
        let Some(pose) = pose_from_betas(&v, &betas, &alphas, points3d) else {
            continue;
        };
        absolute_pose_residuals(points2d, points3d, &pose, &mut residuals);
        let error: f64 = residuals.iter().map(|r| r.min(1e10)).sum();
        if best.as_ref().is_none_or(|(e, _)| error < *e) {
            best = Some((error, pose));
        }
    }
    best.map(|(_, p)| p)
}

fn least_squares(a: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    let svd = a.clone().svd(true, true);
    svd.solve(b, 1e-12).ok()
}

fn initial_betas(
    l: &SMatrix<f64, 6, 10>,
    rho: &SVector<f64, 6>,
    approx: usize,
) -> Option<Vector4<f64>> {
    let columns: &[usize] = match approx {
        1 => &[0, 1, 3, 6],
        2 => &[0, 1, 2],
        _ => &[0, 1, 2, 3, 4],
    };
    let mut a = DMatrix::<f64>::zeros(6, columns.len());
    for (j, &c) in columns.iter().enumerate() {
        for i in 0..6 {
            a[(i, j)] = l[(i, c)];
        }
    }
    let b = DVector::from_iterator(6, rho.iter().copied());
    let x = least_squares(&a, &b)?;
    let mut betas = Vector4::zeros();
    match approx {
        1 => {
            // x = [b11, b12, b13, b14].
            let b1 = x[0].abs().sqrt();
            if b1 < 1e-12 {
                return None;
            }
            let sign = if x[0] < 0.0 { -1.0 } else { 1.0 };
            betas = Vector4::new(b1, sign * x[1] / b1, sign * x[2] / b1, sign * x[3] / b1);
        }
        _ => {
            // x = [b11, b12, b22, (b13, b23)].
            let (b1, b2) = if x[0] < 0.0 {
                (
                    (-x[0]).sqrt(),
                    if x[2] < 0.0 { (-x[2]).sqrt() } else { 0.0 },
                )
            } else {
                (x[0].sqrt(), if x[2] > 0.0 { x[2].sqrt() } else { 0.0 })
            };
            let b1 = if x[1] < 0.0 { -b1 } else { b1 };
            betas[0] = b1;
            betas[1] = b2;
            if approx == 3 && b1.abs() > 1e-12 {
                betas[2] = x[3] / b1;
            }
        }
    }
    betas.iter().all(|b| b.is_finite()).then_some(betas)
}

fn beta_products(b: &Vector4<f64>) -> SVector<f64, 10> {
    SVector::<f64, 10>::from_column_slice(&[
        b[0] * b[0],
        b[0] * b[1],
        b[1] * b[1],
        b[0] * b[2],
        b[1] * b[2],
        b[2] * b[2],
        b[0] * b[3],
        b[1] * b[3],
        b[2] * b[3],
        b[3] * b[3],
    ])
}

fn gauss_newton_betas(l: &SMatrix<f64, 6, 10>, rho: &SVector<f64, 6>, betas: &mut Vector4<f64>) {
    for _ in 0..5 {
        let b = *betas;
        let mut jac = SMatrix::<f64, 6, 4>::zeros();
        let mut r = SVector::<f64, 6>::zeros();
        for i in 0..6 {
            let li = l.row(i);
            r[i] = (li * beta_products(&b))[0] - rho[i];
            jac[(i, 0)] = 2.0 * li[0] * b[0] + li[1] * b[1] + li[3] * b[2] + li[6] * b[3];
            jac[(i, 1)] = li[1] * b[0] + 2.0 * li[2] * b[1] + li[4] * b[2] + li[7] * b[3];
            jac[(i, 2)] = li[3] * b[0] + li[4] * b[1] + 2.0 * li[5] * b[2] + li[8] * b[3];
            jac[(i, 3)] = li[6] * b[0] + li[7] * b[1] + li[8] * b[2] + 2.0 * li[9] * b[3];
        }
        let jtj: Matrix4<f64> = jac.transpose() * jac;
        let jtr: Vector4<f64> = jac.transpose() * r;
        let Some(step) = (jtj + Matrix4::identity() * 1e-12).lu().solve(&jtr) else {
            return;
        };
        *betas -= step;
    }
}

fn pose_from_betas(
    v: &[Vector12],
    betas: &Vector4<f64>,
    alphas: &[Vector4<f64>],
    points3d: &[Vector3<f64>],
) -> Option<Matrix3x4<f64>> {
    let mut control = Vector12::zeros();
    for k in 0..4 {
        control += v[k] * betas[k];
    }
    let point = |alpha: &Vector4<f64>| -> Vector3<f64> {
        let mut p = Vector3::zeros();
        for j in 0..4 {
            p += Vector3::new(control[3 * j], control[3 * j + 1], control[3 * j + 2]) * alpha[j];
        }
        p
    };
    let mut cam: Vec<Vector3<f64>> = alphas.iter().map(point).collect();
    // The null-space solution has an arbitrary sign: points must be in front of the camera.
    let mean_z = cam.iter().map(|p| p.z).sum::<f64>();
    if mean_z < 0.0 {
        for p in &mut cam {
            *p = -*p;
        }
    }
    let (r, t) = rigid_from_correspondences(points3d, &cam)?;
    Some(pose_matrix(&r, &t))
}

/// EPnP as a RANSAC estimator (the local estimator for P3P in LO-RANSAC).
#[derive(Debug, Clone, Copy, Default)]
pub struct EpnpEstimator;

impl Estimator for EpnpEstimator {
    type X = Vector2<f64>;
    type Y = Vector3<f64>;
    type Model = Matrix3x4<f64>;
    fn min_samples(&self) -> usize {
        4
    }
    fn estimate(&self, x: &[Self::X], y: &[Self::Y], models: &mut Vec<Self::Model>) {
        models.extend(epnp(x, y));
    }
    fn residuals(&self, x: &[Self::X], y: &[Self::Y], m: &Self::Model, r: &mut Vec<f64>) {
        absolute_pose_residuals(x, y, m, r);
    }
}
