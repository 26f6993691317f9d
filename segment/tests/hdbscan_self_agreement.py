"""How far the Python `hdbscan` package is from itself at tied edges: its default call and
`prims_kdtree`, each with numpy's SIMD argsort (this CPU's dispatch) and its portable one.

usage: hdbscan_self_agreement.py DIR
DIR holds blobs_{2,8,20}d.f64 and potsdam_features_6d.f64, as written by
`SHERD_DUMP=DIR cargo test --release -p sherd-segment --test hdbscan_python --test recipes`.
Each variant runs in a child process (numpy reads NPY_DISABLE_CPU_FEATURES at import).
"""
import os
import subprocess
import sys

import numpy as np

# name: (dim, min_cluster_size, min_samples, method, epsilon, allow_single_cluster), as the tests.
SETS = {
    "blobs_2d": (2, 15, 5, "eom", 0.0, False),
    "blobs_8d": (8, 25, 8, "eom", 0.3, True),
    "blobs_20d": (20, 30, 4, "leaf", 0.0, False),
    "potsdam_features_6d": (6, None, None, "eom", 0.3, True),
}
PORTABLE = "X86_V3 X86_V4 AVX2 AVX512F"

if len(sys.argv) == 10 and sys.argv[1] == "--child":
    import hdbscan
    path, dim, mcs, ms, method, eps, single, alg = sys.argv[2:10]
    X = np.fromfile(path, "<f8").reshape(-1, int(dim))
    l = hdbscan.HDBSCAN(min_cluster_size=int(mcs), min_samples=int(ms), cluster_selection_method=method,
                        cluster_selection_epsilon=float(eps), allow_single_cluster=single == "1",
                        approx_min_span_tree=False, core_dist_n_jobs=2, algorithm=alg).fit_predict(X)
    sys.stdout.buffer.write(l.astype("<i8").tobytes())
    sys.exit(0)

from sklearn.metrics import adjusted_rand_score

d = sys.argv[1]
for name, (dim, mcs, ms, method, eps, single) in SETS.items():
    path = os.path.join(d, name + ".f64")
    if not os.path.exists(path):
        print(f"{name}: {path} missing, skipped")
        continue
    n = os.path.getsize(path) // 8 // dim
    if mcs is None:  # the reference recipe's rule
        mcs, ms = min(max(n // 400, 10), 30), min(max(n // 1000, 3), 8)
    runs = {}
    for alg in ("best", "prims_kdtree"):
        for sort in ("simd", "portable"):
            env = dict(os.environ)
            if sort == "portable":
                env["NPY_DISABLE_CPU_FEATURES"] = PORTABLE
            out = subprocess.run([sys.executable, __file__, "--child", path, str(dim), str(mcs), str(ms), method,
                                  str(eps), "1" if single else "0", alg], env=env, capture_output=True, check=True)
            runs[f"{alg}/{sort}"] = np.frombuffer(out.stdout, "<i8")
    keys = list(runs)
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            a, b = runs[keys[i]], runs[keys[j]]
            print(f"{name}: {keys[i]:22s} vs {keys[j]:22s} ARI {adjusted_rand_score(a, b):.6f}, "
                  f"noise differs at {int(((a == -1) != (b == -1)).sum())}")
