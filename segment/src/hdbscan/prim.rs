//! The Python package's exact spanning tree, edge for edge: Prim's algorithm over the
//! implicit mutual-reachability graph as `mst_linkage_core_vector` runs it
//! (`algorithm="prims_kdtree"`), then its edges sorted by numpy's argsort.
//!
//! O(n^2) distance evaluations like the package (a k-d tree prunes too little in 6-10
//! dimensions: 30 % of the pairs on 10-D blobs), vectorised and split over two threads.
//! In exchange for being slower than Boruvka, the merge order of equal-weight edges,
//! which decides the condensed tree at ties, is the package's.
//!
//! The package's loop, per step: the node added last is `current`; every node j outside
//! the tree gets `left = max(d(current, j), core[current], core[j])`; j's best known
//! distance `right` (source node kept with it) is replaced only when `left < right`; the
//! next node is the first j (ascending) with the smallest distance, recorded with its
//! source. Distances are `sqrt` of the sequential sum of squared differences, as
//! `hdbscan.dist_metrics.EuclideanDistance`; every lane here sums in that order, with
//! separate multiplies and adds, so the values are bit-identical.

use super::kdtree::dist2;
use super::mst::MstEdge;
use super::npsort;

/// The package's MST in the order its `single_linkage` consumes it (already sorted).
/// `points` n x dim row-major in input order, `core` the core distances in input order.
pub fn package_order_mst(points: &[f64], dim: usize, core: &[f64]) -> Vec<MstEdge> {
    let edges = prim_edges(points, dim, core);
    let weights: Vec<f64> = edges.iter().map(|e| e.weight).collect();
    npsort::argsort(&weights)
        .into_iter()
        .map(|i| edges[i as usize])
        .collect()
}

/// Nodes per step below which one thread scans alone.
const PARALLEL_MIN: usize = 4096;

/// Smallest `right` of a range of positions, the first one on ties.
#[derive(Clone, Copy)]
struct Best {
    dist: f64,
    pos: usize,
}

impl Best {
    const NONE: Best = Best {
        dist: f64::MAX,
        pos: usize::MAX,
    };
    /// `later` covers higher positions: it wins only when strictly smaller.
    fn merge(self, later: Best) -> Best {
        if later.dist < self.dist {
            later
        } else {
            self
        }
    }
}

/// The nodes outside the tree, in ascending input index, dimension-major (stride `cap`).
/// Nodes that joined the tree stay as dead lanes (core and `right` +inf: never updated,
/// never chosen) until a compaction; lanes past `len` up to a multiple of 4 are dead too.
struct Remaining {
    dim: usize,
    cap: usize,
    len: usize,
    dead: usize,
    xs: Vec<f64>,
    core: Vec<f64>,
    right: Vec<f64>,
    source: Vec<u32>,
    idx: Vec<u32>,
}

impl Remaining {
    fn new(points: &[f64], dim: usize, core: &[f64]) -> Self {
        let n = core.len();
        let cap = n.div_ceil(4) * 4;
        let mut xs = vec![0.0; dim * cap];
        for i in 0..n {
            for k in 0..dim {
                xs[k * cap + i] = points[i * dim + k];
            }
        }
        let mut c = vec![f64::INFINITY; cap];
        c[..n].copy_from_slice(core);
        Remaining {
            dim,
            cap,
            len: n,
            dead: 0,
            xs,
            core: c,
            // The package starts every node at +inf with source 1.
            right: vec![f64::INFINITY; cap],
            source: vec![1; cap],
            idx: (0..cap as u32).collect(),
        }
    }

    fn kill(&mut self, pos: usize) {
        self.core[pos] = f64::INFINITY;
        self.right[pos] = f64::INFINITY;
        self.dead += 1;
        if self.dead * 8 > self.len {
            self.compact();
        }
    }

    /// Drops the dead lanes, keeping the order.
    fn compact(&mut self) {
        let (cap, old) = (self.cap, self.len.div_ceil(4) * 4);
        let mut w = 0;
        for r in 0..self.len {
            if self.core[r] == f64::INFINITY && self.right[r] == f64::INFINITY {
                continue;
            }
            if w != r {
                for k in 0..self.dim {
                    self.xs[k * cap + w] = self.xs[k * cap + r];
                }
                self.core[w] = self.core[r];
                self.right[w] = self.right[r];
                self.source[w] = self.source[r];
                self.idx[w] = self.idx[r];
            }
            w += 1;
        }
        for r in w..old {
            self.core[r] = f64::INFINITY;
            self.right[r] = f64::INFINITY;
        }
        self.len = w;
        self.dead = 0;
    }
}

/// Prim's edges in the order the package adds them: (source, new node, distance).
pub fn prim_edges(points: &[f64], dim: usize, core: &[f64]) -> Vec<MstEdge> {
    prim_edges_with(points, dim, core, true)
}

/// [`prim_edges`]; `simd` false forces the scalar scan (tests compare both).
fn prim_edges_with(points: &[f64], dim: usize, core: &[f64], simd: bool) -> Vec<MstEdge> {
    let n = core.len();
    let mut out = Vec::with_capacity(n.saturating_sub(1));
    if n < 2 {
        return out;
    }
    let mut rem = Remaining::new(points, dim, core);
    let mut c: Vec<f64> = points[..dim].to_vec();
    let mut core_c = core[0];
    let mut current = 0u32;
    rem.kill(0);
    for _ in 1..n {
        let lanes = rem.len.div_ceil(4) * 4;
        let step = Step {
            c: &c,
            core_c,
            current,
            xs: &rem.xs,
            cap: rem.cap,
            core: &rem.core,
            simd,
        };
        let best = if lanes >= PARALLEL_MIN {
            let half = (lanes / 8) * 4;
            let (r0, r1) = rem.right[..lanes].split_at_mut(half);
            let (s0, s1) = rem.source[..lanes].split_at_mut(half);
            let (a, b) = rayon::join(|| step.scan(0, r0, s0), || step.scan(half, r1, s1));
            a.merge(b)
        } else {
            step.scan(0, &mut rem.right[..lanes], &mut rem.source[..lanes])
        };
        if best.pos == usize::MAX {
            // Unreachable with finite input; the package would record (0, 0, DBL_MAX).
            out.push(MstEdge {
                a: 0,
                b: 0,
                weight: f64::MAX,
            });
            break;
        }
        let p = best.pos;
        out.push(MstEdge {
            a: rem.source[p],
            b: rem.idx[p],
            weight: best.dist,
        });
        current = rem.idx[p];
        for (k, ck) in c.iter_mut().enumerate() {
            *ck = rem.xs[k * rem.cap + p];
        }
        core_c = rem.core[p];
        rem.kill(p);
    }
    out
}

/// One Prim step's read-only inputs.
struct Step<'a> {
    c: &'a [f64],
    core_c: f64,
    current: u32,
    xs: &'a [f64],
    cap: usize,
    core: &'a [f64],
    simd: bool,
}

impl Step<'_> {
    /// Updates positions `base..base + right.len()` (a multiple of 4) and returns their
    /// smallest `right`.
    fn scan(&self, base: usize, right: &mut [f64], source: &mut [u32]) -> Best {
        #[cfg(target_arch = "x86_64")]
        {
            if self.simd && std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: AVX2 is present; slices are multiples of 4 within `cap`.
                return unsafe { self.scan_avx2(base, right, source) };
            }
        }
        self.scan_scalar(base, right, source)
    }

    fn scan_scalar(&self, base: usize, right: &mut [f64], source: &mut [u32]) -> Best {
        let dim = self.c.len();
        let mut best = Best::NONE;
        let mut x = vec![0.0; dim];
        for (i, (r, s)) in right.iter_mut().zip(source.iter_mut()).enumerate() {
            let p = base + i;
            let core_j = self.core[p];
            let m = if core_j > self.core_c {
                core_j
            } else {
                self.core_c
            };
            let rr = *r;
            if m < rr {
                for (k, xk) in x.iter_mut().enumerate() {
                    *xk = self.xs[k * self.cap + p];
                }
                let d2 = dist2(self.c, &x);
                if !skip(rr, d2) {
                    let d = d2.sqrt();
                    let left = if d > m { d } else { m };
                    if left < rr {
                        *r = left;
                        *s = self.current;
                    }
                }
            }
            if *r < best.dist {
                best = Best { dist: *r, pos: p };
            }
        }
        best
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn scan_avx2(&self, base: usize, right: &mut [f64], source: &mut [u32]) -> Best {
        use std::arch::x86_64::*;
        let dim = self.c.len();
        let cc = _mm256_set1_pd(self.core_c);
        let inf = _mm256_set1_pd(f64::INFINITY);
        let tiny = _mm256_set1_pd(1e-150);
        let margin = _mm256_set1_pd(1.0 + 1e-12);
        let mut best_v = _mm256_set1_pd(f64::MAX);
        let mut best_p = _mm256_set1_pd(-1.0);
        let mut pos = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
        let four = _mm256_set1_pd(4.0);
        // Two vectors per iteration: two independent add chains hide their latency.
        let len = right.len();
        let mut i = 0;
        while i < len {
            let two = i + 8 <= len;
            let p = base + i;
            let mut d2a = _mm256_setzero_pd();
            let mut d2b = _mm256_setzero_pd();
            for k in 0..dim {
                let ck = _mm256_set1_pd(*self.c.get_unchecked(k));
                let row = self.xs.as_ptr().add(k * self.cap + p);
                let ea = _mm256_sub_pd(_mm256_loadu_pd(row), ck);
                d2a = _mm256_add_pd(d2a, _mm256_mul_pd(ea, ea));
                if two {
                    let eb = _mm256_sub_pd(_mm256_loadu_pd(row.add(4)), ck);
                    d2b = _mm256_add_pd(d2b, _mm256_mul_pd(eb, eb));
                }
            }
            for (h, d2) in [d2a, d2b].into_iter().enumerate().take(1 + two as usize) {
                let i = i + 4 * h;
                let p = base + i;
                let mut rr = _mm256_loadu_pd(right.as_ptr().add(i));
                let cj = _mm256_loadu_pd(self.core.as_ptr().add(p));
                // core_j > core_c ? core_j : core_c
                let m = _mm256_blendv_pd(cc, cj, _mm256_cmp_pd::<_CMP_GT_OQ>(cj, cc));
                let possible = _mm256_cmp_pd::<_CMP_LT_OQ>(m, rr);
                let checked = _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_LT_OQ>(rr, inf),
                    _mm256_cmp_pd::<_CMP_GT_OQ>(rr, tiny),
                );
                let far = _mm256_and_pd(
                    checked,
                    _mm256_cmp_pd::<_CMP_GT_OQ>(d2, _mm256_mul_pd(_mm256_mul_pd(rr, rr), margin)),
                );
                let need = _mm256_andnot_pd(far, possible);
                if _mm256_movemask_pd(need) != 0 {
                    let d = _mm256_sqrt_pd(d2);
                    let left = _mm256_blendv_pd(m, d, _mm256_cmp_pd::<_CMP_GT_OQ>(d, m));
                    let upd = _mm256_and_pd(need, _mm256_cmp_pd::<_CMP_LT_OQ>(left, rr));
                    let mask = _mm256_movemask_pd(upd);
                    if mask != 0 {
                        rr = _mm256_blendv_pd(rr, left, upd);
                        _mm256_storeu_pd(right.as_mut_ptr().add(i), rr);
                        for l in 0..4 {
                            if mask & (1 << l) != 0 {
                                source[i + l] = self.current;
                            }
                        }
                    }
                }
                let lt = _mm256_cmp_pd::<_CMP_LT_OQ>(rr, best_v);
                best_v = _mm256_blendv_pd(best_v, rr, lt);
                best_p = _mm256_blendv_pd(best_p, pos, lt);
                pos = _mm256_add_pd(pos, four);
            }
            i += if two { 8 } else { 4 };
        }
        let mut v = [0.0; 4];
        let mut q = [0.0; 4];
        _mm256_storeu_pd(v.as_mut_ptr(), best_v);
        _mm256_storeu_pd(q.as_mut_ptr(), best_p);
        let mut best = Best::NONE;
        for l in 0..4 {
            if q[l] >= 0.0 {
                let cand = Best {
                    dist: v[l],
                    pos: base + q[l] as usize,
                };
                if cand.dist < best.dist || (cand.dist == best.dist && cand.pos < best.pos) {
                    best = cand;
                }
            }
        }
        best
    }
}

/// True when `d2` is provably the square of a distance above `rr` (sqrt is monotone; the
/// margin covers its rounding), so the full update test can be skipped.
#[inline]
fn skip(rr: f64, d2: f64) -> bool {
    rr.is_finite() && rr > 1e-150 && d2 > rr * rr * (1.0 + 1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The package's loop transcribed literally (no skipping, no compaction).
    fn literal(points: &[f64], dim: usize, core: &[f64]) -> Vec<MstEdge> {
        let n = core.len();
        let mut in_tree = vec![false; n];
        let mut cur = vec![f64::INFINITY; n];
        let mut src = vec![1usize; n];
        let mut current = 0;
        let mut out = vec![];
        for _ in 1..n {
            in_tree[current] = true;
            let cc = core[current];
            let (mut nd, mut sn, mut nn) = (f64::MAX, 0, 0);
            for j in 0..n {
                if in_tree[j] {
                    continue;
                }
                let (r, rs) = (cur[j], src[j]);
                let mut l =
                    dist2(&points[current * dim..][..dim], &points[j * dim..][..dim]).sqrt();
                let cv = core[j];
                if cc > r || cv > r || l > r {
                    if r < nd {
                        (nd, sn, nn) = (r, rs, j);
                    }
                    continue;
                }
                if cv > cc {
                    if cv > l {
                        l = cv;
                    }
                } else if cc > l {
                    l = cc;
                }
                if l < r {
                    cur[j] = l;
                    src[j] = current;
                    if l < nd {
                        (nd, sn, nn) = (l, current, j);
                    }
                } else if r < nd {
                    (nd, sn, nn) = (r, rs, j);
                }
            }
            out.push(MstEdge {
                a: sn as u32,
                b: nn as u32,
                weight: nd,
            });
            current = nn;
        }
        out
    }

    #[test]
    fn equals_the_literal_loop_on_tie_heavy_points() {
        // Integer grid points with small integer core distances: many exact ties.
        let mut s = 3u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            (s >> 33) as f64
        };
        for (n, dim) in [(2usize, 1usize), (50, 2), (300, 3), (9000, 2)] {
            let points: Vec<f64> = (0..n * dim).map(|_| (next() % 12.0).floor()).collect();
            let core: Vec<f64> = (0..n).map(|_| (next() % 4.0).floor()).collect();
            let lit = literal(&points, dim, &core);
            assert_eq!(prim_edges(&points, dim, &core), lit, "n {n} dim {dim}");
            let scalar = prim_edges_with(&points, dim, &core, false);
            assert_eq!(scalar, lit, "scalar, n {n} dim {dim}");
        }
    }

    #[test]
    fn equals_the_literal_loop_on_continuous_points() {
        // Lengths off the vector width, both scan paths, the two-thread split (> 4096).
        let mut s = 5u64;
        let mut next = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for (n, dim) in [(7usize, 10usize), (1001, 5), (8203, 7)] {
            let points: Vec<f64> = (0..n * dim).map(|_| next() * 10.0 - 5.0).collect();
            // Core distances in the range of the neighbour distances, some zero.
            let core: Vec<f64> = (0..n)
                .map(|i| if i % 7 == 0 { 0.0 } else { next() * 0.5 })
                .collect();
            let lit = literal(&points, dim, &core);
            assert_eq!(prim_edges(&points, dim, &core), lit, "n {n} dim {dim}");
            assert_eq!(
                prim_edges_with(&points, dim, &core, false),
                lit,
                "scalar n {n}"
            );
        }
    }

    #[test]
    fn is_a_spanning_tree_of_minimum_weight() {
        // Against Kruskal on the dense mutual-reachability graph.
        let (n, dim) = (120, 3);
        let mut s = 11u64;
        let points: Vec<f64> = (0..n * dim)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                (s >> 11) as f64 / (1u64 << 53) as f64
            })
            .collect();
        let core: Vec<f64> = (0..n).map(|i| 0.05 * (i % 3) as f64).collect();
        let mr = |a: usize, b: usize| {
            dist2(&points[a * dim..][..dim], &points[b * dim..][..dim])
                .sqrt()
                .max(core[a])
                .max(core[b])
        };
        let mut all: Vec<(f64, usize, usize)> = (0..n)
            .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
            .map(|(a, b)| (mr(a, b), a, b))
            .collect();
        all.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                x = p[x];
            }
            x
        }
        let mut kruskal = 0.0;
        for (w, a, b) in all {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra] = rb;
                kruskal += w;
            }
        }
        let edges = package_order_mst(&points, dim, &core);
        assert_eq!(edges.len(), n - 1);
        assert!(edges.windows(2).all(|w| w[0].weight <= w[1].weight));
        let total: f64 = edges.iter().map(|e| e.weight).sum();
        assert!((total - kruskal).abs() < 1e-9, "{total} vs {kruskal}");
        let mut parent: Vec<usize> = (0..n).collect();
        for e in &edges {
            assert_eq!(e.weight, mr(e.a as usize, e.b as usize));
            let (ra, rb) = (
                find(&mut parent, e.a as usize),
                find(&mut parent, e.b as usize),
            );
            assert_ne!(ra, rb, "cycle");
            parent[ra] = rb;
        }
    }
}
