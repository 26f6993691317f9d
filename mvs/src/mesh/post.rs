//! Clean-up of the extracted surface: trimming of faces far from the samples (the Poisson surface
//! closes holes and wraps open scenes; PoissonRecon's SurfaceTrimmer removes those parts by
//! density, we use the distance to the nearest sample compared with the grid cell and with the
//! local sample spacing, the same signal), connected components, vertex colours from the nearest
//! sample and vertex normals.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Point3, Vector3};
use rayon::prelude::*;

use crate::MvsError;

/// A k-d tree over the samples for the trimming queries.
pub(crate) struct SampleTree {
    points: Vec<[f32; 3]>,
    tree: ImmutableKdTree<f32, 3>,
}

impl SampleTree {
    pub fn new(samples: &[Point3<f32>]) -> Result<Self, MvsError> {
        let points: Vec<[f32; 3]> = samples.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&points)
            .map_err(|e| MvsError::InvalidOption(format!("k-d tree construction failed: {e:?}")))?;
        Ok(Self { points, tree })
    }

    /// Nearest-sample index and distance of every query point.
    pub fn nearest(&self, queries: &[Point3<f32>]) -> Vec<(u32, f32)> {
        queries
            .par_iter()
            .map(|q| {
                let nn = self
                    .tree
                    .query(&[q.x, q.y, q.z])
                    .nearest_one::<SquaredEuclidean<f32>>()
                    .execute();
                (nn.item, nn.distance.max(0.0).sqrt())
            })
            .collect()
    }

    /// The local sample spacing at every sample: the distance to its `k`-th nearest other
    /// sample, then the median of that over the sample and its `k` neighbours, so an isolated
    /// outlier takes the spacing of the surface around it rather than its own large gap.
    pub fn spacing(&self, k: usize) -> Vec<f32> {
        let n = self.points.len();
        if n < 2 {
            return vec![0.0; n];
        }
        let k = k.clamp(1, n - 1);
        // k + 1: the query point itself comes back first.
        let count = NonZeroUsize::new(k + 1).unwrap_or(NonZeroUsize::MIN);
        let neighbours: Vec<(f32, Vec<u32>)> = self
            .points
            .par_iter()
            .map(|p| {
                let nn = self
                    .tree
                    .query(p)
                    .nearest_n::<SquaredEuclidean<f32>>(count)
                    .execute();
                let far = nn.last().map_or(0.0, |e| e.distance.max(0.0).sqrt());
                (far, nn.iter().map(|e| e.item).collect())
            })
            .collect();
        neighbours
            .par_iter()
            .map(|(_, around)| {
                let mut gaps: Vec<f32> = around.iter().map(|&j| neighbours[j as usize].0).collect();
                let mid = gaps.len() / 2;
                *gaps.select_nth_unstable_by(mid, f32::total_cmp).1
            })
            .collect()
    }
}

fn find(parent: &mut [u32], mut v: u32) -> u32 {
    while parent[v as usize] != v {
        let up = parent[parent[v as usize] as usize];
        parent[v as usize] = up;
        v = up;
    }
    v
}

/// Component id (the root vertex) of every face, faces joined through shared vertices.
pub(crate) fn face_components(num_vertices: usize, faces: &[[u32; 3]]) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..num_vertices as u32).collect();
    for f in faces {
        let a = find(&mut parent, f[0]);
        for &v in &f[1..] {
            let r = find(&mut parent, v);
            if r != a {
                let (lo, hi) = if r < a { (r, a) } else { (a, r) };
                parent[hi as usize] = lo;
            }
        }
    }
    faces.iter().map(|f| find(&mut parent, f[0])).collect()
}

/// Which faces to keep: those in the `keep_largest` largest components (all when `None`) that
/// also have at least `min_faces` faces and at least `min_share` of the largest one's faces.
pub(crate) fn keep_components(
    num_vertices: usize,
    faces: &[[u32; 3]],
    keep_largest: Option<usize>,
    min_faces: usize,
    min_share: f64,
) -> Vec<bool> {
    let component = face_components(num_vertices, faces);
    let mut size = std::collections::HashMap::<u32, usize>::new();
    for &c in &component {
        *size.entry(c).or_insert(0) += 1;
    }
    let mut ranked: Vec<(u32, usize)> = size.into_iter().collect();
    // Largest first; ties by id so the choice is deterministic.
    ranked.sort_unstable_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let limit = keep_largest.unwrap_or(usize::MAX);
    let largest = ranked.first().map_or(0, |&(_, n)| n);
    let min_faces = min_faces.max((min_share * largest as f64).ceil() as usize);
    let kept: std::collections::HashSet<u32> = ranked
        .iter()
        .take(limit)
        .filter(|&&(_, n)| n >= min_faces)
        .map(|&(c, _)| c)
        .collect();
    component.iter().map(|c| kept.contains(c)).collect()
}

/// Drops the faces not kept and the vertices no face uses; returns the old index of every kept
/// vertex.
pub(crate) fn compact(
    positions: &mut Vec<Point3<f32>>,
    faces: &mut Vec<[u32; 3]>,
    keep_face: &[bool],
) -> Vec<u32> {
    let mut kept_faces: Vec<[u32; 3]> = faces
        .iter()
        .zip(keep_face)
        .filter(|(_, &k)| k)
        .map(|(f, _)| *f)
        .collect();
    let mut new_index = vec![u32::MAX; positions.len()];
    let mut old_of_new = Vec::new();
    for f in &mut kept_faces {
        for v in f.iter_mut() {
            let slot = &mut new_index[*v as usize];
            if *slot == u32::MAX {
                *slot = old_of_new.len() as u32;
                old_of_new.push(*v);
            }
            *v = *slot;
        }
    }
    *positions = old_of_new.iter().map(|&o| positions[o as usize]).collect();
    *faces = kept_faces;
    old_of_new
}

/// Area-weighted vertex normals (faces are counter-clockwise seen from outside).
pub(crate) fn vertex_normals(positions: &[Point3<f32>], faces: &[[u32; 3]]) -> Vec<Vector3<f32>> {
    let mut normals = vec![Vector3::zeros(); positions.len()];
    for f in faces {
        let [a, b, c] = f.map(|v| positions[v as usize]);
        let n = (b - a).cross(&(c - a));
        for &v in f {
            normals[v as usize] += n;
        }
    }
    for n in &mut normals {
        let len = n.norm();
        *n = if len > 0.0 { *n / len } else { Vector3::z() };
    }
    normals
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_and_compaction() {
        // Two triangles sharing an edge, and a separate one.
        let mut positions: Vec<Point3<f32>> =
            (0..7).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect();
        let mut faces = vec![[0, 1, 2], [1, 2, 3], [4, 5, 6]];
        let keep = keep_components(positions.len(), &faces, Some(1), 0, 0.0);
        assert_eq!(keep, vec![true, true, false]);
        let old = compact(&mut positions, &mut faces, &keep);
        assert_eq!(old, vec![0, 1, 2, 3]);
        assert_eq!(faces, vec![[0, 1, 2], [1, 2, 3]]);
        let keep = keep_components(7, &[[0, 1, 2], [1, 2, 3], [4, 5, 6]], None, 2, 0.0);
        assert_eq!(keep, vec![true, true, false]);
        // The lone triangle is half the size of the largest component.
        let faces = [[0, 1, 2], [1, 2, 3], [4, 5, 6]];
        assert_eq!(keep_components(7, &faces, None, 0, 0.5), vec![true; 3]);
        assert_eq!(keep_components(7, &faces, None, 0, 0.51), keep);
    }
}
