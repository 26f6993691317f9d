//! Exact minimum spanning tree of the mutual-reachability graph, without O(n^2) work:
//! core distances from k-NN queries on a k-d tree, then Boruvka rounds in which every
//! component finds its lightest outgoing edge with pruned k-d tree queries, the queries of
//! one leaf sharing a traversal.
//!
//! Ties are broken by the total order (weight, lower index, higher index), so the tree is
//! deterministic whatever the thread count. Weights mimic the Python package's arithmetic:
//! core distances are square roots of squared k-NN distances, squared again for the
//! comparison, and the final weight is the square root of the largest squared term.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use super::filter::{block_test, threshold};
use super::kdtree::{dist2, padded, KdTree, LANES};
use super::knn::all_knn;

/// An MST edge between input indices `a` and `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MstEdge {
    /// Input index of one end.
    pub a: u32,
    /// Input index of the other end.
    pub b: u32,
    /// Mutual-reachability distance.
    pub weight: f64,
}

/// Core distances (distance to the `min_samples`-th nearest other point) in tree order,
/// plus the k-NN lists used to seed and short-cut Boruvka: `k` entries per point (self
/// included), a few more than the core distance needs, so that the lightest listed edge
/// is often provably the lightest of all (see [`mutual_reachability_mst`]).
pub struct CoreDistances {
    /// Core distance of every tree point.
    pub core: Vec<f64>,
    /// `k` nearest tree points of every tree point (itself included), ascending.
    pub knn: Vec<u32>,
    /// Their squared distances.
    pub knn_d2: Vec<f64>,
    /// Neighbours listed per point.
    pub k: usize,
}

/// Extra neighbours listed beyond the `min_samples + 1` the core distance needs.
const EXTRA_NEIGHBOURS: usize = 2;

/// Core distances and k-NN lists of every tree point for `min_samples` (excluding the point
/// itself).
pub fn core_distances(tree: &KdTree, min_samples: usize) -> CoreDistances {
    let n = tree.order.len();
    let k_core = (min_samples + 1).min(n);
    let k = (k_core + EXTRA_NEIGHBOURS).min(n);
    let (knn, knn_d2) = all_knn(tree, k);
    // The k_core-th smallest distance does not depend on which tied points were kept.
    let core = if k == 0 {
        vec![0.0; n]
    } else {
        knn_d2.par_chunks(k).map(|d| d[k_core - 1].sqrt()).collect()
    };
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

/// Per node: the smallest squared core distance `m1` (of a point in component `c1`) and the
/// smallest over the points of other components `m2`, so that the smallest core distance
/// outside any one component is known: edges into the node from a point of component c
/// weigh at least that, which prunes nodes shared with the query's own component.
#[derive(Debug, Clone, Copy)]
struct CoreSummary {
    c1: u32,
    m1: f64,
    m2: f64,
}

impl CoreSummary {
    const EMPTY: CoreSummary = CoreSummary {
        c1: u32::MAX,
        m1: f64::INFINITY,
        m2: f64::INFINITY,
    };

    /// Smallest squared core distance of the node's points not in component `c`.
    #[inline]
    fn outside(&self, c: u32) -> f64 {
        if self.c1 == c {
            self.m2
        } else {
            self.m1
        }
    }

    fn add_point(&mut self, c: u32, m: f64) {
        if m < self.m1 {
            if c != self.c1 {
                self.m2 = self.m1;
            }
            self.c1 = c;
            self.m1 = m;
        } else if c != self.c1 && m < self.m2 {
            self.m2 = m;
        }
    }

    fn merge(a: &CoreSummary, b: &CoreSummary) -> CoreSummary {
        let (lo, hi) = if a.m1 <= b.m1 { (a, b) } else { (b, a) };
        CoreSummary {
            c1: lo.c1,
            m1: lo.m1,
            m2: lo.m2.min(hi.outside(lo.c1)),
        }
    }
}

/// Fills `out` with every node's [`CoreSummary`], bottom-up (children have larger ids).
fn summarise_cores(tree: &KdTree, comp: &[u32], core2: &[f64], out: &mut [CoreSummary]) {
    for id in (0..tree.nodes.len()).rev() {
        let nd = tree.nodes[id];
        out[id] = if nd.is_leaf() {
            let mut s = CoreSummary::EMPTY;
            for p in nd.start as usize..nd.end as usize {
                s.add_point(comp[p], core2[p]);
            }
            s
        } else {
            CoreSummary::merge(&out[nd.left as usize], &out[nd.right as usize])
        };
    }
}

/// One unresolved query point of a leaf group.
struct Active {
    /// Index within the leaf.
    slot: u32,
    t: u32,
    c: u32,
    core2q: f64,
    best: Key,
}

/// The queries of one leaf, searched together.
struct Group<'a> {
    leaf: usize,
    /// The leaf's component if all its points share one, else `u32::MAX`.
    uniform: u32,
    active: &'a mut Vec<Active>,
    /// Per tree depth: the active queries (indices into `active`) a node may still
    /// improve, and the box distances of the second child (kept while the first is
    /// searched); the first child's box distances.
    lists: Vec<Vec<u32>>,
    second: Vec<Vec<f64>>,
    first: Vec<f64>,
    /// Buffers of one scan: the tested active queries, their `-2 a'` rows and
    /// thresholds (padded to a multiple of 4 rows), the filter's masks.
    sel: Vec<u32>,
    q32: Vec<f32>,
    thr: Vec<f32>,
    masks: Vec<u8>,
}

struct Search<'a> {
    tree: &'a KdTree,
    core2: &'a [f64],
    comp: &'a [u32],
    node_comp: &'a [u32],
    node_min_core2: &'a [f64],
    node_core: &'a [CoreSummary],
    bounds: &'a [AtomicU64],
}

impl Search<'_> {
    /// Whether some point outside component `c` might have an edge to a point of `node`
    /// (all of whose points are in `c`) not heavier than the component's current bound;
    /// false proves that no point of `node` can improve the component's lightest edge.
    fn node_may_reach(&self, node: usize, c: u32) -> bool {
        let bound = f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed));
        let core2q = self.node_min_core2[node];
        if core2q > bound {
            return false;
        }
        let mut scratch = Vec::new();
        self.reach_rec(0, node, c, core2q, &mut scratch)
    }

    fn reach_rec(&self, m: usize, qn: usize, c: u32, core2q: f64, scratch: &mut Vec<f64>) -> bool {
        if self.node_comp[m] == c {
            return false;
        }
        let bound = f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed));
        if core2q.max(self.node_core[m].outside(c)) > bound {
            return false;
        }
        let nd = self.tree.nodes[m];
        if nd.is_leaf() {
            let len = (nd.end - nd.start) as usize;
            scratch.resize(padded(len), 0.0);
            // Distances from each point of leaf m to the box of qn, side by side.
            self.tree.leaf_box_dist2(m, qn, scratch);
            let start = nd.start as usize;
            return (0..len).any(|j| {
                let p = start + j;
                self.comp[p] != c && core2q.max(self.core2[p]) <= bound && scratch[j] <= bound
            });
        }
        let (l, r) = (nd.left as usize, nd.right as usize);
        let dl = self.tree.box_box_dist2(l, qn);
        let dr = self.tree.box_box_dist2(r, qn);
        let (first, df, second, ds) = if dl <= dr {
            (l, dl, r, dr)
        } else {
            (r, dr, l, dl)
        };
        (df <= bound && self.reach_rec(first, qn, c, core2q, scratch))
            || (ds <= bound && self.reach_rec(second, qn, c, core2q, scratch))
    }

    /// [`Search::query`] for every unresolved point of leaf `leaf` at once: one traversal
    /// shared by the leaf's queries (a node is skipped when it cannot improve any of them),
    /// and each reference leaf scanned with the vectorised kernel. Same results as one
    /// query per point: every query keeps its own best key and pruning test.
    fn query_leaf(
        &self,
        leaf: usize,
        resolved: &[Option<Key>],
        lower: &mut [f64],
        out: &mut [Option<Key>],
    ) {
        let start = self.tree.nodes[leaf].start as usize;
        let mut active: Vec<Active> = Vec::new();
        for (i, (o, lb)) in out.iter_mut().zip(lower.iter_mut()).enumerate() {
            let t = start + i;
            if let Some(key) = resolved[t] {
                *lb = lb.max(key.0);
                *o = Some(key);
                continue;
            }
            let c = self.comp[t];
            let bound = self.bound(c);
            let core2q = self.core2[t];
            *lb = lb.max(core2q);
            *o = None;
            if *lb > bound {
                continue;
            }
            active.push(Active {
                slot: i as u32,
                t: t as u32,
                c,
                core2q,
                best: (bound, u32::MAX, u32::MAX),
            });
        }
        if active.is_empty() {
            return;
        }
        let uniform = self.node_comp[leaf];
        let all: Vec<u32> = (0..active.len() as u32).collect();
        let mut group = Group {
            leaf,
            uniform,
            active: &mut active,
            lists: vec![all],
            second: vec![Vec::new()],
            first: Vec::new(),
            sel: Vec::new(),
            q32: Vec::new(),
            thr: Vec::new(),
            masks: Vec::new(),
        };
        self.visit(0, 0, &mut group);
        for a in active {
            let i = a.slot as usize;
            // Every edge not reported weighs at least best.0 (pruning drops only heavier ones).
            lower[i] = lower[i].max(a.best.0);
            if a.best.1 != u32::MAX {
                self.bounds[a.c as usize].fetch_min(a.best.0.to_bits(), Ordering::Relaxed);
                out[i] = Some(a.best);
            }
        }
    }

    #[inline]
    fn bound(&self, c: u32) -> f64 {
        f64::from_bits(self.bounds[c as usize].load(Ordering::Relaxed))
    }

    /// Refreshes query `a`'s best from its component's bound and says whether node `m`,
    /// at squared box distance `boxd` from it, may hold a lighter edge for it.
    #[inline]
    fn keeps(&self, a: &mut Active, m: usize, boxd: f64) -> bool {
        let shared = self.bound(a.c);
        if shared < a.best.0 {
            a.best = (shared, u32::MAX, u32::MAX);
        }
        self.node_comp[m] != a.c
            && a.core2q.max(self.node_core[m].outside(a.c)) <= a.best.0
            && boxd <= a.best.0
    }

    /// Searches `node` for the queries in `g.lists[depth]` (those that the node's
    /// component, core distances and box do not rule out). Each child gets the queries it
    /// does not rule out, the nearer child first (by the smallest box distance).
    fn visit(&self, node: usize, depth: usize, g: &mut Group) {
        if g.uniform != u32::MAX && self.node_comp[node] == g.uniform {
            return;
        }
        let tree = self.tree;
        let nd = tree.nodes[node];
        if nd.is_leaf() {
            self.scan(node, depth, g);
            return;
        }
        if g.lists.len() < depth + 2 {
            g.lists.resize_with(depth + 2, Vec::new);
            g.second.resize_with(depth + 2, Vec::new);
        }
        let gn = tree.nodes[g.leaf];
        let pq = padded((gn.end - gn.start) as usize);
        let (l, r) = (nd.left as usize, nd.right as usize);
        g.first.resize(pq, 0.0);
        g.second[depth].resize(pq, 0.0);
        tree.leaf_box_dist2(g.leaf, l, &mut g.first);
        tree.leaf_box_dist2(g.leaf, r, &mut g.second[depth]);
        let (mut ml, mut mr) = (f64::INFINITY, f64::INFINITY);
        for &ai in &g.lists[depth] {
            let a = &mut g.active[ai as usize];
            let slot = a.slot as usize;
            if self.keeps(a, l, g.first[slot]) {
                ml = ml.min(g.first[slot]);
            }
            if self.keeps(a, r, g.second[depth][slot]) {
                mr = mr.min(g.second[depth][slot]);
            }
        }
        let (first, second) = if ml <= mr { (l, r) } else { (r, l) };
        if ml > mr {
            std::mem::swap(&mut g.first, &mut g.second[depth]);
        }
        // Now `first` holds the first child's box distances, `second[depth]` the other's.
        for pass in 0..2 {
            let child = if pass == 0 { first } else { second };
            let (head, tail) = g.lists.split_at_mut(depth + 1);
            let (parent, list) = (&head[depth], &mut tail[0]);
            let dists = if pass == 0 {
                &g.first
            } else {
                &g.second[depth]
            };
            list.clear();
            for &ai in parent {
                let a = &mut g.active[ai as usize];
                if self.keeps(a, child, dists[a.slot as usize]) {
                    list.push(ai);
                }
            }
            if !list.is_empty() {
                self.visit(child, depth + 1, g);
            }
        }
    }

    /// The queries in `g.lists[depth]` against leaf `node`: each query not ruled out by
    /// the component and core-distance tests goes through the f32 filter with its current
    /// best weight as the bound, and only the survivors get the exact distance. Every
    /// point that could give a key not above the best survives, so the result is that of
    /// a full exact scan.
    fn scan(&self, node: usize, depth: usize, g: &mut Group) {
        let tree = self.tree;
        let p32 = &tree.p32;
        let dim = tree.dim;
        let nd = tree.nodes[node];
        let start = nd.start as usize;
        let rc = self.node_comp[node];
        let summary = self.node_core[node];
        let mb = p32.max_norm[node];
        g.sel.clear();
        g.q32.clear();
        g.thr.clear();
        for &ai in &g.lists[depth] {
            let a = &mut g.active[ai as usize];
            if rc == a.c {
                continue;
            }
            let shared = self.bound(a.c);
            if shared < a.best.0 {
                a.best = (shared, u32::MAX, u32::MAX);
            }
            if a.core2q.max(summary.outside(a.c)) > a.best.0 {
                continue;
            }
            let t = a.t as usize;
            g.sel.push(ai);
            g.q32.extend_from_slice(&p32.qm2[t * dim..(t + 1) * dim]);
            g.thr
                .push(threshold(a.best.0, p32.norm2[t], p32.norm[t], mb, dim));
        }
        if g.sel.is_empty() {
            return;
        }
        let rows = g.sel.len().div_ceil(4) * 4;
        g.q32.resize(rows * dim, 0.0);
        g.thr.resize(rows, f32::NEG_INFINITY);
        let (rb, rnorm, pl) = tree.block32(node);
        let nc = pl / LANES;
        g.masks.resize(rows * nc, 0);
        if !block_test(dim, &g.q32, &g.thr, rows, rb, rnorm, pl, &mut g.masks) {
            return;
        }
        for (r, &ai) in g.sel.iter().enumerate() {
            let a = &mut g.active[ai as usize];
            let q = tree.point(a.t as usize);
            let t = a.t;
            let before = a.best;
            for (c, &m) in g.masks[r * nc..(r + 1) * nc].iter().enumerate() {
                let mut m = m as u32;
                while m != 0 {
                    let p = start + c * LANES + m.trailing_zeros() as usize;
                    m &= m - 1;
                    if self.comp[p] == a.c {
                        continue;
                    }
                    let w0 = a.core2q.max(self.core2[p]);
                    if w0 > a.best.0 {
                        continue;
                    }
                    let w = w0.max(dist2(q, tree.point(p)));
                    let key = (w, t.min(p as u32), t.max(p as u32));
                    if w < a.best.0
                        || (w == a.best.0 && (a.best.1 == u32::MAX || key_less(&key, &a.best)))
                    {
                        a.best = key;
                    }
                }
            }
            if a.best != before && a.best.1 != u32::MAX {
                self.bounds[a.c as usize].fetch_min(a.best.0.to_bits(), Ordering::Relaxed);
            }
        }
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
            self.query_leaf(node, resolved, lower, out);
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
    let mut node_core = vec![CoreSummary::EMPTY; nn];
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
        summarise_cores(tree, &comp, &core2, &mut node_core);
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
            node_core: &node_core,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Clustered points with exact duplicates and a uniform background.
    fn points(n: usize, dim: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64) / (1u64 << 53) as f64
        };
        let mut pts = Vec::with_capacity(n * dim);
        for i in 0..n {
            let c = (i % 6) as f64 * 2.5;
            for _ in 0..dim {
                pts.push(if i % 89 == 0 {
                    0.5
                } else if i % 13 == 0 {
                    next() * 20.0 - 5.0
                } else {
                    c + next()
                });
            }
        }
        pts
    }

    /// Kruskal over all pairs with the same total edge order (weight, lower tree index,
    /// higher tree index): that MST is unique, so ours must be exactly it.
    fn brute_force_mst(tree: &KdTree, cd: &CoreDistances) -> Vec<(u32, u32, f64)> {
        let n = tree.order.len();
        let core2: Vec<f64> = cd.core.iter().map(|c| c * c).collect();
        let mut all = Vec::with_capacity(n * (n - 1) / 2);
        for t in 0..n {
            for p in t + 1..n {
                let w = core2[t]
                    .max(core2[p])
                    .max(dist2(tree.point(t), tree.point(p)));
                all.push((w, t as u32, p as u32));
            }
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
        let mut uf = UnionFind::new(n);
        let mut out = Vec::new();
        for (w, t, p) in all {
            if uf.union(t, p) {
                let (a, b) = (tree.order[t as usize], tree.order[p as usize]);
                out.push((a.min(b), a.max(b), w.sqrt()));
            }
        }
        out.sort_by_key(|e| (e.0, e.1));
        out
    }

    #[test]
    fn mst_equals_brute_force_kruskal() {
        // The last set far from the origin at a small scale (the f32 filter must centre).
        for (n, dim, ms, seed, scale, offset) in [
            (1200usize, 3usize, 4usize, 7u64, 1.0, 0.0),
            (1500, 10, 8, 8, 1.0, 0.0),
            (900, 17, 2, 9, 1.0, 0.0),
            (1000, 5, 5, 10, 1e-3, 1e4),
        ] {
            let pts: Vec<f64> = points(n, dim, seed)
                .iter()
                .map(|x| offset + scale * x)
                .collect();
            let tree = KdTree::build(&pts, dim);
            let cd = core_distances(&tree, ms);
            let mut ours: Vec<(u32, u32, f64)> = mutual_reachability_mst(&tree, &cd)
                .iter()
                .map(|e| (e.a.min(e.b), e.a.max(e.b), e.weight))
                .collect();
            ours.sort_by_key(|e| (e.0, e.1));
            let want = brute_force_mst(&tree, &cd);
            assert_eq!(ours.len(), n - 1, "n {n} dim {dim}");
            assert_eq!(ours, want, "n {n} dim {dim}");
        }
    }
}
