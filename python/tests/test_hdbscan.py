"""sherd.hdbscan against the Python hdbscan package 0.8.44.

The sets are those of segment/tests/hdbscan_python.rs (Gaussian blobs of different spreads plus
a uniform background, 10,000 points in 2, 8 and 20 dimensions, the same three option sets), drawn
here with numpy. As the Rust tests say: labels are identical to the package's ``prims_kdtree``
when numpy runs its portable argsort (NPY_DISABLE_CPU_FEATURES, so the package's tie order does
not depend on the CPU), and equal up to exactly tied splits to its default call with the exact
spanning tree (``approx_min_span_tree=False``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

import sherd

from conftest import oracle

# numpy's portable introsort orders these equal keys so (the SIMD sorts do not).
PORTABLE_PROBE = [1, 3, 13, 5, 7, 15, 9, 11, 0, 14, 12, 8, 6, 4, 2, 10, 16]

ORACLE = r"""
import json, sys
import numpy as np
import hdbscan
probe = np.argsort(np.array([float((i + 1) % 2) for i in range(17)])).tolist()
points, out, params = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
labels = hdbscan.HDBSCAN(**params).fit_predict(np.load(points))
np.save(out, labels.astype(np.int64))
print(json.dumps(probe))
"""


def blobs(n: int, dim: int, centers: int, seed: int) -> np.ndarray:
    """Blobs as hdbscan_python.rs draws them: every 20th point uniform in [-12, 12]^dim."""
    rng = np.random.default_rng(seed)
    cs = rng.uniform(-10, 10, size=(centers, dim))
    spreads = rng.uniform(0.3, 1.5, size=centers)
    which = rng.integers(0, centers, size=n)
    pts = cs[which] + spreads[which, None] * rng.standard_normal((n, dim))
    pts[::20] = rng.uniform(-12, 12, size=(len(pts[::20]), dim))
    return pts


SETS = [
    # (dim, centers, seed, options), from blobs_match_python_hdbscan.
    (2, 6, 1, dict(min_cluster_size=15, min_samples=5)),
    (
        8,
        10,
        2,
        dict(
            min_cluster_size=25,
            min_samples=8,
            cluster_selection_method="eom",
            cluster_selection_epsilon=0.3,
            allow_single_cluster=True,
        ),
    ),
    (20, 15, 3, dict(min_cluster_size=30, min_samples=4, cluster_selection_method="leaf")),
]


def package_labels(tmp_path, X, params, portable: bool) -> np.ndarray:
    """The package's labels, run in a child process (numpy reads its CPU flags at import)."""
    oracle("hdbscan")
    points, out = tmp_path / "points.npy", tmp_path / "labels.npy"
    np.save(points, X)
    env = dict(os.environ)
    if portable:
        env["NPY_DISABLE_CPU_FEATURES"] = "X86_V3 X86_V4 AVX2 AVX512F"
    run = subprocess.run(
        [sys.executable, "-c", ORACLE, str(points), str(out), json.dumps(params)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert run.returncode == 0, run.stderr
    if portable:
        assert json.loads(run.stdout.strip().splitlines()[-1]) == PORTABLE_PROBE, (
            "numpy did not take its portable argsort under NPY_DISABLE_CPU_FEATURES"
        )
    return np.load(out)


def ari(a: np.ndarray, b: np.ndarray) -> float:
    """Adjusted Rand index (noise as one more label)."""
    from sklearn.metrics import adjusted_rand_score

    return adjusted_rand_score(a, b)


@pytest.mark.parametrize("dim,centers,seed,params", SETS, ids=["2d", "8d", "20d"])
def test_identical_to_prims_kdtree(tmp_path, dim, centers, seed, params):
    X = blobs(10_000, dim, centers, seed)
    theirs = package_labels(tmp_path, X, {**params, "algorithm": "prims_kdtree"}, portable=True)
    ours = sherd.hdbscan(X, algorithm="prims_kdtree", **params)
    assert ours.dtype == np.int64 and ours.shape == (10_000,)
    differ = int((ours != theirs).sum())
    assert differ == 0, f"labels differ at {differ} of {len(X)} points"
    # "best" takes the same Prim tree at this size.
    assert np.array_equal(sherd.hdbscan(X, **params), ours)
    # The drop-in class gives the same.
    assert np.array_equal(sherd.HDBSCAN(**params).fit_predict(X), ours)


@pytest.mark.parametrize("dim,centers,seed,params", SETS, ids=["2d", "8d", "20d"])
def test_default_call_equal_up_to_ties(tmp_path, dim, centers, seed, params):
    X = blobs(10_000, dim, centers, seed)
    oracle("sklearn")
    # The exact tree (approx_min_span_tree=False), as hdbscan_python.rs compares: the package's
    # default approximate Boruvka tree is not always minimal.
    theirs = package_labels(tmp_path, X, {**params, "approx_min_span_tree": False}, portable=False)
    for algorithm in ("best", "boruvka_kdtree"):
        ours = sherd.hdbscan(X, algorithm=algorithm, **params)
        assert ours.max() == theirs.max(), f"{algorithm}: cluster counts differ"
        assert ari(ours, theirs) >= 0.999, algorithm
        noise_differs = int(((ours == -1) != (theirs == -1)).sum())
        assert noise_differs * 2000 <= len(X), f"{algorithm}: {noise_differs} noise differences"


def test_inputs_any_layout_dtype_and_lists():
    X = blobs(2_000, 3, 4, 7)
    ref = sherd.hdbscan(X, min_cluster_size=10)
    assert np.array_equal(sherd.hdbscan(np.asfortranarray(X), min_cluster_size=10), ref)
    assert np.array_equal(sherd.hdbscan(X[::-1][::-1], min_cluster_size=10), ref)
    assert np.array_equal(sherd.hdbscan(X.astype(">f8"), min_cluster_size=10), ref)
    assert np.array_equal(sherd.hdbscan(X.tolist(), min_cluster_size=10), ref)
    wide = np.zeros((2_000, 6))
    wide[:, ::2] = X
    assert np.array_equal(sherd.hdbscan(wide[:, ::2], min_cluster_size=10), ref)
    # float32 is widened as the package does.
    X32 = X.astype(np.float32)
    assert np.array_equal(
        sherd.hdbscan(X32, min_cluster_size=10), sherd.hdbscan(X32.astype(np.float64), min_cluster_size=10)
    )


def test_bad_inputs():
    X = blobs(200, 2, 2, 1)
    with pytest.raises(sherd.SherdValueError, match=r"X must be 2-D \(n_samples, n_features\), got a 1-D array of shape \(400,\)"):
        sherd.hdbscan(X.ravel())
    with pytest.raises(ValueError, match="got a 3-D array"):
        sherd.hdbscan(X.reshape(10, 20, 2))
    bad = X.copy()
    bad[17, 1] = np.nan
    with pytest.raises(sherd.SherdValueError, match="point 17 has a non-finite coordinate"):
        sherd.hdbscan(bad)
    with pytest.raises(sherd.SherdTypeError, match="X must be a numeric .* got dtype <U"):
        sherd.hdbscan(np.array([["a", "b"], ["c", "d"]]))
    with pytest.raises(TypeError, match="got dtype"):
        sherd.hdbscan(X.astype(np.complex128))
    with pytest.raises(TypeError, match="got str"):
        sherd.hdbscan("points.csv")
    with pytest.raises(ValueError, match="min_cluster_size must be at least 2, got 1"):
        sherd.hdbscan(X, min_cluster_size=1)
    with pytest.raises(ValueError, match="min_samples must be at least 1, got 0"):
        sherd.hdbscan(X, min_samples=0)
    with pytest.raises(ValueError, match=r"metric must be one of \"euclidean\", got \"manhattan\""):
        sherd.hdbscan(X, metric="manhattan")
    with pytest.raises(ValueError, match="cluster_selection_method must be one of"):
        sherd.hdbscan(X, cluster_selection_method="excess")
    with pytest.raises(ValueError, match="cluster_selection_epsilon must be finite"):
        sherd.hdbscan(X, cluster_selection_epsilon=-1.0)
    with pytest.raises(ValueError, match="at least 2 points"):
        sherd.hdbscan(X[:1])
    with pytest.raises(ValueError, match="threads must be at least 1"):
        sherd.hdbscan(X, threads=0)
    # Every error is a SherdError.
    with pytest.raises(sherd.SherdError):
        sherd.hdbscan(X, alpha=0.5)


def test_releases_the_gil():
    X = blobs(60_000, 4, 8, 3)
    done = threading.Event()
    ticks = 0

    def work():
        sherd.hdbscan(X, min_cluster_size=20, algorithm="boruvka_kdtree", threads=1)
        done.set()

    t = threading.Thread(target=work)
    start = time.perf_counter()
    t.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0.001)
    t.join()
    elapsed = time.perf_counter() - start
    # With the GIL held for the whole call this loop could not run while it lasts.
    assert elapsed < 0.05 or ticks >= 10, f"{ticks} ticks in {elapsed:.2f}s"
