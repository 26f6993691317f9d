"""read_envi against Spectral Python on the real cubes; cluster_hsi against `sherd hsi cluster`;
bad cubes and arrays."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import sherd

from conftest import oracle, read_png, run_cli

CUBES = ["enmap_gamsberg/cubus_gamsberg_subset.hdr", "enmap_potsdam/potsdam_mosaic.hdr"]


def spectral_load(hdr, data=None) -> np.ndarray:
    spectral = oracle("spectral")
    img = spectral.envi.open(str(hdr), image=None if data is None else str(data))
    return np.asarray(img.load())


@pytest.mark.parametrize("rel", CUBES)
def test_read_envi_equals_spectral_python(shared, rel):
    hdr = shared / "data/hsi" / rel
    cube, header = sherd.read_envi(hdr)
    theirs = spectral_load(hdr)
    assert cube.dtype == np.float32 and cube.shape == theirs.shape
    assert (cube.shape[0], cube.shape[1], cube.shape[2]) == (header["lines"], header["samples"], header["bands"])
    np.testing.assert_array_equal(cube.astype(np.float64), theirs.astype(np.float64))
    native, _ = sherd.read_envi(hdr, dtype="native")
    assert native.dtype == np.float32
    np.testing.assert_array_equal(native, cube)
    wide, _ = sherd.read_envi(hdr, dtype="float64")
    np.testing.assert_array_equal(wide, cube.astype(np.float64))
    spectral = oracle("spectral")
    wl = [float(w) for w in spectral.envi.open(str(hdr)).metadata.get("wavelength", [])]
    assert (header["wavelength"] or []) == wl
    assert header["interleave"] == "bsq" and header["header_path"] == str(hdr)


def test_read_envi_corn_without_byte_order(shared, tmp_path):
    # The header has no `byte order`: Spectral Python refuses it, so it reads a copy with
    # `byte order = 0`; sherd warns and assumes little-endian.
    hdr = shared / "data/hsi/plantcv_corn/corn-kernel-hyperspectral.hdr"
    cube, header = sherd.read_envi(hdr, dtype="native")
    assert cube.dtype == np.uint16
    assert header["byte_order"] == "little" and not header["byte_order_in_header"]
    assert any("byte order" in w for w in header["warnings"])
    fixed = tmp_path / "corn.hdr"
    fixed.write_text(hdr.read_text() + "\nbyte order = 0\n")
    theirs = spectral_load(fixed, hdr.with_suffix(".raw"))
    assert cube.shape == theirs.shape == (31, 43, 580)
    np.testing.assert_array_equal(cube.astype(np.float64), theirs.astype(np.float64))
    big, _ = sherd.read_envi(hdr, dtype="native", byte_order="big")
    np.testing.assert_array_equal(big, cube.byteswap())


def write_cube(tmp_path, lines=6, samples=5, bands=4, interleave="bil", data_type=12, extra=""):
    values = np.arange(lines * samples * bands, dtype=np.uint16).reshape(lines, samples, bands)
    order = {"bsq": (2, 0, 1), "bil": (0, 2, 1), "bip": (0, 1, 2)}[interleave]
    hdr = tmp_path / "cube.hdr"
    hdr.write_text(
        f"ENVI\nsamples = {samples}\nlines = {lines}\nbands = {bands}\nheader offset = 0\n"
        f"data type = {data_type}\ninterleave = {interleave}\nbyte order = 0\n{extra}"
    )
    (tmp_path / "cube.raw").write_bytes(values.transpose(order).astype("<u2").tobytes())
    return hdr, values


@pytest.mark.parametrize("interleave", ["bsq", "bil", "bip"])
def test_read_envi_synthetic_interleaves(tmp_path, interleave):
    hdr, values = write_cube(tmp_path, interleave=interleave)
    cube, header = sherd.read_envi(hdr, dtype="native")
    assert cube.dtype == np.uint16 and header["interleave"] == interleave
    np.testing.assert_array_equal(cube, values)
    cube32, _ = sherd.read_envi(str(hdr))
    np.testing.assert_array_equal(cube32, values.astype(np.float32))


def test_read_envi_bad_files(tmp_path):
    missing = tmp_path / "nope.hdr"
    with pytest.raises(FileNotFoundError, match="nope.hdr: no such file"):
        sherd.read_envi(missing)
    with pytest.raises(sherd.SherdFileNotFoundError):
        sherd.read_envi(missing)
    bad = tmp_path / "bad.hdr"
    bad.write_text("this is not an ENVI header\n")
    (tmp_path / "bad.raw").write_bytes(b"\0" * 16)
    with pytest.raises(sherd.SherdValueError, match="bad.hdr"):
        sherd.read_envi(bad)
    hdr, _ = write_cube(tmp_path)
    raw = tmp_path / "cube.raw"
    raw.write_bytes(raw.read_bytes()[:-10])
    with pytest.raises(ValueError, match="cube.raw: truncated"):
        sherd.read_envi(hdr)
    with pytest.raises(ValueError, match="dtype must be one of"):
        sherd.read_envi(hdr, dtype="int8")


def test_read_envi_over_the_size_guard(tmp_path):
    # The size guard is read once per process: a child process with a tiny limit.
    hdr, _ = write_cube(tmp_path)
    code = (
        "import sherd, sys\n"
        "try:\n    sherd.read_envi(sys.argv[1])\n"
        "except MemoryError as e:\n    print(type(e).__name__, e)\n"
    )
    env = {**os.environ, "SHERD_MAX_ALLOC_BYTES": "100"}
    out = subprocess.run([sys.executable, "-c", code, str(hdr)], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("SherdMemoryError"), out.stdout
    assert "cube.hdr: cube" in out.stdout and "over the limit" in out.stdout


@pytest.mark.parametrize("recipe", ["default", "reference"])
def test_cluster_hsi_equals_cli(shared, sherd_cli, tmp_path, recipe):
    hdr = shared / "data/hsi/enmap_potsdam/potsdam_mosaic.hdr"
    out = tmp_path / "clusters"
    run_cli(sherd_cli, "hsi", "cluster", "--cube", str(hdr), "--recipe", recipe, "-o", str(out))
    cli = read_png(out / "labels.png").astype(np.int32) - 1
    ours = sherd.cluster_hsi(str(hdr), recipe=recipe, threads=2)
    assert ours.dtype == np.int32 and ours.shape == cli.shape == (192, 160)
    assert np.array_equal(ours, cli), f"{int((ours != cli).sum())} labels differ"
    # The same cube as an array with its header gives the same labels.
    cube, header = sherd.read_envi(hdr)
    from_array, info = sherd.cluster_hsi(cube, recipe=recipe, header=header, threads=2, return_info=True)
    assert np.array_equal(from_array, cli)
    assert info["n_clusters"] == int(cli.max()) + 1
    assert info["mask"].shape == (192, 160) and info["mask"].dtype == np.bool_


def test_cluster_hsi_with_mask_and_layouts():
    # Four materials in a 40 x 40 x 12 cube with noise: the mask keeps the left 30 columns.
    rng = np.random.default_rng(5)
    spectra = rng.uniform(0.2, 1.0, size=(4, 12))
    region = (np.arange(40)[:, None] // 20) * 2 + (np.arange(40)[None, :] // 20)
    cube = spectra[region] + 0.01 * rng.standard_normal((40, 40, 12))
    mask = np.zeros((40, 40), dtype=bool)
    mask[:, :30] = True
    labels = sherd.cluster_hsi(cube, mask=mask, recipe="reference")
    assert (labels[:, 30:] == -1).all()
    # Integer masks, Fortran-order and float64 cubes give the same labels.
    assert np.array_equal(sherd.cluster_hsi(cube, mask=mask.astype(np.uint8), recipe="reference"), labels)
    assert np.array_equal(
        sherd.cluster_hsi(np.asfortranarray(cube.astype(np.float32)), mask=mask, recipe="reference"), labels
    )


def test_cluster_hsi_bad_inputs(tmp_path):
    cube = np.random.default_rng(1).uniform(size=(20, 20, 5)).astype(np.float32)
    with pytest.raises(sherd.SherdValueError, match=r"cube must be 3-D \(lines, samples, bands\), got a 2-D array"):
        sherd.cluster_hsi(cube[:, :, 0])
    with pytest.raises(ValueError, match=r"cube has no bands \(shape \(20, 20, 0\)\)"):
        sherd.cluster_hsi(np.zeros((20, 20, 0)))
    with pytest.raises(TypeError, match="cube must be a numeric"):
        sherd.cluster_hsi(cube.astype(np.complex64))
    with pytest.raises(ValueError, match=r"mask must have shape \(lines, samples\) of the cube, got \(20, 19\)"):
        sherd.cluster_hsi(cube, mask=np.ones((20, 19), dtype=bool))
    with pytest.raises(TypeError, match="mask must be a boolean or integer array, got dtype float64"):
        sherd.cluster_hsi(cube, mask=np.ones((20, 20)))
    with pytest.raises(ValueError, match='recipe must be one of "default", "reference", got "fast"'):
        sherd.cluster_hsi(cube, recipe="fast")
    with pytest.raises(ValueError, match="bbl has 3 values, the cube has 5 bands"):
        sherd.cluster_hsi(cube, bbl=[1, 1, 0])
    with pytest.raises(ValueError, match="pca_variance must be in"):
        sherd.cluster_hsi(cube, pca_variance=1.5)
    with pytest.raises(ValueError, match="only 0 pixels left in the mask"):
        sherd.cluster_hsi(cube, mask=np.zeros((20, 20), dtype=bool))
    with pytest.raises(FileNotFoundError, match="nowhere.hdr: no such file"):
        sherd.cluster_hsi(str(tmp_path / "nowhere.hdr"))
    with pytest.raises(FileNotFoundError, match="mask.png: no such mask file"):
        sherd.cluster_hsi(cube, mask=str(tmp_path / "mask.png"))
    with pytest.raises(ValueError, match="either mask or auto_mask"):
        sherd.cluster_hsi(cube, mask=np.ones((20, 20), dtype=bool), auto_mask=True)
