"""How much do the package's labels depend on the order of equal-weight MST edges?

usage: hdbscan_ties.py FEATURES DIM  (FEATURES: float64 little-endian, as written by
`SHERD_DUMP=DIR cargo test -p sherd-segment --test recipes potsdam`, reference parameters).
Runs the package (exact MST), then re-labels its own MST with other orders of the tied
edges: ours (weight, lower index, higher index) and random stable orders.
"""
import sys
import numpy as np
import hdbscan
from hdbscan._hdbscan_linkage import label
from hdbscan.hdbscan_ import _tree_to_labels
from sklearn.metrics import adjusted_rand_score

X = np.fromfile(sys.argv[1], dtype="<f8").reshape(-1, int(sys.argv[2]))
n = len(X)
mcs = min(max(n // 400, 10), 30)
ms = min(max(n // 1000, 3), 8)
c = hdbscan.HDBSCAN(min_cluster_size=mcs, min_samples=ms, cluster_selection_epsilon=0.3,
                    allow_single_cluster=True, approx_min_span_tree=False,
                    gen_min_span_tree=True, core_dist_n_jobs=2).fit(X)
base = c.labels_
mst = c._min_spanning_tree
w = mst[:, 2]
u, cnt = np.unique(w, return_counts=True)
print(f"n {n} mcs {mcs} ms {ms}: {len(mst)} MST edges, {int(cnt[cnt > 1].sum())} share their weight with another")
def labels_of(m):
    return _tree_to_labels(X, label(m), mcs, "eom", True, False, 0.3)[0]
same = labels_of(mst)
print("re-run of the package's own order: ARI", adjusted_rand_score(base, same))
lo = np.minimum(mst[:, 0], mst[:, 1]); hi = np.maximum(mst[:, 0], mst[:, 1])
o = np.lexsort((hi, lo, w))
l2 = labels_of(mst[o])
print("ties by (lower, higher) index: ARI", adjusted_rand_score(base, l2), "noise differs", int(((l2 == -1) != (base == -1)).sum()))
for seed in range(6):
    p = np.random.default_rng(seed).permutation(len(mst))
    m = mst[p]
    m = m[np.argsort(m[:, 2], kind="stable")]
    l = labels_of(m)
    print(f"random tie order {seed}: ARI {adjusted_rand_score(base, l):.6f}, noise differs {int(((l == -1) != (base == -1)).sum())}")
