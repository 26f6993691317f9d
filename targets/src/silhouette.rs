//! Silhouettes by projecting the mesh's triangles: the pixel centres covered by any triangle,
//! the same coverage rule as the first-hit ray caster (a mask ignores depth order), but without
//! casting a ray per pixel. The registration evaluates thousands of candidate cameras, and this
//! is what makes a thorough search affordable.

use nalgebra::Point3;
use rayon::prelude::*;

use crate::camera::HsiCamera;
use crate::labels::Mask;

/// Pinhole coverage mask of `positions` / `faces` seen by `camera`; `None` when the camera is
/// not a plain pinhole or a vertex lies at or behind the camera plane (the caller then falls
/// back to ray casting).
pub fn project_silhouette(
    positions: &[Point3<f64>],
    faces: &[[u32; 3]],
    camera: &HsiCamera,
) -> Option<Mask> {
    if camera.camera.model != sherd_geometry::CameraModelId::Pinhole {
        return None;
    }
    let (w, h) = (camera.width() as usize, camera.height() as usize);
    let p = &camera.camera.params;
    let (fx, fy, cx, cy) = (p[0], p[1], p[2], p[3]);
    let pose = &camera.cam_from_world;
    let rot = pose.rotation.to_rotation_matrix();
    let mut uv: Vec<[f64; 2]> = Vec::with_capacity(positions.len());
    for q in positions {
        let c = rot * q.coords + pose.translation;
        if c.z.is_nan() || c.z <= 1e-9 {
            return None;
        }
        uv.push([fx * c.x / c.z + cx, fy * c.y / c.z + cy]);
    }
    // Rows in a few parallel bands (each band tests every triangle's rows against its own).
    let band = h.div_ceil(2 * rayon::current_num_threads()).max(16);
    let mut data = vec![false; w * h];
    data.par_chunks_mut(band * w)
        .enumerate()
        .for_each(|(bi, chunk)| {
            let r0 = bi * band;
            let r1 = r0 + chunk.len() / w;
            for f in faces {
                let [a, b, c] = f.map(|i| uv.get(i as usize).copied());
                if let (Some(a), Some(b), Some(c)) = (a, b, c) {
                    fill_triangle(chunk, w, r0, r1, a, b, c);
                }
            }
        });
    Some(Mask {
        width: w,
        height: h,
        data,
    })
}

/// Sets the pixels of rows `r0..r1` (chunk-relative) whose centres lie in the triangle
/// (edges included).
fn fill_triangle(
    chunk: &mut [bool],
    w: usize,
    r0: usize,
    r1: usize,
    a: [f64; 2],
    b: [f64; 2],
    c: [f64; 2],
) {
    let vmin = a[1].min(b[1]).min(c[1]);
    let vmax = a[1].max(b[1]).max(c[1]);
    // Rows whose centre r + 0.5 lies in [vmin, vmax].
    let rlo = (vmin - 0.5).ceil().max(r0 as f64);
    let rhi = (vmax - 0.5).floor().min(r1 as f64 - 1.0);
    if rlo > rhi || rlo.is_nan() || rhi.is_nan() {
        return;
    }
    let umin = a[0].min(b[0]).min(c[0]);
    let umax = a[0].max(b[0]).max(c[0]);
    let clo = (umin - 0.5).ceil().max(0.0);
    let chi = (umax - 0.5).floor().min(w as f64 - 1.0);
    if clo > chi || clo.is_nan() || chi.is_nan() {
        return;
    }
    let area = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]);
    if area == 0.0 || !area.is_finite() {
        return;
    }
    let s = area.signum();
    let edge = |p: [f64; 2], q: [f64; 2], x: f64, y: f64| {
        s * ((q[0] - p[0]) * (y - p[1]) - (q[1] - p[1]) * (x - p[0]))
    };
    for r in rlo as usize..=rhi as usize {
        let y = r as f64 + 0.5;
        // The covered span of this row: intersect the three half-planes along the row.
        let (mut lo, mut hi) = (clo, chi);
        for (p, q) in [(a, b), (b, c), (c, a)] {
            // edge(x) = s((q - p) x (row point - p)) is linear in x: e0 + k x.
            let k = -s * (q[1] - p[1]);
            let e0 = s * ((q[0] - p[0]) * (y - p[1]) + (q[1] - p[1]) * p[0]);
            if k == 0.0 {
                if e0 < 0.0 {
                    lo = f64::INFINITY;
                }
                continue;
            }
            // Pixel centres x = col + 0.5 with e0 + k x >= 0.
            let x0 = -e0 / k;
            if k > 0.0 {
                lo = lo.max((x0 - 0.5).ceil());
            } else {
                hi = hi.min((x0 - 0.5).floor());
            }
        }
        if lo > hi {
            continue;
        }
        let row = (r - r0) * w;
        for col in lo as usize..=hi as usize {
            // Guard the rounding of the span ends.
            let x = col as f64 + 0.5;
            if edge(a, b, x, y) >= 0.0 && edge(b, c, x, y) >= 0.0 && edge(c, a, x, y) >= 0.0 {
                chunk[row + col] = true;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::facebuffer::ray_caster;
    use nalgebra::{UnitQuaternion, Vector3};
    use sherd_geometry::Rigid3;

    #[test]
    fn projected_coverage_matches_the_ray_caster() {
        // A bumpy open sheet with overlapping folds seen obliquely.
        let n = 30;
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let (u, v) = (
                    i as f64 / (n - 1) as f64 - 0.5,
                    j as f64 / (n - 1) as f64 - 0.5,
                );
                pos.push(Point3::new(
                    8.0 * u,
                    6.0 * v + 2.0 * (3.0 * u).sin(),
                    1.5 * (5.0 * v).cos() * u,
                ));
            }
        }
        let mut faces = Vec::new();
        for i in 0..n - 1 {
            for j in 0..n - 1 {
                let a = (i * n + j) as u32;
                faces.push([a, a + 1, a + n as u32 + 1]);
                faces.push([a, a + n as u32 + 1, a + n as u32]);
            }
        }
        let cam = HsiCamera::pinhole(
            97,
            83,
            [120.0, 125.0],
            [50.0, 40.0],
            Rigid3 {
                rotation: UnitQuaternion::from_euler_angles(0.5, -0.3, 0.2),
                translation: Vector3::new(0.3, -0.2, 20.0),
            },
        );
        let projected = project_silhouette(&pos, &faces, &cam).unwrap();
        let caster = ray_caster(&pos, &faces).unwrap();
        let cast = caster.mask(&cam.view().unwrap(), 0);
        let differ = projected
            .data
            .iter()
            .zip(&cast.data)
            .filter(|(a, b)| **a != (**b != 0))
            .count();
        let covered = projected.data.iter().filter(|&&b| b).count();
        assert!(covered > 1000, "{covered}");
        // Only pixel centres on a triangle edge may be decided differently.
        assert!(differ <= 2, "{differ} of {covered} pixels differ");
    }
}
