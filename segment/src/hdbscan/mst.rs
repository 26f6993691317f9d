//! Exact minimum spanning tree of the mutual-reachability graph, without O(n^2) work:
//! core distances from k-NN queries on a k-d tree, then Boruvka rounds in which every
//! component finds its lightest outgoing edge with pruned k-d tree queries.
//!
//! Ties are broken by the total order (weight, lower index, higher index), so the tree is
//! deterministic whatever the thread count. Weights mimic the Python package's arithmetic:
//! core distances are square roots of squared k-NN distances, squared again for the
//! comparison, and the final weight is the square root of the largest squared term.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use super::kdtree::{dist2_within, KdTree};

/// An MST edge between input indices `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MstEdge {
    pub a: u32,
    pub b: u32,
    pub weight: f64,
}

/// Core distances (distance to the `min_samples`-th nearest other point) in tree order,
/// plus the k-NN lists used to seed and short-cut Boruvka: `k` entries per point (self
/// included), a few more than the core distance needs, so that the lightest listed edge
/// is often provably the lightest of all (see [`mutual_reachability_mst`]).
pub struct CoreDistances {
    pub core: Vec<f64>,
    pub knn: Vec<u32>,
    pub knn_d2: Vec<f64>,
    pub k: usize,
}

/// Extra neighbours listed beyond the `min_samples + 1` the core distance needs.
const EXTRA_NEIGHBOURS: usize = 2;

pub fn core_distances(tree: &KdTree, min_samples: usize) -> CoreDistances {
    let n = tree.order.len();
    let k_core = (min_samples + 1).min(n);
    let k = (k_core + EXTRA_NEIGHBOURS).min(n);
    let mut knn = vec![0u32; n * k];
    let mut knn_d2 = vec![0f64; n * k];
    let mut core = vec![0f64; n];
    if k == 0 {
        return CoreDistances {
            core,
            knn,
            knn_d2,
            k,
        };
    }
    knn.par_chunks_mut(k)
        .zip(knn_d2.par_chunks_mut(k))
        .zip(core.par_iter_mut())
        .enumerate()
        .for_each_init(
            || (Vec::with_capacity(k + 1), Vec::with_capacity(k + 1)),
            |(bd, bi), (t, ((ki, kd), c))| {
                tree.knn(t, k, bd, bi);
                ki.copy_from_slice(bi);
                kd.copy_from_slice(bd);
                // The k_core-th smallest distance does not depend on which tied points
                // were kept.
                *c = bd[k_core - 1].sqrt();
            },
        );
    CoreDistances {
        core,
        knn,
        knn_d2,
        k,
    }
}

struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
            size: vec![1; n],
        }
    }
    fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = p;
        }
        x
    }
    fn union(&mut self, a: u32, b: u32) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        let (big, small) = if self.size[ra as usize] >= self.size[rb as usize] {
            (ra, rb)
        } else {
            (rb, ra)
        };
        self.parent[small as usize] = big;
        self.size[big as usize] += self.size[small as usize];
        true
    }
}

type Key = (f64, u32, u32);

#[inline]
fn key_less(a: &Key, b: &Key) -> bool {
    a.0 < b.0 || (a.0 == b.0 && (a.1, a.2) < (b.1, b.2))
}

struct Search<'a> {
    tree: &'a KdTree,
    core2: &'a [f64],
    comp: &'a [u32],
    node_comp: &'a [u32],
    node_min_core2: &'a [f64],
    bounds: &'a [AtomicU64],
}

impl Search<'_> {
    /// The lightest edge from `t` to another component if it is not heavier than the
    /// component's bound, and a lower bound on every edge from `t` out of its component.
    /// `lb` is such a lower bound from an earlier round: components only grow, so it stays
    /// valid, and a point whose bound exceeds its component's best cannot improve it.
    fn query(&self, t: usize, lb: f64) -> (Option<Key>, f64) {
        let c = self.comp[t];
        let bound = f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed));
        let core2q = self.core2[t];
        let lb = lb.max(core2q);
        if lb > bound {
            return (None, lb);
        }
        let mut best: Key = (bound, u32::MAX, u32::MAX);
        self.rec(0, t, c, core2q, &mut best);
        // Every edge not reported weighs at least best.0 (pruning drops only heavier ones).
        let lb = lb.max(best.0);
        if best.1 == u32::MAX {
            return (None, lb);
        }
        self.bounds[c as usize].fetch_min(best.0.to_bits(), Ordering::Relaxed);
        (Some(best), lb)
    }

    /// Whether some point outside component `c` might have an edge to a point of `node`
    /// (all of whose points are in `c`) not heavier than the component's current bound;
    /// false proves that no point of `node` can improve the component's lightest edge.
    fn node_may_reach(&self, node: usize, c: u32) -> bool {
        let bound = f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed));
        let core2q = self.node_min_core2[node];
        if core2q > bound {
            return false;
        }
        self.reach_rec(0, node, c, core2q)
    }

    fn reach_rec(&self, m: usize, qn: usize, c: u32, core2q: f64) -> bool {
        if self.node_comp[m] == c {
            return false;
        }
        let bound = f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed));
        if core2q.max(self.node_min_core2[m]) > bound {
            return false;
        }
        let nd = self.tree.nodes[m];
        if nd.is_leaf() {
            for p in nd.start as usize..nd.end as usize {
                if self.comp[p] != c
                    && core2q.max(self.core2[p]) <= bound
                    && self.tree.box_dist2_within(qn, self.tree.point(p), bound) <= bound
                {
                    return true;
                }
            }
            return false;
        }
        let (l, r) = (nd.left as usize, nd.right as usize);
        let dl = self.tree.box_box_dist2(l, qn);
        let dr = self.tree.box_box_dist2(r, qn);
        let (first, df, second, ds) = if dl <= dr {
            (l, dl, r, dr)
        } else {
            (r, dr, l, dl)
        };
        (df <= bound && self.reach_rec(first, qn, c, core2q))
            || (ds <= bound && self.reach_rec(second, qn, c, core2q))
    }

    /// Per-point results for the points of `node` (tree order `node.start..`): resolved
    /// ones as given, the others by [`Search::query`] unless the whole node is pruned.
    fn process(
        &self,
        node: usize,
        resolved: &[Option<Key>],
        lower: &mut [f64],
        out: &mut [Option<Key>],
    ) {
        let nd = self.tree.nodes[node];
        let c = self.node_comp[node];
        let start = nd.start as usize;
        if c != u32::MAX && !self.node_may_reach(node, c) {
            for (i, o) in out.iter_mut().enumerate() {
                *o = resolved[start + i];
            }
            return;
        }
        if nd.is_leaf() {
            for (i, (o, lb)) in out.iter_mut().zip(lower.iter_mut()).enumerate() {
                let t = start + i;
                *o = match resolved[t] {
                    Some(key) => {
                        *lb = lb.max(key.0);
                        Some(key)
                    }
                    None => {
                        let (f, l) = self.query(t, *lb);
                        *lb = l;
                        f
                    }
                };
            }
            return;
        }
        let split = self.tree.nodes[nd.left as usize].end as usize - start;
        let (ol, or) = out.split_at_mut(split);
        let (ll, lr) = lower.split_at_mut(split);
        if nd.end - nd.start > 2048 {
            rayon::join(
                || self.process(nd.left as usize, resolved, ll, ol),
                || self.process(nd.right as usize, resolved, lr, or),
            );
        } else {
            self.process(nd.left as usize, resolved, ll, ol);
            self.process(nd.right as usize, resolved, lr, or);
        }
    }

    fn rec(&self, node: usize, t: usize, c: u32, core2q: f64, best: &mut Key) {
        if self.node_comp[node] == c {
            return;
        }
        // Another point of the component may have found a lighter edge meanwhile.
        let shared = f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed));
        if shared < best.0 {
            *best = (shared, u32::MAX, u32::MAX);
        }
        let lb0 = core2q.max(self.node_min_core2[node]);
        if lb0 > best.0 {
            return;
        }
        let q = self.tree.point(t);
        let nd = self.tree.nodes[node];
        if nd.is_leaf() {
            for p in nd.start as usize..nd.end as usize {
                if self.comp[p] == c {
                    continue;
                }
                let w0 = core2q.max(self.core2[p]);
                if w0 > best.0 {
                    continue;
                }
                let w = w0.max(dist2_within(q, self.tree.point(p), best.0));
                let key = (w, (t as u32).min(p as u32), (t as u32).max(p as u32));
                if w < best.0 || (w == best.0 && (best.1 == u32::MAX || key_less(&key, best))) {
                    *best = key;
                }
            }
            return;
        }
        let (l, r) = (nd.left as usize, nd.right as usize);
        let dl = self.tree.box_dist2_within(l, q, best.0);
        let dr = self.tree.box_dist2_within(r, q, best.0);
        let (first, df, second, ds) = if dl <= dr {
            (l, dl, r, dr)
        } else {
            (r, dr, l, dl)
        };
        if df.max(lb0) <= best.0 {
            self.rec(first, t, c, core2q, best);
        }
        if ds.max(lb0) <= best.0 {
            self.rec(second, t, c, core2q, best);
        }
    }
}

/// The exact MST of the mutual-reachability graph; edge endpoints are input indices.
/// Returned in the order the edges were found (the caller sorts them).
pub fn mutual_reachability_mst(tree: &KdTree, cd: &CoreDistances) -> Vec<MstEdge> {
    let n = tree.order.len();
    if n < 2 {
        return Vec::new();
    }
    let core2: Vec<f64> = cd.core.iter().map(|c| c * c).collect();
    let nn = tree.nodes.len();
    let mut node_min_core2 = vec![f64::INFINITY; nn];
    for id in (0..nn).rev() {
        let nd = tree.nodes[id];
        node_min_core2[id] = if nd.is_leaf() {
            core2[nd.start as usize..nd.end as usize]
                .iter()
                .fold(f64::INFINITY, |a, &b| a.min(b))
        } else {
            node_min_core2[nd.left as usize].min(node_min_core2[nd.right as usize])
        };
    }
    let mut uf = UnionFind::new(n);
    let mut comp: Vec<u32> = (0..n as u32).collect();
    let mut node_comp = vec![u32::MAX; nn];
    let bounds: Vec<AtomicU64> = (0..n)
        .map(|_| AtomicU64::new(f64::INFINITY.to_bits()))
        .collect();
    let mut edges: Vec<MstEdge> = Vec::with_capacity(n - 1);
    let mut tree_edges: Vec<(u32, u32, f64)> = Vec::with_capacity(n - 1);
    let mut best_of: Vec<Key> = vec![(f64::INFINITY, u32::MAX, u32::MAX); n];
    // Each point's edge found in the previous round: still a valid upper bound for its
    // component's lightest outgoing edge while its other end lies outside the component.
    let mut prev: Vec<Option<Key>> = vec![None; n];
    let mut lower: Vec<f64> = vec![0.0; n];
    while tree_edges.len() < n - 1 {
        // Components per node (uniform or MAX), bottom-up: children have larger ids.
        for id in (0..nn).rev() {
            let nd = tree.nodes[id];
            node_comp[id] = if nd.is_leaf() {
                let c0 = comp[nd.start as usize];
                if comp[nd.start as usize..nd.end as usize]
                    .iter()
                    .all(|&c| c == c0)
                {
                    c0
                } else {
                    u32::MAX
                }
            } else {
                let (a, b) = (node_comp[nd.left as usize], node_comp[nd.right as usize]);
                if a == b {
                    a
                } else {
                    u32::MAX
                }
            };
        }
        bounds
            .par_iter()
            .for_each(|b| b.store(f64::INFINITY.to_bits(), Ordering::Relaxed));
        // Seed each component's bound with its k-NN edges that leave it. Every unlisted
        // point lies at least as far as the last listed one, so its edge weighs at least
        // that squared distance: a listed edge strictly lighter is the point's lightest.
        let resolved: Vec<Option<Key>> = (0..n)
            .into_par_iter()
            .with_min_len(1024)
            .map(|t| {
                let c = comp[t];
                let mut best: Option<Key> = None;
                for j in 0..cd.k {
                    let p = cd.knn[t * cd.k + j] as usize;
                    if comp[p] != c {
                        let w = core2[t].max(core2[p]).max(cd.knn_d2[t * cd.k + j]);
                        let key = (w, (t as u32).min(p as u32), (t as u32).max(p as u32));
                        if best.is_none_or(|b| key_less(&key, &b)) {
                            best = Some(key);
                        }
                    }
                }
                let mut w_min = best.map_or(f64::INFINITY, |b| b.0);
                if let Some((w, a, b)) = prev[t] {
                    let other = if a as usize == t { b } else { a };
                    if comp[other as usize] != c {
                        w_min = w_min.min(w);
                    }
                }
                if w_min < f64::INFINITY {
                    bounds[c as usize].fetch_min(w_min.to_bits(), Ordering::Relaxed);
                }
                let last = cd.knn_d2[t * cd.k + cd.k - 1];
                best.filter(|b| b.0 < last)
            })
            .collect();
        let search = Search {
            tree,
            core2: &core2,
            comp: &comp,
            node_comp: &node_comp,
            node_min_core2: &node_min_core2,
            bounds: &bounds,
        };
        let mut found: Vec<Option<Key>> = vec![None; n];
        search.process(0, &resolved, &mut lower, &mut found);
        for (p, f) in prev.iter_mut().zip(&found) {
            if f.is_some() {
                *p = *f;
            }
        }
        for b in best_of.iter_mut() {
            *b = (f64::INFINITY, u32::MAX, u32::MAX);
        }
        for (t, f) in found.iter().enumerate() {
            if let Some(key) = f {
                let c = comp[t] as usize;
                if best_of[c].1 == u32::MAX || key_less(key, &best_of[c]) {
                    best_of[c] = *key;
                }
            }
        }
        let mut added = 0;
        for c in 0..n {
            let (w, a, b) = best_of[c];
            if a == u32::MAX {
                continue;
            }
            if uf.union(a, b) {
                tree_edges.push((a, b, w));
                added += 1;
            }
        }
        if added == 0 {
            // Cannot happen for finite points; guard against an endless loop.
            break;
        }
        for t in 0..n {
            comp[t] = uf.find(t as u32);
        }
    }
    for (a, b, w2) in tree_edges {
        edges.push(MstEdge {
            a: tree.order[a as usize],
            b: tree.order[b as usize],
            weight: w2.sqrt(),
        });
    }
    edges
}
