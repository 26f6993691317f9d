//! The rim and steep-surface map (reference spec §5): camera-visible vertices whose smoothed
//! normal turns more than 55° away from the direction to the camera (but not more than 120°,
//! which is the back side), kept in a k-d tree for distance queries in centimetres.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Point3, Vector3};

use crate::descriptors::MeshDescriptors;

/// Options of the rim map, defaults of the reference.
#[derive(Debug, Clone, PartialEq)]
pub struct RimOptions {
    /// Steep when the smoothed normal is more than this far from the view direction (degrees).
    pub rim_angle_deg: f64,
    /// Back-facing cut: vertices with dot below this are the hidden side, not rim.
    pub back_face_dot: f64,
    /// Use the direction from each vertex to the camera centre (true) or the reference's single
    /// object-to-camera direction (false).
    pub perspective_view: bool,
    /// Also count open mesh boundaries next to visible faces as rim (a surface ends there).
    pub boundary_is_rim: bool,
    /// Also count sharp creases (two faces turning more than `rim_angle_deg` apart) next to
    /// visible faces as rim: the cut edge of a sherd or bowl, whose smoothed normal averages the
    /// two sides back towards the camera and escapes the normal test.
    pub crease_is_rim: bool,
    /// Only vertices of visible faces and their one-ring can be steep (the reference tests
    /// every vertex, so the far side's flanks count as rim too).
    pub visible_only: bool,
}

impl Default for RimOptions {
    fn default() -> Self {
        Self {
            rim_angle_deg: 55.0,
            back_face_dot: -0.5,
            perspective_view: true,
            boundary_is_rim: true,
            crease_is_rim: true,
            visible_only: true,
        }
    }
}

impl RimOptions {
    /// The reference: one view direction from the bounding-box centre, every vertex, no
    /// boundaries or creases.
    pub fn reference() -> Self {
        Self {
            perspective_view: false,
            boundary_is_rim: false,
            crease_is_rim: false,
            visible_only: false,
            ..Self::default()
        }
    }
}

/// Steep vertices and their k-d tree.
pub struct RimMap {
    /// Ids of the steep (rim) vertices.
    pub steep_vertices: Vec<u32>,
    tree: Option<ImmutableKdTree<f64, 3>>,
}

impl RimMap {
    /// `visible_face[f]` marks the faces seen in the face buffer; `camera_centre` is in cm.
    pub fn build(
        desc: &MeshDescriptors,
        visible_face: &[bool],
        camera_centre: &Point3<f64>,
        options: &RimOptions,
    ) -> Self {
        let n = desc.num_vertices();
        // Vertices of visible faces and their one-ring: the steep flank next to a visible top
        // surface is often seen at grazing angles and hit by few rays.
        let mut near_visible = vec![false; n];
        for (f, _) in desc.faces.iter().zip(visible_face).filter(|(_, v)| **v) {
            for &v in f {
                near_visible[v as usize] = true;
            }
        }
        let seed = near_visible.clone();
        for (v, _) in seed.iter().enumerate().filter(|(_, s)| **s) {
            let adj = &desc.adjacency;
            for &j in &adj.neighbours[adj.offsets[v] as usize..adj.offsets[v + 1] as usize] {
                near_visible[j as usize] = true;
            }
        }
        // The reference's object centre is the bounding-box centre (its mesh_norm origin).
        let (lo, hi) = desc.positions_cm.iter().fold(
            (
                Vector3::repeat(f64::INFINITY),
                Vector3::repeat(f64::NEG_INFINITY),
            ),
            |(l, h), p| (l.inf(&p.coords), h.sup(&p.coords)),
        );
        let object_dir = (camera_centre.coords - 0.5 * (lo + hi)).normalize();
        let cos_rim = options.rim_angle_deg.to_radians().cos();
        let mut steep = vec![false; n];
        for v in 0..n {
            if options.visible_only && !seed[v] && !near_visible[v] {
                continue;
            }
            let dir = if options.perspective_view {
                (camera_centre - desc.positions_cm[v]).normalize()
            } else {
                object_dir
            };
            let d = desc.smoothed_normals[v].dot(&dir);
            if d < cos_rim && d > options.back_face_dot {
                steep[v] = true;
            }
        }
        if options.boundary_is_rim {
            let adj = &desc.adjacency;
            for v in 0..n {
                if !seed[v] {
                    continue;
                }
                let (a, b) = (adj.offsets[v] as usize, adj.offsets[v + 1] as usize);
                // An edge used by a single face is on the open boundary.
                if adj.weights[a..b].contains(&1.0) {
                    steep[v] = true;
                }
            }
        }
        if options.crease_is_rim {
            mark_creases(desc, &seed, cos_rim, &mut steep);
        }
        let steep_vertices: Vec<u32> = (0..n as u32).filter(|&v| steep[v as usize]).collect();
        let pts: Vec<[f64; 3]> = steep_vertices
            .iter()
            .map(|&v| {
                let p = desc.positions_cm[v as usize];
                [p.x, p.y, p.z]
            })
            .collect();
        let tree = if pts.is_empty() {
            None
        } else {
            ImmutableKdTree::new_from_slice(&pts).ok()
        };
        Self {
            steep_vertices,
            tree,
        }
    }

    /// Distance in cm to the nearest steep vertex; `None` when there is no rim at all.
    pub fn distance(&self, p: &Point3<f64>) -> Option<f64> {
        let tree = self.tree.as_ref()?;
        let r = tree
            .query(&[p.x, p.y, p.z])
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        Some(r.distance.sqrt())
    }

    /// The reference's graded rim deficit: 1 on the rim, 0 at or beyond `min_rim_dist`.
    pub fn deficit(&self, p: &Point3<f64>, min_rim_dist: f64) -> f64 {
        match self.distance(p) {
            Some(d) => (1.0 - d / min_rim_dist).max(0.0),
            None => 0.0,
        }
    }
}

/// Marks both ends of every edge whose two faces' normals differ by more than the rim angle,
/// for edges touching a `seed` vertex.
fn mark_creases(desc: &MeshDescriptors, seed: &[bool], cos_rim: f64, steep: &mut [bool]) {
    let normal = |f: &[u32; 3]| {
        let [a, b, c] = f.map(|v| desc.positions_cm[v as usize]);
        let n = (b - a).cross(&(c - a));
        n / (n.norm() + 1e-30)
    };
    let mut edges: Vec<(u64, u32)> = Vec::with_capacity(desc.faces.len() * 3);
    for (fi, f) in desc.faces.iter().enumerate() {
        for (a, b) in [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])] {
            if !(seed[a as usize] || seed[b as usize]) {
                continue;
            }
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            edges.push((((lo as u64) << 32) | hi as u64, fi as u32));
        }
    }
    edges.sort_unstable();
    for pair in edges.windows(2) {
        let ((e0, f0), (e1, f1)) = (pair[0], pair[1]);
        if e0 != e1 {
            continue;
        }
        let d = normal(&desc.faces[f0 as usize]).dot(&normal(&desc.faces[f1 as usize]));
        if d < cos_rim {
            steep[(e0 >> 32) as usize] = true;
            steep[(e0 & 0xffff_ffff) as usize] = true;
        }
    }
}
