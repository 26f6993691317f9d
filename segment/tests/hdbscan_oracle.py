"""Oracle for our HDBSCAN: runs the Python `hdbscan` package on points written by a test.

usage: hdbscan_oracle.py POINTS N DIM OUT MCS MS METHOD EPS ALLOW_SINGLE APPROX [ALGORITHM]
POINTS: float64 little-endian, row-major N x DIM. OUT gets int64 labels. stdout: seconds.
ALGORITHM: the package's `algorithm` (default "best"). Run with
NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX2 AVX512F" for numpy's portable argsort, whose
order of equal keys does not depend on the CPU; stderr says which argsort numpy used.
"""
import sys
import time

import numpy as np
import hdbscan

path, n, d, out, mcs, ms, method, eps, single, approx = sys.argv[1:11]
algorithm = sys.argv[11] if len(sys.argv) > 11 else "best"
# numpy's portable introsort orders these equal keys so (the SIMD sorts do not).
probe = np.argsort(np.array([float((i + 1) % 2) for i in range(17)])).tolist()
portable = probe == [1, 3, 13, 5, 7, 15, 9, 11, 0, 14, 12, 8, 6, 4, 2, 10, 16]
print("numpy argsort: %s" % ("portable" if portable else "SIMD (not portable)"), file=sys.stderr)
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
    algorithm=algorithm,
).fit_predict(X)
print(time.perf_counter() - t)
try:
    import resource
    # Peak resident memory of this process (KiB on Linux), for benchmarks.
    print("python peak RSS %.0f MiB" % (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024), file=sys.stderr)
except Exception:
    pass
labels.astype("<i8").tofile(out)
