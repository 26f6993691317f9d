//! From oriented samples to the screened Poisson system on the grid.
//!
//! Each sample stands for a patch of surface of area `A_p ~ h^2 / D(p)`, where `D` is the
//! trilinearly splatted sample count read back at the sample (so dense regions do not dominate).
//! Its normal, times that weight, is splatted onto the staggered edge lattices (the x component
//! onto the x-edges, ...), which discretises the vector field `V`; the right-hand side is then
//! `-div V` of the node Laplacian's normal equations. The screening term
//! `alpha * sum_p w_p chi(p)^2` is lumped onto the nodes around each sample.

use nalgebra::{Point3, Vector3};

use super::grid::{corner_weight, Grid};

/// The assembled system and the per-sample weights.
pub(crate) struct System {
    pub b: Vec<f32>,
    pub s: Vec<f32>,
    /// `w_p = 1 / D(p)` per sample (0 for samples that were skipped).
    pub weights: Vec<f64>,
}

/// Grid nodes of the 8 corners of the lattice cell at `base` on a lattice with node spacing of
/// the grid (the staggered lattices share the grid's node indexing for their base corner).
#[inline]
fn corner_node(grid: &Grid, base: [usize; 3], c: usize) -> usize {
    grid.index(
        base[0] + (c & 1),
        base[1] + ((c >> 1) & 1),
        base[2] + ((c >> 2) & 1),
    )
}

/// Builds `b`, `s` and the sample weights. Samples outside the grid are skipped (the grid is
/// built around them, so none are in practice).
pub(crate) fn assemble(
    grid: &Grid,
    points: &[Point3<f64>],
    normals: &[Vector3<f64>],
    point_weight: f64,
) -> System {
    let n = grid.len();
    let d = grid.dims;
    // Sample density on the nodes.
    let mut counts = vec![0f32; n];
    let cells: Vec<Option<([usize; 3], [f64; 3])>> = points
        .iter()
        .map(|p| grid.trilinear(grid.grid_coords(p), d))
        .collect();
    for cell in cells.iter().flatten() {
        let (base, t) = *cell;
        for c in 0..8 {
            counts[corner_node(grid, base, c)] += corner_weight(c, t) as f32;
        }
    }
    let weights: Vec<f64> = cells
        .iter()
        .map(|cell| match cell {
            Some((base, t)) => {
                let density: f64 = (0..8)
                    .map(|c| corner_weight(c, *t) * counts[corner_node(grid, *base, c)] as f64)
                    .sum();
                if density > 0.0 {
                    1.0 / density
                } else {
                    0.0
                }
            }
            None => 0.0,
        })
        .collect();
    drop(counts);

    let mut b = vec![0f32; n];
    let mut s = vec![0f32; n];
    let strides = [1usize, d[0], d[0] * d[1]];
    for ((p, normal), (&w, cell)) in points.iter().zip(normals).zip(weights.iter().zip(&cells)) {
        let Some((base, t)) = cell else { continue };
        if w == 0.0 {
            continue;
        }
        for c in 0..8 {
            s[corner_node(grid, *base, c)] += (point_weight * w * corner_weight(c, *t)) as f32;
        }
        let g = grid.grid_coords(p);
        for axis in 0..3 {
            // The axis-edge lattice: nodes at the edge midpoints, one fewer along `axis`.
            let mut extent = d;
            extent[axis] -= 1;
            let mut shifted = g;
            shifted[axis] -= 0.5;
            let Some((eb, et)) = grid.trilinear(shifted, extent) else {
                continue;
            };
            let strength = normal[axis] * w;
            for c in 0..8 {
                let v = (strength * corner_weight(c, et)) as f32;
                let tail = corner_node(grid, eb, c);
                b[tail] -= v;
                b[tail + strides[axis]] += v;
            }
        }
    }
    System { b, s, weights }
}

/// Trilinear interpolation of node values at a point (`None` outside the grid).
pub(crate) fn interpolate(grid: &Grid, values: &[f32], p: &Point3<f64>) -> Option<f64> {
    let (base, t) = grid.trilinear(grid.grid_coords(p), grid.dims)?;
    Some(
        (0..8)
            .map(|c| corner_weight(c, t) * values[corner_node(grid, base, c)] as f64)
            .sum(),
    )
}
