//! Procedural meshes with UVs and normals: a UV sphere, a sherd-like curved slab with a rim, a
//! strongly concave bowl fragment and a box. All are closed (watertight), wound counter-clockwise
//! seen from outside, and centred on their bounding-box centre.

use std::f64::consts::PI;

use nalgebra::{Point3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sherd_raster::Mesh;

/// A UV sphere: `rings` latitude bands, `segments` longitude bands, with a UV seam (the seam
/// column of vertices is duplicated) and exact normals. Poles are one triangle fan per band.
pub fn uv_sphere(radius: f64, rings: u32, segments: u32) -> Mesh {
    let (rings, segments) = (rings.max(2), segments.max(3));
    let mut m = Mesh::default();
    for i in 0..=rings {
        let theta = PI * i as f64 / rings as f64;
        for j in 0..=segments {
            let phi = 2.0 * PI * j as f64 / segments as f64;
            let n = Vector3::new(
                theta.sin() * phi.cos(),
                theta.sin() * phi.sin(),
                theta.cos(),
            );
            m.positions.push(Point3::from(n * radius).cast());
            m.normals.push(n.cast());
            m.uvs.push(Vector2::new(
                j as f32 / segments as f32,
                i as f32 / rings as f32,
            ));
        }
    }
    let row = segments + 1;
    for i in 0..rings {
        for j in 0..segments {
            let a = i * row + j;
            let (b, c, d) = (a + 1, a + row + 1, a + row);
            // Outward winding: theta grows downwards (towards -z), phi counter-clockwise.
            if i != 0 {
                m.faces.push([a, d, b]);
            }
            if i != rings - 1 {
                m.faces.push([b, d, c]);
            }
        }
    }
    m
}

/// An axis-aligned box centred at the origin. Each face has its own four vertices (sharp
/// normals) and its own cell of a 3 x 2 texture atlas.
pub fn box_mesh(size: Vector3<f64>) -> Mesh {
    let h = size / 2.0;
    let mut m = Mesh::default();
    // (normal axis, sign): +x -x +y -y +z -z
    for (k, (axis, sign)) in [
        (0, 1.0),
        (0, -1.0),
        (1, 1.0),
        (1, -1.0),
        (2, 1.0),
        (2, -1.0),
    ]
    .into_iter()
    .enumerate()
    {
        let mut n = Vector3::zeros();
        n[axis] = sign;
        // Two tangents with t1 x t2 = n.
        let t1 = {
            let mut t = Vector3::zeros();
            t[(axis + 1) % 3] = 1.0;
            t
        };
        let t2 = n.cross(&t1);
        let (cu, cv) = ((k % 3) as f32 / 3.0, (k / 3) as f32 / 2.0);
        let base = m.positions.len() as u32;
        for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
            let p = n.component_mul(&h) + (t1 * a).component_mul(&h) + (t2 * b).component_mul(&h);
            m.positions.push(Point3::from(p).cast());
            m.normals.push(n.cast());
            let uv = Vector2::new(
                cu + (0.02 + 0.96 * (a as f32 + 1.0) / 2.0) / 3.0,
                cv + (0.02 + 0.96 * (1.0 - b as f32) / 2.0) / 2.0,
            );
            m.uvs.push(uv);
        }
        m.faces.push([base, base + 1, base + 2]);
        m.faces.push([base, base + 2, base + 3]);
    }
    m
}

/// Parameters of a shell piece (a sherd or a bowl fragment): a cap of an ellipsoid, cut along an
/// irregular outline, given a thickness, so it has an outer face, an inner face and a rim.
#[derive(Debug, Clone, PartialEq)]
pub struct ShellSpec {
    /// Ellipsoid semi-axes (x, y, z) of the outer surface.
    pub radii: Vector3<f64>,
    /// Angular radius (radians) of the cap, measured from the ellipsoid's bottom pole.
    pub cap_angle: f64,
    /// Relative irregularity of the outline (0 = circular cap).
    pub outline_irregularity: f64,
    /// Thickness (mesh units).
    pub thickness: f64,
    /// Radial subdivisions of the cap and subdivisions around its outline.
    pub rings: u32,
    /// Subdivisions around the outline (see `rings`).
    pub segments: u32,
    /// Low-amplitude surface relief, relative to the thickness.
    pub relief: f64,
    /// Seed of the outline and relief.
    pub seed: u64,
}

impl ShellSpec {
    /// A gently, doubly curved potsherd about 0.1 x 0.08 units, 7 mm thick.
    pub fn sherd(seed: u64) -> Self {
        Self {
            radii: Vector3::new(0.16, 0.11, 0.13),
            cap_angle: 0.45,
            outline_irregularity: 0.22,
            thickness: 0.007,
            rings: 24,
            segments: 96,
            relief: 0.15,
            seed,
        }
    }

    /// A flat decorated slab (a tile or plaque) about 0.12 units across, 12 mm thick: a cap of a
    /// 2-unit sphere, so its faces are flat to within a millimetre.
    pub fn flat_slab(seed: u64) -> Self {
        Self {
            radii: Vector3::new(2.0, 2.0, 2.0),
            cap_angle: 0.03,
            outline_irregularity: 0.15,
            thickness: 0.012,
            rings: 16,
            segments: 96,
            relief: 0.05,
            seed,
        }
    }

    /// A deep, strongly concave bowl fragment.
    pub fn bowl_fragment(seed: u64) -> Self {
        Self {
            radii: Vector3::new(0.07, 0.07, 0.06),
            cap_angle: 1.15,
            outline_irregularity: 0.28,
            thickness: 0.005,
            rings: 32,
            segments: 128,
            relief: 0.1,
            seed,
        }
    }
}

/// A smooth random periodic function of an angle, in [-1, 1] roughly (a few random harmonics).
struct Harmonics(Vec<(f64, f64, f64)>);

impl Harmonics {
    fn new(rng: &mut ChaCha8Rng, count: usize) -> Self {
        Self(
            (1..=count)
                .map(|k| {
                    (
                        k as f64,
                        rng.random_range(0.0..2.0 * PI),
                        rng.random_range(0.3..1.0) / k as f64,
                    )
                })
                .collect(),
        )
    }
    fn at(&self, a: f64) -> f64 {
        self.0
            .iter()
            .map(|(k, ph, amp)| amp * (k * a + ph).sin())
            .sum()
    }
}

/// Face index ranges of a shell's parts (outer face, inner face, rim), in mesh face order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShellParts {
    /// The outer face's faces.
    pub outer: std::ops::Range<usize>,
    /// The inner face's faces.
    pub inner: std::ops::Range<usize>,
    /// The rim's faces.
    pub rim: std::ops::Range<usize>,
}

/// Builds a shell piece. UVs: outer face in the left half of the texture, inner face in the
/// right half (planar projections, no seams), rim along the bottom 10%.
pub fn shell(spec: &ShellSpec) -> Mesh {
    shell_with_parts(spec).0
}

/// As [`shell`], with the face ranges of its parts (the true rim, for target checks).
pub fn shell_with_parts(spec: &ShellSpec) -> (Mesh, ShellParts) {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let outline = Harmonics::new(&mut rng, 7);
    let relief_u = Harmonics::new(&mut rng, 5);
    let relief_v = Harmonics::new(&mut rng, 5);
    let (rings, segs) = (spec.rings.max(2), spec.segments.max(8));
    let r = spec.radii;
    // Point on the ellipsoid (bottom pole at theta = 0) and its outward normal.
    let surface = |s: f64, alpha: f64| -> (Vector3<f64>, Vector3<f64>) {
        let theta =
            s * spec.cap_angle * (1.0 + spec.outline_irregularity * outline.at(alpha)).max(0.2);
        let d = Vector3::new(
            theta.sin() * alpha.cos(),
            theta.sin() * alpha.sin(),
            -theta.cos(),
        );
        let p = d.component_mul(&r);
        let n = Vector3::new(p.x / (r.x * r.x), p.y / (r.y * r.y), p.z / (r.z * r.z)).normalize();
        let bump = spec.relief
            * spec.thickness
            * relief_u.at(3.0 * s + alpha)
            * relief_v.at(2.0 * alpha - 5.0 * s);
        (p + n * bump, n)
    };
    let mut m = Mesh::default();
    // Vertex index of ring i (1..=rings), segment j; index 0 of each side is the centre.
    let side = |m: &mut Mesh, inner: bool| -> u32 {
        let base = m.positions.len() as u32;
        let u0 = if inner { 0.75 } else { 0.25 };
        let sign = if inner { -1.0 } else { 1.0 };
        let mut push = |s: f64, alpha: f64| {
            let (p, n) = surface(s, alpha);
            let p = if inner { p - n * spec.thickness } else { p };
            m.positions.push(Point3::from(p).cast());
            m.normals.push((n * sign).cast());
            let uv = Vector2::new(
                u0 + 0.23 * s * alpha.cos() * sign,
                0.45 + 0.43 * s * alpha.sin(),
            );
            m.uvs.push(uv.cast());
        };
        push(0.0, 0.0);
        for i in 1..=rings {
            for j in 0..segs {
                push(i as f64 / rings as f64, 2.0 * PI * j as f64 / segs as f64);
            }
        }
        let at = |i: u32, j: u32| base + 1 + (i - 1) * segs + (j % segs);
        let tri = |m: &mut Mesh, a: u32, b: u32, c: u32| {
            // Outer side faces away from the ellipsoid centre; the inner side the other way.
            m.faces.push(if inner { [a, c, b] } else { [a, b, c] });
        };
        for j in 0..segs {
            tri(m, base, at(1, j + 1), at(1, j));
        }
        for i in 1..rings {
            for j in 0..segs {
                let (a, b, c, d) = (at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j));
                tri(m, a, b, c);
                tri(m, a, c, d);
            }
        }
        base
    };
    let centre_point = surface(0.0, 0.0).0;
    side(&mut m, false);
    orient_faces(&mut m, 0);
    let inner_start = m.faces.len();
    side(&mut m, true);
    orient_faces(&mut m, inner_start);
    // Rim: its own vertices (sharp edge), two per outline point, with a UV seam column.
    let rim_base = m.positions.len() as u32;
    let rim_faces = m.faces.len();
    for j in 0..=segs {
        let alpha = 2.0 * PI * j as f64 / segs as f64;
        let (p, n) = surface(1.0, alpha);
        let (p_next, _) = surface(1.0, alpha + 1e-4);
        let tangent = p_next - p;
        // Perpendicular to the outline and the surface normal, pointing away from the cap centre.
        let mut rim_normal = tangent.cross(&n).try_normalize(1e-12).unwrap_or(n);
        if rim_normal.dot(&(p - centre_point)) < 0.0 {
            rim_normal = -rim_normal;
        }
        for (k, q) in [p, p - n * spec.thickness].into_iter().enumerate() {
            m.positions.push(Point3::from(q).cast());
            m.normals.push(rim_normal.cast());
            m.uvs
                .push(Vector2::new(j as f32 / segs as f32, 0.92 + 0.06 * k as f32));
        }
    }
    for j in 0..segs {
        let (a, b) = (rim_base + 2 * j, rim_base + 2 * j + 1); // outer, inner at j
        let (c, d) = (a + 2, b + 2); // at j + 1
        m.faces.push([a, b, d]);
        m.faces.push([a, d, c]);
    }
    orient_faces(&mut m, rim_faces);
    centre(&mut m);
    let parts = ShellParts {
        outer: 0..inner_start,
        inner: inner_start..rim_faces,
        rim: rim_faces..m.faces.len(),
    };
    (m, parts)
}

/// Flips the faces from `start` on if their winding disagrees with the vertex normals (the
/// parameterisation's handedness is easier to check than to reason about).
fn orient_faces(m: &mut Mesh, start: usize) {
    let score: f64 = m.faces[start..]
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|v| m.positions[v as usize].cast::<f64>());
            (b - a)
                .cross(&(c - a))
                .dot(&m.normals[f[0] as usize].cast::<f64>())
        })
        .sum();
    if score < 0.0 {
        for f in &mut m.faces[start..] {
            f.swap(1, 2);
        }
    }
}

/// Moves the mesh so that its bounding-box centre is the origin.
pub fn centre(m: &mut Mesh) {
    if let Some((lo, hi)) = m.bounds() {
        let c = nalgebra::center(&lo, &hi).coords;
        for p in &mut m.positions {
            *p -= c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// Every undirected edge is used by exactly two faces, once in each direction.
    fn assert_closed_and_oriented(m: &Mesh) {
        let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
        // Weld coincident positions first (seams and rims duplicate vertices).
        let mut weld: HashMap<[u32; 3], u32> = HashMap::new();
        let id: Vec<u32> = m
            .positions
            .iter()
            .map(|p| {
                let key = [p.x, p.y, p.z].map(|c| ((c * 1e5).round() + 0.0).to_bits());
                let n = weld.len() as u32;
                *weld.entry(key).or_insert(n)
            })
            .collect();
        for f in &m.faces {
            for k in 0..3 {
                let (a, b) = (id[f[k] as usize], id[f[(k + 1) % 3] as usize]);
                *edges.entry((a.min(b), a.max(b))).or_insert(0) += if a < b { 1 } else { -1 };
            }
        }
        let mut count: HashMap<(u32, u32), u32> = HashMap::new();
        for f in &m.faces {
            for k in 0..3 {
                let (a, b) = (id[f[k] as usize], id[f[(k + 1) % 3] as usize]);
                *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        assert!(count.values().all(|&c| c == 2), "not closed");
        assert!(edges.values().all(|&d| d == 0), "inconsistent winding");
    }

    fn signed_volume(m: &Mesh) -> f64 {
        m.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|v| m.positions[v as usize].coords.cast::<f64>());
                a.dot(&b.cross(&c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn sphere_is_closed_outward_with_the_right_volume() {
        let m = uv_sphere(2.0, 48, 96);
        m.validate().unwrap();
        assert_eq!(m.count_degenerate_faces(), 0);
        assert_closed_and_oriented(&m);
        let exact = 4.0 / 3.0 * PI * 8.0;
        let v = signed_volume(&m);
        assert!(
            v > 0.0 && (v - exact).abs() / exact < 0.01,
            "{v} vs {exact}"
        );
    }

    #[test]
    fn box_has_its_volume_and_normals_agree_with_winding() {
        let m = box_mesh(Vector3::new(1.0, 2.0, 3.0));
        m.validate().unwrap();
        assert_closed_and_oriented(&m);
        assert!((signed_volume(&m) - 6.0).abs() < 1e-5);
        for f in &m.faces {
            let [a, b, c] = f.map(|v| m.positions[v as usize]);
            assert!((b - a).cross(&(c - a)).dot(&m.normals[f[0] as usize]) > 0.0);
        }
    }

    #[test]
    fn shells_are_closed_with_positive_volume_close_to_area_times_thickness() {
        for spec in [ShellSpec::sherd(3), ShellSpec::bowl_fragment(4)] {
            let m = shell(&spec);
            m.validate().unwrap();
            assert_eq!(m.count_degenerate_faces(), 0);
            assert_closed_and_oriented(&m);
            // Outer face area (one third of the faces belong to it roughly): volume ~ area * t.
            let outer_faces = (spec.segments * (2 * spec.rings - 1)) as usize;
            let area: f64 = m.faces[..outer_faces]
                .iter()
                .map(|f| {
                    let [a, b, c] = f.map(|v| m.positions[v as usize].cast::<f64>());
                    (b - a).cross(&(c - a)).norm() / 2.0
                })
                .sum();
            let v = signed_volume(&m);
            let expected = area * spec.thickness;
            assert!(
                v > 0.0 && (v / expected - 1.0).abs() < 0.3,
                "volume {v} vs area*t {expected}"
            );
            // Face winding agrees with the stored normals (outward).
            let agree = m
                .faces
                .iter()
                .filter(|f| {
                    let [a, b, c] = f.map(|v| m.positions[v as usize]);
                    (b - a).cross(&(c - a)).dot(&m.normals[f[0] as usize]) > 0.0
                })
                .count();
            assert!(agree as f64 > 0.99 * m.faces.len() as f64);
        }
    }

    #[test]
    fn bowl_fragment_is_strongly_concave() {
        // Its inner surface normals span more than 90 degrees: far from a flat slab.
        let m = shell(&ShellSpec::bowl_fragment(1));
        let normals: Vec<_> = m.normals.iter().map(|n| n.cast::<f64>()).collect();
        let min_dot = normals
            .iter()
            .step_by(37)
            .flat_map(|a| normals.iter().step_by(41).map(move |b| a.dot(b)))
            .fold(1.0, f64::min);
        assert!(min_dot < -0.5, "normals too similar: {min_dot}");
    }
}
