"""Features, matching and reconstruction from Python: the same model as the CLI, progress
events, Ctrl-C, and bad input."""

from __future__ import annotations

import filecmp
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import sherd
from conftest import run_cli

# `sherd sparse` starts from COLMAP's initial camera; sherd.toml's default reads the EXIF focal.
NO_EXIF = {"camera": {"exif_focal": False}}


def sceaux_images(shared: Path) -> Path:
    return shared / "data" / "sceaux_castle" / "images"


def value_noise(height: int, width: int, seed: int = 0) -> np.ndarray:
    """A textured grey image (bilinear value noise at two scales), 0..255 uint8."""
    rng = np.random.default_rng(seed)
    out = np.zeros((height, width))
    for cell, weight in ((12, 0.6), (40, 0.4)):
        grid = rng.random((height // cell + 2, width // cell + 2))
        y = np.arange(height) / cell
        x = np.arange(width) / cell
        y0, x0 = np.floor(y).astype(int), np.floor(x).astype(int)
        fy, fx = (y - y0)[:, None], (x - x0)[None, :]
        a = grid[y0][:, x0] * (1 - fx) + grid[y0][:, x0 + 1] * fx
        b = grid[y0 + 1][:, x0] * (1 - fx) + grid[y0 + 1][:, x0 + 1] * fx
        out += weight * (a * (1 - fy) + b * fy)
    return np.clip(out * 255, 0, 255).astype(np.uint8)


def test_features_follow_a_known_rotation():
    """Keypoints of an image and of its 90-degree rotation, matched: each match maps through
    the true rotation to within a pixel (an independent ground truth)."""
    image = value_noise(240, 320)
    rotated = np.rot90(image)  # a view, not contiguous: copied in
    k1, d1 = sherd.extract_features(image)
    k2, d2 = sherd.extract_features(rotated)
    assert k1.shape[1] == 4 and d1.shape[1] == 128 and d1.dtype == np.uint8
    assert len(k1) > 100
    m = sherd.match(d1, d2)
    assert m.shape[1] == 2 and len(m) > 50
    # np.rot90: pixel (x, y) of the image is (y, W - 1 - x) of the rotation (pixel centres at
    # +0.5 in COLMAP's convention: x' = y, y' = W - x).
    x, y = k1[m[:, 0], 0], k1[m[:, 0], 1]
    expected = np.stack([y, image.shape[1] - x], axis=1)
    error = np.linalg.norm(k2[m[:, 1], :2] - expected, axis=1)
    assert np.mean(error < 1.0) > 0.9, np.median(error)


def test_match_of_a_descriptor_set_with_itself_is_the_identity():
    _, d = sherd.extract_features(value_noise(200, 200, seed=3))
    m = sherd.match(d, d)
    assert len(m) > 0.9 * len(d)
    assert np.array_equal(m[:, 0], m[:, 1])


def test_reconstruct_gives_the_cli_model(shared, sherd_cli, tmp_path):
    """sherd.reconstruct on Sceaux writes the model `sherd sparse` writes, byte for byte."""
    images = sceaux_images(shared)
    run_cli(sherd_cli, "sparse", "--images", str(images), "-o", str(tmp_path / "cli"))
    events = []
    t0 = time.perf_counter()
    rec = sherd.reconstruct(
        images,
        options=NO_EXIF,
        output=tmp_path / "py",
        threads=2,
        progress=lambda *e: events.append(e),
    )
    seconds = time.perf_counter() - t0
    print(f"sherd.reconstruct on Sceaux: {seconds:.2f} s")
    assert rec.num_images == 11
    for name in ("cameras.bin", "images.bin", "points3D.bin"):
        assert filecmp.cmp(tmp_path / "cli" / name, tmp_path / "py" / name, shallow=False), name
    steps = [e[1] for e in events]
    for step in ("features", "matching, round 0", "verification, round 0", "mapping"):
        assert step in steps, steps
    assert all(e[0] == "sparse" and 0 <= e[2] <= e[3] for e in events), events[:5]


SIGINT_CHILD = textwrap.dedent(
    """
    import signal, sys, time
    import sherd
    # As in a terminal: a runner started in the background (nohup, `&`) ignores SIGINT, and
    # Python then keeps ignoring it.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    started = False
    def progress(stage, step, done, total):
        global started
        if not started:
            started = True
            print("started", flush=True)
    try:
        sherd.reconstruct(sys.argv[1], options={"camera": {"exif_focal": False}},
                          output=sys.argv[2], threads=2, progress=progress)
        print("finished", flush=True)
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    """
)


@pytest.mark.parametrize("delay", [0.5, 3.0])
def test_ctrl_c_stops_reconstruct_within_a_second(shared, tmp_path, delay):
    """SIGINT during the extraction (0.5 s in) and the matching or verification (3 s in):
    KeyboardInterrupt within 1 s, no model written."""
    script = tmp_path / "child.py"
    script.write_text(SIGINT_CHILD)
    out = tmp_path / "model"
    child = subprocess.Popen(
        [sys.executable, str(script), str(sceaux_images(shared)), str(out)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "SHERD_QUIET": "1"},
    )
    assert child.stdout.readline().strip() == "started"
    time.sleep(delay)
    sent = time.perf_counter()
    child.send_signal(signal.SIGINT)
    line = child.stdout.readline().strip()
    took = time.perf_counter() - sent
    child.wait(timeout=30)
    print(f"SIGINT {delay} s in: {line} after {took * 1e3:.0f} ms")
    assert line == "interrupted"
    assert took < 1.0
    assert not (out / "images.bin").exists()


def test_bad_input_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        sherd.reconstruct(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(sherd.SherdError, match="no JPEG, PNG or TIFF"):
        sherd.reconstruct(tmp_path / "empty")
    with pytest.raises(ValueError, match="max_exhaustiv"):
        sherd.reconstruct(tmp_path / "empty", options={"sparse": {"max_exhaustiv": 3}})
    with pytest.raises(ValueError, match="image"):
        sherd.extract_features(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="descriptors1"):
        sherd.match(np.zeros((3, 64), np.uint8), np.zeros((3, 128), np.uint8))
    with pytest.raises(FileNotFoundError, match="missing.jpg"):
        sherd.extract_features(tmp_path / "missing.jpg")
