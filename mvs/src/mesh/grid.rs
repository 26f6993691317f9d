//! The regular node grid the indicator function lives on: a box around the samples, cubic cells of
//! side `h`, node counts chosen so the multigrid can halve every axis several times.

use nalgebra::{Point3, Vector3};

/// A regular grid of `dims[0] * dims[1] * dims[2]` nodes, x fastest. Node (i, j, k) sits at
/// `origin + h * (i, j, k)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Grid {
    pub origin: Vector3<f64>,
    pub h: f64,
    pub dims: [usize; 3],
}

impl Grid {
    /// A grid with `2^depth` cells along the longest side of the padded bounding box; the other
    /// sides get as many cells as they need, rounded up to a multiple of `2^(depth - 4)` so every
    /// axis coarsens down to the same level.
    pub fn around(lo: Vector3<f64>, hi: Vector3<f64>, depth: u32, padding: f64) -> Self {
        let extent = hi - lo;
        let longest = extent.max().max(1e-12) * (1.0 + 2.0 * padding);
        let cells_longest = 1usize << depth;
        let h = longest / cells_longest as f64;
        let multiple = 1usize << depth.saturating_sub(4);
        let mut dims = [0usize; 3];
        let mut origin = Vector3::zeros();
        for a in 0..3 {
            let needed = (extent[a] * (1.0 + 2.0 * padding) / h).ceil() as usize;
            let cells = needed.div_ceil(multiple).max(2) * multiple;
            let cells = cells.min(cells_longest);
            dims[a] = cells + 1;
            // Centre the box of this axis on the samples.
            let centre = 0.5 * (lo[a] + hi[a]);
            origin[a] = centre - 0.5 * cells as f64 * h;
        }
        Self { origin, h, dims }
    }

    pub fn len(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Continuous grid coordinates (in cells) of a point.
    #[inline]
    pub fn grid_coords(&self, p: &Point3<f64>) -> Vector3<f64> {
        (p.coords - self.origin) / self.h
    }

    #[inline]
    pub fn node_position(&self, i: usize, j: usize, k: usize) -> Vector3<f64> {
        self.origin + Vector3::new(i as f64, j as f64, k as f64) * self.h
    }

    /// The 8 nodes around grid coordinate `g` with their trilinear weights, or `None` when `g`
    /// lies outside the node box. `offset` shifts the lattice (used for the staggered edge
    /// lattices); the returned indices are of the base (i, j, k) of the lattice cell.
    #[inline]
    pub fn trilinear(&self, g: Vector3<f64>, extent: [usize; 3]) -> Option<([usize; 3], [f64; 3])> {
        let mut base = [0usize; 3];
        let mut frac = [0f64; 3];
        for a in 0..3 {
            if g[a].is_nan() || g[a] < 0.0 || extent[a] < 2 {
                return None;
            }
            let f = g[a].floor();
            let mut b = f as usize;
            let mut t = g[a] - f;
            if b + 1 >= extent[a] {
                if b + 1 == extent[a] && t == 0.0 {
                    // Exactly on the last node: use the last cell with t = 1.
                    b -= 1;
                    t = 1.0;
                } else {
                    return None;
                }
            }
            base[a] = b;
            frac[a] = t;
        }
        Some((base, frac))
    }
}

/// Trilinear weight of corner `c` (bits x, y, z) of a cell with fractional position `t`.
#[inline]
pub(crate) fn corner_weight(c: usize, t: [f64; 3]) -> f64 {
    let w = |bit: usize, t: f64| if bit == 0 { 1.0 - t } else { t };
    w(c & 1, t[0]) * w((c >> 1) & 1, t[1]) * w((c >> 2) & 1, t[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_covers_the_box_and_coarsens() {
        let lo = Vector3::new(-1.0, 0.0, 2.0);
        let hi = Vector3::new(3.0, 1.0, 2.5);
        let g = Grid::around(lo, hi, 7, 0.1);
        assert_eq!(g.dims[0], 129);
        for a in 0..3 {
            let cells = g.dims[a] - 1;
            assert_eq!(cells % 8, 0, "axis {a}: {cells} cells");
            assert!(g.origin[a] < lo[a] && g.origin[a] + cells as f64 * g.h > hi[a]);
        }
        let t = [0.25, 0.5, 0.75];
        let s: f64 = (0..8).map(|c| corner_weight(c, t)).sum();
        assert!((s - 1.0).abs() < 1e-12);
    }
}
