//! The face buffer: for every pixel of the HSI image, the first triangle its centre ray hits
//! (no back-face culling, as the reference's ray caster), from the shared BVH ray caster
//! ([`sherd_raster::raycast`]), and the 3D point on it.

use nalgebra::{Point3, Vector3};
pub use sherd_raster::raycast::FaceBuffer;
use sherd_raster::raycast::RayCaster;
use sherd_raster::Mesh;

use crate::camera::HsiCamera;
use crate::TargetsError;

/// A surface point seen through a pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index of the face hit.
    pub face: u32,
    /// The surface point (mesh frame, cm).
    pub point_in_world: Point3<f64>,
    /// Barycentric weights of the face's three vertices.
    pub bary: [f64; 3],
}

/// The BVH of a mesh in cm; build it once per mesh and cast every view against it.
pub fn ray_caster(
    positions_cm: &[Point3<f64>],
    faces: &[[u32; 3]],
) -> Result<RayCaster, TargetsError> {
    let mesh = Mesh {
        positions: positions_cm.iter().map(|p| p.cast::<f32>()).collect(),
        faces: faces.to_vec(),
        ..Mesh::default()
    };
    RayCaster::new(&mesh).map_err(|e| TargetsError::InvalidMesh(e.to_string()))
}

/// First-hit faces of every pixel centre of the camera.
pub fn face_buffer(caster: &RayCaster, camera: &HsiCamera) -> Result<FaceBuffer, TargetsError> {
    Ok(caster.face_buffer(&camera.view()?))
}

/// The face seen through pixel (col, row), if any.
pub fn face_at(buffer: &FaceBuffer, col: u32, row: u32) -> Option<u32> {
    if col >= buffer.width || row >= buffer.height {
        return None;
    }
    let f = *buffer.face.get((row * buffer.width + col) as usize)?;
    (f >= 0).then_some(f as u32)
}

/// Faces hit anywhere in the image, as a per-face flag.
pub fn visible_faces(buffer: &FaceBuffer, num_faces: usize) -> Vec<bool> {
    let mut vis = vec![false; num_faces];
    for &f in &buffer.face {
        if f >= 0 && (f as usize) < num_faces {
            vis[f as usize] = true;
        }
    }
    vis
}

/// The 3D point where the ray through the centre of pixel (col, row) meets its face,
/// intersected again in f64 from the cm positions (the buffer's barycentrics are f32).
pub fn hit(
    buffer: &FaceBuffer,
    camera: &HsiCamera,
    positions: &[Point3<f64>],
    faces: &[[u32; 3]],
    col: u32,
    row: u32,
) -> Option<Hit> {
    let f = face_at(buffer, col, row)?;
    let [a, b, c] = faces
        .get(f as usize)?
        .map(|v| positions.get(v as usize).copied());
    let (a, b, c) = (a?, b?, c?);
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
    use sherd_geometry::{CameraModelId, Rigid3};

    /// A square and a nearer triangle seen through a distorted camera: the exact hit of every
    /// covered pixel projects back to its centre and its barycentrics rebuild the point.
    /// (First-hit correctness against brute force is tested in sherd_raster::raycast.)
    #[test]
    fn hits_project_back_to_their_pixel_centres() {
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
        let camera = sherd_geometry::Camera::new(
            CameraModelId::OpenCv,
            64,
            48,
            vec![150.0, 152.0, 32.0, 24.0, -0.05, 0.01, 0.001, -0.001],
        )
        .unwrap();
        let cam = HsiCamera::from_colmap(&camera, &pose, 1.0).unwrap();
        let caster = ray_caster(&pos, &faces).unwrap();
        let buf = face_buffer(&caster, &cam).unwrap();
        let mut hits = 0;
        for r in 0..48 {
            for c in 0..64 {
                let Some(h) = hit(&buf, &cam, &pos, &faces, c, r) else {
                    continue;
                };
                hits += 1;
                let (u, v) = cam.project(&h.point_in_world).unwrap();
                assert!((u - c as f64 - 0.5).abs() < 1e-6 && (v - r as f64 - 0.5).abs() < 1e-6);
                let f = faces[h.face as usize];
                let rebuilt = f.iter().zip(h.bary).fold(Vector3::zeros(), |s, (&i, w)| {
                    s + pos[i as usize].coords * w
                });
                assert!((rebuilt - h.point_in_world.coords).norm() < 1e-9);
            }
        }
        assert!(hits > 500);
        assert!(visible_faces(&buf, 3).iter().all(|&v| v));
        assert_eq!(face_at(&buf, 64, 0), None);
    }
}
