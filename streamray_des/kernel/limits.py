"""Upper bounds on the sizes a user chooses, each with the reason it sits where it does.

Every bound is checked before any work starts, and its error names the bound and its reason,
so a typo such as ``--width 100000`` fails in milliseconds instead of allocating for minutes.
"""

from __future__ import annotations

import math

from streamray_des.kernel.errors import BadInputError

#: The frame traced on the fly when no workload directory is given, (width px, height px,
#: samples per pixel): small, so a run takes seconds (one 64x64 stream at 1 sample per pixel;
#: a bigger frame is `--width/--height/--spp`).
DEFAULT_FRAME = (64, 64, 1)
#: Widest or tallest image or traced frame, pixels: 16K, past any display or the paper's
#: 1024 x 1024 frame; the tile grid and per-row buffers stay small.
MAX_IMAGE_SIDE = 16384
#: Most pixels in one image or traced frame: 8192 x 8192. The tracer holds the frame's
#: radiance as float64 RGB (24 bytes a pixel): 1.5 GiB at this size.
MAX_IMAGE_PIXELS = 8192 * 8192
#: Most samples per pixel: 65536, 1000x the paper's 64 and far past convergence.
MAX_SPP = 65536
#: Deepest path (surface interactions): 1024, 128x the scenes' default of 8: Russian
#: roulette and escaping rays end almost every path long before.
MAX_DEPTH = 1024
#: Most rays in one stream (a ray-buffer load): 65536 = 256 x 256, 16x the paper's 64 x 64;
#: the tracer and the address map allocate per ray of a stream.
MAX_STREAM_RAYS = 65536
#: Most threads or worker processes a command starts: 1024, past the cores of any one machine;
#: each holds its own buffers, so more only costs memory.
MAX_PARALLEL = 1024
#: Most SAH bins per axis: 1024, far past where a finer split stops improving the BVH
#: (the builder allocates bins per node).
MAX_BINS = 1024
#: Most triangles in a BVH leaf: 1024, far past where a larger leaf only slows tracing.
MAX_LEAF_SIZE = 1024
#: Most triangles in a BVH leaf unless told otherwise (``frame.bvh_leaf_size``, `build_bvh`).
DEFAULT_LEAF_SIZE = 4
#: Why `MAX_LEAF_SIZE` bounds a leaf (the reason its errors give).
LEAF_SIZE_WHY = "a bigger leaf only slows tracing"
#: Largest random seed: the tracer's and the sampler's random keys are 64-bit integers.
MAX_SEED = 2**63 - 1
#: Widest SIMD a command's lane accounting takes: the model's widest (`core.simd_width`).
MAX_SIMD = 64
#: Largest exposure: the scenes' radiance is of order 1, so 10^6 already saturates a pixel
#: a millionth as bright as the light; larger scales only overflow.
MAX_EXPOSURE = 1e6
#: The reason `MAX_PARALLEL` gives in its error.
PARALLEL_WHY = "past the cores of any one machine"

_SIDE_REASON = f"at most {MAX_IMAGE_SIDE} pixels (16K, past any display)"
_PIXELS_REASON = (
    f"at most {MAX_IMAGE_PIXELS:,} pixels (8192 x 8192: the tracer holds 24 bytes of "
    "radiance a pixel, 1.5 GiB at that size)"
)


def check_image_size(
    width: int, height: int, spp: int, max_depth: int | None = None, source: str | None = None
) -> None:
    """Raise `BadInputError` naming the field if an image or frame size is out of range."""
    for field, value in (("width", width), ("height", height)):
        if value < 1:
            raise BadInputError(source, field, f"must be >= 1 pixel, got {value}")
        if value > MAX_IMAGE_SIDE:
            raise BadInputError(source, field, f"must be {_SIDE_REASON}, got {value}")
    if width * height > MAX_IMAGE_PIXELS:
        raise BadInputError(
            source, "width x height", f"must be {_PIXELS_REASON}, got {width}x{height}"
        )
    if spp < 1:
        raise BadInputError(source, "spp", f"samples per pixel must be >= 1, got {spp}")
    if spp > MAX_SPP:
        raise BadInputError(
            source, "spp", f"must be at most {MAX_SPP} samples per pixel (1000x the paper's "
            f"64, far past convergence), got {spp}",
        )  # fmt: skip
    if max_depth is not None:
        if max_depth < 1:
            raise BadInputError(source, "max_depth", f"must be >= 1, got {max_depth}")
        if max_depth > MAX_DEPTH:
            raise BadInputError(
                source, "max_depth", f"must be at most {MAX_DEPTH} (far deeper than any path "
                f"survives in these scenes), got {max_depth}",
            )  # fmt: skip


def check_stream_size(width: int, height: int, field: str, source: str | None = None) -> None:
    """Raise `BadInputError` unless a WxH stream has 1..MAX_STREAM_RAYS rays."""
    if width < 1 or height < 1:
        raise BadInputError(source, field, f"stream size must be positive, got {width}x{height}")
    if width * height > MAX_STREAM_RAYS:
        raise BadInputError(
            source, field, f"must hold at most {MAX_STREAM_RAYS} rays (256x256, 16x the "
            f"paper's 64x64; the tracer allocates per ray of a stream), got {width}x{height}",
        )  # fmt: skip


def check_count(value: int | None, field: str, low: int, high: int, why: str) -> None:
    """Raise `BadInputError` naming `field` unless `value` (None: not given) is in
    [low, high]; `why` is the reason for `high`."""
    if value is None:
        return
    if value < low:
        raise BadInputError(None, field, f"must be >= {low}, got {value}")
    if value > high:
        raise BadInputError(None, field, f"must be <= {high} ({why}), got {value}")


def check_leaf_size(value: int | None, field: str = "--leaf-size") -> None:
    """`check_count` of a BVH leaf size: 1 to `MAX_LEAF_SIZE` triangles."""
    check_count(value, field, 1, MAX_LEAF_SIZE, LEAF_SIZE_WHY)


def seed_argument(text: str) -> int:
    """An argparse ``type`` for seeds: a whole number in 0..MAX_SEED."""
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(
            f"must be in 0..2^63-1 (random keys are 64-bit integers), got {value}"
        )
    return value


def check_exposure(exposure: float, field: str = "--exposure") -> None:
    """Raise `BadInputError` unless `exposure` is finite and in (0, MAX_EXPOSURE]: 0, a
    negative or NaN exposure would write an all-black image."""
    if not (math.isfinite(exposure) and 0 < exposure <= MAX_EXPOSURE):
        raise BadInputError(
            None, field, f"must be > 0 and <= {MAX_EXPOSURE:g} (0, negative or NaN make a "
            f"black image; 10^6 saturates any pixel), got {exposure}",
        )  # fmt: skip
