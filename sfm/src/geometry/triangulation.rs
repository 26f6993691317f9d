//! Triangulation in normalised coordinates: linear (DLT) two- and multi-view, non-linear
//! refinement of the reprojection error, triangulation angle and cheirality.

use nalgebra::{DMatrix, Matrix3, Matrix3x4, Matrix4, Point3, Vector2, Vector3};
use sherd_geometry::Rigid3;

/// `[R | t]` of a pose (a projection matrix in normalised coordinates).
pub fn projection_matrix(cam_from_world: &Rigid3) -> Matrix3x4<f64> {
    let r = cam_from_world.rotation.to_rotation_matrix().into_inner();
    let mut p = Matrix3x4::zeros();
    p.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    p.set_column(3, &cam_from_world.translation);
    p
}

/// Linear two-view triangulation; `None` for a point at infinity.
pub fn triangulate_two_view(
    cam1_from_world: &Matrix3x4<f64>,
    cam2_from_world: &Matrix3x4<f64>,
    x1: &Vector2<f64>,
    x2: &Vector2<f64>,
) -> Option<Vector3<f64>> {
    let mut a = Matrix4::zeros();
    a.set_row(0, &(cam1_from_world.row(2) * x1.x - cam1_from_world.row(0)));
    a.set_row(1, &(cam1_from_world.row(2) * x1.y - cam1_from_world.row(1)));
    a.set_row(2, &(cam2_from_world.row(2) * x2.x - cam2_from_world.row(0)));
    a.set_row(3, &(cam2_from_world.row(2) * x2.y - cam2_from_world.row(1)));
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    dehomogenize(&[v_t[(3, 0)], v_t[(3, 1)], v_t[(3, 2)], v_t[(3, 3)]])
}

fn dehomogenize(h: &[f64; 4]) -> Option<Vector3<f64>> {
    if h[3].abs() < 1e-14 * (h[0].abs() + h[1].abs() + h[2].abs()).max(1e-300) {
        return None;
    }
    let p = Vector3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// Linear multi-view triangulation (DLT over all views).
pub fn triangulate_multi_view(
    cams_from_world: &[Matrix3x4<f64>],
    points: &[Vector2<f64>],
) -> Option<Vector3<f64>> {
    let n = cams_from_world.len().min(points.len());
    if n < 2 {
        return None;
    }
    let mut a = DMatrix::<f64>::zeros((2 * n).max(4), 4);
    for i in 0..n {
        let p = &cams_from_world[i];
        let x = &points[i];
        a.set_row(2 * i, &(p.row(2) * x.x - p.row(0)));
        a.set_row(2 * i + 1, &(p.row(2) * x.y - p.row(1)));
    }
    let svd = a.svd(false, true);
    let v_t = svd.v_t?;
    let last = v_t.nrows() - 1;
    dehomogenize(&[
        v_t[(last, 0)],
        v_t[(last, 1)],
        v_t[(last, 2)],
        v_t[(last, 3)],
    ])
}

/// Depth of a point in a camera (`z` of the point in the camera frame).
pub fn depth(cam_from_world: &Matrix3x4<f64>, point_in_world: &Vector3<f64>) -> f64 {
    (cam_from_world.row(2) * point_in_world.push(1.0))[0]
}

/// Squared reprojection error in normalised coordinates; `f64::MAX` behind the camera.
pub fn reprojection_error_squared(
    cam_from_world: &Matrix3x4<f64>,
    x: &Vector2<f64>,
    point_in_world: &Vector3<f64>,
) -> f64 {
    let p = cam_from_world * point_in_world.push(1.0);
    if p.z <= f64::EPSILON {
        return f64::MAX;
    }
    (Vector2::new(p.x / p.z, p.y / p.z) - x).norm_squared()
}

/// Gauss-Newton refinement of a point's reprojection error over all views (a few iterations;
/// returns the input if a step would not decrease the error).
pub fn refine_point(
    cams_from_world: &[Matrix3x4<f64>],
    points: &[Vector2<f64>],
    initial: &Vector3<f64>,
    max_iterations: usize,
) -> Vector3<f64> {
    let cost = |x: &Vector3<f64>| -> f64 {
        cams_from_world
            .iter()
            .zip(points)
            .map(|(p, o)| reprojection_error_squared(p, o, x))
            .sum()
    };
    let mut x = *initial;
    let mut current = cost(&x);
    for _ in 0..max_iterations {
        let mut h = Matrix3::<f64>::zeros();
        let mut g = Vector3::<f64>::zeros();
        for (p, o) in cams_from_world.iter().zip(points) {
            let q = p * x.push(1.0);
            if q.z <= f64::EPSILON {
                continue;
            }
            let inv_z = 1.0 / q.z;
            let r = Vector2::new(q.x * inv_z - o.x, q.y * inv_z - o.y);
            let m = p.fixed_view::<3, 3>(0, 0);
            // d(q.xy / q.z)/dX = (row0 - u row2) / z, (row1 - v row2) / z.
            let j0 = (m.row(0) - m.row(2) * (q.x * inv_z)) * inv_z;
            let j1 = (m.row(1) - m.row(2) * (q.y * inv_z)) * inv_z;
            h += j0.transpose() * j0 + j1.transpose() * j1;
            g += j0.transpose() * r.x + j1.transpose() * r.y;
        }
        let Some(step) = h.cholesky().map(|c| c.solve(&g)) else {
            break;
        };
        let candidate = x - step;
        let next = cost(&candidate);
        if next.is_nan() || next >= current {
            break;
        }
        let converged = step.norm() < 1e-12 * (1.0 + x.norm());
        x = candidate;
        current = next;
        if converged {
            break;
        }
    }
    x
}

/// Angle (radians) between the rays from two camera centres to a point.
pub fn triangulation_angle(
    center1: &Vector3<f64>,
    center2: &Vector3<f64>,
    point_in_world: &Vector3<f64>,
) -> f64 {
    let a = center1 - point_in_world;
    let b = center2 - point_in_world;
    let denom = a.norm() * b.norm();
    if denom <= 0.0 {
        return 0.0;
    }
    (a.dot(&b) / denom).clamp(-1.0, 1.0).acos()
}

/// Whether some pair of camera `centres` sees `point` at least `min_angle` (radians) apart:
/// the maximum [`triangulation_angle`] over all pairs against the threshold, without an acos
/// per pair and ending at the first pair that passes.
pub fn some_pair_at_least(centres: &[Vector3<f64>], point: &Vector3<f64>, min_angle: f64) -> bool {
    let rays: Vec<Vector3<f64>> = centres
        .iter()
        .filter_map(|c| (c - point).try_normalize(0.0))
        .collect();
    let max_cos = min_angle.cos();
    (0..rays.len()).any(|a| (a + 1..rays.len()).any(|b| rays[a].dot(&rays[b]) <= max_cos))
}

/// Camera centre of a pose, in world coordinates.
pub fn camera_center(cam_from_world: &Rigid3) -> Vector3<f64> {
    cam_from_world
        .inverse()
        .transform_point(&Point3::origin())
        .coords
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pair_test_agrees_with_the_maximum_angle() {
        let mut state = 7u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let point = Vector3::new(0.1, -0.2, 0.3);
        for trial in 0..2000 {
            let n = 2 + trial % 6;
            let spread = 0.02 * (1 + trial % 10) as f64;
            let centres: Vec<Vector3<f64>> = (0..n)
                .map(|_| Vector3::new(spread * next(), spread * next(), 1.0 + spread * next()))
                .collect();
            let mut max_angle = 0.0f64;
            for a in 0..n {
                for b in a + 1..n {
                    max_angle =
                        max_angle.max(triangulation_angle(&centres[a], &centres[b], &point));
                }
            }
            let min_angle = 1.5f64.to_radians();
            // Away from the threshold itself, where rounding may decide either way.
            if (max_angle - min_angle).abs() > 1e-9 {
                assert_eq!(
                    some_pair_at_least(&centres, &point, min_angle),
                    max_angle >= min_angle,
                    "trial {trial}: max angle {max_angle}"
                );
            }
        }
    }
}
