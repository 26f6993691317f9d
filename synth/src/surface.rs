//! Distances from points to a true surface (a triangle mesh), for judging reconstructions:
//! exact point-to-triangle distances over the triangles of a uniform grid's nearby cells.

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_raster::Mesh;

/// Closest distance from `p` to triangle (a, b, c) (Ericson's region tests).
pub fn point_triangle_distance(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm()
}

/// A mesh prepared for distance queries up to a cut-off.
pub struct SurfaceDistance {
    triangles: Vec<[Point3<f64>; 3]>,
    origin: Point3<f64>,
    cell: f64,
    dims: [usize; 3],
    /// Triangle indices per cell (CSR).
    starts: Vec<usize>,
    items: Vec<u32>,
}

impl SurfaceDistance {
    /// `cell` is the grid spacing; queries are exact up to `cell` and report at least `cell`
    /// beyond it.
    pub fn new(mesh: &Mesh, cell: f64) -> Option<Self> {
        let (lo, hi) = mesh.bounds()?;
        if !(cell.is_finite() && cell > 0.0) {
            return None;
        }
        let origin = lo.cast::<f64>() - Vector3::repeat(cell);
        let span = hi.cast::<f64>() - origin + Vector3::repeat(cell);
        let dims = [0, 1, 2].map(|k| ((span[k] / cell).ceil() as usize).clamp(1, 1024));
        let triangles: Vec<[Point3<f64>; 3]> = mesh
            .faces
            .iter()
            .map(|f| f.map(|v| mesh.positions[v as usize].cast::<f64>()))
            .collect();
        let cell_of = |p: &Point3<f64>, k: usize| {
            (((p[k] - origin[k]) / cell).floor().max(0.0) as usize).min(dims[k] - 1)
        };
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (t, tri) in triangles.iter().enumerate() {
            let r: [(usize, usize); 3] = [0, 1, 2].map(|k| {
                let (mn, mx) = tri
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[k]), b.max(p[k])));
                let p_lo = Point3::new(mn, mn, mn);
                let p_hi = Point3::new(mx, mx, mx);
                (cell_of(&p_lo, k), cell_of(&p_hi, k))
            });
            for x in r[0].0..=r[0].1 {
                for y in r[1].0..=r[1].1 {
                    for z in r[2].0..=r[2].1 {
                        lists[(z * dims[1] + y) * dims[0] + x].push(t as u32);
                    }
                }
            }
        }
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut items = Vec::new();
        for l in &lists {
            starts.push(items.len());
            items.extend_from_slice(l);
        }
        starts.push(items.len());
        Some(Self {
            triangles,
            origin,
            cell,
            dims,
            starts,
            items,
        })
    }

    /// Distance from `p` to the surface: exact when below the cell size, otherwise a value
    /// of at least the cell size (the cells around `p` hold no closer triangle).
    pub fn distance(&self, p: &Point3<f64>) -> f64 {
        let c = [0, 1, 2].map(|k| ((p[k] - self.origin[k]) / self.cell).floor() as i64);
        let mut best = f64::INFINITY;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (x, y, z) = (c[0] + dx, c[1] + dy, c[2] + dz);
                    let inside = |v: i64, k: usize| v >= 0 && (v as usize) < self.dims[k];
                    if !(inside(x, 0) && inside(y, 1) && inside(z, 2)) {
                        continue;
                    }
                    let i = (z as usize * self.dims[1] + y as usize) * self.dims[0] + x as usize;
                    for &t in &self.items[self.starts[i]..self.starts[i + 1]] {
                        let [a, b, cc] = &self.triangles[t as usize];
                        best = best.min(point_triangle_distance(p, a, b, cc));
                    }
                }
            }
        }
        if best.is_finite() {
            best
        } else {
            self.cell
        }
    }
}

/// `n` points sampled uniformly by area on the mesh (seeded).
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Vec<Point3<f64>> {
    let tris: Vec<[Point3<f64>; 3]> = mesh
        .faces
        .iter()
        .map(|f| f.map(|v| mesh.positions[v as usize].cast::<f64>()))
        .collect();
    let mut cumulative = Vec::with_capacity(tris.len());
    let mut total = 0.0;
    for [a, b, c] in &tris {
        total += (b - a).cross(&(c - a)).norm() / 2.0;
        cumulative.push(total);
    }
    if tris.is_empty() || total <= 0.0 {
        return Vec::new();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let r = rng.random::<f64>() * total;
            let t = cumulative.partition_point(|&c| c < r).min(tris.len() - 1);
            let [a, b, c] = &tris[t];
            let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            a + (b - a) * u + (c - a) * v
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{shell, ShellSpec};

    #[test]
    fn grid_distance_matches_brute_force_below_the_cell_size() {
        let mesh = shell(&ShellSpec::sherd(2));
        let cell = 0.01;
        let sd = SurfaceDistance::new(&mesh, cell).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let near = sample_surface(&mesh, 300, 9);
        for (k, p) in near.iter().enumerate() {
            // Points on the surface, then pushed off it by up to 1.5 cells.
            let offset = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            ) * cell
                * (k % 3) as f64
                * 0.5;
            let q = p + offset;
            let brute = mesh
                .faces
                .iter()
                .map(|f| {
                    let [a, b, c] = f.map(|v| mesh.positions[v as usize].cast::<f64>());
                    point_triangle_distance(&q, &a, &b, &c)
                })
                .fold(f64::INFINITY, f64::min);
            let fast = sd.distance(&q);
            if brute < cell {
                assert!((fast - brute).abs() < 1e-12, "{fast} vs {brute}");
            } else {
                assert!(fast >= cell.min(brute) - 1e-12, "{fast} vs {brute}");
            }
            if k % 3 == 0 {
                assert!(fast < 1e-9, "a surface sample is {fast} off the surface");
            }
        }
    }

    #[test]
    fn point_triangle_distance_regions() {
        let (a, b, c) = (
            Point3::new(0.0, 0.0, 0.0),
            Point3::new(1.0, 0.0, 0.0),
            Point3::new(0.0, 1.0, 0.0),
        );
        let d = |x: f64, y: f64, z: f64| point_triangle_distance(&Point3::new(x, y, z), &a, &b, &c);
        assert!((d(0.2, 0.2, 0.5) - 0.5).abs() < 1e-12); // face
        assert!((d(-1.0, -1.0, 0.0) - 2f64.sqrt()).abs() < 1e-12); // vertex a
        assert!((d(0.5, -2.0, 0.0) - 2.0).abs() < 1e-12); // edge ab
        assert!((d(1.0, 1.0, 0.0) - 0.5f64.sqrt()).abs() < 1e-12); // edge bc
    }
}
