"""Independent port of the Python reference's pXRF selection, written from
shared/spec/reference_targets.md (sections 3.1, 5 and 6) with numpy and scipy, as an oracle for
sherd-targets' reference mode.

Usage: xrf_reference.py IN_DIR OUT_DIR
IN_DIR holds V.npy (n x 3, cm), F.npy (m x 3), visible.npy (m, bool: faces in the face buffer)
and view_dir.npy (3,: object towards camera). OUT_DIR receives normals.npy, h_local.npy,
concave.npy, steep.npy (vertex ids), cand.npy (subsampled candidates) and xrf.json.
"""
import json
import sys

import numpy as np
import scipy.sparse as sp
from scipy.spatial import ConvexHull, cKDTree


def cot(a, b):
    # The reference's "cot": dot / |cross|, clipped (spec 3.1).
    cr = np.cross(a, b)
    d = np.einsum("ij,ij->i", a, b) / np.sqrt(np.maximum(np.einsum("ij,ij->i", cr, cr), 1e-10))
    return np.clip(d, -1e5, 1e5)


def cotlap(V, F):
    i0, i1, i2 = F[:, 0], F[:, 1], F[:, 2]
    e0, e1, e2 = V[i2] - V[i1], V[i0] - V[i2], V[i1] - V[i0]
    c0, c1, c2 = cot(e1, e2), cot(e2, e0), cot(e0, e1)
    rows = np.concatenate([i1, i2, i2, i0, i0, i1])
    cols = np.concatenate([i2, i1, i0, i2, i1, i0])
    vals = 0.5 * np.concatenate([c0, c0, c1, c1, c2, c2])
    n = len(V)
    L = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    L = L - sp.diags(np.asarray(L.sum(axis=1)).ravel())
    return L


def adjacency(V, F):
    i0, i1, i2 = F[:, 0], F[:, 1], F[:, 2]
    rows = np.concatenate([i0, i1, i1, i2, i2, i0])
    cols = np.concatenate([i1, i0, i2, i1, i0, i2])
    n = len(V)
    W = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
    deg = np.asarray(W.sum(axis=1)).ravel() + 1.0
    return W, deg


def smooth(W, deg, r, k):
    for _ in range(k):
        if r.ndim == 1:
            r = (r + W @ r) / deg
        else:
            r = (r + W @ r) / deg[:, None]
    return r


def descriptors(V, F):
    n = len(V)
    cr = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    fa = 0.5 * np.linalg.norm(cr, axis=1)
    A = np.zeros(n)
    N = np.zeros((n, 3))
    for k in range(3):
        np.add.at(A, F[:, k], fa / 3.0)
        np.add.at(N, F[:, k], cr)
    ln = np.linalg.norm(N, axis=1)
    N = np.where(ln[:, None] > 0, N / np.where(ln > 0, ln, 1.0)[:, None], 0.0)
    L = cotlap(V, F)
    h_raw = 0.5 * np.linalg.norm(L @ V, axis=1) / np.maximum(A, 1e-20)
    W, deg = adjacency(V, F)
    h_local = smooth(W, deg, h_raw, 2)
    try:
        hull = ConvexHull(V)
        eq = hull.equations
        depth = np.empty(n)
        for s in range(0, n, 10000):
            d = V[s:s + 10000] @ eq[:, :3].T + eq[:, 3]
            depth[s:s + 10000] = -d.max(axis=1)
        depth = np.maximum(depth, 0.0)
        depth = smooth(W, deg, depth, 20)
        concave = depth / (depth.max() + 1e-10)
    except Exception:
        concave = np.zeros(n)
    ns = smooth(W, deg, N.copy(), 5)
    ns = ns / (np.linalg.norm(ns, axis=1)[:, None] + 1e-20)
    return N, h_local, concave, ns


def xrf(V, F, visible, N, h_local, concave, rim_tree, min_rim_dist=1.0, n_points=3):
    vis_faces = np.nonzero(visible)[0]
    cand = np.unique(F[vis_faces].ravel()) if len(vis_faces) else np.arange(len(V))
    if len(cand) > 1500:
        cand = cand[:: len(cand) // 1500]
    if rim_tree is not None:
        rim_d = rim_tree.query(V[cand], k=1)[0]
    else:
        rim_d = np.full(len(cand), np.inf)
    tree = cKDTree(V)
    best = []
    for scale in [1.0, 0.8, 0.6, 0.4, 0.2, 0.1, 0.05, 0.025]:
        half, gap = 0.5 * scale, 3.0 * scale
        kept = []
        for ci, c in enumerate(cand):
            p = V[c]
            # Strictly inside the 1.5 half sphere (spec 6.5).
            nearby = np.array(tree.query_ball_point(p, 1.5 * half), dtype=np.int64)
            if len(nearby):
                d2 = ((V[nearby] - p) ** 2).sum(axis=1)
                nearby = nearby[d2 < (1.5 * half) ** 2]
            n = N[c]
            up = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.99 else np.array([1.0, 0.0, 0.0])
            tx = np.cross(up, n)
            tx = tx / (np.linalg.norm(tx) + 1e-20)
            ty = np.cross(n, tx)
            if len(nearby) == 0:
                continue
            rel = V[nearby] - p
            sq = nearby[(np.abs(rel @ tx) <= half) & (np.abs(rel @ ty) <= half)]
            if len(sq) == 0:
                continue
            d = N[sq] @ n
            if d.min() < 0.95:
                continue
            h = h_local[sq].mean() + 100.0 * (1.0 - d.mean()) + 50.0 * concave[c]
            kept.append((int(c), h, float(rim_d[ci])))
        if not kept:
            continue
        hs = np.array([k[1] for k in kept])
        h_lo, h_rng = hs.min(), max(hs.max() - hs.min(), 1e-9)
        scores = []
        for c, h, rd in kept:
            rim_def = max(0.0, 1.0 - rd / min_rim_dist)
            scores.append((h - h_lo) / h_rng + 2.0 * rim_def)
        order = sorted(range(len(kept)), key=lambda i: scores[i])
        chosen = []
        for i in order:
            if len(chosen) >= n_points:
                break
            c = kept[i][0]
            if any(np.linalg.norm(V[c] - V[o["vertex"]]) < gap for o in chosen):
                continue
            chosen.append({"vertex": c, "half_size": half, "score": scores[i], "h": kept[i][1]})
        if len(chosen) > len(best):
            best = chosen
        if len(best) >= n_points:
            break
    return cand, best


def main():
    src, dst = sys.argv[1], sys.argv[2]
    V = np.load(f"{src}/V.npy").astype(np.float64)
    F = np.load(f"{src}/F.npy").astype(np.int64)
    visible = np.load(f"{src}/visible.npy").astype(bool)
    view_dir = np.load(f"{src}/view_dir.npy").astype(np.float64)
    N, h_local, concave, ns = descriptors(V, F)
    dots = ns @ view_dir
    steep = np.nonzero((dots < np.cos(np.radians(55.0))) & (dots > -0.5))[0]
    rim_tree = cKDTree(V[steep]) if len(steep) else None
    cand, best = xrf(V, F, visible, N, h_local, concave, rim_tree)
    np.save(f"{dst}/normals.npy", N)
    np.save(f"{dst}/h_local.npy", h_local)
    np.save(f"{dst}/concave.npy", concave)
    np.save(f"{dst}/steep.npy", steep.astype(np.int64))
    np.save(f"{dst}/cand.npy", np.asarray(cand, dtype=np.int64))
    with open(f"{dst}/xrf.json", "w") as f:
        json.dump(best, f, indent=1)


if __name__ == "__main__":
    main()
