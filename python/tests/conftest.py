"""Shared fixtures: the real data in ../shared, the sherd CLI, the oracles, PNG helpers.

Tests that need ``/work/shared`` (or ``SHERD_SHARED``), the ``sherd`` CLI or an oracle package
skip with a reason when it is missing, and fail instead when ``SHERD_REQUIRE_DATA=1``.
"""

from __future__ import annotations

import importlib
import os
import struct
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("SHERD_SHARED", REPO.parent / "shared"))
REQUIRE = os.environ.get("SHERD_REQUIRE_DATA") == "1"


def missing(reason: str) -> None:
    """Skips the test, or fails it when SHERD_REQUIRE_DATA=1."""
    if REQUIRE:
        pytest.fail(f"{reason} (SHERD_REQUIRE_DATA=1)")
    pytest.skip(reason)


@pytest.fixture(scope="session")
def shared() -> Path:
    """The shared data folder (data/ and oracles/)."""
    if not (SHARED / "data").is_dir():
        missing(f"{SHARED} is absent: the real data and oracles live there")
    return SHARED


@pytest.fixture(scope="session")
def sherd_cli() -> Path:
    """The sherd CLI: $SHERD_BIN, else the newest of target/{release,debug}/sherd."""
    env = os.environ.get("SHERD_BIN")
    if env:
        if not Path(env).is_file():
            pytest.fail(f"SHERD_BIN={env} is not a file")
        return Path(env)
    found = [p for p in (REPO / "target/release/sherd", REPO / "target/debug/sherd") if p.is_file()]
    if not found:
        missing("no sherd CLI: build it with `cargo build --bin sherd` or set SHERD_BIN")
    return max(found, key=lambda p: p.stat().st_mtime)


def run_cli(cli: Path, *args: str) -> subprocess.CompletedProcess:
    """Runs the CLI with two threads (the same as the Python calls in the tests)."""
    out = subprocess.run(
        [str(cli), "--threads", "2", *args], capture_output=True, text=True, env={**os.environ, "SHERD_QUIET": "1"}
    )
    assert out.returncode == 0, f"sherd {' '.join(args)} failed:\n{out.stderr}"
    return out


def oracle(name: str):
    """Imports an oracle package (hdbscan, spectral), or skips/fails without it."""
    try:
        return importlib.import_module(name)
    except ImportError:
        missing(f"the oracle package `{name}` is not installed (bash .ci/install-oracles)")


def read_png(path: Path) -> np.ndarray:
    """A grey 8- or 16-bit, non-interlaced PNG as a 2-D array (enough for sherd's label PNGs)."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path}: not a PNG"
    pos, idat, ihdr = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    width, height, depth, colour, _, _, interlace = ihdr
    assert colour == 0 and interlace == 0 and depth in (8, 16), f"{path}: unsupported PNG {ihdr}"
    bpp = depth // 8
    stride = width * bpp
    raw = zlib.decompress(idat)
    out = np.zeros((height, stride), dtype=np.uint8)
    prev = np.zeros(stride, dtype=np.int32)
    for r in range(height):
        f = raw[r * (stride + 1)]
        line = np.frombuffer(raw, np.uint8, stride, r * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, dtype=np.int32)
        for i in range(stride):
            a = cur[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if f == 0:
                pred = 0
            elif f == 1:
                pred = a
            elif f == 2:
                pred = b
            elif f == 3:
                pred = (a + b) // 2
            else:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[i] = (line[i] + pred) & 0xFF
        out[r] = cur
        prev = cur
    if depth == 16:
        return out.view(">u2").reshape(height, width).astype(np.uint16)
    return out


def write_png16(path: Path, image: np.ndarray) -> None:
    """Writes a 2-D uint16 array as a 16-bit grey PNG."""
    h, w = image.shape
    rows = b"".join(b"\x00" + image[r].astype(">u2").tobytes() for r in range(h))

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")
    Path(path).write_bytes(png)
