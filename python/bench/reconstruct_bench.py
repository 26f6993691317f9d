"""sherd.reconstruct against the CLI's `sherd sparse` on the same photos, in one run.

    python python/bench/reconstruct_bench.py [PHOTO_FOLDER] [--runs 3] [--sherd target/release/sherd]

Alternates the two (CLI first) `--runs` times on 2 threads, prints each wall time, the medians
and their ratio (bar of issue 19: within 5 %), and whether the models are byte-identical. The
package must be installed from a release build (`pip install ./python`).
"""

from __future__ import annotations

import argparse
import filecmp
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import sherd

REPO = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("photos", nargs="?", default=str(REPO.parent / "shared/data/sceaux_castle/images"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--sherd", default=str(REPO / "target/release/sherd"))
    args = ap.parse_args()
    env = {**os.environ, "SHERD_QUIET": "1"}
    cli, py = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for k in range(args.runs):
            out_cli, out_py = tmp / f"cli{k}", tmp / f"py{k}"
            t0 = time.perf_counter()
            subprocess.run(
                [args.sherd, "--threads", "2", "sparse", "--images", args.photos, "-o", str(out_cli)],
                check=True,
                env=env,
                capture_output=True,
            )
            cli.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            sherd.reconstruct(args.photos, options={"camera": {"exif_focal": False}}, output=out_py, threads=2)
            py.append(time.perf_counter() - t0)
            same = all(
                filecmp.cmp(out_cli / n, out_py / n, shallow=False) for n in ("cameras.bin", "images.bin", "points3D.bin")
            )
            print(f"run {k}: CLI {cli[-1]:.2f} s, Python {py[-1]:.2f} s, models identical: {same}")
    mc, mp = statistics.median(cli), statistics.median(py)
    print(f"median: CLI {mc:.2f} s, Python {mp:.2f} s, Python/CLI {mp / mc:.3f}")


if __name__ == "__main__":
    main()
