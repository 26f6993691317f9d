//! A k-d tree over f64 points of any dimension, with bounding boxes per node, for the
//! core-distance k-NN queries and the Boruvka nearest-other-component queries.
//! Points are stored reordered (tree order) so that a node is a contiguous range.

/// One node: the points `start..end` (tree order) and, for inner nodes, two children.
#[derive(Debug, Clone, Copy)]
pub struct Node {
    pub start: u32,
    pub end: u32,
    /// Child node ids; `u32::MAX` for leaves.
    pub left: u32,
    pub right: u32,
}

impl Node {
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.left == u32::MAX
    }
}

pub struct KdTree {
    pub dim: usize,
    /// Points in tree order, row-major.
    pub points: Vec<f64>,
    /// `order[t]` is the input index of tree point t.
    pub order: Vec<u32>,
    pub nodes: Vec<Node>,
    /// Per node: lower corner then upper corner (2 * dim values).
    pub bbox: Vec<f64>,
}

const LEAF_SIZE: usize = 24;

impl KdTree {
    /// Builds the tree; `points` is n x dim row-major.
    pub fn build(points: &[f64], dim: usize) -> Self {
        let n = points.len().checked_div(dim).unwrap_or(0);
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut nodes = Vec::with_capacity(2 * n / LEAF_SIZE + 2);
        let mut bbox = Vec::new();
        if n > 0 {
            build_rec(points, dim, &mut order, 0, n, &mut nodes, &mut bbox);
        }
        let mut reordered = Vec::with_capacity(n * dim);
        for &i in &order {
            reordered.extend_from_slice(&points[i as usize * dim..(i as usize + 1) * dim]);
        }
        KdTree {
            dim,
            points: reordered,
            order,
            nodes,
            bbox,
        }
    }

    #[inline]
    pub fn point(&self, t: usize) -> &[f64] {
        &self.points[t * self.dim..(t + 1) * self.dim]
    }

    /// Squared distance from `q` to the box of `node` (0 inside).
    #[inline]
    pub fn box_dist2(&self, node: usize, q: &[f64]) -> f64 {
        let d = self.dim;
        let lo = &self.bbox[2 * d * node..2 * d * node + d];
        let hi = &self.bbox[2 * d * node + d..2 * d * (node + 1)];
        let mut s = 0.0;
        for k in 0..d {
            let x = q[k];
            let e = if x < lo[k] {
                lo[k] - x
            } else if x > hi[k] {
                x - hi[k]
            } else {
                0.0
            };
            s += e * e;
        }
        s
    }

    /// [`KdTree::box_dist2`], or any value above `bound` once the partial sum exceeds it.
    #[inline]
    pub fn box_dist2_within(&self, node: usize, q: &[f64], bound: f64) -> f64 {
        let d = self.dim;
        let lo = &self.bbox[2 * d * node..2 * d * node + d];
        let hi = &self.bbox[2 * d * node + d..2 * d * (node + 1)];
        let mut s = 0.0;
        for k in 0..d {
            let x = q[k];
            let e = (lo[k] - x).max(x - hi[k]).max(0.0);
            s += e * e;
            if s > bound {
                return s;
            }
        }
        s
    }

    /// Squared distance between the boxes of nodes `a` and `b` (0 if they overlap).
    #[inline]
    pub fn box_box_dist2(&self, a: usize, b: usize) -> f64 {
        let d = self.dim;
        let (alo, ahi) = (
            &self.bbox[2 * d * a..2 * d * a + d],
            &self.bbox[2 * d * a + d..2 * d * (a + 1)],
        );
        let (blo, bhi) = (
            &self.bbox[2 * d * b..2 * d * b + d],
            &self.bbox[2 * d * b + d..2 * d * (b + 1)],
        );
        let mut s = 0.0;
        for k in 0..d {
            let e = (alo[k] - bhi[k]).max(blo[k] - ahi[k]).max(0.0);
            s += e * e;
        }
        s
    }

    /// The `k` nearest tree points to tree point `t` (itself included, as sklearn's query
    /// does), as ascending squared distances and tree indices, written into `out_d2`/`out_i`.
    pub fn knn(&self, t: usize, k: usize, out_d2: &mut Vec<f64>, out_i: &mut Vec<u32>) {
        out_d2.clear();
        out_i.clear();
        if self.nodes.is_empty() || k == 0 {
            return;
        }
        let q = self.point(t);
        self.knn_rec(0, q, k, out_d2, out_i);
    }

    fn knn_rec(&self, node: usize, q: &[f64], k: usize, bd: &mut Vec<f64>, bi: &mut Vec<u32>) {
        let nd = self.nodes[node];
        if nd.is_leaf() {
            for p in nd.start as usize..nd.end as usize {
                let worst = if bd.len() < k {
                    f64::INFINITY
                } else {
                    bd[bd.len() - 1]
                };
                let d2 = dist2_within(q, self.point(p), worst);
                if d2 < worst {
                    // Insert keeping ascending order (ties: earlier found first).
                    let mut pos = bd.len();
                    while pos > 0 && bd[pos - 1] > d2 {
                        pos -= 1;
                    }
                    bd.insert(pos, d2);
                    bi.insert(pos, p as u32);
                    if bd.len() > k {
                        bd.pop();
                        bi.pop();
                    }
                }
            }
            return;
        }
        let (l, r) = (nd.left as usize, nd.right as usize);
        // Truncated distances only above the bound: same order and pruning as exact ones.
        let worst = if bd.len() < k {
            f64::INFINITY
        } else {
            bd[bd.len() - 1]
        };
        let dl = self.box_dist2_within(l, q, worst);
        let dr = self.box_dist2_within(r, q, worst);
        let (first, df, second, ds) = if dl <= dr {
            (l, dl, r, dr)
        } else {
            (r, dr, l, dl)
        };
        if bd.len() < k || df <= bd[bd.len() - 1] {
            self.knn_rec(first, q, k, bd, bi);
        }
        if bd.len() < k || ds <= bd[bd.len() - 1] {
            self.knn_rec(second, q, k, bd, bi);
        }
    }
}

/// [`dist2`], or any value above `bound` once the partial sum exceeds it: sums of
/// non-negative terms only grow, so the exact sum would exceed `bound` as well, and sums
/// not above `bound` are bit-identical to [`dist2`].
#[inline]
pub fn dist2_within(a: &[f64], b: &[f64], bound: f64) -> f64 {
    let mut s = 0.0;
    let d = a.len().min(b.len());
    let mut k = 0;
    while k + 4 <= d {
        for j in k..k + 4 {
            let e = a[j] - b[j];
            s += e * e;
        }
        if s > bound {
            return s;
        }
        k += 4;
    }
    for j in k..d {
        let e = a[j] - b[j];
        s += e * e;
    }
    s
}

/// Squared Euclidean distance, summed over dimensions in order (as sklearn's KDTree).
#[inline]
pub fn dist2(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for k in 0..a.len() {
        let e = a[k] - b[k];
        s += e * e;
    }
    s
}

fn build_rec(
    points: &[f64],
    dim: usize,
    order: &mut [u32],
    start: usize,
    end: usize,
    nodes: &mut Vec<Node>,
    bbox: &mut Vec<f64>,
) -> u32 {
    let id = nodes.len();
    nodes.push(Node {
        start: start as u32,
        end: end as u32,
        left: u32::MAX,
        right: u32::MAX,
    });
    let mut lo = vec![f64::INFINITY; dim];
    let mut hi = vec![f64::NEG_INFINITY; dim];
    for &i in &order[start..end] {
        let p = &points[i as usize * dim..(i as usize + 1) * dim];
        for k in 0..dim {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    bbox.extend_from_slice(&lo);
    bbox.extend_from_slice(&hi);
    if end - start <= LEAF_SIZE {
        return id as u32;
    }
    let mut axis = 0;
    let mut spread = -1.0;
    for k in 0..dim {
        if hi[k] - lo[k] > spread {
            spread = hi[k] - lo[k];
            axis = k;
        }
    }
    if spread <= 0.0 {
        // All points identical: keep one (large) leaf.
        return id as u32;
    }
    let mid = (start + end) / 2;
    order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
        points[a as usize * dim + axis].total_cmp(&points[b as usize * dim + axis])
    });
    let left = build_rec(points, dim, order, start, mid, nodes, bbox);
    let right = build_rec(points, dim, order, mid, end, nodes, bbox);
    nodes[id].left = left;
    nodes[id].right = right;
    id as u32
}
