"""Densify, mesh and texture from Python on Sceaux's undistorted COLMAP model: the same cloud
as `sherd densify`, a mesh on that cloud, a textured GLB."""

from __future__ import annotations

import filecmp

import numpy as np

import sherd
from conftest import run_cli

# Small depth maps keep the test quick (a quarter of the photos' size).
DENSIFY = {"densify": {"resolution_level": 2, "min_resolution": 0}}


def test_densify_mesh_texture(shared, sherd_cli, tmp_path):
    base = shared / "oracles" / "sceaux_castle" / "colmap-3.8-undistorted"
    model, images = base / "sparse", base / "images"
    run_cli(
        sherd_cli, "densify", "--model", str(model), "--images", str(images),
        "-o", str(tmp_path / "cli.ply"), "--resolution-level", "2", "--min-resolution", "0",
    )
    events = []
    cloud = sherd.densify(
        model, images, output=tmp_path / "py.ply", options=DENSIFY, threads=2,
        progress=lambda *e: events.append(e),
    )
    assert filecmp.cmp(tmp_path / "cli.ply", tmp_path / "py.ply", shallow=False)
    n = len(cloud["xyz"])
    assert n > 1000 and cloud["xyz"].shape == (n, 3) and cloud["colors"].dtype == np.uint8
    assert {"depth maps", "fusion"} <= {e[1] for e in events}

    mesh = sherd.mesh(tmp_path / "py.ply", output=tmp_path / "mesh.ply", model=model, threads=2)
    assert mesh["faces"].shape[1] == 3 and len(mesh["faces"]) > 1000
    # The surface lies on the cloud: every vertex inside its bounding box, grown by 5 %.
    lo, hi = cloud["xyz"].min(axis=0), cloud["xyz"].max(axis=0)
    margin = 0.05 * (hi - lo)
    assert np.all((mesh["xyz"] >= lo - margin) & (mesh["xyz"] <= hi + margin))

    notes = sherd.texture(
        tmp_path / "mesh.ply", model, images, tmp_path / "textured.glb",
        options={"texture": {"resolution_level": 2}}, threads=2,
    )
    assert notes["charts"] > 0
    assert (tmp_path / "textured.glb").read_bytes()[:4] == b"glTF"
