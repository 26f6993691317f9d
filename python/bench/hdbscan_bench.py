"""sherd.hdbscan against hdbscan.HDBSCAN(...).fit_predict in the same process.

100,000 points in 10 dimensions, a mixture of 12 Gaussians of different spreads plus 5 %
uniform background (seed 2024). Both run their default spanning tree (sherd: exact Boruvka above
40,000 points; the package: boruvka_kdtree with approx_min_span_tree=True) with the same
options. Prints both times, the ratio, and whether the labels are identical (and if not, the
ARI and how many points differ in their noise status: the package orders tied edges with numpy's
CPU-dependent argsort, see segment/src/hdbscan/mod.rs).

Then the two comparisons the Rust tests make (segment/tests/hdbscan_python.rs): the package's
exact tree (approx_min_span_tree=False), equal up to exactly tied splits; and its prims_kdtree
with numpy's portable argsort (a child process with NPY_DISABLE_CPU_FEATURES, on the first
PRIM_N points: Prim is O(n^2) in both), identical labels.

usage: python python/bench/hdbscan_bench.py [N] [DIM] [PRIM_N]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import hdbscan
import sherd


def mixture(n: int, dim: int, seed: int = 2024) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-10, 10, size=(12, dim))
    spreads = rng.uniform(0.3, 1.5, size=12)
    which = rng.integers(0, 12, size=n)
    x = centres[which] + spreads[which, None] * rng.standard_normal((n, dim))
    background = rng.random(n) < 0.05
    x[background] = rng.uniform(-12, 12, size=(int(background.sum()), dim))
    return x


PRIM_ORACLE = r"""
import json, sys, time
import numpy as np
import hdbscan
probe = np.argsort(np.array([float((i + 1) % 2) for i in range(17)])).tolist()
x = np.load(sys.argv[1])
t = time.perf_counter()
labels = hdbscan.HDBSCAN(algorithm="prims_kdtree", **json.loads(sys.argv[3])).fit_predict(x)
np.save(sys.argv[2], labels.astype(np.int64))
print(json.dumps({"seconds": time.perf_counter() - t,
                  "portable": probe == [1, 3, 13, 5, 7, 15, 9, 11, 0, 14, 12, 8, 6, 4, 2, 10, 16]}))
"""


def report(name: str, ours: np.ndarray, theirs: np.ndarray) -> None:
    identical = bool(np.array_equal(ours, theirs))
    print(f"{name}: labels identical: {identical}")
    if not identical:
        from sklearn.metrics import adjusted_rand_score

        noise = int(((ours == -1) != (theirs == -1)).sum())
        print(f"  ARI {adjusted_rand_score(ours, theirs):.6f}, noise status differs at {noise} of {len(ours)} "
              f"points, labels differ at {int((ours != theirs).sum())} (numbering follows the tree)")


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    dim = int(sys.argv[2]) if len(sys.argv) > 2 else 10
    options = dict(min_cluster_size=25, min_samples=10)
    x = mixture(n, dim)
    print(f"{n} points x {dim} dims, {options}, sherd {sherd.__version__}, hdbscan 0.8.x")

    t = time.perf_counter()
    ours = sherd.hdbscan(x, **options)
    t_sherd = time.perf_counter() - t
    print(f"sherd.hdbscan:                {t_sherd:8.2f} s  ({ours.max() + 1} clusters, {(ours == -1).sum()} noise)")

    t = time.perf_counter()
    theirs = hdbscan.HDBSCAN(**options).fit_predict(x)
    t_pkg = time.perf_counter() - t
    print(f"hdbscan.HDBSCAN.fit_predict:  {t_pkg:8.2f} s  ({theirs.max() + 1} clusters, {(theirs == -1).sum()} noise)")

    print(f"ratio (package / sherd):      {t_pkg / t_sherd:8.1f} x")
    report("default calls", ours, theirs)

    t = time.perf_counter()
    one = sherd.hdbscan(x, threads=1, **options)
    print(f"sherd.hdbscan, 1 thread:      {time.perf_counter() - t:8.2f} s (same labels: {np.array_equal(one, ours)})")

    t = time.perf_counter()
    exact = hdbscan.HDBSCAN(approx_min_span_tree=False, **options).fit_predict(x)
    t_exact = time.perf_counter() - t
    print(f"package, exact tree:          {t_exact:8.2f} s  (ratio {t_exact / t_sherd:.1f} x)")
    report("exact tree (approx_min_span_tree=False)", ours, exact)

    prim_n = int(sys.argv[3]) if len(sys.argv) > 3 else 20_000
    sub = np.ascontiguousarray(x[:prim_n])
    with tempfile.TemporaryDirectory() as tmp:
        np.save(f"{tmp}/x.npy", sub)
        env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX2 AVX512F"}
        run = subprocess.run([sys.executable, "-c", PRIM_ORACLE, f"{tmp}/x.npy", f"{tmp}/l.npy", json.dumps(options)],
                             capture_output=True, text=True, env=env, check=True)
        info = json.loads(run.stdout.strip().splitlines()[-1])
        theirs_prim = np.load(f"{tmp}/l.npy")
    t = time.perf_counter()
    ours_prim = sherd.hdbscan(sub, algorithm="prims_kdtree", **options)
    t_prim = time.perf_counter() - t
    print(f"prims_kdtree on {prim_n} points: sherd {t_prim:.2f} s, package {info['seconds']:.2f} s "
          f"(ratio {info['seconds'] / t_prim:.1f} x; numpy argsort portable: {info['portable']})")
    report("prims_kdtree", ours_prim, theirs_prim)


if __name__ == "__main__":
    main()
