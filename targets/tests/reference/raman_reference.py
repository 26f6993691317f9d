"""Independent port of the Python reference's Raman point selection, written from
shared/spec/reference_targets.md section 7 (7.1-7.5) with numpy and scipy, as an oracle for
sherd-targets' Raman stage.

Usage: raman_reference.py IN_DIR OUT_DIR MODE [MODE ...]
IN_DIR holds
  V.npy (n x 3, cm), F.npy (m x 3), h_local.npy (n,), steep.npy (rim vertex ids),
  labels.npy (H x W cluster ids, 0 = none), face.npy (H x W first-hit face per pixel, -1 none),
  camera.npy ([fx, fy, cx, cy] then cam_from_world R row-major (9) then t (3), cm),
  xrf.npy (vertex ids of the pXRF targets in rank order).
The label image is the reference's cube grid (512 px on its long side, so its pixel constants
apply unchanged) and the face buffer is the reference's face buffer at that resolution (an
identity M: the camera is known exactly).

MODE selects the rules:
  reference  the reference's rules (spec 7), bugs included;
  sherd      the same rules with each deviation of sherd-targets switched on:
    half_pixel  pXRF points are looked up at floor(u) (the reference rounds a continuous
                coordinate: half a pixel off, spec 11.8);
    xrf_label   a pXRF point is adopted only by the cluster whose own pixel (or an unlabelled
                one) it lands on (the reference lets a closed mask take another cluster's pixel);
    split       the principal-axis split keeps the pixels at the maximum projection (the
                reference's half-open last bin drops them, spec 11.15), and the axis is the
                covariance's major axis with a fixed sign;
    surface     the Raman point is the ray's hit on the face (the reference takes the face vertex
                nearest the face centroid), scored with H_local interpolated there;
    consistent  a hit counts only if its face's centre projects into the same cluster;
    centroid    the fallback's centroid pixel must belong to the cluster.
  Any single deviation name applies that one only (for attributing differences).
OUT_DIR receives raman_<MODE>.json: one entry per cluster in cluster order.
"""
import json
import sys

import numpy as np
from scipy import ndimage

A_STEP, B_STEP = 0.955, 1.3693
ALL = ["half_pixel", "xrf_label", "split", "surface", "consistent", "centroid"]


def chamfer(source):
    """OpenCV DIST_L2 / mask 3 distance to the nearest True pixel; outside is not a source.
    Two passes; the in-row recurrence v[c] = min(x[c], v[c-1] + a) is a running minimum of
    x[k] - a k, plus a c."""
    h, w = source.shape
    d = np.where(source, 0.0, np.inf)
    cols = np.arange(w) * A_STEP
    inf_col = np.array([np.inf])
    for r in range(h):
        x = d[r].copy()
        if r > 0:
            p = d[r - 1]
            x = np.minimum(x, p + A_STEP)
            x = np.minimum(x, np.concatenate([inf_col, p[:-1]]) + B_STEP)
            x = np.minimum(x, np.concatenate([p[1:], inf_col]) + B_STEP)
        d[r] = np.minimum.accumulate(x - cols) + cols
    for r in range(h - 1, -1, -1):
        x = d[r].copy()
        if r + 1 < h:
            p = d[r + 1]
            x = np.minimum(x, p + A_STEP)
            x = np.minimum(x, np.concatenate([p[1:], inf_col]) + B_STEP)
            x = np.minimum(x, np.concatenate([inf_col, p[:-1]]) + B_STEP)
        rev = x[::-1]
        d[r] = (np.minimum.accumulate(rev - cols) + cols)[::-1]
    return d


def close(mask, k):
    s = np.ones((k, k), dtype=bool)
    dil = ndimage.binary_dilation(mask, structure=s, border_value=0)
    return ndimage.binary_erosion(dil, structure=s, border_value=1)


def components8(mask):
    lab, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=int))
    out = []
    for i in range(1, n + 1):
        rr, cc = np.nonzero(lab == i)  # row-major order
        out.append((rr, cc))
    return out


class Ctx:
    def __init__(self, src, fixes):
        self.V = np.load(f"{src}/V.npy").astype(np.float64)
        self.F = np.load(f"{src}/F.npy").astype(np.int64)
        self.H = np.load(f"{src}/h_local.npy").astype(np.float64)
        steep = np.load(f"{src}/steep.npy").astype(np.int64)
        self.labels = np.load(f"{src}/labels.npy").astype(np.int64)
        self.face = np.load(f"{src}/face.npy").astype(np.int64)
        cam = np.load(f"{src}/camera.npy").astype(np.float64)
        self.K = cam[:4]
        self.R = cam[4:13].reshape(3, 3)
        self.t = cam[13:16]
        self.xrf = np.load(f"{src}/xrf.npy").astype(np.int64)
        self.fixes = set(fixes)
        from scipy.spatial import cKDTree

        self.rim_tree = cKDTree(self.V[steep]) if len(steep) else None

    def project(self, p):
        c = self.R @ p + self.t
        if c[2] <= 1e-6:
            return None
        fx, fy, cx, cy = self.K
        return fx * c[0] / c[2] + cx, fy * c[1] / c[2] + cy

    def rim_dist(self, p):
        if self.rim_tree is None:
            return np.inf
        return self.rim_tree.query(p, k=1)[0]

    def px_hit(self, sy, sx, fi_set, label_id):
        """(point, h_local, vertex or None) seen through pixel (sy, sx), or None."""
        h, w = self.face.shape
        if not (0 <= sy < h and 0 <= sx < w):
            return None
        f = self.face[sy, sx]
        if f < 0 or f not in fi_set:
            return None
        tri = self.F[f]
        P = self.V[tri]
        if "consistent" in self.fixes:
            uv = self.project(P.mean(axis=0))
            if uv is None:
                return None
            cu, cv = np.floor(uv[0]), np.floor(uv[1])
            if cu < 0 or cv < 0 or cu >= w or cv >= h or self.labels[int(cv), int(cu)] != label_id:
                return None
        if "surface" in self.fixes:
            fx, fy, cx, cy = self.K
            d_cam = np.array([(sx + 0.5 - cx) / fx, (sy + 0.5 - cy) / fy, 1.0])
            d = self.R.T @ (d_cam / np.linalg.norm(d_cam))
            o = -self.R.T @ self.t
            n = np.cross(P[1] - P[0], P[2] - P[0])
            den = n @ d
            p = o + d * ((n @ (P[0] - o)) / den) if abs(den) > 1e-15 else P.mean(axis=0)
            v0, v1, v2 = P[1] - P[0], P[2] - P[0], p - P[0]
            d00, d01, d11, d20, d21 = v0 @ v0, v0 @ v1, v1 @ v1, v2 @ v0, v2 @ v1
            dd = d00 * d11 - d01 * d01
            if abs(dd) < 1e-30:
                bary = np.full(3, 1.0 / 3.0)
            else:
                b1 = (d11 * d20 - d01 * d21) / dd
                b2 = (d00 * d21 - d01 * d20) / dd
                bary = np.array([1.0 - b1 - b2, b1, b2])
            return p, float(self.H[tri] @ bary), None
        c = P.mean(axis=0)
        k = int(np.argmin(((P - c) ** 2).sum(axis=1)))  # first on ties
        v = int(tri[k])
        return self.V[v], self.H[v], v


def extract_clusters(labels, min_blob_px=10):
    out = []
    for cid in np.unique(labels):
        if cid == 0:
            continue
        kept = np.zeros(labels.shape, dtype=bool)
        for rr, cc in components8(labels == cid):
            if len(rr) >= min_blob_px:
                kept[rr, cc] = True
        if kept.any():
            out.append((int(cid), kept))
    # Largest first; a stable sort keeps ascending ids on ties.
    out.sort(key=lambda t: -int(t[1].sum()))
    return out


def assign_xrf(ctx, clusters):
    h, w = ctx.labels.shape
    prepared = [(close(m, 15), chamfer(m)) for _, m in clusters]
    reuse = [[] for _ in clusters]
    for rank, v in enumerate(ctx.xrf):
        uv = ctx.project(ctx.V[v])
        if uv is None:
            continue
        if "half_pixel" in ctx.fixes:
            col, row = int(np.floor(uv[0])), int(np.floor(uv[1]))
        else:
            col, row = round(uv[0]), round(uv[1])
        if not (0 <= col < w and 0 <= row < h):
            continue
        best, best_d = None, None
        under = ctx.labels[row, col]
        for ci, (closed, dt) in enumerate(prepared):
            if "xrf_label" in ctx.fixes and not (under == 0 or under == clusters[ci][0]):
                continue
            if closed[row, col] and (best_d is None or dt[row, col] < best_d):
                best, best_d = ci, dt[row, col]
        if best is not None:
            reuse[best].append({"vertex": int(v), "point": ctx.V[v], "xrf_rank": rank + 1})
    return reuse


def split_axis(rr, cc, need, fixes):
    coords = np.stack([rr, cc], axis=1).astype(np.float64)
    n = len(rr)
    if "split" in fixes:
        # Sequential sums (cumsum) as sherd-targets adds them: pixels on a bin edge are common
        # (the edge between two pieces is the mean of two extreme projections), so the last bit
        # of the axis decides their piece.
        seq = lambda x: np.cumsum(x)[-1]
        my, mx = seq(coords[:, 0]) / n, seq(coords[:, 1]) / n
        dy, dx = coords[:, 0] - my, coords[:, 1] - mx
        syy, sxx, sxy = seq(dy * dy) / n, seq(dx * dx) / n, seq(dx * dy) / n
        th = 0.5 * np.arctan2(2.0 * sxy, syy - sxx)
        axis = np.array([np.cos(th), np.sin(th)])
    else:
        _, _, vt = np.linalg.svd(coords - coords.mean(axis=0), full_matrices=False)
        axis = vt[0]
    proj = coords[:, 0] * axis[0] + coords[:, 1] * axis[1]
    edges = np.linspace(proj.min(), proj.max(), need + 1)
    pieces = []
    for k in range(need):
        sel = (proj >= edges[k]) & (proj < edges[k + 1])
        if "split" in fixes and k == need - 1:
            sel = proj >= edges[k]
        if sel.any():
            pieces.append((rr[sel], cc[sel]))
    return pieces


def find_targets(ctx, mask, label_id, fi_set, other, excluded, n_points):
    half = 0.35
    gap = max(0.8, 2.1 * half)
    h, w = mask.shape
    blobs = components8(mask)
    # Area descending, stable (ties by label order).
    blobs.sort(key=lambda b: -len(b[0]))
    d_other = chamfer(close(other, 7)) if other.any() else None
    cands = []
    if blobs and len(blobs) < n_points:
        need = n_points - len(blobs) + 1
        cands.extend(split_axis(blobs[0][0], blobs[0][1], need, ctx.fixes))
        cands.extend(blobs[1:])
    else:
        cands.extend(blobs)
    chosen = []
    for rr, cc in cands:
        if len(chosen) >= n_points:
            break
        cy, cx = rr.mean(), cc.mean()
        img = np.zeros((h, w), dtype=bool)
        img[rr, cc] = True
        depth = chamfer(~close(img, 5))[rr, cc]
        md = depth.max()
        # Ties of 0.4 * max with a chamfer depth are common (4a = 0.4 * 10a): decided with a
        # tolerance, as sherd-targets does, whatever the rounding of the sums.
        core = depth >= min(md, max(1.0, 0.4 * md)) - 1e-3
        pr, pc = (rr[core], cc[core]) if core.any() else (rr, cc)
        if len(pr) > 80:
            idx = np.linspace(0, len(pr) - 1, 80).astype(np.int64)
            pr, pc = pr[idx], pc[idx]
        scored = []
        for sy, sx in zip(pr.tolist(), pc.tolist()):
            r = ctx.px_hit(sy, sx, fi_set, label_id)
            if r is None:
                continue
            p, hl, v = r
            flat = hl + 0.03 * np.hypot(sy - cy, sx - cx)
            rim_def = max(0.0, 1.0 - ctx.rim_dist(p) / 1.0)
            oth = 0.0 if d_other is None else max(0.0, 1.0 - d_other[sy, sx] / 16.0)
            scored.append((flat, rim_def, oth, p, v, sy, sx))
        avoid = [t["point"] for t in chosen] + list(excluded)
        pick = None
        if scored:
            fl = np.array([s[0] for s in scored])
            lo, rng = fl.min(), max(fl.max() - fl.min(), 1e-9)
            score = [(s[0] - lo) / rng + 2.0 * s[1] + 1.0 * s[2] for s in scored]
            for i in sorted(range(len(scored)), key=lambda i: score[i]):
                p = scored[i][3]
                if all(np.linalg.norm(p - a) >= gap for a in avoid):
                    pick = (p, scored[i][4], scored[i][5], scored[i][6])
                    break
        if pick is None:
            order = sorted(range(len(rr)), key=lambda i: (rr[i] - cy) ** 2 + (cc[i] - cx) ** 2)
            tries = [(int(cy), int(cx))] + [(int(rr[i]), int(cc[i])) for i in order]
            for k, (sy, sx) in enumerate(tries):
                if k == 0 and "centroid" in ctx.fixes and not (
                    0 <= sy < h and 0 <= sx < w and mask[sy, sx]
                ):
                    continue
                r = ctx.px_hit(sy, sx, fi_set, label_id)
                if r is not None:
                    if all(np.linalg.norm(r[0] - a) >= gap for a in avoid):
                        pick = (r[0], r[2], sy, sx)
                    break
        if pick is None:
            continue
        chosen.append({"point": pick[0], "vertex": pick[1], "n_px": int(len(rr)), "pixel": [pick[3], pick[2]]})
    return chosen


def run(ctx):
    clusters = extract_clusters(ctx.labels)
    reuse = assign_xrf(ctx, clusters)
    placed = []
    results = []
    for ci, (cid, mask) in enumerate(clusters):
        fi = np.unique(ctx.face[mask])
        fi = fi[fi >= 0]
        rec = {"cluster": ci, "label_id": cid, "n_px": int(mask.sum())}
        if len(fi) == 0:
            rec.update(skipped=True, reason="no 3d faces", targets=[])
            results.append(rec)
            continue
        fi_set = set(fi.tolist())
        reused = reuse[ci]
        n_rem = 3 - len(reused)
        auto = []
        if n_rem > 0:
            other = np.zeros(mask.shape, dtype=bool)
            for cj, (_, m) in enumerate(clusters):
                if cj != ci:
                    other |= m
            excluded = placed + [r["point"] for r in reused]
            auto = find_targets(ctx, mask, cid, fi_set, other, excluded, n_rem)
        targets = [dict(t, source="xrf", n_px=None) for t in reused] + [
            dict(t, source="auto", xrf_rank=None) for t in auto
        ]
        targets = targets[:3]
        rec["n_faces"] = len(fi)
        if len(targets) < 2:
            rec.update(skipped=True, reason="insufficient components", targets=[])
            results.append(rec)
            continue
        placed.extend(t["point"] for t in targets)
        rec.update(
            skipped=False,
            reason=None,
            targets=[
                {
                    "point": [float(x) for x in t["point"]],
                    "source": t["source"],
                    "xrf_rank": t.get("xrf_rank"),
                    "n_px": t.get("n_px"),
                }
                for t in targets
            ],
        )
        results.append(rec)
    return results


def main():
    src, dst, modes = sys.argv[1], sys.argv[2], sys.argv[3:]
    for mode in modes:
        fixes = {"reference": [], "sherd": ALL}.get(mode, [mode])
        out = run(Ctx(src, fixes))
        with open(f"{dst}/raman_{mode}.json", "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
