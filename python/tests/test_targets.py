"""select_targets against `sherd targets` on the Stanford bunny with a JSON camera and labels."""

from __future__ import annotations

import json

import numpy as np
import pytest

import sherd

from conftest import run_cli, write_png16

POSE = {"rotation_wxyz": [0.0, 1.0, 0.0, 0.0], "translation": [0.017, 0.11, 0.6]}
CAM = {"model": "PINHOLE", "width": 512, "height": 512, "params": [1400.0, 1400.0, 256.0, 256.0], "cam_from_world": POSE}
P = np.array([[1.0, 0, 0, 0.017], [0, -1.0, 0, 0.11], [0, 0, -1.0, 0.6]])


@pytest.fixture(scope="module")
def bunny(shared, tmp_path_factory):
    """The bunny, its camera JSON and a label image of four quadrants of its silhouette."""
    tmp = tmp_path_factory.mktemp("bunny")
    mesh = shared / "data/mesh/bunny/bun_zipper.ply"
    cam_path = tmp / "cam.json"
    cam_path.write_text(json.dumps(CAM))
    camera = sherd.Camera("PINHOLE", 512, 512, [1400.0, 1400.0, 256.0, 256.0])
    _, faces, _ = sherd.raycast(str(mesh), camera, P)
    rows, cols = np.nonzero(faces >= 0)
    r0, c0 = np.median(rows), np.median(cols)
    rr, cc = np.mgrid[0:512, 0:512]
    labels = (1 + (rr > r0) + 2 * (cc > c0)).astype(np.uint16)
    labels[faces < 0] = 0
    labels_path = tmp / "labels.png"
    write_png16(labels_path, labels)
    return dict(mesh=mesh, cam=cam_path, camera=camera, labels=labels, labels_path=labels_path, tmp=tmp)


def test_reports_equal_cli(bunny, sherd_cli):
    out = bunny["tmp"] / "cli"
    run_cli(
        sherd_cli, "targets", "--mesh", str(bunny["mesh"]), "--camera-json", str(bunny["cam"]),
        "--labels", str(bunny["labels_path"]), "--units-per-cm", "0.01", "--artifact", "bunny", "-o", str(out),
    )
    cli = {
        "xrf_report": json.loads((out / "bunny_xrf_report.json").read_text()),
        "raman_report": json.loads((out / "bunny_raman_targets.json").read_text()),
        "hsi_camera": json.loads((out / "bunny_hsi_camera.json").read_text()),
    }
    ours = sherd.select_targets(
        str(bunny["mesh"]), units_per_cm=0.01, camera_json=bunny["cam"], labels=bunny["labels_path"], artifact="bunny", threads=2
    )
    assert ours == cli
    targets = ours["xrf_report"]["targets"]
    assert targets and all(isinstance(t, dict) and t["normal"][2] > 0 for t in targets)
    assert any(not c["skipped"] for c in ours["raman_report"]["results"])
    # Labels as an array and the camera as a Camera + pose matrix give the same targets; the
    # camera in the reports differs by the matrix-to-quaternion round-off (1e-16).
    same = sherd.select_targets(
        str(bunny["mesh"]), units_per_cm=0.01, camera=bunny["camera"], cam_from_world=P,
        labels=bunny["labels"], artifact="bunny", threads=2,
    )
    for key in ("xrf_report", "raman_report"):
        a, b = dict(same[key]), dict(cli[key])
        ca, cb = a.pop("camera"), b.pop("camera")
        assert a == b, key
        np.testing.assert_allclose(ca["cam_from_world"]["rotation_wxyz"], cb["cam_from_world"]["rotation_wxyz"], atol=1e-12)
        np.testing.assert_allclose(ca["cam_from_world"]["translation"], cb["cam_from_world"]["translation"], atol=1e-12)


def test_without_labels_and_bad_inputs(bunny, tmp_path):
    mesh = str(bunny["mesh"])
    r = sherd.select_targets(mesh, units_per_cm=0.01, camera_json=bunny["cam"])
    assert r["raman_report"] is None and r["xrf_report"]["artifact"] == "bun_zipper"
    with pytest.raises(ValueError, match="units_per_cm must be positive"):
        sherd.select_targets(mesh, units_per_cm=0.0, camera_json=bunny["cam"])
    with pytest.raises(TypeError):
        sherd.select_targets(mesh, camera_json=bunny["cam"])
    with pytest.raises(ValueError, match="silhouette registration needs labels"):
        sherd.select_targets(mesh, units_per_cm=0.01)
    with pytest.raises(ValueError, match="give one HSI camera"):
        sherd.select_targets(mesh, units_per_cm=0.01, camera_json=bunny["cam"], camera=bunny["camera"], cam_from_world=P)
    with pytest.raises(ValueError, match="label image is 511x512 but the HSI camera is 512x512"):
        sherd.select_targets(mesh, units_per_cm=0.01, camera_json=bunny["cam"], labels=bunny["labels"][:, :511])
    with pytest.raises(ValueError, match="labels has the value -1"):
        sherd.select_targets(mesh, units_per_cm=0.01, camera_json=bunny["cam"], labels=bunny["labels"].astype(np.int32) - 1)
    with pytest.raises(FileNotFoundError, match="nocam.json: no such camera JSON"):
        sherd.select_targets(mesh, units_per_cm=0.01, camera_json=tmp_path / "nocam.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(sherd.SherdValueError, match="bad.json: not a camera JSON"):
        sherd.select_targets(mesh, units_per_cm=0.01, camera_json=bad)
    away = np.array([[1.0, 0, 0, 0.0], [0, 1.0, 0, 0.0], [0, 0, 1.0, -0.6]])
    with pytest.raises(sherd.SherdError, match="no face of the mesh is visible"):
        sherd.select_targets(mesh, units_per_cm=0.01, camera=bunny["camera"], cam_from_world=away)
