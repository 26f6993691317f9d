//! Iso-surface extraction by marching cubes on the node grid.
//!
//! The 256-case table is derived at start-up rather than typed in: on each cube face the edge
//! crossings are paired so that positive corners are kept apart (the same rule seen from both
//! cubes that share the face, so neighbouring cubes always agree and the surface has no
//! ambiguity holes), the face segments are chained into loops and each loop is fanned into
//! triangles. Triangles face the positive side. One vertex per crossed grid edge, shared by the
//! cubes around it: for a closed level set the mesh is watertight.

use std::sync::OnceLock;

use nalgebra::Point3;
use rayon::prelude::*;

use super::grid::Grid;

/// The 12 cube edges as (corner, axis); corner bits are x = 1, y = 2, z = 4.
const EDGES: [(usize, usize); 12] = [
    (0, 0),
    (2, 0),
    (4, 0),
    (6, 0),
    (0, 1),
    (1, 1),
    (4, 1),
    (5, 1),
    (0, 2),
    (1, 2),
    (2, 2),
    (3, 2),
];

fn edge_of(a: usize, b: usize) -> usize {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    let axis = (hi ^ lo).trailing_zeros() as usize;
    EDGES
        .iter()
        .position(|&(c, ax)| c == lo && ax == axis)
        .unwrap_or(usize::MAX)
}

/// Triangles (as local edge ids) of every sign configuration; bit c of the case is set when
/// corner c is positive.
fn table() -> &'static [Vec<[u8; 3]>; 256] {
    static TABLE: OnceLock<[Vec<[u8; 3]>; 256]> = OnceLock::new();
    TABLE.get_or_init(|| std::array::from_fn(build_case))
}

fn build_case(case: usize) -> Vec<[u8; 3]> {
    let positive = |c: usize| (case >> c) & 1 == 1;
    // next[e] = the edge the surface loop goes to after edge e.
    let mut next = [usize::MAX; 12];
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        for side in 0..2 {
            // Face corners counter-clockwise seen from outside the cube.
            let square = [(0, 0), (1, 0), (1, 1), (0, 1)];
            let mut corners: Vec<usize> = square
                .iter()
                .map(|&(a, b)| (side << axis) | (a << u) | (b << v))
                .collect();
            if side == 0 {
                corners.reverse();
            }
            // Crossings in counter-clockwise order: (edge, entering the positive region).
            let crossings: Vec<(usize, bool)> = (0..4)
                .filter_map(|q| {
                    let (a, b) = (corners[q], corners[(q + 1) % 4]);
                    (positive(a) != positive(b)).then(|| (edge_of(a, b), positive(b)))
                })
                .collect();
            let m = crossings.len();
            for (q, &(edge_in, entering)) in crossings.iter().enumerate() {
                if entering {
                    // The positive arc runs from here to the next crossing; the segment closes
                    // it from that crossing back to this one.
                    let edge_out = crossings[(q + 1) % m].0;
                    next[edge_out] = edge_in;
                }
            }
        }
    }
    let mut triangles = Vec::new();
    let mut seen = [false; 12];
    for start in 0..12 {
        if next[start] == usize::MAX || seen[start] {
            continue;
        }
        let mut ring = Vec::new();
        let mut e = start;
        while !seen[e] && e != usize::MAX {
            seen[e] = true;
            ring.push(e as u8);
            e = next[e];
        }
        for t in 1..ring.len().saturating_sub(1) {
            triangles.push([ring[0], ring[t], ring[t + 1]]);
        }
    }
    triangles
}

/// Triangles of the level set `values = 0` (values at the grid nodes). Returns positions and
/// faces; vertices are ordered by grid edge, so the result is deterministic.
pub(crate) fn extract(grid: &Grid, values: &[f32]) -> (Vec<Point3<f32>>, Vec<[u32; 3]>) {
    let d = grid.dims;
    let plane = d[0] * d[1];
    let positive = |idx: usize| values[idx] >= 0.0;
    let strides = [1, d[0], plane];
    // Pass 1: one vertex per crossed edge, keyed by 3 * node + axis (sorted by construction).
    let per_plane: Vec<(Vec<u64>, Vec<Point3<f32>>)> = (0..d[2])
        .into_par_iter()
        .map(|k| {
            let mut keys = Vec::new();
            let mut points = Vec::new();
            for j in 0..d[1] {
                for i in 0..d[0] {
                    let idx = grid.index(i, j, k);
                    let ijk = [i, j, k];
                    for axis in 0..3 {
                        if ijk[axis] + 1 >= d[axis] {
                            continue;
                        }
                        let other = idx + strides[axis];
                        if positive(idx) == positive(other) {
                            continue;
                        }
                        let (fa, fb) = (values[idx] as f64, values[other] as f64);
                        // Kept off the nodes so no two vertices coincide.
                        let t = (fa / (fa - fb)).clamp(1e-3, 1.0 - 1e-3);
                        let mut p = grid.node_position(i, j, k);
                        p[axis] += t * grid.h;
                        keys.push(3 * idx as u64 + axis as u64);
                        points.push(Point3::new(p.x as f32, p.y as f32, p.z as f32));
                    }
                }
            }
            (keys, points)
        })
        .collect();
    let mut keys = Vec::new();
    let mut positions = Vec::new();
    for (k, p) in per_plane {
        keys.extend(k);
        positions.extend(p);
    }
    let table = table();
    // Pass 2: the triangles of every cube.
    let faces: Vec<[u32; 3]> = (0..d[2].saturating_sub(1))
        .into_par_iter()
        .flat_map_iter(|k| {
            let mut out = Vec::new();
            for j in 0..d[1] - 1 {
                for i in 0..d[0] - 1 {
                    let base = grid.index(i, j, k);
                    let corner = |c: usize| {
                        base + (c & 1) * strides[0]
                            + ((c >> 1) & 1) * strides[1]
                            + ((c >> 2) & 1) * strides[2]
                    };
                    let case = (0..8).fold(0usize, |acc, c| {
                        acc | (usize::from(positive(corner(c))) << c)
                    });
                    if case == 0 || case == 255 {
                        continue;
                    }
                    for tri in &table[case] {
                        let mut f = [0u32; 3];
                        for (slot, &e) in f.iter_mut().zip(tri) {
                            let (c, axis) = EDGES[e as usize];
                            let key = 3 * corner(c) as u64 + axis as u64;
                            // Every crossed edge got a vertex in pass 1.
                            *slot = keys.binary_search(&key).unwrap_or(0) as u32;
                        }
                        out.push(f);
                    }
                }
            }
            out
        })
        .collect();
    (positions, faces)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_closes_its_loops() {
        for case in 1..255usize {
            let tris = build_case(case);
            assert!(
                !tris.is_empty() && tris.len() <= 12,
                "case {case}: {}",
                tris.len()
            );
            // Crossed edges of the case are exactly the edges used by its triangles.
            let crossed: Vec<usize> = (0..12)
                .filter(|&e| {
                    let (c, axis) = EDGES[e];
                    ((case >> c) & 1) != ((case >> (c | (1 << axis))) & 1)
                })
                .collect();
            let mut used: Vec<usize> = tris.iter().flatten().map(|&e| e as usize).collect();
            used.sort_unstable();
            used.dedup();
            assert_eq!(used, crossed, "case {case}");
        }
        assert!(build_case(0).is_empty() && build_case(255).is_empty());
    }
}
