"""Oracle for our HDBSCAN: runs the Python `hdbscan` package on points written by a test.

usage: hdbscan_oracle.py POINTS N DIM OUT MCS MS METHOD EPS ALLOW_SINGLE APPROX
POINTS: float64 little-endian, row-major N x DIM. OUT gets int64 labels. stdout: seconds.
"""
import sys
import time

import numpy as np
import hdbscan

path, n, d, out, mcs, ms, method, eps, single, approx = sys.argv[1:11]
X = np.fromfile(path, dtype="<f8").reshape(int(n), int(d))
t = time.perf_counter()
labels = hdbscan.HDBSCAN(
    min_cluster_size=int(mcs),
    min_samples=int(ms),
    cluster_selection_method=method,
    cluster_selection_epsilon=float(eps),
    allow_single_cluster=single == "1",
    approx_min_span_tree=approx == "1",
    core_dist_n_jobs=2,
).fit_predict(X)
print(time.perf_counter() - t)
try:
    import resource
    # Peak resident memory of this process (KiB on Linux), for benchmarks.
    print("python peak RSS %.0f MiB" % (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024), file=sys.stderr)
except Exception:
    pass
labels.astype("<i8").tofile(out)
