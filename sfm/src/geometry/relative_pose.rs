//! Relative pose from an essential matrix or a homography, disambiguated by cheirality.

use super::essential::cross_matrix;
use super::triangulation::{depth, projection_matrix, triangulate_two_view};
use nalgebra::{Matrix3, Matrix3x4, Rotation3, UnitQuaternion, Vector2, Vector3};
use sherd_geometry::Rigid3;

/// The four pose candidates of an essential matrix: rotations `R1`, `R2` and the unit baseline
/// `t` (candidates are `(R1, t), (R2, t), (R1, -t), (R2, -t)`).
pub fn decompose_essential(e: &Matrix3<f64>) -> Option<(Matrix3<f64>, Matrix3<f64>, Vector3<f64>)> {
    let svd = e.svd(true, true);
    let mut u = svd.u?;
    let mut v_t = svd.v_t?;
    if u.determinant() < 0.0 {
        u = -u;
    }
    if v_t.determinant() < 0.0 {
        v_t = -v_t;
    }
    let w = Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let r1 = u * w * v_t;
    let r2 = u * w.transpose() * v_t;
    let t = u.column(2).normalize();
    Some((r1, r2, t))
}

/// Result of a relative pose estimation: `cam2_from_cam1` (unit baseline for E) and the
/// points (in camera 1) of the correspondences that passed the cheirality test.
#[derive(Debug, Clone)]
pub struct RelativePose {
    /// The relative pose.
    pub cam2_from_cam1: Rigid3,
    /// Triangulated points in camera 1's frame.
    pub points_in_cam1: Vec<Vector3<f64>>,
    /// Indices (into the input correspondences) of `points_in_cam1`.
    pub point_indices: Vec<usize>,
}

fn rigid_from(r: &Matrix3<f64>, t: &Vector3<f64>) -> Rigid3 {
    Rigid3 {
        rotation: UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r)),
        translation: *t,
    }
}

/// Triangulates all correspondences for one candidate pose and keeps those in front of both
/// cameras (and not too far: COLMAP's `max_depth` guard against points near infinity).
fn cheirality(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) -> (Vec<Vector3<f64>>, Vec<usize>) {
    let p1 = Matrix3x4::identity();
    let mut p2 = Matrix3x4::zeros();
    p2.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    p2.set_column(3, t);
    let max_depth = 1000.0 * t.norm().max(1e-12);
    let mut points = Vec::new();
    let mut indices = Vec::new();
    for (i, (a, b)) in x1.iter().zip(x2).enumerate() {
        let Some(x) = triangulate_two_view(&p1, &p2, a, b) else {
            continue;
        };
        let d1 = depth(&p1, &x);
        let d2 = depth(&p2, &x);
        if d1 > f64::EPSILON && d2 > f64::EPSILON && d1 < max_depth && d2 < max_depth {
            points.push(x);
            indices.push(i);
        }
    }
    (points, indices)
}

/// Relative pose of an essential matrix: the candidate with the most points in front of both
/// cameras. `None` if no candidate has any.
pub fn pose_from_essential(
    e: &Matrix3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) -> Option<RelativePose> {
    let (r1, r2, t) = decompose_essential(e)?;
    let candidates = [(r1, t), (r2, t), (r1, -t), (r2, -t)];
    let mut best: Option<RelativePose> = None;
    for (r, t) in candidates.iter() {
        let (points, indices) = cheirality(r, t, x1, x2);
        if points.is_empty() {
            continue;
        }
        if best
            .as_ref()
            .is_none_or(|b| points.len() > b.points_in_cam1.len())
        {
            best = Some(RelativePose {
                cam2_from_cam1: rigid_from(r, t),
                points_in_cam1: points,
                point_indices: indices,
            });
        }
    }
    best
}

/// Decomposes a homography between normalised coordinates (`x2 ~ H x1`, i.e. `H = R + t n^T / d`
/// for the plane `n^T X1 = d`) into up to four `(R, t / d, n)` candidates, following Ma, Soatto,
/// Košecká and Sastry, "An Invitation to 3-D Vision", section 5.3.
pub fn decompose_homography(h: &Matrix3<f64>) -> Vec<(Matrix3<f64>, Vector3<f64>, Vector3<f64>)> {
    let svd = h.svd(false, false);
    let mut sv = svd.singular_values.as_slice().to_vec();
    sv.sort_by(|a, b| b.total_cmp(a));
    if sv[1] <= 0.0 {
        return Vec::new();
    }
    let h = h / sv[1];
    let hth = h.transpose() * h;
    let eig = hth.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let s1 = eig.eigenvalues[order[0]];
    let s3 = eig.eigenvalues[order[2]];
    let mut v1: Vector3<f64> = eig.eigenvectors.column(order[0]).into();
    let v2: Vector3<f64> = eig.eigenvectors.column(order[1]).into();
    let v3: Vector3<f64> = eig.eigenvectors.column(order[2]).into();
    // Keep V a rotation so that the constructed frames are right-handed.
    if v1.cross(&v2).dot(&v3) < 0.0 {
        v1 = -v1;
    }
    // COLMAP's test for a rotation: H^T H close to the identity (infinity norm below 1e-3).
    let deviation = (hth - Matrix3::identity()).abs().max();
    if deviation < 1e-3 {
        // Pure rotation (or a plane at infinity): H itself is the rotation.
        let svd = h.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Vec::new();
        };
        let mut r = u * v_t;
        if r.determinant() < 0.0 {
            r = -r;
        }
        return vec![(r, Vector3::zeros(), Vector3::z())];
    }
    let a = (1.0 - s3).max(0.0).sqrt();
    let b = (s1 - 1.0).max(0.0).sqrt();
    let denom = (s1 - s3).sqrt();
    let u1 = (v1 * a + v3 * b) / denom;
    let u2 = (v1 * a - v3 * b) / denom;
    let mut out = Vec::with_capacity(4);
    for u in [u1, u2] {
        let frame_u = Matrix3::from_columns(&[v2, u, cross_matrix(&v2) * u]);
        let hv2 = h * v2;
        let hu = h * u;
        let frame_w = Matrix3::from_columns(&[hv2, hu, cross_matrix(&hv2) * hu]);
        let r = frame_w * frame_u.transpose();
        let n = cross_matrix(&v2) * u;
        let t = (h - r) * n;
        out.push((r, t, n));
        out.push((r, -t, -n));
    }
    out
}

/// Relative pose from a homography between normalised coordinates: the candidate with the
/// most points in front of both cameras. The baseline is `t / d` (zero for a pure rotation).
pub fn pose_from_homography(
    h: &Matrix3<f64>,
    x1: &[Vector2<f64>],
    x2: &[Vector2<f64>],
) -> Option<RelativePose> {
    // H is defined up to sign: choose the sign under which points have positive depth ratio.
    let positive = x1
        .iter()
        .zip(x2)
        .filter(|(a, b)| b.push(1.0).dot(&(h * a.push(1.0))) > 0.0)
        .count();
    let h = if 2 * positive >= x1.len() { *h } else { -h };
    let mut best: Option<RelativePose> = None;
    for (r, t, n) in decompose_homography(&h) {
        if t.norm() == 0.0 {
            return Some(RelativePose {
                cam2_from_cam1: rigid_from(&r, &t),
                points_in_cam1: Vec::new(),
                point_indices: Vec::new(),
            });
        }
        // The plane must face camera 1 (n^T e3 > 0 for points in front).
        if n.z <= 0.0 {
            continue;
        }
        let (points, indices) = cheirality(&r, &t, x1, x2);
        if best
            .as_ref()
            .is_none_or(|b| points.len() > b.points_in_cam1.len())
        {
            best = Some(RelativePose {
                cam2_from_cam1: rigid_from(&r, &t),
                points_in_cam1: points,
                point_indices: indices,
            });
        }
    }
    best
}

/// Pose of camera 1 as the world frame and camera 2 as `cam2_from_cam1`: projection matrices.
pub fn projection_pair(cam2_from_cam1: &Rigid3) -> (Matrix3x4<f64>, Matrix3x4<f64>) {
    (Matrix3x4::identity(), projection_matrix(cam2_from_cam1))
}
