"""sRGB tone mapping against hand-computed values; PNG and .npy round trips."""

from __future__ import annotations

import zlib
from pathlib import Path

import matplotlib.image
import numpy as np
import pytest

from streamray_des.kernel.errors import BadInputError
from workloads.image_io import (
    SRGB_LINEAR_THRESHOLD,
    encode_png,
    srgb_encode,
    tonemap_srgb8,
    write_png,
    write_radiance_npy,
)


def _pixels(values: list[float]) -> np.ndarray:
    return np.repeat(np.asarray(values, dtype=np.float64)[None, :, None], 3, axis=2)


def test_known_srgb_values() -> None:
    # 0.5: 1.055 · 0.5^(1/2.4) - 0.055 = 0.73536 -> 187.52 -> 188.
    image = tonemap_srgb8(_pixels([0.0, 1.0, 0.5, SRGB_LINEAR_THRESHOLD, 0.18, 0.001]))
    np.testing.assert_array_equal(image[0, :, 0], [0, 255, 188, 10, 118, 3])
    assert image.dtype == np.uint8 and image.shape == (1, 6, 3)


def test_transfer_curve_is_continuous_at_the_threshold() -> None:
    below = srgb_encode(SRGB_LINEAR_THRESHOLD)
    above = srgb_encode(np.nextafter(SRGB_LINEAR_THRESHOLD, 1.0))
    assert float(below) == pytest.approx(12.92 * SRGB_LINEAR_THRESHOLD)
    assert float(above) == pytest.approx(float(below), abs=1e-7)
    ramp = srgb_encode(np.linspace(0.0, 1.0, 10_001))
    assert np.all(np.diff(ramp) > 0.0)


def test_out_of_range_values_are_clamped() -> None:
    image = tonemap_srgb8(_pixels([-1.0, 7.0, np.inf, np.nan]))
    np.testing.assert_array_equal(image[0, :, 0], [0, 255, 255, 0])
    np.testing.assert_array_equal(tonemap_srgb8(_pixels([0.25]), exposure=2.0), 188)


def test_png_round_trip_keeps_size_orientation_and_values(tmp_path: Path) -> None:
    height, width = 5, 7
    radiance = np.zeros((height, width, 3))
    radiance[0, :, 0] = 1.0  # top row red
    radiance[:, 0, 2] = 0.5  # left column blue
    radiance[height - 1, width - 1] = 0.18
    path = tmp_path / "out.png"
    write_png(path, radiance)
    read = matplotlib.image.imread(path)  # Pillow decodes: an independent reader
    assert read.shape == (height, width, 3)
    np.testing.assert_array_equal(np.round(read * 255).astype(np.uint8), tonemap_srgb8(radiance))
    assert np.round(read[0, 3, 0] * 255) == 255 and np.round(read[3, 0, 2] * 255) == 188


def test_png_bytes_are_well_formed() -> None:
    data = encode_png(np.full((2, 3, 3), 9, dtype=np.uint8))
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert data[12:16] == b"IHDR" and int.from_bytes(data[16:20], "big") == 3
    assert int.from_bytes(data[20:24], "big") == 2
    idat = data.index(b"IDAT")
    length = int.from_bytes(data[idat - 4 : idat], "big")
    rows = zlib.decompress(data[idat + 4 : idat + 4 + length])
    assert rows == (b"\x00" + b"\x09" * 9) * 2  # filter byte 0, then RGB triples
    assert data.endswith(b"IEND\xaeB`\x82")


def test_npy_is_float32_hw3_row_zero_at_top(tmp_path: Path) -> None:
    radiance = np.arange(2 * 4 * 3, dtype=np.float64).reshape(2, 4, 3) / 7.0
    path = tmp_path / "radiance.npy"
    write_radiance_npy(path, radiance)
    loaded = np.load(path)
    assert loaded.dtype == np.float32 and loaded.shape == (2, 4, 3)
    np.testing.assert_array_equal(loaded, radiance.astype(np.float32))


def test_bad_shapes_and_unwritable_paths(tmp_path: Path) -> None:
    with pytest.raises(ValueError):
        tonemap_srgb8(np.zeros((4, 4)))
    with pytest.raises(ValueError):
        encode_png(np.zeros((0, 4, 3), dtype=np.uint8))
    with pytest.raises(BadInputError):
        write_png(tmp_path / "missing" / "x.png", np.zeros((2, 2, 3)))
    with pytest.raises(BadInputError):
        write_radiance_npy(tmp_path / "missing" / "x.npy", np.zeros((2, 2, 3)))
