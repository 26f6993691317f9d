//! What the refinement needs of the mesh's connectivity: one-ring neighbours (with the border
//! neighbours of border vertices apart), area-weighted vertex normals, local edge lengths.

use nalgebra::Vector3;

/// Neighbours per vertex in CSR layout.
pub(crate) struct Rings {
    offsets: Vec<usize>,
    items: Vec<u32>,
}

impl Rings {
    /// The neighbours of vertex `v`.
    pub fn of(&self, v: usize) -> &[u32] {
        &self.items[self.offsets[v]..self.offsets[v + 1]]
    }

    fn from_lists(lists: Vec<Vec<u32>>) -> Self {
        let mut offsets = Vec::with_capacity(lists.len() + 1);
        offsets.push(0);
        let mut items = Vec::with_capacity(lists.iter().map(Vec::len).sum());
        for l in lists {
            items.extend(l);
            offsets.push(items.len());
        }
        Self { offsets, items }
    }
}

/// The one-ring of every vertex, and for border vertices (on an edge of one face only) the
/// neighbours along the border: smoothing a border vertex towards its whole ring would pull
/// the border inwards, towards its border neighbours it straightens a frayed border.
pub(crate) struct Topology {
    pub ring: Rings,
    /// Empty for inner vertices.
    pub border: Rings,
}

impl Topology {
    pub fn new(num_vertices: usize, faces: &[[u32; 3]]) -> Self {
        // Each undirected edge with the number of faces using it.
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(faces.len() * 3);
        for f in faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                if a != b {
                    edges.push((a.min(b), a.max(b)));
                }
            }
        }
        edges.sort_unstable();
        let mut ring = vec![Vec::new(); num_vertices];
        let mut border = vec![Vec::new(); num_vertices];
        let mut i = 0;
        while i < edges.len() {
            let mut j = i + 1;
            while j < edges.len() && edges[j] == edges[i] {
                j += 1;
            }
            let (a, b) = edges[i];
            ring[a as usize].push(b);
            ring[b as usize].push(a);
            if j - i == 1 {
                border[a as usize].push(b);
                border[b as usize].push(a);
            }
            i = j;
        }
        Self {
            ring: Rings::from_lists(ring),
            border: Rings::from_lists(border),
        }
    }
}

/// Area-weighted vertex normals (zero for vertices of degenerate faces only).
pub(crate) fn vertex_normals(positions: &[Vector3<f64>], faces: &[[u32; 3]]) -> Vec<Vector3<f64>> {
    let mut normals = vec![Vector3::zeros(); positions.len()];
    for f in faces {
        let [a, b, c] = f.map(|v| positions[v as usize]);
        // Twice the area times the unit normal.
        let n = (b - a).cross(&(c - a));
        for &v in f {
            normals[v as usize] += n;
        }
    }
    for n in &mut normals {
        *n = n.try_normalize(0.0).unwrap_or_else(Vector3::zeros);
    }
    normals
}

/// Mean length of the edges at each vertex (0 for isolated vertices).
pub(crate) fn mean_edge_lengths(positions: &[Vector3<f64>], ring: &Rings) -> Vec<f64> {
    (0..positions.len())
        .map(|v| {
            let n = ring.of(v);
            if n.is_empty() {
                return 0.0;
            }
            n.iter()
                .map(|&u| (positions[u as usize] - positions[v]).norm())
                .sum::<f64>()
                / n.len() as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_square_of_two_triangles_has_four_border_vertices() {
        let faces = [[0, 1, 2], [0, 2, 3]];
        let t = Topology::new(4, &faces);
        assert_eq!(t.ring.of(0).len(), 3);
        assert_eq!(t.ring.of(1).len(), 2);
        // The diagonal 0-2 is inner: 0's border neighbours are 1 and 3.
        let mut b = t.border.of(0).to_vec();
        b.sort();
        assert_eq!(b, vec![1, 3]);
        let p = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(1.0, 1.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
        ];
        let n = vertex_normals(&p, &faces);
        assert!((n[0] - Vector3::z()).norm() < 1e-12);
        let e = mean_edge_lengths(&p, &t.ring);
        assert!((e[1] - 1.0).abs() < 1e-12);
        assert!((e[0] - (2.0 + 2f64.sqrt()) / 3.0).abs() < 1e-12);
    }
}
