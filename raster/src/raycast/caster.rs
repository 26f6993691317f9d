//! The BVH over a mesh's triangles and single-ray queries.
//!
//! Traversal runs in f32 (obvhs CWBVH, positions relative to the mesh's bounding-box centre so
//! large world coordinates keep their precision); the winning triangle is then re-intersected
//! in f64 from the original vertices, so `t`, `u`, `v` are as exact as a brute-force f64
//! Möller-Trumbore on that face.

use std::time::{Duration, Instant};

use glam::Vec3A;
use nalgebra::{Point3, Vector3};
use obvhs::{
    aabb::Aabb,
    cwbvh::{builder::build_cwbvh, CwBvh},
    ray::{Ray, RayHit},
    rt_triangle::RtTriangle,
    Boundable, BvhBuildParams,
};

use crate::{Mesh, RasterError};

/// A ray hit: `face` index into the mesh, ray parameter `t` (in units of the direction's
/// length) and barycentrics: the point is `(1 - u - v) p0 + u p1 + v p2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Index of the hit face in the mesh.
    pub face: u32,
    /// Ray parameter of the hit.
    pub t: f64,
    /// Barycentric weight of the face's second vertex.
    pub u: f64,
    /// Barycentric weight of the face's third vertex.
    pub v: f64,
}

/// How much effort goes into the BVH (obvhs presets): faster builds traverse a little slower.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BvhQuality {
    /// obvhs `fast_build`.
    Fast,
    /// obvhs `medium_build` (the default).
    #[default]
    Medium,
    /// obvhs `slow_build` without spatial pre-splits (one leaf entry per face).
    High,
}

impl BvhQuality {
    fn params(self) -> BvhBuildParams {
        match self {
            Self::Fast => BvhBuildParams::fast_build(),
            Self::Medium => BvhBuildParams::medium_build(),
            // Spatial pre-splits would duplicate primitives; keep one leaf entry per face.
            Self::High => BvhBuildParams {
                pre_split: false,
                ..BvhBuildParams::slow_build()
            },
        }
    }
}

/// Möller-Trumbore in f32 on obvhs's triangle layout. Unlike `RtTriangle::intersect`, which
/// rejects a barycentric of -0.0 by its sign bit, this accepts hits exactly on an edge, so a
/// ray through a shared edge is not lost by both faces.
#[inline(always)]
fn intersect(tri: &RtTriangle, ray: &Ray) -> f32 {
    let c = tri.v0 - ray.origin;
    let r = ray.direction.cross(c);
    let det = tri.ng.dot(ray.direction);
    if det == 0.0 {
        return f32::INFINITY;
    }
    let inv_det = 1.0 / det;
    let u = r.dot(tri.e2) * inv_det;
    let v = r.dot(tri.e1) * inv_det;
    if u >= 0.0 && v >= 0.0 && u + v <= 1.0 {
        let t = tri.ng.dot(c) * inv_det;
        if t >= ray.tmin && t <= ray.tmax {
            return t;
        }
    }
    f32::INFINITY
}

/// A triangle whose box is padded: CWBVH quantises child boxes against their extent, and a
/// box that is flat on some axis (an axis-aligned planar mesh) would otherwise be missed.
struct PaddedTriangle {
    triangle: RtTriangle,
    pad: Vec3A,
}

impl Boundable for PaddedTriangle {
    fn aabb(&self) -> Aabb {
        let b = self.triangle.aabb();
        Aabb::new(b.min - self.pad, b.max + self.pad)
    }
}

/// Ray queries against a triangle mesh. Degenerate (zero-area) faces are kept out of the BVH
/// and are never hit.
pub struct RayCaster {
    bvh: CwBvh,
    /// Triangles in BVH primitive order, relative to `offset`.
    triangles: Vec<RtTriangle>,
    /// BVH primitive order -> face index.
    face_of_primitive: Vec<u32>,
    /// World position of the local origin (mesh bounding-box centre).
    offset: Vector3<f64>,
    positions: Vec<Point3<f32>>,
    faces: Vec<[u32; 3]>,
    vertex_normals: Vec<Vector3<f32>>,
    build_time: Duration,
}

impl RayCaster {
    /// Validates the mesh (finite vertices, faces in range, not empty) and builds its BVH.
    pub fn new(mesh: &Mesh) -> Result<Self, RasterError> {
        Self::with_quality(mesh, BvhQuality::default())
    }

    /// As [`new`](Self::new), with the given BVH build effort.
    pub fn with_quality(mesh: &Mesh, quality: BvhQuality) -> Result<Self, RasterError> {
        mesh.validate()?;
        let start = Instant::now();
        let (lo, hi) = mesh
            .bounds()
            .ok_or_else(|| RasterError::InvalidMesh("mesh is empty".into()))?;
        let offset = (lo.coords.cast::<f64>() + hi.coords.cast::<f64>()) / 2.0;
        let local = |i: u32| {
            let p = mesh.positions[i as usize].coords.cast::<f64>() - offset;
            Vec3A::new(p.x as f32, p.y as f32, p.z as f32)
        };
        let mut kept_faces = Vec::with_capacity(mesh.faces.len());
        let mut kept_triangles = Vec::with_capacity(mesh.faces.len());
        for (fi, f) in mesh.faces.iter().enumerate() {
            let tri = RtTriangle::new(local(f[0]), local(f[1]), local(f[2]));
            // Zero-area faces (also after rounding to f32) can never be hit meaningfully.
            if tri.ng.length_squared() > 0.0 {
                kept_faces.push(fi as u32);
                kept_triangles.push(tri);
            }
        }
        if kept_triangles.is_empty() {
            return Err(RasterError::InvalidMesh(format!(
                "all {} faces are degenerate (zero area)",
                mesh.faces.len()
            )));
        }
        // Padding relative to the scene size, far below a pixel footprint; it only enlarges
        // boxes, so no hit can be lost.
        let diagonal = (hi - lo).norm().max(f32::MIN_POSITIVE);
        let pad = Vec3A::splat(diagonal * 1e-6);
        let padded: Vec<PaddedTriangle> = kept_triangles
            .iter()
            .map(|&triangle| PaddedTriangle { triangle, pad })
            .collect();
        let bvh = build_cwbvh(&padded, quality.params(), &mut Duration::default());
        drop(padded);
        // Lay the triangles out in BVH order so traversal indexes them directly.
        let triangles = bvh
            .primitive_indices
            .iter()
            .map(|&i| kept_triangles[i as usize])
            .collect();
        let face_of_primitive = bvh
            .primitive_indices
            .iter()
            .map(|&i| kept_faces[i as usize])
            .collect();
        Ok(Self {
            bvh,
            triangles,
            face_of_primitive,
            offset,
            positions: mesh.positions.clone(),
            faces: mesh.faces.clone(),
            vertex_normals: mesh.normals.clone(),
            build_time: start.elapsed(),
        })
    }

    /// Time spent building the BVH (including the triangle set-up).
    pub fn build_time(&self) -> Duration {
        self.build_time
    }

    /// Number of faces of the mesh (degenerate ones included).
    pub fn num_faces(&self) -> usize {
        self.faces.len()
    }

    /// Faces in the BVH (non-degenerate ones).
    pub fn num_indexed_faces(&self) -> usize {
        self.face_of_primitive.len()
    }

    fn local_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, tmin: f64, tmax: f64) -> Ray {
        let o = origin.coords - self.offset;
        Ray::new(
            Vec3A::new(o.x as f32, o.y as f32, o.z as f32),
            Vec3A::new(dir.x as f32, dir.y as f32, dir.z as f32),
            tmin as f32,
            tmax as f32,
        )
    }

    fn ray_ok(origin: &Point3<f64>, dir: &Vector3<f64>, tmin: f64, tmax: f64) -> bool {
        origin.coords.iter().all(|c| c.is_finite())
            && dir.iter().all(|c| c.is_finite())
            && dir.norm_squared() > 0.0
            && !tmin.is_nan()
            && !tmax.is_nan()
            && tmin <= tmax
    }

    /// The closest hit with `tmin <= t <= tmax` (t in units of `dir`), if any. Note: the BVH
    /// node test ignores boxes closer than 1e-4 (obvhs's epsilon, in units of `dir`), so keep
    /// the ray origin at least that far from the surface.
    pub fn closest_hit(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        tmin: f64,
        tmax: f64,
    ) -> Option<Hit> {
        if !Self::ray_ok(origin, dir, tmin, tmax) {
            return None;
        }
        let ray = self.local_ray(origin, dir, tmin, tmax);
        let mut hit = RayHit::none();
        let found = self
            .bvh
            .ray_traverse(ray, &mut hit, |ray, id| intersect(&self.triangles[id], ray));
        if !found {
            return None;
        }
        let face = self.face_of_primitive[hit.primitive_id as usize];
        Some(self.refine(face, origin, dir, hit.t as f64))
    }

    /// Whether anything is hit with `tmin <= t <= tmax`.
    pub fn any_hit(&self, origin: &Point3<f64>, dir: &Vector3<f64>, tmin: f64, tmax: f64) -> bool {
        if !Self::ray_ok(origin, dir, tmin, tmax) {
            return false;
        }
        let ray = self.local_ray(origin, dir, tmin, tmax);
        !self
            .bvh
            .ray_traverse_miss(ray, |ray, id| intersect(&self.triangles[id], ray))
    }

    /// Re-intersects the found face in f64 (Möller-Trumbore on the plane of the face, so it
    /// gives t, u, v even when f32 rounding put the hit a hair outside the face).
    fn refine(&self, face: u32, origin: &Point3<f64>, dir: &Vector3<f64>, t_f32: f64) -> Hit {
        let [p0, p1, p2] = self.face_vertices(face);
        let e1 = p1 - p0;
        let e2 = p2 - p0;
        let pvec = dir.cross(&e2);
        let det = e1.dot(&pvec);
        if det == 0.0 {
            // Grazing in f64 although f32 saw a hit: keep the f32 distance.
            return Hit {
                face,
                t: t_f32,
                u: 0.0,
                v: 0.0,
            };
        }
        let inv_det = 1.0 / det;
        let tvec = origin - p0;
        let u = tvec.dot(&pvec) * inv_det;
        let qvec = tvec.cross(&e1);
        let v = dir.dot(&qvec) * inv_det;
        let t = e2.dot(&qvec) * inv_det;
        Hit { face, t, u, v }
    }

    /// The three corners of a face, in world coordinates (f64).
    pub fn face_vertices(&self, face: u32) -> [Point3<f64>; 3] {
        self.faces[face as usize].map(|i| self.positions[i as usize].cast::<f64>())
    }

    /// Unit geometric normal of a face (right-handed winding p0, p1, p2); zero if degenerate.
    pub fn face_normal(&self, face: u32) -> Vector3<f64> {
        let [p0, p1, p2] = self.face_vertices(face);
        (p1 - p0)
            .cross(&(p2 - p0))
            .try_normalize(0.0)
            .unwrap_or_else(Vector3::zeros)
    }

    /// Whether the mesh carried per-vertex normals.
    pub fn has_vertex_normals(&self) -> bool {
        !self.vertex_normals.is_empty()
    }

    /// Vertex normals interpolated with the hit's barycentrics and normalised; the face normal
    /// if the mesh has no vertex normals (or they cancel out).
    pub fn shading_normal(&self, hit: &Hit) -> Vector3<f64> {
        if self.vertex_normals.is_empty() {
            return self.face_normal(hit.face);
        }
        let [n0, n1, n2] =
            self.faces[hit.face as usize].map(|i| self.vertex_normals[i as usize].cast::<f64>());
        let w = 1.0 - hit.u - hit.v;
        (n0 * w + n1 * hit.u + n2 * hit.v)
            .try_normalize(1e-12)
            .unwrap_or_else(|| self.face_normal(hit.face))
    }
}
