"""From linear radiance to files: sRGB tone mapping, a minimal PNG writer and float `.npy`.

Images are (H, W, 3) arrays, row 0 at the top, column 0 at the left, as the camera sees them.

Tone mapping is deliberately simple and documented: radiance is scaled by `exposure`, NaN
becomes 0, values are clamped to [0, 1], then encoded with the sRGB transfer curve (IEC
61966-2-1): ``12.92 c`` for ``c <= 0.0031308``, else ``1.055 c^(1/2.4) - 0.055``, and quantised
to 8 bits by ``floor(255 v + 0.5)``. So 0 -> 0, 1 -> 255 and linear 0.5 -> 188.
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from streamray_des.kernel.errors import BadInputError

SRGB_LINEAR_THRESHOLD = 0.0031308  # linear value where the sRGB curve switches to the power law
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _check_image(image: NDArray[np.generic], what: str) -> None:
    if image.ndim != 3 or image.shape[2] != 3 or image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"{what} must have shape (H, W, 3) with H, W > 0, got {image.shape}")


def srgb_encode(linear: ArrayLike) -> NDArray[np.float64]:
    """sRGB-encoded values in [0, 1] from linear values (clamped to [0, 1]; NaN -> 0)."""
    c = np.clip(np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0), 0.0, 1.0)
    power_law = 1.055 * np.power(np.maximum(c, SRGB_LINEAR_THRESHOLD), 1.0 / 2.4) - 0.055
    return np.where(c <= SRGB_LINEAR_THRESHOLD, 12.92 * c, power_law)


def tonemap_srgb8(radiance: ArrayLike, exposure: float = 1.0) -> NDArray[np.uint8]:
    """8-bit sRGB image (H, W, 3) from linear radiance (H, W, 3) times `exposure`."""
    image = np.asarray(radiance, dtype=np.float64)
    _check_image(image, "radiance")
    encoded = srgb_encode(image * exposure)
    return np.floor(encoded * 255.0 + 0.5).astype(np.uint8)


def _png_chunk(kind: bytes, payload: bytes) -> bytes:
    crc = zlib.crc32(kind + payload) & 0xFFFFFFFF
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", crc)


def encode_png(rgb8: ArrayLike) -> bytes:
    """PNG file bytes of an 8-bit RGB image (H, W, 3): colour type 2, filter 0 on every row."""
    image = np.ascontiguousarray(np.asarray(rgb8))
    _check_image(image, "image")
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    height, width = image.shape[:2]
    rows = np.concatenate([np.zeros((height, 1), dtype=np.uint8), image.reshape(height, -1)], 1)
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        _PNG_SIGNATURE
        + _png_chunk(b"IHDR", header)
        + _png_chunk(b"IDAT", zlib.compress(rows.tobytes(), 6))
        + _png_chunk(b"IEND", b"")
    )


def _write_bytes(path: str | Path, data: bytes) -> None:
    try:
        Path(path).write_bytes(data)
    except OSError as error:
        raise BadInputError(path, None, f"cannot write: {error.strerror or error}") from error


def write_png(path: str | Path, radiance: ArrayLike, exposure: float = 1.0) -> None:
    """Tone-map linear radiance (H, W, 3) to sRGB and write it as a PNG file."""
    _write_bytes(path, encode_png(tonemap_srgb8(radiance, exposure)))


def write_radiance_npy(path: str | Path, radiance: ArrayLike) -> None:
    """Write linear radiance as float32 (H, W, 3), row 0 at the top, in NumPy `.npy` format."""
    image = np.asarray(radiance, dtype=np.float32)
    _check_image(image, "radiance")
    try:
        with Path(path).open("wb") as stream:
            np.save(stream, image, allow_pickle=False)
    except OSError as error:
        raise BadInputError(path, None, f"cannot write: {error.strerror or error}") from error
