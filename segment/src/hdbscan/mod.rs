//! HDBSCAN with the semantics of the Python `hdbscan` package 0.8.x (Euclidean metric):
//! `min_samples` excludes the point itself, mutual reachability, single linkage over an
//! exact MST, condensed tree, EOM or leaf selection, `cluster_selection_epsilon`,
//! `allow_single_cluster`. The package's default Boruvka tree is approximate
//! (`approx_min_span_tree=True`); ours is exact, i.e. it matches
//! `approx_min_span_tree=False`, which equals the default whenever the default is minimal.
//!
//! Ties: mutual-reachability MSTs have many equal-weight edges (a point's edges to nearer
//! neighbours all weigh its core distance), and single linkage depends on their order, so
//! labels can differ at tied splits. Two spanning trees, see [`MstAlgorithm`]:
//! - [`MstAlgorithm::Prim`] reproduces the package's `prims_kdtree` edge for edge (its Prim
//!   loop, then numpy's portable argsort, `npsort`): identical labels, O(n^2) time.
//! - [`MstAlgorithm::Boruvka`] is O(n log n)-ish and orders ties by (weight, lower index,
//!   higher index). The package's Boruvka emits edges in an order that depends on
//!   scikit-learn's k-d tree layout, and numpy's default argsort is x86-simd-sort on AVX2 /
//!   AVX-512 CPUs, whose tie order differs by CPU, so the package does not agree with
//!   itself across algorithms and CPUs at ties either. Measured on the Potsdam reference
//!   features (18063 points, 1838 of 18062 MST edges tied, `tests/hdbscan_ties.py`): the
//!   package's own MST relabelled with our tie order gives ARI 0.99884 against the
//!   package, random tie orders 0.99828 to 0.99997.
//!
//! [`MstAlgorithm::Auto`] (the default) takes Prim up to [`PRIM_MAX_POINTS`] points.

pub mod filter;
pub mod kdtree;
pub mod knn;
pub mod mst;
pub mod npsort;
pub mod prim;
mod pyset;
pub mod tree;

pub use tree::Selection;

use crate::error::{Result, SegmentError};

/// Parameters, named as in `hdbscan.HDBSCAN`.
#[derive(Debug, Clone)]
pub struct HdbscanParams {
    /// Smallest cluster size (at least 2).
    pub min_cluster_size: usize,
    /// `None`: equal to `min_cluster_size` (as the package).
    pub min_samples: Option<usize>,
    /// Cluster selection from the condensed tree.
    pub selection: Selection,
    /// Distance threshold: clusters that split below it are kept whole (0: off).
    pub cluster_selection_epsilon: f64,
    /// Whether the root may be selected as the only cluster.
    pub allow_single_cluster: bool,
    /// Which spanning tree to build.
    pub algorithm: MstAlgorithm,
}

/// Which spanning tree (the package's `algorithm`, for its two k-d tree variants).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MstAlgorithm {
    /// Prim up to [`PRIM_MAX_POINTS`] points, Boruvka above.
    #[default]
    Auto,
    /// The package's `prims_kdtree`, tie order included: labels identical to it. O(n^2).
    Prim,
    /// Dual-tree Boruvka, ties by index: fast on large n.
    Boruvka,
}

impl MstAlgorithm {
    /// The tree used for `n` points: `Prim` or `Boruvka`.
    pub fn resolve(self, n: usize) -> MstAlgorithm {
        match self {
            MstAlgorithm::Auto if n <= PRIM_MAX_POINTS => MstAlgorithm::Prim,
            MstAlgorithm::Auto => MstAlgorithm::Boruvka,
            other => other,
        }
    }

    /// Lower-case name (`auto`, `prim`, `boruvka`).
    pub fn name(self) -> &'static str {
        match self {
            MstAlgorithm::Auto => "auto",
            MstAlgorithm::Prim => "prim",
            MstAlgorithm::Boruvka => "boruvka",
        }
    }
}

/// Largest n for which [`MstAlgorithm::Auto`] takes Prim's O(n^2) tree (about a second at
/// 6 dimensions on 2 cores).
pub const PRIM_MAX_POINTS: usize = 40_000;

impl Default for HdbscanParams {
    /// The package defaults: min_cluster_size 5, EOM, epsilon 0, no single cluster.
    fn default() -> Self {
        HdbscanParams {
            min_cluster_size: 5,
            min_samples: None,
            selection: Selection::Eom,
            cluster_selection_epsilon: 0.0,
            allow_single_cluster: false,
            algorithm: MstAlgorithm::Auto,
        }
    }
}

impl HdbscanParams {
    /// Checks `min_cluster_size >= 2`, `min_samples >= 1` and a finite, non-negative epsilon.
    pub fn validate(&self) -> Result<()> {
        if self.min_cluster_size < 2 {
            return Err(SegmentError::InvalidOptions(
                "min_cluster_size must be at least 2".into(),
            ));
        }
        if self.min_samples == Some(0) {
            return Err(SegmentError::InvalidOptions(
                "min_samples must be at least 1".into(),
            ));
        }
        if self.cluster_selection_epsilon.is_nan()
            || self.cluster_selection_epsilon < 0.0
            || !self.cluster_selection_epsilon.is_finite()
        {
            return Err(SegmentError::InvalidOptions(
                "cluster_selection_epsilon must be finite and >= 0".into(),
            ));
        }
        Ok(())
    }
}

/// Timings of the phases (seconds), for benchmarks.
#[derive(Debug, Clone, Default)]
pub struct HdbscanTimings {
    /// k-d tree build.
    pub tree: f64,
    /// Core distances.
    pub core: f64,
    /// Spanning tree.
    pub mst: f64,
    /// Linkage, condensed tree and labelling.
    pub hierarchy: f64,
}

/// Labels of n points (`points` is n x dim, row-major): -1 noise, else 0..k-1 numbered by
/// ascending condensed-tree cluster id, as the package numbers them.
pub fn hdbscan(points: &[f64], dim: usize, params: &HdbscanParams) -> Result<Vec<i32>> {
    hdbscan_timed(points, dim, params).map(|(l, _)| l)
}

/// [`hdbscan`] plus per-phase timings.
pub fn hdbscan_timed(
    points: &[f64],
    dim: usize,
    params: &HdbscanParams,
) -> Result<(Vec<i32>, HdbscanTimings)> {
    params.validate()?;
    if dim == 0 || !points.len().is_multiple_of(dim) {
        return Err(SegmentError::InvalidInput(format!(
            "{} values are not a whole number of {dim}-dimensional points",
            points.len()
        )));
    }
    let n = points.len() / dim;
    if n < 2 {
        return Err(SegmentError::InvalidInput(format!(
            "HDBSCAN needs at least 2 points, got {n}"
        )));
    }
    if n > u32::MAX as usize / 2 {
        return Err(SegmentError::InvalidInput(format!("too many points: {n}")));
    }
    if let Some(i) = points.iter().position(|v| !v.is_finite()) {
        return Err(SegmentError::InvalidInput(format!(
            "point {} has a non-finite coordinate",
            i / dim
        )));
    }
    // Squared distances must stay finite (and far from overflow, for the bounds' margins).
    let (mut span2, mut widest) = (0.0, 0.0f64);
    for k in 0..dim {
        let (lo, hi) = points
            .iter()
            .skip(k)
            .step_by(dim)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        span2 += (hi - lo) * (hi - lo);
        widest = widest.max(hi - lo);
    }
    if span2 >= f64::MAX / 16.0 {
        return Err(SegmentError::InvalidInput(format!(
            "the points span {widest:e} in one dimension: squared distances would overflow"
        )));
    }
    let min_samples = params
        .min_samples
        .unwrap_or(params.min_cluster_size)
        .min(n - 1)
        .max(1);
    let mut timings = HdbscanTimings::default();
    let t0 = std::time::Instant::now();
    let tree = kdtree::KdTree::build(points, dim);
    timings.tree = t0.elapsed().as_secs_f64();
    let t1 = std::time::Instant::now();
    let cd = mst::core_distances(&tree, min_samples);
    timings.core = t1.elapsed().as_secs_f64();
    let t2 = std::time::Instant::now();
    let edges = if params.algorithm.resolve(n) == MstAlgorithm::Prim {
        let mut core = vec![0.0; n];
        for (t, &i) in tree.order.iter().enumerate() {
            core[i as usize] = cd.core[t];
        }
        prim::package_order_mst(points, dim, &core)
    } else {
        let mut edges = mst::mutual_reachability_mst(&tree, &cd);
        edges.sort_unstable_by(|x, y| {
            x.weight
                .total_cmp(&y.weight)
                .then((x.a.min(x.b), x.a.max(x.b)).cmp(&(y.a.min(y.b), y.a.max(y.b))))
        });
        edges
    };
    timings.mst = t2.elapsed().as_secs_f64();
    let t3 = std::time::Instant::now();
    let hier = tree::single_linkage(n, &edges);
    let rows = tree::condense(&hier, n, params.min_cluster_size);
    let labels = tree::extract_labels(
        &rows,
        n,
        params.selection,
        params.allow_single_cluster,
        params.cluster_selection_epsilon,
    );
    timings.hierarchy = t3.elapsed().as_secs_f64();
    Ok((labels, timings))
}
