//! All-points k-nearest neighbours, leaf against leaf: the queries of one leaf share one
//! traversal, each node searched for the queries whose current k-th distance does not
//! rule its box out (per-query pruning: one far query does not widen the others' search),
//! and each visited leaf is tested against its listed queries at once with the f32 filter
//! ([`super::filter`]), the survivors with the exact f64 distance. Exact: distances are
//! those of [`super::kdtree::dist2`].

use rayon::prelude::*;

use super::filter::{block_test, QueryBound};
use super::kdtree::{dist2, padded, KdTree, LANES};

/// k nearest tree points of every tree point (itself included, as sklearn's query), as
/// ascending squared distances and tree indices, `k` per point, in tree order.
pub fn all_knn(tree: &KdTree, k: usize) -> (Vec<u32>, Vec<f64>) {
    let n = tree.order.len();
    let k = k.min(n);
    let mut idx = vec![0u32; n * k];
    let mut d2 = vec![0f64; n * k];
    if k == 0 || n == 0 {
        return (idx, d2);
    }
    // One chunk per leaf: leaves are contiguous and in tree order.
    let mut chunks: Vec<(u32, &mut [u32], &mut [f64])> = Vec::with_capacity(tree.leaves.len());
    let (mut ri, mut rd) = (idx.as_mut_slice(), d2.as_mut_slice());
    for &leaf in &tree.leaves {
        let nd = tree.nodes[leaf as usize];
        let len = (nd.end - nd.start) as usize * k;
        let (a, b) = ri.split_at_mut(len);
        let (c, d) = rd.split_at_mut(len);
        chunks.push((leaf, a, c));
        ri = b;
        rd = d;
    }
    chunks
        .into_par_iter()
        .for_each_init(Scratch::default, |sc, (leaf, ci, cd)| {
            leaf_knn(tree, leaf as usize, k, ci, cd, sc);
        });
    (idx, d2)
}

/// Per-thread buffers of one query leaf's search.
#[derive(Default)]
struct Scratch {
    /// Per query: the query part of its filter threshold, refreshed when its k-th
    /// distance drops.
    qb: Vec<QueryBound>,
    /// Per tree depth: the queries a node may still improve, and the box distances of the
    /// second child (kept while the first is searched).
    lists: Vec<Vec<u32>>,
    second: Vec<Vec<f64>>,
    /// Box distances of the first child.
    first: Vec<f64>,
    /// The listed queries' `-2 a'` rows and thresholds, padded to a multiple of 4 rows.
    q32: Vec<f32>,
    thr: Vec<f32>,
    masks: Vec<u8>,
}

struct LeafQuery<'a> {
    tree: &'a KdTree,
    leaf: usize,
    k: usize,
    /// Per query: k ascending squared distances / indices (INFINITY / MAX while unfilled).
    bd: &'a mut [f64],
    bi: &'a mut [u32],
    sc: &'a mut Scratch,
}

fn leaf_knn(
    tree: &KdTree,
    leaf: usize,
    k: usize,
    bi: &mut [u32],
    bd: &mut [f64],
    sc: &mut Scratch,
) {
    bd.fill(f64::INFINITY);
    bi.fill(u32::MAX);
    let nd = tree.nodes[leaf];
    let (s, e) = (nd.start as usize, nd.end as usize);
    sc.qb.clear();
    sc.qb
        .extend((s..e).map(|t| QueryBound::new(f64::INFINITY, tree.p32.norm2[t], tree.dim)));
    if sc.lists.is_empty() {
        sc.lists.push(Vec::new());
        sc.second.push(Vec::new());
    }
    sc.lists[0].clear();
    sc.lists[0].extend(0..(e - s) as u32);
    let mut lq = LeafQuery {
        tree,
        leaf,
        k,
        bd,
        bi,
        sc,
    };
    // The own leaf first: it gives tight bounds for the rest of the traversal.
    lq.scan(leaf, 0);
    lq.visit(0, 0);
}

impl LeafQuery<'_> {
    /// Searches `node` for the queries in `lists[depth]` (those whose k-th distance does
    /// not rule the node's box out). Each child gets the queries its box does not rule
    /// out, the nearer child first (by the smallest box distance).
    fn visit(&mut self, node: usize, depth: usize) {
        let tree = self.tree;
        let nd = tree.nodes[node];
        if nd.is_leaf() {
            if node != self.leaf {
                self.scan(node, depth);
            }
            return;
        }
        if self.sc.lists.len() < depth + 2 {
            self.sc.lists.resize_with(depth + 2, Vec::new);
            self.sc.second.resize_with(depth + 2, Vec::new);
        }
        let qlen = (tree.nodes[self.leaf].end - tree.nodes[self.leaf].start) as usize;
        let pq = padded(qlen);
        let (l, r) = (nd.left as usize, nd.right as usize);
        let sc = &mut *self.sc;
        sc.first.resize(pq, 0.0);
        sc.second[depth].resize(pq, 0.0);
        tree.leaf_box_dist2(self.leaf, l, &mut sc.first);
        tree.leaf_box_dist2(self.leaf, r, &mut sc.second[depth]);
        let (mut ml, mut mr) = (f64::INFINITY, f64::INFINITY);
        for &qi in &sc.lists[depth] {
            let qi = qi as usize;
            let w = self.bd[qi * self.k + self.k - 1];
            if sc.first[qi] <= w {
                ml = ml.min(sc.first[qi]);
            }
            if sc.second[depth][qi] <= w {
                mr = mr.min(sc.second[depth][qi]);
            }
        }
        let (first, second) = if ml <= mr { (l, r) } else { (r, l) };
        if ml > mr {
            std::mem::swap(&mut sc.first, &mut sc.second[depth]);
        }
        // Now `first` holds the first child's box distances, `second[depth]` the other's.
        for pass in 0..2 {
            let child = if pass == 0 { first } else { second };
            let sc = &mut *self.sc;
            let (head, tail) = sc.lists.split_at_mut(depth + 1);
            let (parent, list) = (&head[depth], &mut tail[0]);
            let dists = if pass == 0 {
                &sc.first
            } else {
                &sc.second[depth]
            };
            list.clear();
            for &qi in parent {
                let q = qi as usize;
                if dists[q] <= self.bd[q * self.k + self.k - 1] {
                    list.push(qi);
                }
            }
            if !list.is_empty() {
                self.visit(child, depth + 1);
            }
        }
    }

    /// The queries in `lists[depth]` against leaf `node`: the f32 filter on the whole
    /// block, then the exact distance for the survivors only. Every point nearer than a
    /// query's current k-th distance survives, so the lists are those of a full exact scan.
    fn scan(&mut self, node: usize, depth: usize) {
        let tree = self.tree;
        let p32 = &tree.p32;
        let k = self.k;
        let dim = tree.dim;
        let qs = tree.nodes[self.leaf].start as usize;
        let rn = tree.nodes[node];
        let mb = p32.max_norm[node];
        let sc = &mut *self.sc;
        let list = &sc.lists[depth];
        let rows = list.len().div_ceil(4) * 4;
        sc.q32.clear();
        sc.thr.clear();
        for &qi in list {
            let t = qs + qi as usize;
            sc.q32.extend_from_slice(&p32.qm2[t * dim..(t + 1) * dim]);
            sc.thr.push(sc.qb[qi as usize].at(p32.norm[t] + mb));
        }
        sc.q32.resize(rows * dim, 0.0);
        sc.thr.resize(rows, f32::NEG_INFINITY);
        let (rb, rnorm, pl) = tree.block32(node);
        let nc = pl / LANES;
        sc.masks.resize(rows * nc, 0);
        if !block_test(dim, &sc.q32, &sc.thr, rows, rb, rnorm, pl, &mut sc.masks) {
            return;
        }
        for (r, &qi) in list.iter().enumerate() {
            let qi = qi as usize;
            let bd = &mut self.bd[qi * k..(qi + 1) * k];
            let bi = &mut self.bi[qi * k..(qi + 1) * k];
            let before = bd[k - 1];
            let q = tree.point(qs + qi);
            for (c, &m) in sc.masks[r * nc..(r + 1) * nc].iter().enumerate() {
                let mut m = m as u32;
                while m != 0 {
                    let j = c * LANES + m.trailing_zeros() as usize;
                    m &= m - 1;
                    let p = rn.start as usize + j;
                    let d = dist2(q, tree.point(p));
                    if d < bd[k - 1] {
                        // Insert keeping ascending order (ties: earlier found first).
                        let mut pos = k - 1;
                        while pos > 0 && bd[pos - 1] > d {
                            bd[pos] = bd[pos - 1];
                            bi[pos] = bi[pos - 1];
                            pos -= 1;
                        }
                        bd[pos] = d;
                        bi[pos] = p as u32;
                    }
                }
            }
            if bd[k - 1] != before {
                sc.qb[qi] = QueryBound::new(bd[k - 1], p32.norm2[qs + qi], dim);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_knn_equals_brute_force_bit_for_bit() {
        // Clustered points with exact duplicates and odd leaf sizes; far from the origin
        // at a small scale (the f32 filter must centre); with one far outlier (large norms
        // in its leaf); in 1, 3, 7 and 16 dimensions.
        for (n, dim, k, scale, offset, outlier) in [
            (1500usize, 7usize, 9usize, 1.0, 0.0, false),
            (1200, 3, 5, 1e-3, 1e4, false),
            (900, 16, 12, 1.0, -50.0, true),
            (700, 1, 4, 1.0, 3.0, false),
        ] {
            let mut s = 12345u64 + n as u64;
            let mut next = move || {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64) / (1u64 << 53) as f64
            };
            let mut pts = Vec::with_capacity(n * dim);
            for i in 0..n {
                let c = (i % 5) as f64 * 3.0;
                for _ in 0..dim {
                    let x = if i % 97 == 0 { 1.0 } else { c + next() };
                    pts.push(if outlier && i == 1 {
                        1e6
                    } else {
                        offset + scale * x
                    });
                }
            }
            let tree = KdTree::build(&pts, dim);
            let (idx, d2) = all_knn(&tree, k);
            for t in 0..n {
                let mut all: Vec<f64> = (0..n)
                    .map(|p| dist2(tree.point(t), tree.point(p)))
                    .collect();
                all.sort_by(f64::total_cmp);
                assert_eq!(&d2[t * k..(t + 1) * k], &all[..k], "dim {dim} point {t}");
                for j in 0..k {
                    let p = idx[t * k + j] as usize;
                    assert_eq!(dist2(tree.point(t), tree.point(p)), d2[t * k + j]);
                }
            }
        }
    }
}
