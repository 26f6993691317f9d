"""Ray casting against analytic planes and against `sherd raster` on the Stanford bunny."""

from __future__ import annotations

import json

import numpy as np
import pytest

import sherd

from conftest import run_cli

IDENTITY = np.hstack([np.eye(3), np.zeros((3, 1))])


def plane(z0: float, slope: float, half: float = 100.0):
    """Two triangles of z = z0 + slope * x over [-half, half]^2, wound to face -z (the camera)."""
    xy = np.array([[-half, -half], [half, -half], [half, half], [-half, half]])
    v = np.column_stack([xy, z0 + slope * xy[:, 0]])
    f = np.array([[0, 2, 1], [0, 3, 2]])
    return v, f


def test_tilted_plane_depth_is_analytic():
    cam = sherd.Camera("PINHOLE", 64, 48, [50.0, 55.0, 32.0, 24.0])
    v, f = plane(5.0, 0.1)
    depth, faces, normals = sherd.raycast((v, f), cam, IDENTITY)
    assert depth.shape == (48, 64) and depth.dtype == np.float32
    assert faces.dtype == np.int32 and normals.shape == (48, 64, 3)
    # Pixel centres (c + 0.5, r + 0.5); the ray (x, y, 1) meets z = 5 + 0.1 x at z = 5 / (1 - 0.1 x).
    cols, rows = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)
    x = (cols - 32.0) / 50.0
    np.testing.assert_allclose(depth, 5.0 / (1.0 - 0.1 * x), rtol=1e-6)
    assert set(np.unique(faces)) == {0, 1}
    n = np.array([0.1, 0.0, -1.0]) / np.hypot(0.1, 1.0)
    np.testing.assert_allclose(normals.reshape(-1, 3), np.tile(n, (48 * 64, 1)), atol=1e-6)
    # The same normal in the camera frame of a camera turned 90 degrees about z.
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    _, _, n_cam = sherd.raycast((v, f), cam, np.hstack([Rz, np.zeros((3, 1))]), normal_frame="camera")
    np.testing.assert_allclose(n_cam[0, 0], Rz @ n, atol=1e-6)


def test_misses_are_nan_and_minus_one():
    cam = sherd.Camera("SIMPLE_PINHOLE", 40, 30, [30.0, 20.0, 15.0])
    v, f = plane(2.0, 0.0, half=0.5)
    caster = sherd.RayCaster((v, f))
    assert caster.num_faces == 2
    depth, faces, normals = caster.cast(cam, IDENTITY)
    hit = faces >= 0
    assert 0 < hit.sum() < hit.size
    assert np.isnan(depth[~hit]).all() and np.allclose(depth[hit], 2.0)
    assert (normals[~hit] == 0).all()
    # Half the resolution, as `sherd raster --scale 0.5`.
    d2, _, _ = caster.cast(cam, np.vstack([IDENTITY, [0, 0, 0, 1]]), scale=0.5)
    assert d2.shape == (15, 20)


def test_bunny_equals_sherd_raster(shared, sherd_cli, tmp_path):
    mesh = shared / "data/mesh/bunny/bun_zipper_res2.ply"
    pose = {"rotation_wxyz": [0.0, 1.0, 0.0, 0.0], "translation": [0.017, 0.11, 0.6]}
    cam_json = {"model": "PINHOLE", "width": 320, "height": 240, "params": [900.0, 900.0, 160.0, 120.0], "cam_from_world": pose}
    (tmp_path / "cam.json").write_text(json.dumps(cam_json))
    for kind in ("depth", "facebuffer"):
        run_cli(sherd_cli, "raster", kind, "--mesh", str(mesh), "--camera-json", str(tmp_path / "cam.json"), "-o", str(tmp_path / kind))
    cli_depth = np.load(tmp_path / "depth/camera0000.depth.npy")
    cli_faces = np.load(tmp_path / "facebuffer/camera0000.faces.npy")
    cam = sherd.Camera("PINHOLE", 320, 240, [900.0, 900.0, 160.0, 120.0])
    # rotation_wxyz (0, 1, 0, 0): 180 degrees about x.
    P = np.array([[1.0, 0, 0, 0.017], [0, -1.0, 0, 0.11], [0, 0, -1.0, 0.6]])
    depth, faces, normals = sherd.raycast(str(mesh), cam, P)
    np.testing.assert_array_equal(faces, cli_faces)
    np.testing.assert_array_equal(np.nan_to_num(depth, nan=0.0), cli_depth)
    hit = faces >= 0
    assert hit.sum() > 5000
    # Visible surface faces the camera (at +z from the bunny): normals have z > 0 mostly.
    assert (normals[hit][:, 2] > 0).mean() > 0.9
    np.testing.assert_allclose(np.linalg.norm(normals[hit], axis=1), 1.0, atol=1e-5)
    arrays = sherd.read_mesh(mesh)
    d2, f2, _ = sherd.raycast((arrays["vertices"], arrays["faces"]), cam, P)
    np.testing.assert_array_equal(f2, faces)


def test_bad_inputs(tmp_path):
    cam = sherd.Camera("PINHOLE", 16, 16, [10.0, 10.0, 8.0, 8.0])
    v, f = plane(2.0, 0.0)
    with pytest.raises(sherd.SherdValueError, match=r"faces has the value 4, outside 0..=3"):
        sherd.raycast((v, f + 2), cam, IDENTITY)
    with pytest.raises(TypeError, match="faces must be an integer array, got dtype float64"):
        sherd.raycast((v, f.astype(float)), cam, IDENTITY)
    with pytest.raises(ValueError, match=r"vertices must have shape \(n_vertices, 3\), got \(4, 2\)"):
        sherd.raycast((v[:, :2], f), cam, IDENTITY)
    bad = v.copy()
    bad[1, 2] = np.inf
    with pytest.raises(ValueError, match="vertex 1 is not finite"):
        sherd.raycast((bad, f), cam, IDENTITY)
    with pytest.raises(ValueError, match="not a rotation"):
        sherd.raycast((v, f), cam, np.hstack([2 * np.eye(3), np.zeros((3, 1))]))
    with pytest.raises(ValueError, match=r"cam_from_world must be 2-D"):
        sherd.raycast((v, f), cam, np.zeros(12))
    with pytest.raises(FileNotFoundError, match="gone.ply: no such mesh file"):
        sherd.raycast(str(tmp_path / "gone.ply"), cam, IDENTITY)
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"ply\nformat nonsense\n")
    with pytest.raises(sherd.SherdError, match="junk.ply"):
        sherd.RayCaster(str(junk))
    with pytest.raises(TypeError, match="mesh must be a path or a tuple"):
        sherd.RayCaster(42)
    with pytest.raises(ValueError, match="normal_frame must be one of"):
        sherd.raycast((v, f), cam, IDENTITY, normal_frame="object")
