//! All-points k-nearest neighbours, leaf against leaf: the queries of one leaf share one
//! traversal (pruned by box-to-box distance against their worst current k-th distance),
//! and each visited leaf is scanned with the vectorised kernel for every query that its box
//! does not rule out. Exact: distances are those of [`super::kdtree::dist2`].

use rayon::prelude::*;

use super::kdtree::{padded, KdTree};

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
        .for_each_init(Vec::new, |scratch, (leaf, ci, cd)| {
            leaf_knn(tree, leaf as usize, k, ci, cd, scratch);
        });
    (idx, d2)
}

struct LeafQuery<'a> {
    tree: &'a KdTree,
    leaf: usize,
    k: usize,
    /// Per query: k ascending squared distances / indices (INFINITY / MAX while unfilled).
    bd: &'a mut [f64],
    bi: &'a mut [u32],
    /// Largest k-th distance over the queries: nodes farther than this are skipped.
    bound: f64,
    scratch: &'a mut Vec<f64>,
}

fn leaf_knn(
    tree: &KdTree,
    leaf: usize,
    k: usize,
    bi: &mut [u32],
    bd: &mut [f64],
    scratch: &mut Vec<f64>,
) {
    bd.fill(f64::INFINITY);
    bi.fill(u32::MAX);
    let mut lq = LeafQuery {
        tree,
        leaf,
        k,
        bd,
        bi,
        bound: f64::INFINITY,
        scratch,
    };
    // The own leaf first: it gives tight bounds for the rest of the traversal.
    lq.scan(leaf);
    lq.visit(0);
}

impl LeafQuery<'_> {
    fn visit(&mut self, node: usize) {
        let nd = self.tree.nodes[node];
        if nd.is_leaf() {
            if node != self.leaf {
                self.scan(node);
            }
            return;
        }
        let (l, r) = (nd.left as usize, nd.right as usize);
        let dl = self.tree.box_box_dist2(l, self.leaf);
        let dr = self.tree.box_box_dist2(r, self.leaf);
        let (first, df, second, ds) = if dl <= dr {
            (l, dl, r, dr)
        } else {
            (r, dr, l, dl)
        };
        if df <= self.bound {
            self.visit(first);
        }
        if ds <= self.bound {
            self.visit(second);
        }
    }

    fn scan(&mut self, node: usize) {
        let tree = self.tree;
        let k = self.k;
        let qn = tree.nodes[self.leaf];
        let rn = tree.nodes[node];
        let rlen = (rn.end - rn.start) as usize;
        let qlen = padded((qn.end - qn.start) as usize);
        let rpad = padded(rlen);
        self.scratch.resize(rpad + qlen, 0.0);
        let (dists, boxd) = self.scratch.split_at_mut(rpad);
        if node != self.leaf {
            tree.leaf_box_dist2(self.leaf, node, boxd);
        }
        let mut bound: f64 = 0.0;
        for (qi, t) in (qn.start as usize..qn.end as usize).enumerate() {
            let q = tree.point(t);
            let bd = &mut self.bd[qi * k..(qi + 1) * k];
            let bi = &mut self.bi[qi * k..(qi + 1) * k];
            let worst = bd[k - 1];
            if node == self.leaf || boxd[qi] <= worst {
                let min = tree.leaf_dist2(node, q, dists);
                if min >= worst {
                    bound = bound.max(worst);
                    continue;
                }
                for (j, &d) in dists[..rlen].iter().enumerate() {
                    if d < bd[k - 1] {
                        // Insert keeping ascending order.
                        let mut pos = k - 1;
                        while pos > 0 && bd[pos - 1] > d {
                            bd[pos] = bd[pos - 1];
                            bi[pos] = bi[pos - 1];
                            pos -= 1;
                        }
                        bd[pos] = d;
                        bi[pos] = (rn.start as usize + j) as u32;
                    }
                }
            }
            bound = bound.max(bd[k - 1]);
        }
        self.bound = bound;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hdbscan::kdtree::dist2;

    #[test]
    fn all_knn_equals_brute_force_bit_for_bit() {
        // Clustered points with exact duplicates and odd leaf sizes.
        let (n, dim, k) = (1500usize, 7usize, 9usize);
        let mut s = 12345u64;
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
                pts.push(if i % 97 == 0 { 1.0 } else { c + next() });
            }
        }
        let tree = KdTree::build(&pts, dim);
        let (idx, d2) = all_knn(&tree, k);
        for t in 0..n {
            let mut all: Vec<f64> = (0..n)
                .map(|p| dist2(tree.point(t), tree.point(p)))
                .collect();
            all.sort_by(f64::total_cmp);
            assert_eq!(&d2[t * k..(t + 1) * k], &all[..k], "point {t}");
            for j in 0..k {
                let p = idx[t * k + j] as usize;
                assert_eq!(dist2(tree.point(t), tree.point(p)), d2[t * k + j]);
            }
        }
    }
}
