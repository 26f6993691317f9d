//! A k-d tree over f64 points of any dimension, with bounding boxes per node, for the
//! core-distance k-NN queries and the Boruvka nearest-other-component queries.
//! Points are stored reordered (tree order) so that a node is a contiguous range.

use super::filter::Points32;

/// One node: the points `start..end` (tree order) and, for inner nodes, two children.
#[derive(Debug, Clone, Copy)]
pub struct Node {
    /// First point of the node (tree order).
    pub start: u32,
    /// One past the last point of the node.
    pub end: u32,
    /// Child node ids; `u32::MAX` for leaves.
    pub left: u32,
    /// Right child node id; `u32::MAX` for leaves.
    pub right: u32,
}

impl Node {
    /// True for a leaf (no children).
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.left == u32::MAX
    }
}

/// The k-d tree: reordered points, nodes and their bounding boxes.
pub struct KdTree {
    /// Dimension of the points.
    pub dim: usize,
    /// Points in tree order, row-major.
    pub points: Vec<f64>,
    /// `order[t]` is the input index of tree point t.
    pub order: Vec<u32>,
    /// Nodes; node 0 is the root.
    pub nodes: Vec<Node>,
    /// Per node: lower corner then upper corner (2 * dim values).
    pub bbox: Vec<f64>,
    /// Points again, dimension-major within each leaf, each leaf padded to a multiple of
    /// [`LANES`] points (far-away padding): coordinate `k` of point `j` of a leaf is at
    /// `soa_start[leaf] + k * padded_len + j`, so that distances to a whole leaf vectorise.
    pub soa: Vec<f64>,
    /// Per node: where its block starts in `soa` (leaves only).
    pub soa_start: Vec<usize>,
    /// Ids of the leaf nodes, in tree order.
    pub leaves: Vec<u32>,
    /// f32 copies for the distance pre-filter.
    pub p32: Points32,
}

const LEAF_SIZE: usize = 64;

/// Vector width the leaf blocks are padded to.
pub const LANES: usize = 8;

/// Padding coordinate: squared differences stay finite (about 1e300 per dimension) and
/// exceed every real distance; padded lanes are never read back as candidates anyway.
const PAD: f64 = 1e150;

/// Number of values a leaf of `len` points holds per dimension in `soa`.
#[inline]
pub fn padded(len: usize) -> usize {
    len.div_ceil(LANES) * LANES
}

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
        let mut leaves: Vec<u32> = (0..nodes.len() as u32)
            .filter(|&id| nodes[id as usize].is_leaf())
            .collect();
        leaves.sort_unstable_by_key(|&id| nodes[id as usize].start);
        let mut soa_start = vec![0usize; nodes.len()];
        let mut soa = Vec::new();
        for &id in &leaves {
            let nd = nodes[id as usize];
            let (s, e) = (nd.start as usize, nd.end as usize);
            let (len, pl) = (e - s, padded(e - s));
            soa_start[id as usize] = soa.len();
            for k in 0..dim {
                soa.extend((0..len).map(|j| reordered[(s + j) * dim + k]));
                soa.extend(std::iter::repeat_n(PAD, pl - len));
            }
        }
        let p32 = points32(
            dim,
            &reordered,
            &nodes,
            &bbox,
            &leaves,
            &soa_start,
            soa.len(),
        );
        KdTree {
            dim,
            points: reordered,
            order,
            nodes,
            bbox,
            soa,
            soa_start,
            leaves,
            p32,
        }
    }

    /// The f32 block of leaf `leaf`, its squared norms and padded length.
    #[inline]
    pub fn block32(&self, leaf: usize) -> (&[f32], &[f32], usize) {
        let nd = self.nodes[leaf];
        let pl = padded((nd.end - nd.start) as usize);
        let s = self.soa_start[leaf];
        let sn = s / self.dim.max(1);
        (
            &self.p32.soa[s..s + pl * self.dim],
            &self.p32.soa_norm2[sn..sn + pl],
            pl,
        )
    }

    /// The `soa` block of leaf `leaf` and its padded length.
    #[inline]
    fn block(&self, leaf: usize) -> (&[f64], usize) {
        let nd = self.nodes[leaf];
        let pl = padded((nd.end - nd.start) as usize);
        let s = self.soa_start[leaf];
        (&self.soa[s..s + pl * self.dim], pl)
    }

    /// Squared distances from every point of leaf `leaf` to the box of `node`, into `out`
    /// (at least [`padded`] of the leaf's size long; padded lanes get huge values).
    #[inline]
    pub fn leaf_box_dist2(&self, leaf: usize, node: usize, out: &mut [f64]) {
        let d = self.dim;
        let lo = &self.bbox[2 * d * node..2 * d * node + d];
        let hi = &self.bbox[2 * d * node + d..2 * d * (node + 1)];
        let (block, pl) = self.block(leaf);
        simd::box_dist2(lo, hi, block, &mut out[..pl]);
    }

    /// Squared distance between the box of node `a` and the box `lo..hi` (0 if they overlap).
    #[inline]
    pub fn box_to_box_dist2(&self, a: usize, lo: &[f64], hi: &[f64]) -> f64 {
        let d = self.dim;
        let alo = &self.bbox[2 * d * a..2 * d * a + d];
        let ahi = &self.bbox[2 * d * a + d..2 * d * (a + 1)];
        let mut s = 0.0;
        for k in 0..d {
            let e = (alo[k] - hi[k]).max(lo[k] - ahi[k]).max(0.0);
            s += e * e;
        }
        s
    }

    /// Coordinates of tree point `t`.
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

    /// The `k` nearest tree points to any point `q` (same conventions as [`KdTree::knn`]).
    pub fn knn_point(&self, q: &[f64], k: usize, out_d2: &mut Vec<f64>, out_i: &mut Vec<u32>) {
        out_d2.clear();
        out_i.clear();
        if self.nodes.is_empty() || k == 0 {
            return;
        }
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

/// The f32 filter data of a built tree (points in tree order, centred on the root box).
fn points32(
    dim: usize,
    points: &[f64],
    nodes: &[Node],
    bbox: &[f64],
    leaves: &[u32],
    soa_start: &[usize],
    soa_len: usize,
) -> Points32 {
    let n = points.len().checked_div(dim).unwrap_or(0);
    let centre: Vec<f64> = if nodes.is_empty() {
        vec![0.0; dim]
    } else {
        (0..dim).map(|k| 0.5 * (bbox[k] + bbox[dim + k])).collect()
    };
    let mut c32 = vec![0f32; n * dim];
    let mut norm = vec![0f64; n];
    let mut norm2 = vec![0f64; n];
    for t in 0..n {
        let mut s64 = 0.0;
        let mut s32 = 0.0;
        for k in 0..dim {
            let x = points[t * dim + k] - centre[k];
            s64 += x * x;
            let y = x as f32;
            c32[t * dim + k] = y;
            s32 += y as f64 * y as f64;
        }
        norm[t] = s64.sqrt();
        norm2[t] = s32;
    }
    let qm2: Vec<f32> = c32.iter().map(|&x| -2.0 * x).collect();
    let mut soa = vec![0f32; soa_len];
    let mut soa_norm2 = vec![f32::NAN; soa_len.checked_div(dim).unwrap_or(0)];
    for &id in leaves {
        let nd = nodes[id as usize];
        let (s, e) = (nd.start as usize, nd.end as usize);
        let pl = padded(e - s);
        let b = soa_start[id as usize];
        for j in 0..e - s {
            for k in 0..dim {
                soa[b + k * pl + j] = c32[(s + j) * dim + k];
            }
            soa_norm2[b / dim + j] = norm2[s + j] as f32;
        }
    }
    let mut max_norm = vec![0f64; nodes.len()];
    for id in (0..nodes.len()).rev() {
        let nd = nodes[id];
        max_norm[id] = if nd.is_leaf() {
            norm[nd.start as usize..nd.end as usize]
                .iter()
                .fold(0.0, |a, &b| a.max(b))
        } else {
            max_norm[nd.left as usize].max(max_norm[nd.right as usize])
        };
    }
    Points32 {
        centre,
        qm2,
        norm2,
        norm,
        soa,
        soa_norm2,
        max_norm,
    }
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

/// The vectorised point-to-box kernel, compiled for AVX2 or AVX-512 when the CPU has it.
/// Multiplications and additions stay separate (Rust does not fuse them), so results do
/// not depend on the path.
mod simd {
    /// Squared distances from each of the points of a dimension-major `block` to the box
    /// `lo..hi`, into `out`.
    #[inline(always)]
    fn box_kernel(lo: &[f64], hi: &[f64], block: &[f64], out: &mut [f64]) {
        let len = out.len();
        out.fill(0.0);
        for k in 0..lo.len() {
            let (l, h) = (lo[k], hi[k]);
            let row = &block[k * len..(k + 1) * len];
            for (o, &x) in out.iter_mut().zip(row) {
                let e = (l - x).max(x - h).max(0.0);
                *o += e * e;
            }
        }
    }

    /// # Safety
    /// The CPU must support AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn box_kernel_avx512(lo: &[f64], hi: &[f64], block: &[f64], out: &mut [f64]) {
        box_kernel(lo, hi, block, out)
    }

    /// [`box_kernel`] with the accumulators in registers: the same operations in the same
    /// order per lane, so the same values.
    ///
    /// # Safety
    /// The CPU must support AVX2; `out.len()` a multiple of 8, `block` at least
    /// `lo.len() * out.len()` long, `hi` as long as `lo`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn box_kernel_avx2(lo: &[f64], hi: &[f64], block: &[f64], out: &mut [f64]) {
        use std::arch::x86_64::*;
        let len = out.len();
        let b = block.as_ptr();
        let zero = _mm256_setzero_pd();
        for j in (0..len).step_by(8) {
            let (mut s0, mut s1) = (zero, zero);
            for k in 0..lo.len() {
                let l = _mm256_set1_pd(lo[k]);
                let h = _mm256_set1_pd(hi[k]);
                let x0 = _mm256_loadu_pd(b.add(k * len + j));
                let x1 = _mm256_loadu_pd(b.add(k * len + j + 4));
                let e0 = _mm256_max_pd(
                    _mm256_max_pd(_mm256_sub_pd(l, x0), _mm256_sub_pd(x0, h)),
                    zero,
                );
                let e1 = _mm256_max_pd(
                    _mm256_max_pd(_mm256_sub_pd(l, x1), _mm256_sub_pd(x1, h)),
                    zero,
                );
                s0 = _mm256_add_pd(s0, _mm256_mul_pd(e0, e0));
                s1 = _mm256_add_pd(s1, _mm256_mul_pd(e1, e1));
            }
            _mm256_storeu_pd(out.as_mut_ptr().add(j), s0);
            _mm256_storeu_pd(out.as_mut_ptr().add(j + 4), s1);
        }
    }

    #[inline]
    pub fn box_dist2(lo: &[f64], hi: &[f64], block: &[f64], out: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F (checked just above).
                return unsafe { box_kernel_avx512(lo, hi, block, out) };
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                assert!(out.len().is_multiple_of(8) && hi.len() == lo.len());
                assert!(block.len() >= lo.len() * out.len());
                // SAFETY: the CPU supports AVX2 (checked just above), lengths as asserted.
                return unsafe { box_kernel_avx2(lo, hi, block, out) };
            }
        }
        box_kernel(lo, hi, block, out)
    }
}
