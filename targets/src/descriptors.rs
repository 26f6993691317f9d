//! Per-vertex mesh descriptors in centimetres (reference spec §3.1): vertex areas, area-weighted
//! normals, cotangent mean curvature at a local and a coarser scale, concavity depth to the convex
//! hull, smoothed normals for the rim map and the flatness value used for display.

use nalgebra::{Point3, Vector3};
use rayon::prelude::*;
use sherd_raster::Mesh;

use crate::TargetsError;

/// Smoothing iterations of the reference for the coarse curvature.
pub const SMOOTH_COARSE: usize = 10;
/// Smoothing iterations of the reference for the local curvature.
pub const SMOOTH_LOCAL: usize = 2;
/// Smoothing iterations of the reference for the concavity.
pub const SMOOTH_CONCAVITY: usize = 20;
/// Smoothing iterations of the reference for the normals of the rim map.
pub const SMOOTH_NORMALS: usize = 5;
/// Smallest depth range (cm) used to normalise concavity.
pub const CONCAVITY_FLOOR_CM: f64 = 0.05;

/// Vertex adjacency with edge multiplicities (the number of faces sharing an edge), in CSR form.
/// This is the weight matrix of the reference smoothing operator.
#[derive(Debug, Clone)]
pub struct Adjacency {
    /// `offsets.len() == num_vertices + 1`; vertex v's row is `offsets[v]..offsets[v + 1]`.
    pub offsets: Vec<u32>,
    /// Neighbouring vertex ids, per row ascending.
    pub neighbours: Vec<u32>,
    /// Number of faces sharing each edge.
    pub weights: Vec<f32>,
}

impl Adjacency {
    /// The adjacency of a mesh with `num_vertices` vertices and `faces`.
    pub fn build(num_vertices: usize, faces: &[[u32; 3]]) -> Self {
        // Directed edges packed as (from << 32 | to); sorting groups duplicates, which become weights.
        let mut edges: Vec<u64> = Vec::with_capacity(faces.len() * 6);
        for f in faces {
            for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
                if a != b {
                    edges.push(((a as u64) << 32) | b as u64);
                    edges.push(((b as u64) << 32) | a as u64);
                }
            }
        }
        edges.par_sort_unstable();
        let mut offsets = vec![0u32; num_vertices + 1];
        let mut neighbours = Vec::with_capacity(edges.len() / 2);
        let mut weights = Vec::with_capacity(edges.len() / 2);
        let mut i = 0;
        while i < edges.len() {
            let e = edges[i];
            let mut j = i + 1;
            while j < edges.len() && edges[j] == e {
                j += 1;
            }
            let from = (e >> 32) as usize;
            offsets[from + 1] += 1;
            neighbours.push((e & 0xffff_ffff) as u32);
            weights.push((j - i) as f32);
            i = j;
        }
        for v in 0..num_vertices {
            offsets[v + 1] += offsets[v];
        }
        Self {
            offsets,
            neighbours,
            weights,
        }
    }

    fn row(&self, v: usize) -> (&[u32], &[f32]) {
        let (a, b) = (self.offsets[v] as usize, self.offsets[v + 1] as usize);
        (&self.neighbours[a..b], &self.weights[a..b])
    }

    /// The reference smoothing operator S_k: `r <- (r + W r) / (sum_j W_ij + 1)`, k times.
    pub fn smooth_scalar(&self, values: &[f64], iterations: usize) -> Vec<f64> {
        let mut cur = values.to_vec();
        let mut next = vec![0.0; cur.len()];
        for _ in 0..iterations {
            next.par_iter_mut().enumerate().for_each(|(v, out)| {
                let (nb, w) = self.row(v);
                let mut acc = cur[v];
                let mut deg = 1.0;
                for (&j, &wj) in nb.iter().zip(w) {
                    acc += wj as f64 * cur[j as usize];
                    deg += wj as f64;
                }
                *out = acc / deg;
            });
            std::mem::swap(&mut cur, &mut next);
        }
        cur
    }

    /// S_k applied per component to vectors.
    pub fn smooth_vectors(&self, values: &[Vector3<f64>], iterations: usize) -> Vec<Vector3<f64>> {
        let mut cur = values.to_vec();
        let mut next = vec![Vector3::zeros(); cur.len()];
        for _ in 0..iterations {
            next.par_iter_mut().enumerate().for_each(|(v, out)| {
                let (nb, w) = self.row(v);
                let mut acc = cur[v];
                let mut deg = 1.0;
                for (&j, &wj) in nb.iter().zip(w) {
                    acc += wj as f64 * cur[j as usize];
                    deg += wj as f64;
                }
                *out = acc / deg;
            });
            std::mem::swap(&mut cur, &mut next);
        }
        cur
    }
}

/// Descriptors of every vertex. Positions are in centimetres in the model's axes.
#[derive(Debug, Clone)]
pub struct MeshDescriptors {
    /// Vertex positions in centimetres.
    pub positions_cm: Vec<Point3<f64>>,
    /// The mesh's triangles (vertex indices).
    pub faces: Vec<[u32; 3]>,
    /// Vertex adjacency (the smoothing operator's weights).
    pub adjacency: Adjacency,
    /// Barycentric vertex area (cm²): a third of each incident face.
    pub vertex_area: Vec<f64>,
    /// Area-weighted unit vertex normals (zero where the weighted sum vanishes).
    pub normals: Vec<Vector3<f64>>,
    /// Raw discrete mean curvature magnitude (1/cm).
    pub curvature_raw: Vec<f64>,
    /// `S_2(curvature_raw)`: the local scale used for targets.
    pub curvature_local: Vec<f64>,
    /// `S_10(curvature_raw)`: the coarser scale.
    pub curvature_coarse: Vec<f64>,
    /// Smoothed depth below the convex hull, normalised to [0, 1].
    pub concavity: Vec<f64>,
    /// `S_5(normals)`, renormalised: the normals of the rim map.
    pub smoothed_normals: Vec<Vector3<f64>>,
    /// Display flatness in [0, 1] (1 = flattest), robustly normalised (5th-95th percentile).
    pub flatness: Vec<f64>,
}

impl MeshDescriptors {
    /// Computes all descriptors. `units_per_cm` is the number of model units in one centimetre
    /// (100 for a mesh in metres, 0.1 for millimetres).
    pub fn compute(mesh: &Mesh, units_per_cm: f64) -> Result<Self, TargetsError> {
        if !(units_per_cm.is_finite() && units_per_cm > 0.0) {
            return Err(TargetsError::InvalidOptions(format!(
                "units per cm must be a positive number, got {units_per_cm}"
            )));
        }
        mesh.validate()
            .map_err(|e| TargetsError::InvalidMesh(e.to_string()))?;
        let positions_cm: Vec<Point3<f64>> = mesh
            .positions
            .iter()
            .map(|p| Point3::from(p.coords.cast::<f64>() / units_per_cm))
            .collect();
        let faces = mesh.faces.clone();
        let n = positions_cm.len();
        let adjacency = Adjacency::build(n, &faces);

        let mut vertex_area = vec![0.0; n];
        let mut normal_sum = vec![Vector3::zeros(); n];
        // L·V accumulated edge by edge: (L V)_i = sum_j w_ij (v_j - v_i).
        let mut lap = vec![Vector3::<f64>::zeros(); n];
        for f in &faces {
            let [i0, i1, i2] = f.map(|v| v as usize);
            let (v0, v1, v2) = (positions_cm[i0], positions_cm[i1], positions_cm[i2]);
            let cross = (v1 - v0).cross(&(v2 - v0));
            let area = 0.5 * cross.norm();
            for i in [i0, i1, i2] {
                vertex_area[i] += area / 3.0;
                normal_sum[i] += cross;
            }
            let (e0, e1, e2) = (v2 - v1, v0 - v2, v1 - v0);
            let c0 = 0.5 * reference_cot(&e1, &e2);
            let c1 = 0.5 * reference_cot(&e2, &e0);
            let c2 = 0.5 * reference_cot(&e0, &e1);
            for (a, b, w) in [(i1, i2, c0), (i2, i0, c1), (i0, i1, c2)] {
                let d = positions_cm[b] - positions_cm[a];
                lap[a] += w * d;
                lap[b] -= w * d;
            }
        }
        let normals: Vec<Vector3<f64>> = normal_sum
            .iter()
            .map(|s| {
                let l = s.norm();
                if l > 0.0 {
                    s / l
                } else {
                    Vector3::zeros()
                }
            })
            .collect();
        let curvature_raw: Vec<f64> = lap
            .iter()
            .zip(&vertex_area)
            .map(|(l, a)| 0.5 * l.norm() / a.max(1e-20))
            .collect();
        let curvature_local = adjacency.smooth_scalar(&curvature_raw, SMOOTH_LOCAL);
        let curvature_coarse = adjacency.smooth_scalar(&curvature_raw, SMOOTH_COARSE);
        let depth = hull_depth(&positions_cm);
        let depth = adjacency.smooth_scalar(&depth, SMOOTH_CONCAVITY);
        // The reference divides by (max + 1e-10); a floor of half a millimetre keeps the hull's
        // numerical noise on convex shapes from being blown up to the full [0, 1] range.
        let max_depth = depth
            .iter()
            .cloned()
            .fold(0.0, f64::max)
            .max(CONCAVITY_FLOOR_CM);
        let concavity = depth.iter().map(|d| d / max_depth).collect();
        let smoothed_normals = adjacency
            .smooth_vectors(&normals, SMOOTH_NORMALS)
            .into_iter()
            .map(|v| v / (v.norm() + 1e-20))
            .collect();
        let flatness = display_flatness(&curvature_local);
        Ok(Self {
            positions_cm,
            faces,
            adjacency,
            vertex_area,
            normals,
            curvature_raw,
            curvature_local,
            curvature_coarse,
            concavity,
            smoothed_normals,
            flatness,
        })
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.positions_cm.len()
    }
}

/// The reference's "cot": dot / |cross| with a floor on |cross|², clipped to ±1e5. It is minus the
/// cotangent of the opposite angle; only its magnitude enters the curvature.
fn reference_cot(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let s = a.cross(b).norm_squared().max(1e-10).sqrt();
    (a.dot(b) / s).clamp(-1e5, 1e5)
}

/// Distance of each vertex below the nearest convex-hull facet plane (≥ 0); zeros if the hull
/// cannot be built (flat or degenerate input), as the reference does.
fn hull_depth(points: &[Point3<f64>]) -> Vec<f64> {
    let n = points.len();
    let centre = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n.max(1) as f64;
    // parry works in f32: centre first so that large coordinates keep their precision.
    let pts: Vec<parry3d::math::Vector3> = points
        .iter()
        .map(|p| {
            let q = p.coords - centre;
            parry3d::math::Vector3::new(q.x as f32, q.y as f32, q.z as f32)
        })
        .collect();
    let Ok((hull_pts, hull_tris)) = parry3d::transformation::try_convex_hull(&pts) else {
        return vec![0.0; n];
    };
    let planes: Vec<(Vector3<f64>, f64)> = hull_tris
        .iter()
        .filter_map(|t| {
            let [a, b, c] = t.map(|i| {
                let v = hull_pts[i as usize];
                Vector3::new(v.x as f64, v.y as f64, v.z as f64)
            });
            let nrm = (b - a).cross(&(c - a));
            let l = nrm.norm();
            (l > 1e-12).then(|| (nrm / l, -(nrm / l).dot(&a)))
        })
        .collect();
    if planes.is_empty() {
        return vec![0.0; n];
    }
    // The hull winding is CCW seen from outside, so n·x + o ≤ 0 inside; make sure of it with the
    // centroid, which is inside.
    let sign = if planes
        .iter()
        .map(|(nv, o)| nv.dot(&Vector3::zeros()) + o)
        .sum::<f64>()
        > 0.0
    {
        -1.0
    } else {
        1.0
    };
    points
        .par_iter()
        .map(|p| {
            let q = p.coords - centre;
            let mut best = f64::NEG_INFINITY;
            for (nv, o) in &planes {
                let s = sign * (nv.dot(&q) + o);
                if s > best {
                    best = s;
                }
            }
            (-best).max(0.0)
        })
        .collect()
}

/// Flatness for display: 1 - curvature rank-normalised between the 5th and 95th percentiles (the
/// reference's min-max of 1/H is dominated by a few vertices, spec §11.12).
fn display_flatness(curvature: &[f64]) -> Vec<f64> {
    if curvature.is_empty() {
        return Vec::new();
    }
    let mut sorted: Vec<f64> = curvature
        .iter()
        .cloned()
        .filter(|c| c.is_finite())
        .collect();
    if sorted.is_empty() {
        return vec![0.5; curvature.len()];
    }
    sorted.sort_by(|a, b| a.total_cmp(b));
    let pick = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
    let (lo, hi) = (pick(0.05), pick(0.95));
    if hi - lo <= 0.0 {
        return vec![0.5; curvature.len()];
    }
    curvature
        .iter()
        .map(|c| 1.0 - ((c - lo) / (hi - lo)).clamp(0.0, 1.0))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A UV sphere of radius r: mean curvature 1/r, all normals radial.
    fn sphere(r: f32, rings: u32, segs: u32) -> Mesh {
        let mut m = Mesh::default();
        m.positions.push(Point3::new(0.0, 0.0, r));
        for i in 1..rings {
            let th = std::f32::consts::PI * i as f32 / rings as f32;
            for j in 0..segs {
                let ph = 2.0 * std::f32::consts::PI * j as f32 / segs as f32;
                m.positions.push(Point3::new(
                    r * th.sin() * ph.cos(),
                    r * th.sin() * ph.sin(),
                    r * th.cos(),
                ));
            }
        }
        m.positions.push(Point3::new(0.0, 0.0, -r));
        let south = m.positions.len() as u32 - 1;
        let ring = |i: u32, j: u32| 1 + (i - 1) * segs + (j % segs);
        for j in 0..segs {
            m.faces.push([0, ring(1, j), ring(1, j + 1)]);
            m.faces
                .push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
        }
        for i in 1..rings - 1 {
            for j in 0..segs {
                let (a, b, c, d) = (
                    ring(i, j),
                    ring(i, j + 1),
                    ring(i + 1, j),
                    ring(i + 1, j + 1),
                );
                m.faces.push([a, c, b]);
                m.faces.push([b, c, d]);
            }
        }
        m
    }

    #[test]
    fn sphere_curvature_and_normals_match_the_analytic_values() {
        // 2 m radius sphere given in metres: 200 cm, so H = 1/200 per cm.
        let d = MeshDescriptors::compute(&sphere(2.0, 60, 120), 0.01).unwrap();
        let mid: Vec<usize> = (0..d.num_vertices())
            .filter(|&i| d.positions_cm[i].z.abs() < 100.0)
            .collect();
        let mean = mid.iter().map(|&i| d.curvature_raw[i]).sum::<f64>() / mid.len() as f64;
        assert!(
            (mean - 1.0 / 200.0).abs() < 0.02 / 200.0,
            "mean curvature {mean}"
        );
        for &i in &mid {
            let radial = d.positions_cm[i].coords.normalize();
            assert!(d.normals[i].dot(&radial) > 0.9999, "normal of vertex {i}");
            // A convex shape lies on its hull: concavity ~ 0.
            assert!(d.concavity[i] < 0.05);
        }
    }

    #[test]
    fn smoothing_preserves_constants_and_weights_count_shared_faces() {
        let faces = vec![[0, 1, 2], [0, 2, 3]];
        let adj = Adjacency::build(4, &faces);
        let (nb, w) = adj.row(0);
        let mut pairs: Vec<(u32, f32)> = nb.iter().cloned().zip(w.iter().cloned()).collect();
        pairs.sort_by_key(|p| p.0);
        assert_eq!(pairs, vec![(1, 1.0), (2, 2.0), (3, 1.0)]);
        let s = adj.smooth_scalar(&[3.0; 4], 7);
        assert!(s.iter().all(|v| (v - 3.0).abs() < 1e-12));
        // One step on a spike at vertex 1: (0 + 1·1)/(4+1) at vertex 0 (neighbours 1, 2, 2, 3).
        let s = adj.smooth_scalar(&[0.0, 1.0, 0.0, 0.0], 1);
        assert!((s[0] - 1.0 / 5.0).abs() < 1e-12);
        assert!((s[1] - 1.0 / 3.0).abs() < 1e-12);
    }
}
