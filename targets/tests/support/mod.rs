//! Synthetic artefacts for the target tests: thick sheets (a top surface facing the camera, a
//! bottom at a fixed thickness, closed side walls) with a known rim, painted regions and a
//! known HSI camera.
#![allow(dead_code)]

use nalgebra::{Point3, UnitQuaternion, Vector3};
use sherd_geometry::Rigid3;
use sherd_raster::Mesh;
use sherd_targets::facebuffer::{face_buffer, hit, ray_caster};
use sherd_targets::{HsiCamera, LabelImage};

pub struct Scene {
    pub name: &'static str,
    /// In model units (`units_per_cm` per cm).
    pub mesh: Mesh,
    pub units_per_cm: f64,
    /// HSI camera, in cm.
    pub camera: HsiCamera,
    /// Samples of the top surface's boundary (cm): the true rim.
    pub rim_samples: Vec<Point3<f64>>,
    /// Painted region id (1..) of a point in cm; 0 = unpainted.
    pub region: fn(&Point3<f64>) -> u16,
    /// The top surface as a function of (u, v) in [-1, 1]², in cm, and its outward normal.
    pub surface: fn(f64, f64) -> (Point3<f64>, Vector3<f64>),
    pub thickness: f64,
}

impl Scene {
    pub fn rim_distance(&self, p: &Point3<f64>) -> f64 {
        self.rim_samples
            .iter()
            .map(|q| (q - p).norm())
            .fold(f64::INFINITY, f64::min)
    }

    /// The label image the HSI camera would see: region ids of the first hit per pixel.
    pub fn labels(&self) -> LabelImage {
        let pos: Vec<Point3<f64>> = self
            .mesh
            .positions
            .iter()
            .map(|p| Point3::from(p.coords.cast::<f64>() / self.units_per_cm))
            .collect();
        let caster = ray_caster(&pos, &self.mesh.faces).unwrap();
        let buf = face_buffer(&caster, &self.camera).unwrap();
        let (w, h) = (self.camera.width(), self.camera.height());
        let mut labels = vec![0u16; (w * h) as usize];
        for r in 0..h {
            for c in 0..w {
                if let Some(seen) = hit(&buf, &self.camera, &pos, &self.mesh.faces, c, r) {
                    labels[(r * w + c) as usize] = (self.region)(&seen.point_in_world);
                }
            }
        }
        LabelImage::new(w, h, labels).unwrap()
    }
}

/// A closed thick sheet from a parametric top surface: an n x n grid on top, the same grid moved
/// by `-thickness` along the normal underneath, and side walls joining the two boundaries.
pub fn thick_sheet(
    surface: fn(f64, f64) -> (Point3<f64>, Vector3<f64>),
    n: usize,
    thickness: f64,
    units_per_cm: f64,
) -> Mesh {
    let mut m = Mesh::default();
    let idx = |layer: usize, i: usize, j: usize| (layer * n * n + i * n + j) as u32;
    for layer in 0..2 {
        for i in 0..n {
            for j in 0..n {
                let (u, v) = (
                    -1.0 + 2.0 * j as f64 / (n - 1) as f64,
                    -1.0 + 2.0 * i as f64 / (n - 1) as f64,
                );
                let (p, nrm) = surface(u, v);
                let q = if layer == 0 { p } else { p - thickness * nrm };
                m.positions.push(Point3::new(
                    (q.x * units_per_cm) as f32,
                    (q.y * units_per_cm) as f32,
                    (q.z * units_per_cm) as f32,
                ));
            }
        }
    }
    for i in 0..n - 1 {
        for j in 0..n - 1 {
            let (a, b, c, d) = (
                idx(0, i, j),
                idx(0, i, j + 1),
                idx(0, i + 1, j),
                idx(0, i + 1, j + 1),
            );
            // Top: counter-clockwise seen from the normal side (u to the right, v up).
            m.faces.push([a, b, d]);
            m.faces.push([a, d, c]);
            let (a, b, c, d) = (
                idx(1, i, j),
                idx(1, i, j + 1),
                idx(1, i + 1, j),
                idx(1, i + 1, j + 1),
            );
            m.faces.push([a, d, b]);
            m.faces.push([a, c, d]);
        }
    }
    // Boundary loop of the grid, counter-clockwise in (u, v).
    let mut lp: Vec<(usize, usize)> = Vec::new();
    for j in 0..n - 1 {
        lp.push((0, j));
    }
    for i in 0..n - 1 {
        lp.push((i, n - 1));
    }
    for j in (1..n).rev() {
        lp.push((n - 1, j));
    }
    for i in (1..n).rev() {
        lp.push((i, 0));
    }
    for k in 0..lp.len() {
        let (p0, p1) = (lp[k], lp[(k + 1) % lp.len()]);
        let (t0, t1) = (idx(0, p0.0, p0.1), idx(0, p1.0, p1.1));
        let (b0, b1) = (idx(1, p0.0, p0.1), idx(1, p1.0, p1.1));
        m.faces.push([t0, b0, b1]);
        m.faces.push([t0, b1, t1]);
    }
    m
}

fn rim_samples(surface: fn(f64, f64) -> (Point3<f64>, Vector3<f64>)) -> Vec<Point3<f64>> {
    let mut out = Vec::new();
    let k = 400;
    for s in 0..=k {
        let t = -1.0 + 2.0 * s as f64 / k as f64;
        for (u, v) in [(t, -1.0), (t, 1.0), (-1.0, t), (1.0, t)] {
            out.push(surface(u, v).0);
        }
    }
    out
}

/// A camera on +z looking down at the origin, slightly tilted, `size` px, covering `fov_cm`
/// at distance `dist`.
pub fn camera_above(dist: f64, fov_cm: f64, size: u32, tilt_deg: f64) -> HsiCamera {
    // cam_from_world: a rotation of pi about x turns +z (up) into the viewing direction.
    let look = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let tilt =
        UnitQuaternion::from_euler_angles(tilt_deg.to_radians(), 0.5 * tilt_deg.to_radians(), 0.3);
    // The origin lies on the optical axis at `dist`.
    let cam_from_world = Rigid3 {
        rotation: tilt * look,
        translation: Vector3::new(0.0, 0.0, dist),
    };
    let f = size as f64 * dist / fov_cm;
    HsiCamera::pinhole(
        size,
        size,
        [f, f],
        [size as f64 / 2.0, size as f64 / 2.0],
        cam_from_world,
    )
}

/// Flat slab 12 x 8 x 1 cm in millimetres, decorated with two bands and a disc.
pub fn flat_slab() -> Scene {
    fn surface(u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        (Point3::new(6.0 * u, 4.0 * v, 0.0), Vector3::z())
    }
    fn region(p: &Point3<f64>) -> u16 {
        if (p.x - 1.0).hypot(p.y) < 1.6 {
            3
        } else if p.x < -2.0 {
            1
        } else {
            2
        }
    }
    Scene {
        name: "flat slab",
        mesh: thick_sheet(surface, 61, 1.0, 10.0),
        units_per_cm: 10.0,
        camera: camera_above(45.0, 18.0, 256, 4.0),
        rim_samples: rim_samples(surface),
        region,
        surface,
        thickness: 1.0,
    }
}

/// Curved sherd: a cylindrical shell of radius 15 cm, 12 cm of arc by 9 cm, 0.7 cm thick, in
/// metres.
pub fn curved_sherd() -> Scene {
    fn surface(u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let r = 15.0;
        let a = 6.0 * u / r;
        (
            Point3::new(r * a.sin(), 4.5 * v, r * a.cos() - r),
            Vector3::new(a.sin(), 0.0, a.cos()),
        )
    }
    fn region(p: &Point3<f64>) -> u16 {
        if p.y > 1.5 {
            1
        } else if p.x > 0.5 {
            2
        } else {
            3
        }
    }
    Scene {
        name: "curved sherd",
        mesh: thick_sheet(surface, 71, 0.7, 0.01),
        units_per_cm: 0.01,
        camera: camera_above(50.0, 18.0, 256, -5.0),
        rim_samples: rim_samples(surface),
        region,
        surface,
        thickness: 0.7,
    }
}

/// The bowls' painted regions: a central disc and two halves around it.
fn bowl_region(p: &Point3<f64>) -> u16 {
    if p.x.hypot(p.y) < 1.5 {
        1
    } else if p.y > 0.0 {
        2
    } else {
        3
    }
}

/// Strongly concave bowl fragment: the inside of a 6 cm sphere, seen from above, in cm.
pub fn bowl_fragment() -> Scene {
    fn surface(u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let r = 6.0;
        let d = Vector3::new(0.8 * u, 0.8 * v, 1.0).normalize();
        (Point3::new(0.0, 0.0, r) - r * d, d)
    }
    Scene {
        name: "bowl fragment",
        mesh: thick_sheet(surface, 61, 0.5, 1.0),
        units_per_cm: 1.0,
        camera: camera_above(40.0, 16.0, 256, 3.0),
        rim_samples: rim_samples(surface),
        region: bowl_region,
        surface,
        thickness: 0.5,
    }
}

pub fn all_scenes() -> Vec<Scene> {
    vec![flat_slab(), curved_sherd(), bowl_fragment()]
}

/// An irregular quadrilateral slab, gently curved (no symmetry, so silhouettes fix the rotation),
/// in cm, seen by a tilted camera.
pub fn irregular_slab() -> Scene {
    fn surface(u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let corners = [(-6.0, -4.0), (5.0, -3.0), (7.0, 5.0), (-3.0, 2.5)];
        let (a, b) = (0.5 * (u + 1.0), 0.5 * (v + 1.0));
        let x = (1.0 - a) * (1.0 - b) * corners[0].0
            + a * (1.0 - b) * corners[1].0
            + a * b * corners[2].0
            + (1.0 - a) * b * corners[3].0;
        let y = (1.0 - a) * (1.0 - b) * corners[0].1
            + a * (1.0 - b) * corners[1].1
            + a * b * corners[2].1
            + (1.0 - a) * b * corners[3].1;
        let z = -0.01 * x * x;
        (
            Point3::new(x, y, z),
            Vector3::new(0.02 * x, 0.0, 1.0).normalize(),
        )
    }
    fn region(p: &Point3<f64>) -> u16 {
        1 + (p.x > 0.0) as u16
    }
    Scene {
        name: "irregular slab",
        mesh: thick_sheet(surface, 41, 0.8, 1.0),
        units_per_cm: 1.0,
        camera: camera_above(40.0, 20.0, 256, 12.0),
        rim_samples: rim_samples(surface),
        region,
        surface,
        thickness: 0.8,
    }
}

/// The curved sherd with a skewed outline (a cylindrical shell cut as a trapezoid).
pub fn curved_sherd_asymmetric() -> Scene {
    fn surface(u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let r = 12.0;
        let arc = 5.0 * u + 1.5 * v * (1.0 + u) + 1.0;
        let a = arc / r;
        (
            Point3::new(r * a.sin(), 4.0 * v + 0.8 * u * u, r * a.cos() - r),
            Vector3::new(a.sin(), 0.0, a.cos()),
        )
    }
    fn region(p: &Point3<f64>) -> u16 {
        1 + (p.y > 0.0) as u16
    }
    Scene {
        name: "skewed curved sherd",
        mesh: thick_sheet(surface, 51, 0.6, 1.0),
        units_per_cm: 1.0,
        camera: camera_above(45.0, 20.0, 256, -8.0),
        rim_samples: rim_samples(surface),
        region,
        surface,
        thickness: 0.6,
    }
}

/// The concave bowl fragment with an irregular outline (a skewed patch of the inside of a 6 cm
/// sphere, so no symmetry of the outline hides the rotation), in cm, seen from above.
pub fn bowl_fragment_asymmetric() -> Scene {
    fn surface(u: f64, v: f64) -> (Point3<f64>, Vector3<f64>) {
        let r = 6.0;
        let corners = [(-0.9, -0.6), (0.75, -0.85), (0.95, 0.7), (-0.5, 0.8)];
        let (a, b) = (0.5 * (u + 1.0), 0.5 * (v + 1.0));
        let x = (1.0 - a) * (1.0 - b) * corners[0].0
            + a * (1.0 - b) * corners[1].0
            + a * b * corners[2].0
            + (1.0 - a) * b * corners[3].0;
        let y = (1.0 - a) * (1.0 - b) * corners[0].1
            + a * (1.0 - b) * corners[1].1
            + a * b * corners[2].1
            + (1.0 - a) * b * corners[3].1;
        let d = Vector3::new(x, y, 1.0).normalize();
        (Point3::new(0.0, 0.0, r) - r * d, d)
    }
    Scene {
        name: "skewed bowl fragment",
        mesh: thick_sheet(surface, 51, 0.5, 1.0),
        units_per_cm: 1.0,
        camera: camera_above(40.0, 16.0, 256, 6.0),
        rim_samples: rim_samples(surface),
        region: bowl_region,
        surface,
        thickness: 0.5,
    }
}
