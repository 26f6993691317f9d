"""Reconstruction on Sceaux's COLMAP 3.8 model: read, write (identical to `sherd model convert`),
round trip, accessors, and compare (identical to `sherd model compare --json`)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import sherd

from conftest import run_cli


@pytest.fixture(scope="module")
def sceaux(shared):
    return shared / "oracles/sceaux_castle/colmap-3.8"


def test_read_counts_and_accessors(sceaux):
    rec = sherd.read_model(sceaux)
    n_points = sum(1 for l in (sceaux / "points3D.txt").read_text().splitlines() if l and not l.startswith("#"))
    assert rec.num_points3D == n_points
    assert rec.num_cameras == 1 and rec.num_images == 11 and rec.num_reg_images() == 11
    assert repr(rec) == f"Reconstruction(num_cameras=1, num_images=11, num_reg_images=11, num_points3D={n_points})"
    cam = rec.cameras[1]
    assert (cam.model, cam.width, cam.height) == ("SIMPLE_RADIAL", 1416, 1064)
    np.testing.assert_array_equal(cam.params, [1486.5275404204451, 708, 532, -0.15614296843887768])
    img = rec.images[11]
    assert img.name == "100_7110.JPG" and img.camera_id == 1
    P = img.cam_from_world
    assert P.shape == (3, 4) and P.dtype == np.float64
    np.testing.assert_allclose(P[:, :3] @ P[:, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(P[:, 3], [-6.370749928758797, 0.09003937071429198, -0.82042869766193427])
    c = np.array(img.projection_center())
    np.testing.assert_allclose(P[:, :3] @ c + P[:, 3], 0, atol=1e-12)
    assert rec.find_image_with_name("100_7110.JPG").image_id == 11
    assert rec.find_image_with_name("nope.jpg") is None
    assert rec.camera_of(img).model == "SIMPLE_RADIAL" and rec.camera_of(11).camera_id == 1
    xyz, color, err, ids = rec.xyz, rec.color, rec.error, rec.point3D_ids
    assert xyz.shape == (n_points, 3) and color.dtype == np.uint8 and color.shape == (n_points, 3)
    assert err.shape == (n_points,) and np.all(np.diff(ids.astype(np.int64)) > 0)
    tracks = rec.tracks
    pts = rec.points3D
    first = pts[int(ids[0])]
    np.testing.assert_array_equal(first.xyz, xyz[0])
    np.testing.assert_array_equal(first.track, tracks[0])
    # Every track element points back at the image's 2D point that observes it.
    images = rec.images
    for pid, track in zip(ids[:200], tracks[:200]):
        for image_id, idx in track:
            assert images[int(image_id)].point3D_ids[idx] == pid
    s = rec.summary()
    assert s["points3d"] == n_points and s["registered_images"] == 11


@pytest.mark.parametrize("binary", [True, False], ids=["bin", "txt"])
def test_write_identical_to_cli_convert(sceaux, sherd_cli, tmp_path, binary):
    rec = sherd.Reconstruction(sceaux)
    ours, cli = tmp_path / "ours", tmp_path / "cli"
    rec.write(ours, binary=binary)
    run_cli(sherd_cli, "model", "convert", str(sceaux), "-o", str(cli), "--output-type", "bin" if binary else "txt")
    names = sorted(p.name for p in cli.iterdir())
    assert names == sorted(p.name for p in ours.iterdir())
    for name in names:
        assert (ours / name).read_bytes() == (cli / name).read_bytes(), name
    back = sherd.Reconstruction.read(ours)
    np.testing.assert_array_equal(back.xyz, rec.xyz)
    np.testing.assert_array_equal(back.color, rec.color)
    np.testing.assert_array_equal(back.error, rec.error)
    for (a_id, a), (b_id, b) in zip(rec.images.items(), back.images.items()):
        assert a_id == b_id and a.name == b.name
        np.testing.assert_array_equal(a.cam_from_world, b.cam_from_world)
        np.testing.assert_array_equal(a.points2D_xy, b.points2D_xy)
        np.testing.assert_array_equal(a.point3D_ids, b.point3D_ids)
    for a, b in zip(rec.tracks, back.tracks):
        np.testing.assert_array_equal(a, b)
    # Text and binary writers agree with each other too.
    other = tmp_path / "other"
    rec.write_text(other) if binary else rec.write_binary(other)
    np.testing.assert_array_equal(sherd.read_model(other).xyz, rec.xyz)


def test_compare_identical_to_cli(shared, sceaux, sherd_cli):
    other = shared / "oracles/sceaux_castle/pycolmap-4.2.1"
    a, b = sherd.read_model(str(sceaux)), sherd.read_model(str(other))
    for robust in (False, True):
        flags = ["--robust"] if robust else []
        cli = json.loads(run_cli(sherd_cli, "model", "compare", str(sceaux), str(other), "--json", *flags).stdout)
        ours = a.compare(b, robust=robust)
        assert ours == cli
    # The oracles' README: pycolmap vs COLMAP 3.8 on Sceaux, below 0.1 deg.
    assert ours["common"] == 11 and ours["rotation_error_deg"]["max"] < 0.1


def test_bad_models(tmp_path):
    with pytest.raises(FileNotFoundError, match="absent: no such model file or folder"):
        sherd.read_model(tmp_path / "absent")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(sherd.SherdValueError, match="empty"):
        sherd.Reconstruction(empty)
    broken = tmp_path / "broken"
    broken.mkdir()
    for n in ("cameras", "images", "points3D"):
        (broken / f"{n}.txt").write_text("# header\n")
    (broken / "cameras.txt").write_text("1 PINHOLE 100 abc 1 2 3 4\n")
    with pytest.raises(ValueError, match=r"cameras.txt:1"):
        sherd.read_model(broken)
    with pytest.raises(ValueError, match="unknown camera model"):
        sherd.Camera("FISHEYE_MAGIC", 10, 10, [1.0])
    with pytest.raises(ValueError, match="PINHOLE needs 4 parameters"):
        sherd.Camera("PINHOLE", 10, 10, [1.0, 2.0])
    with pytest.raises(ValueError, match=r"params must be 1-D"):
        sherd.Camera("PINHOLE", 10, 10, [[1.0, 2.0, 3.0, 4.0]])
