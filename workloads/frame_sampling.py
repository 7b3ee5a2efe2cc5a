"""Which parts of a frame to trace, and how totals of the traced part extrapolate to the frame.

The sampling unit is a *sampling tile*: a block of pixels whose sides are the least common
multiples of the stream sizes asked for (64×64 for 32×32 and 64×64 streams), on a grid from the
image's top-left corner, edge tiles clipped. Every stream size tiles each sampling tile exactly,
so all stream sizes see the same pixels (a paired comparison), and a chosen sampling tile is
traced for every one of the ``spp`` sample indices.

``--tiles K`` picks K sampling tiles uniformly at random without replacement (seeded);
``--tiles all`` traces the frame. A per-frame total Y (rays, filter steps, ...) is estimated by
the *ratio estimator* on pixels: Ŷ = X · Σy_i / Σx_i, where y_i is tile i's total, x_i its pixel
count and X the frame's pixels (for equal tiles this is T/K times the sampled sum). Its 95%
interval uses the linearised variance of simple random sampling without replacement:
Var(Ŷ) ≈ X² (1 − K/T) s_e² / (K x̄²), with e_i = y_i − R x_i. With K = T the figure is exact.

Default K (`default_tile_count`): enough tiles for a ±5% (95%) interval on a per-frame total
when tile totals vary with a coefficient of variation of 0.25 — K₀ = (1.96 · 0.25 / 0.05)² ≈ 96,
reduced by the finite-population correction K = K₀ / (1 + (K₀ − 1) / T) (71 of the 256 tiles
of a 1024×1024 frame) and never fewer than 30, the usual floor for the normal approximation.
The CV is an assumption, not a measurement, so every estimate is printed with the interval
computed from the tiles actually traced.
"""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from streamray_des.kernel.errors import BadInputError
from workloads.tracer import PassResult, StreamTracer, Tile, image_tiles

T = TypeVar("T")

#: Assumed coefficient of variation of per-tile totals behind the default tile count.
ASSUMED_TILE_CV = 0.25
#: Target relative half-width of the 95% interval on a per-frame total.
TARGET_RELATIVE_HALFWIDTH = 0.05
#: Normal quantile of a two-sided 95% interval.
Z_95 = 1.959963984540054
#: Fewest tiles the default picks (normal approximation of the sample mean).
MIN_DEFAULT_TILES = 30


def default_tile_count(
    total_tiles: int,
    relative_halfwidth: float = TARGET_RELATIVE_HALFWIDTH,
    tile_cv: float = ASSUMED_TILE_CV,
) -> int:
    """Tiles to sample for a ±``relative_halfwidth`` 95% interval on a per-frame total when
    tile totals have coefficient of variation ``tile_cv`` (see the module docstring)."""
    if total_tiles < 1:
        raise ValueError("a frame has at least one tile")
    first = (Z_95 * tile_cv / relative_halfwidth) ** 2
    corrected = math.ceil(first / (1.0 + (first - 1.0) / total_tiles))
    return min(total_tiles, max(MIN_DEFAULT_TILES, corrected))


def parse_tiles(text: str) -> int | None:
    """``--tiles`` value: a positive count, or ``all`` (returned as None)."""
    if text.strip().lower() == "all":
        return None
    try:
        count = int(text)
    except ValueError:
        raise BadInputError(None, "--tiles", f"must be a positive integer or 'all', "
                            f"got {text!r}") from None  # fmt: skip
    if count < 1:
        raise BadInputError(None, "--tiles", f"must be >= 1, got {count}")
    return count


def sampling_tile_size(stream_sizes: Sequence[tuple[int, int]]) -> tuple[int, int]:
    """The sampling tile: lcm of the stream widths × lcm of the stream heights."""
    if not stream_sizes:
        raise ValueError("at least one stream size")
    return (
        math.lcm(*(int(w) for w, _ in stream_sizes)),
        math.lcm(*(int(h) for _, h in stream_sizes)),
    )


@dataclass(frozen=True)
class FrameSample:
    """The sampling tiles chosen from a frame (all of them when ``complete``)."""

    width: int  # frame, pixels
    height: int
    tile_size: tuple[int, int]  # sampling tile, pixels
    tiles: tuple[Tile, ...]  # chosen sampling tiles, in image order
    tile_indices: tuple[int, ...]  # their indices in the row-major tile grid
    total_tiles: int
    seed: int

    @property
    def complete(self) -> bool:
        return len(self.tiles) == self.total_tiles

    @property
    def frame_pixels(self) -> int:
        return self.width * self.height

    @property
    def sampled_pixels(self) -> int:
        return sum(tile.pixel_count for tile in self.tiles)

    def streams(self, stream_size: tuple[int, int]) -> list[tuple[int, Tile]]:
        """(index in the image's stream grid, tile) of every stream tile inside the chosen
        sampling tiles, in image order; the grid is `workloads.tracer.image_tiles`."""
        grid = image_tiles(self.width, self.height, stream_size)
        columns = math.ceil(self.width / stream_size[0])
        chosen: list[tuple[int, Tile]] = []
        for tile in self.tiles:
            for y0 in range(tile.y0, tile.y0 + tile.height, stream_size[1]):
                for x0 in range(tile.x0, tile.x0 + tile.width, stream_size[0]):
                    index = (y0 // stream_size[1]) * columns + x0 // stream_size[0]
                    chosen.append((index, grid[index]))
        return sorted(chosen, key=lambda item: item[0])

    def describe(self) -> str:
        """One sentence saying what was traced and how totals extrapolate."""
        w, h = self.tile_size
        if self.complete:
            return (f"whole frame traced ({self.total_tiles} tiles of {w}x{h}): per-frame "
                    "figures are exact totals")  # fmt: skip
        return (
            f"{len(self.tiles)} of {self.total_tiles} tiles of {w}x{h} px traced (seed "
            f"{self.seed}, {self.sampled_pixels} of {self.frame_pixels} px); per-frame figures "
            f"= sampled totals x {self.frame_pixels / self.sampled_pixels:.3g} (ratio estimator "
            "on pixels, simple random sampling of tiles), with 95% intervals"
        )


def choose_tiles(
    width: int,
    height: int,
    tile_size: tuple[int, int],
    count: int | None,
    seed: int,
) -> FrameSample:
    """``count`` sampling tiles chosen at random (seeded) without replacement, or all (None)."""
    grid = image_tiles(width, height, tile_size)
    if count is None or count >= len(grid):
        indices = list(range(len(grid)))
    else:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5A4D]))
        indices = sorted(int(i) for i in rng.choice(len(grid), size=count, replace=False))
    return FrameSample(
        width, height, tile_size, tuple(grid[i] for i in indices), tuple(indices), len(grid),
        int(seed),
    )  # fmt: skip


@dataclass(frozen=True)
class FrameEstimate:
    """A per-frame total estimated from sampled tiles: value and 95% interval."""

    value: float
    low: float
    high: float
    exact: bool

    @property
    def relative_halfwidth(self) -> float:
        return (self.high - self.low) / (2 * self.value) if self.value else 0.0


def extrapolate(
    tile_totals: Sequence[float] | np.ndarray,
    tile_pixels: Sequence[int] | np.ndarray,
    sample: FrameSample,
) -> FrameEstimate:
    """Per-frame total from per-sampled-tile totals (ratio estimator, see module docstring)."""
    y = np.asarray(tile_totals, np.float64)
    x = np.asarray(tile_pixels, np.float64)
    if y.shape != x.shape or y.shape[0] != len(sample.tiles):
        raise ValueError("one total and one pixel count per sampled tile")
    ratio = y.sum() / x.sum()
    value = ratio * sample.frame_pixels
    if sample.complete:
        return FrameEstimate(value, value, value, True)
    k = y.shape[0]
    if k < 2:
        return FrameEstimate(value, math.nan, math.nan, False)
    residual = y - ratio * x
    variance = (
        sample.frame_pixels**2
        * (1.0 - k / sample.total_tiles)
        * residual.var(ddof=1)
        / (k * x.mean() ** 2)
    )
    half = Z_95 * math.sqrt(variance)
    return FrameEstimate(value, value - half, value + half, False)


def map_passes(
    tracer: StreamTracer,
    streams: Sequence[tuple[int, Tile]],
    spp: int,
    record: bool,
    work: Callable[[int, int, PassResult], T],
    threads: int | None = None,
) -> Iterator[T]:
    """Trace every (stream tile, sample) pass and apply ``work(tile index, sample, result)``
    to it in the same worker thread; yields the outcomes in pass order.

    Passes run on a thread pool (the compiled kernels and zlib release the GIL) with at most
    two per thread in flight, so memory holds a handful of passes, never the frame.
    """
    workers = max(1, threads if threads is not None else (os.cpu_count() or 1))
    jobs = ((index, tile, sample) for index, tile in streams for sample in range(spp))

    def job(index: int, tile: Tile, sample: int) -> T:
        return work(index, sample, tracer.trace_pass(tile, sample, record))

    with ThreadPoolExecutor(max_workers=workers) as pool:
        pending: deque[Future[T]] = deque()
        for index, tile, sample in jobs:
            pending.append(pool.submit(job, index, tile, sample))
            if len(pending) >= 2 * workers:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()


def trace_passes(
    tracer: StreamTracer,
    streams: Sequence[tuple[int, Tile]],
    spp: int,
    record: bool,
    threads: int | None = None,
) -> Iterator[tuple[int, int, PassResult]]:
    """Trace every (stream tile, sample) pass; yields (tile index, sample, result) in order
    (see `map_passes`)."""
    return map_passes(tracer, streams, spp, record, lambda i, s, r: (i, s, r), threads)


__all__ = [
    "ASSUMED_TILE_CV",
    "FrameEstimate",
    "FrameSample",
    "choose_tiles",
    "default_tile_count",
    "extrapolate",
    "map_passes",
    "parse_tiles",
    "sampling_tile_size",
    "trace_passes",
]
