//! The face buffer: for every pixel of the HSI image, the first triangle its centre ray hits
//! (no back-face culling, as the reference's ray caster), and the 3D point on it.
//!
//! Produced here by a z-buffer rasteriser sampling pixel centres, which for a distortion-free
//! pinhole gives the same first hit as casting one ray per pixel centre. With distortion the
//! triangle interiors are interpolated in the distorted image (exact at vertices). Any other
//! producer (for example the raster crate's BVH caster) can fill a [`FaceBuffer`] directly.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::camera::HsiCamera;

/// Per-pixel first-hit face ids, row-major, `-1` where the ray misses.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceBuffer {
    pub width: u32,
    pub height: u32,
    pub face: Vec<i32>,
}

/// A surface point seen through a pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub face: u32,
    pub point_in_world: Point3<f64>,
    /// Barycentric weights of the face's three vertices.
    pub bary: [f64; 3],
}

impl FaceBuffer {
    pub fn get(&self, col: u32, row: u32) -> Option<u32> {
        if col >= self.width || row >= self.height {
            return None;
        }
        let f = self.face[(row * self.width + col) as usize];
        (f >= 0).then_some(f as u32)
    }

    /// Faces hit anywhere in the image, as a per-face flag.
    pub fn visible_faces(&self, num_faces: usize) -> Vec<bool> {
        let mut vis = vec![false; num_faces];
        for &f in &self.face {
            if f >= 0 && (f as usize) < num_faces {
                vis[f as usize] = true;
            }
        }
        vis
    }

    /// The 3D point where the ray through the centre of pixel (col, row) meets its face.
    pub fn hit(
        &self,
        camera: &HsiCamera,
        positions: &[Point3<f64>],
        faces: &[[u32; 3]],
        col: u32,
        row: u32,
    ) -> Option<Hit> {
        let f = self.get(col, row)?;
        let [a, b, c] = faces.get(f as usize)?.map(|v| positions[v as usize]);
        let (o, d) = camera.ray_in_world(col as f64 + 0.5, row as f64 + 0.5);
        let (e1, e2) = (b - a, c - a);
        let n = e1.cross(&e2);
        let denom = n.dot(&d);
        let point = if denom.abs() > 1e-15 {
            o + d * (n.dot(&(a - o)) / denom)
        } else {
            Point3::from((a.coords + b.coords + c.coords) / 3.0)
        };
        let bary = barycentric(&point, &a, &b, &c);
        Some(Hit {
            face: f,
            point_in_world: point,
            bary,
        })
    }
}

fn barycentric(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> [f64; 3] {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(&v0), v0.dot(&v1), v1.dot(&v1));
    let (d20, d21) = (v2.dot(&v0), v2.dot(&v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < 1e-30 {
        return [1.0 / 3.0; 3];
    }
    let v = (d11 * d20 - d01 * d21) / den;
    let w = (d00 * d21 - d01 * d20) / den;
    [1.0 - v - w, v, w]
}

/// Rasterises every face into a buffer of the camera's size, keeping the nearest face per pixel
/// centre. Faces with a vertex behind the camera are skipped (the HSI camera sees the artefact
/// from outside).
pub fn rasterize(camera: &HsiCamera, positions: &[Point3<f64>], faces: &[[u32; 3]]) -> FaceBuffer {
    let (w, h) = (camera.width as usize, camera.height as usize);
    // Project once: screen position and camera depth per vertex.
    let projected: Vec<Option<(f64, f64, f64)>> = positions
        .par_iter()
        .map(|p| {
            let pc = camera.cam_from_world.transform_point(p);
            camera.project_in_cam(&pc).map(|(u, v)| (u, v, pc.z))
        })
        .collect();
    // Bands of rows rasterised in parallel, each owning its slice of the buffers.
    let band_rows = 32usize;
    let mut depth = vec![f32::INFINITY; w * h];
    let mut face = vec![-1i32; w * h];
    // Bin faces by band once so that each band only visits its own faces.
    let n_bands = h.div_ceil(band_rows);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); n_bands];
    for (fi, f) in faces.iter().enumerate() {
        let Some(tri) = tri_screen(&projected, f) else {
            continue;
        };
        let (ymin, ymax) = (
            tri.iter().map(|t| t.1).fold(f64::INFINITY, f64::min),
            tri.iter().map(|t| t.1).fold(f64::NEG_INFINITY, f64::max),
        );
        if ymax < 0.0 || ymin > h as f64 {
            continue;
        }
        let b0 = ((ymin - 0.5).max(0.0) as usize / band_rows).min(n_bands - 1);
        let b1 = ((ymax - 0.5).max(0.0) as usize / band_rows).min(n_bands - 1);
        for bin in &mut bins[b0..=b1] {
            bin.push(fi as u32);
        }
    }
    depth
        .par_chunks_mut(band_rows * w)
        .zip(face.par_chunks_mut(band_rows * w))
        .zip(bins.par_iter())
        .enumerate()
        .for_each(|(band, ((depth, face), bin))| {
            let row0 = band * band_rows;
            let rows = depth.len() / w;
            for &fi in bin {
                let Some(tri) = tri_screen(&projected, &faces[fi as usize]) else {
                    continue;
                };
                raster_triangle(&tri, fi as i32, row0, rows, w, depth, face);
            }
        });
    FaceBuffer {
        width: camera.width,
        height: camera.height,
        face,
    }
}

fn tri_screen(projected: &[Option<(f64, f64, f64)>], f: &[u32; 3]) -> Option<[(f64, f64, f64); 3]> {
    Some([
        projected[f[0] as usize]?,
        projected[f[1] as usize]?,
        projected[f[2] as usize]?,
    ])
}

fn raster_triangle(
    tri: &[(f64, f64, f64); 3],
    fi: i32,
    row0: usize,
    rows: usize,
    w: usize,
    depth: &mut [f32],
    face: &mut [i32],
) {
    let [(x0, y0, z0), (x1, y1, z1), (x2, y2, z2)] = *tri;
    let area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
    if area.abs() < 1e-18 {
        return;
    }
    let xmin = x0.min(x1).min(x2);
    let xmax = x0.max(x1).max(x2);
    let ymin = y0.min(y1).min(y2);
    let ymax = y0.max(y1).max(y2);
    // Pixel centres c + 0.5 inside [min, max].
    let c0 = ((xmin - 0.5).ceil().max(0.0)) as usize;
    let c1 = (xmax - 0.5).floor().min(w as f64 - 1.0);
    let r0 = ((ymin - 0.5).ceil().max(row0 as f64)) as usize;
    let r1 = (ymax - 0.5).floor().min((row0 + rows) as f64 - 1.0);
    if c1 < c0 as f64 || r1 < r0 as f64 {
        return;
    }
    let (c1, r1) = (c1 as usize, r1 as usize);
    let inv_area = 1.0 / area;
    let (iz0, iz1, iz2) = (1.0 / z0, 1.0 / z1, 1.0 / z2);
    for r in r0..=r1 {
        let py = r as f64 + 0.5;
        for c in c0..=c1 {
            let px = c as f64 + 0.5;
            let w0 = ((x1 - px) * (y2 - py) - (x2 - px) * (y1 - py)) * inv_area;
            let w1 = ((x2 - px) * (y0 - py) - (x0 - px) * (y2 - py)) * inv_area;
            let w2 = 1.0 - w0 - w1;
            // Inclusive edges so that shared edges never leave a crack (the nearer face wins).
            if w0 < -1e-12 || w1 < -1e-12 || w2 < -1e-12 {
                continue;
            }
            // 1/z is affine in the image of a pinhole.
            let z = (1.0 / (w0 * iz0 + w1 * iz1 + w2 * iz2)) as f32;
            let idx = (r - row0) * w + c;
            if z < depth[idx] || (z == depth[idx] && fi < face[idx]) {
                depth[idx] = z;
                face[idx] = fi;
            }
        }
    }
}

/// Interpolates a per-vertex vector at a hit.
pub fn interpolate_vector(
    values: &[Vector3<f64>],
    face: &[u32; 3],
    bary: &[f64; 3],
) -> Vector3<f64> {
    values[face[0] as usize] * bary[0]
        + values[face[1] as usize] * bary[1]
        + values[face[2] as usize] * bary[2]
}

/// Interpolates a per-vertex scalar at a hit.
pub fn interpolate_scalar(values: &[f64], face: &[u32; 3], bary: &[f64; 3]) -> f64 {
    values[face[0] as usize] * bary[0]
        + values[face[1] as usize] * bary[1]
        + values[face[2] as usize] * bary[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use sherd_raster::Rigid3;

    /// Two squares at different depths: the nearer one occludes, and per-pixel hits agree with a
    /// brute-force ray-triangle test.
    #[test]
    fn rasteriser_matches_brute_force_first_hits() {
        let pos = vec![
            Point3::new(-1.0, -1.0, 10.0),
            Point3::new(1.0, -1.0, 10.0),
            Point3::new(1.0, 1.0, 10.0),
            Point3::new(-1.0, 1.0, 10.0),
            Point3::new(-0.3, -2.0, 8.0),
            Point3::new(0.5, -2.0, 8.0),
            Point3::new(0.1, 2.0, 8.0),
        ];
        let faces = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6]];
        let pose = Rigid3 {
            rotation: UnitQuaternion::from_euler_angles(0.05, 0.02, 0.3),
            translation: Vector3::new(0.1, 0.0, 0.0),
        };
        let cam = HsiCamera::pinhole(64, 48, [150.0, 150.0], [32.0, 24.0], pose);
        let buf = rasterize(&cam, &pos, &faces);
        let mut hits = 0;
        for r in 0..48 {
            for c in 0..64 {
                let (o, d) = cam.ray_in_world(c as f64 + 0.5, r as f64 + 0.5);
                let mut best: Option<(f64, i32)> = None;
                for (fi, f) in faces.iter().enumerate() {
                    let [a, b, cc] = f.map(|v| pos[v as usize]);
                    if let Some(t) = moller(&o, &d, &a, &b, &cc) {
                        if best.is_none_or(|(bt, _)| t < bt) {
                            best = Some((t, fi as i32));
                        }
                    }
                }
                let expect = best.map_or(-1, |b| b.1);
                let got = buf.face[r * 64 + c];
                // Pixels on a shared edge may go to either face; everything else must agree.
                if expect != got {
                    assert!(
                        expect >= 0 && got >= 0 && expect < 2 && got < 2,
                        "pixel {c},{r}: {got} vs {expect}"
                    );
                }
                if got >= 0 {
                    hits += 1;
                    let hit = buf.hit(&cam, &pos, &faces, c as u32, r as u32).unwrap();
                    let (u, v) = cam.project(&hit.point_in_world).unwrap();
                    assert!((u - c as f64 - 0.5).abs() < 1e-6 && (v - r as f64 - 0.5).abs() < 1e-6);
                }
            }
        }
        assert!(hits > 500);
        assert!(buf.visible_faces(3).iter().all(|&v| v));
    }

    fn moller(
        o: &Point3<f64>,
        d: &Vector3<f64>,
        a: &Point3<f64>,
        b: &Point3<f64>,
        c: &Point3<f64>,
    ) -> Option<f64> {
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(&e2);
        let det = e1.dot(&p);
        if det.abs() < 1e-12 {
            return None;
        }
        let t0 = o - a;
        let u = t0.dot(&p) / det;
        let q = t0.cross(&e1);
        let v = d.dot(&q) / det;
        let t = e2.dot(&q) / det;
        (u >= 0.0 && v >= 0.0 && u + v <= 1.0 && t > 0.0).then_some(t)
    }
}
