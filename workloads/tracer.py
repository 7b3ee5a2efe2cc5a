"""The stream-filtering path tracer: breadth-first generations over tiles (paper section 4.1).

A *stream* is one tile of pixels (``stream_size``, 64×64 or 32×32; edge tiles are smaller) for
one sample index; ``spp`` samples per pixel are ``spp`` passes over each tile. A pass builds the
camera rays of its tile (generation 0, `workloads.camera`), then repeats until the stream is
empty: traverse the whole stream (`workloads.traversal`, one stack per stream), shade it with
the filter stack (`workloads.shading`), which gathers the continuation and shadow rays spawned
into the output buffer; swap input and output buffers. Every input ray spawns at most one ray,
so two buffers of the tile's size suffice.

`render` traces every pass, spread over threads (the compiled kernels release the GIL), and
returns the mean radiance per pixel. `StreamTracer.trace_pass` traces one pass and can record
its filter steps (`workloads.recorder`), which is what the workload recorder builds on.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numba import njit

from scenes.model import RenderSettings, Scene
from streamray_des.kernel.errors import BadInputError
from workloads.bvh import BVH, build_bvh
from workloads.camera import generate_rays
from workloads.recorder import PassRecords, RecordBuffer
from workloads.rng import (
    CAMERA_BOUNCE,
    DIM_LENS_U,
    DIM_LENS_V,
    DIM_PIXEL_X,
    DIM_PIXEL_Y,
    uniform_scalar,
)
from workloads.shading import DIRECT_PROBABILITY, ROULETTE_START_DEPTH, ShadingScene, shade_stream
from workloads.stream import FLAG_COUNT_EMISSION, I_DEPTH, I_FLAGS, I_PIXEL, RayStream
from workloads.traversal import stack_size, traverse_stream

Mode = Literal["stream", "reference"]
ProgressCallback = Callable[[int], None]

DEFAULT_SIMD_WIDTH = 12
DEFAULT_STREAM_SIZE = (64, 64)
_SAMPLES_PER_TASK = 4


@dataclass(frozen=True)
class Tile:
    """A rectangle of pixels: columns x0 .. x0+width-1, rows y0 .. y0+height-1."""

    x0: int
    y0: int
    width: int
    height: int

    @property
    def pixel_count(self) -> int:
        return self.width * self.height


@dataclass(frozen=True)
class GenerationRays:
    """The input buffer of one generation, as traversal received it and as it left it.

    Ray id i (the id the step records use) is row i. origin (n, 3), direction (n, 3) unit,
    t_min (n,), t_max (n,) the interval before traversal; flags (n,) `FLAG_*` bits (shadow rays
    are any-hit); pixel (n,) linear pixel index; depth (n,) interactions before the ray;
    hit_prim (n,) closest (shadow: any) hit's scene triangle, -1 for none; hit_t (n,) its t
    (t_max unchanged on a miss).
    """

    origin: np.ndarray
    direction: np.ndarray
    t_min: np.ndarray
    t_max: np.ndarray
    flags: np.ndarray
    pixel: np.ndarray
    depth: np.ndarray
    hit_prim: np.ndarray
    hit_t: np.ndarray


@dataclass
class PassResult:
    """One traced stream pass: its tile, sample index, per-tile-pixel radiance sum (P, 3),
    rays per generation, SIMD lanes (3 stages × (used, offered)), when recorded its filter
    steps (`recorder`, compacted `workloads.recorder.PassRecords`) and, when asked for
    (``keep_rays``), each generation's rays (`generations`)."""

    tile: Tile
    sample: int
    radiance: np.ndarray
    generation_rays: list[int]
    lanes: np.ndarray
    recorder: PassRecords | None
    generations: list[GenerationRays] | None = None


def _snapshot(stream: RayStream) -> dict[str, np.ndarray]:
    count = stream.count
    return {
        "origin": stream.origin.copy(),
        "direction": stream.direction.copy(),
        "t_min": stream.t_min.copy(),
        "t_max": stream.t_max.copy(),
        "flags": stream.flags.copy(),
        "pixel": stream.ints[I_PIXEL, :count].copy(),
        "depth": stream.ints[I_DEPTH, :count].copy(),
    }


@dataclass
class RenderResult:
    """A rendered image: mean linear radiance (H, W, 3) float64, row 0 at the top, plus the
    totals over all passes: SIMD lanes (3 × (used, offered)) and rays traced."""

    radiance: np.ndarray
    lanes: np.ndarray
    rays_traced: int


def check_settings(settings: RenderSettings) -> None:
    """Raise `BadInputError` for an image size, spp or max_depth out of range
    (`streamray_des.kernel.limits`)."""
    from streamray_des.kernel.limits import check_image_size

    check_image_size(settings.width, settings.height, settings.spp, settings.max_depth)


def image_tiles(width: int, height: int, stream_size: tuple[int, int]) -> list[Tile]:
    """The tiles covering a width × height image, row by row (edge tiles are clipped)."""
    tile_width, tile_height = stream_size
    if tile_width < 1 or tile_height < 1:
        raise BadInputError(None, "stream", f"stream size must be positive, got {stream_size}")
    return [
        Tile(x0, y0, min(tile_width, width - x0), min(tile_height, height - y0))
        for y0 in range(0, height, tile_height)
        for x0 in range(0, width, tile_width)
    ]


@njit(cache=True, nogil=True)
def camera_numbers(seed: int, pixel: np.ndarray, sample: int) -> tuple[np.ndarray, np.ndarray]:
    """(pixel jitter (P, 2), lens sample (P, 2)) of camera rays: `workloads.rng` numbers with
    keys (seed, pixel, sample, CAMERA_BOUNCE, DIM_PIXEL_X/Y and DIM_LENS_U/V)."""
    count = pixel.shape[0]
    jitter = np.empty((count, 2))
    lens = np.empty((count, 2))
    for i in range(count):
        jitter[i, 0] = uniform_scalar(seed, pixel[i], sample, CAMERA_BOUNCE, DIM_PIXEL_X)
        jitter[i, 1] = uniform_scalar(seed, pixel[i], sample, CAMERA_BOUNCE, DIM_PIXEL_Y)
        lens[i, 0] = uniform_scalar(seed, pixel[i], sample, CAMERA_BOUNCE, DIM_LENS_U)
        lens[i, 1] = uniform_scalar(seed, pixel[i], sample, CAMERA_BOUNCE, DIM_LENS_V)
    return jitter, lens


class StreamTracer:
    """A scene prepared for stream tracing at one image size, depth and seed."""

    def __init__(
        self,
        scene: Scene,
        settings: RenderSettings,
        seed: int = 0,
        simd_width: int = DEFAULT_SIMD_WIDTH,
        stream_size: tuple[int, int] = DEFAULT_STREAM_SIZE,
        bvh: BVH | None = None,
    ) -> None:
        check_settings(settings)
        if simd_width < 1:
            raise BadInputError(None, "simd", f"SIMD width must be >= 1, got {simd_width}")
        self.scene = scene
        self.settings = settings
        self.seed = int(seed)
        self.simd_width = int(simd_width)
        self.shading = ShadingScene.from_scene(scene)
        self.bvh = bvh if bvh is not None else build_bvh(scene.triangles)
        self.tiles = image_tiles(settings.width, settings.height, stream_size)
        self._stack_size = stack_size(self.bvh)
        # One record buffer per thread, reused pass after pass: grown once to a pass's size,
        # it is not regrown (copied) nor freshly paged in (page faults are most of the cost
        # of writing new memory) on every pass; each pass ends with one compact copy.
        self._scratch = threading.local()

    def _params(self, sample: int) -> tuple[int, int, int, int, float, float, bool]:
        return (
            self.seed,
            int(sample),
            int(self.settings.max_depth),
            ROULETTE_START_DEPTH,
            DIRECT_PROBABILITY,
            self.shading.ray_epsilon,
            self.shading.has_lights,
        )

    def camera_stream(self, tile: Tile, sample: int) -> RayStream:
        """Generation 0 of a pass: one jittered camera ray per tile pixel, row-major."""
        width = self.settings.width
        rows, columns = np.divmod(np.arange(tile.pixel_count), tile.width)
        rows += tile.y0
        columns += tile.x0
        pixel = rows * width + columns
        jitter, lens = camera_numbers(self.seed, pixel, int(sample))
        origins, directions = generate_rays(
            self.scene.camera, width, self.settings.height,
            np.stack([columns, rows], axis=1), jitter, lens,
        )  # fmt: skip
        stream = RayStream.allocate(tile.pixel_count)
        stream.set_rays(origins, directions, 0.0, np.inf)
        stream.ints[I_PIXEL, : stream.count] = pixel
        stream.ints[I_FLAGS, : stream.count] = FLAG_COUNT_EMISSION
        return stream

    def _record_buffer(self) -> RecordBuffer:
        """This thread's (emptied) record buffer."""
        buffer: RecordBuffer | None = getattr(self._scratch, "buffer", None)
        if buffer is None:
            buffer = RecordBuffer()
            self._scratch.buffer = buffer
        buffer.reset()
        return buffer

    def trace_pass(
        self, tile: Tile, sample: int, record: bool = False, *, keep_rays: bool = False
    ) -> PassResult:
        """Trace one stream (a tile at one sample index) through all its generations;
        ``record``: keep its filter steps; ``keep_rays``: keep every generation's rays."""
        stream = self.camera_stream(tile, sample)
        spare = RayStream.allocate(stream.capacity)
        radiance = np.zeros((tile.pixel_count, 3))
        lanes = np.zeros((3, 2), np.int64)
        recorder = self._record_buffer() if record else None
        buffer = recorder if recorder is not None else _NO_RECORDS
        steps, step_total = buffer.steps, buffer.step_total
        ids, active, id_total = buffer.ids, buffer.active, buffer.id_total
        bvh, shading = self.bvh, self.shading
        tile_tuple = (tile.x0, tile.y0, tile.width, self.settings.width)
        params = self._params(sample)
        generation_rays: list[int] = []
        generations: list[GenerationRays] | None = [] if keep_rays else None
        generation = 0
        while stream.count > 0:
            generation_rays.append(stream.count)
            before = _snapshot(stream) if generations is not None else None
            steps, step_total, ids, active, id_total = traverse_stream(
                bvh.nodes, bvh.node_words, bvh.node_axis, bvh.triangles, bvh.prim_order,
                self._stack_size, stream.floats, stream.ints, stream.count, lanes,
                self.simd_width, record, generation, steps, step_total, ids, active, id_total,
            )  # fmt: skip
            if generations is not None and before is not None:
                hits = {"hit_prim": stream.prim.copy(), "hit_t": stream.t_max.copy()}
                generations.append(GenerationRays(**before, **hits))
            spawned, steps, step_total, ids, active, id_total = shade_stream(
                stream.floats, stream.ints, stream.count, spare.floats, spare.ints,
                radiance, tile_tuple, shading.geometry, shading.materials, shading.lights,
                shading.background, params, lanes, self.simd_width,
                record, generation, steps, step_total, ids, active, id_total,
            )  # fmt: skip
            spare.count = int(spawned)
            stream, spare = spare, stream
            generation += 1
        records = None
        if recorder is not None:
            recorder.update(steps, step_total, ids, active, id_total)
            records = recorder.compact()
        return PassResult(tile, int(sample), radiance, generation_rays, lanes, records, generations)

    def render(
        self, progress: ProgressCallback | None = None, threads: int | None = None
    ) -> RenderResult:
        """Trace every pass of every tile (``threads`` workers, default one per CPU) and
        return the mean radiance; ``progress(n)`` is told of every n pixel samples done."""
        width, height, spp = self.settings.width, self.settings.height, self.settings.spp
        image = np.zeros((height, width, 3))
        lanes = np.zeros((3, 2), np.int64)
        rays = [0]
        lock = threading.Lock()

        def run(tile: Tile, first: int, last: int) -> tuple[Tile, np.ndarray]:
            total = np.zeros((tile.pixel_count, 3))
            for sample in range(first, last):
                result = self.trace_pass(tile, sample)
                total += result.radiance
                with lock:
                    lanes[...] += result.lanes
                    rays[0] += sum(result.generation_rays)
                    if progress is not None:
                        progress(tile.pixel_count)
            return tile, total

        tasks = [
            (tile, first, min(spp, first + _SAMPLES_PER_TASK))
            for first in range(0, spp, _SAMPLES_PER_TASK)
            for tile in self.tiles
        ]
        workers = threads if threads is not None else (os.cpu_count() or 1)
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            for tile, total in pool.map(lambda task: run(*task), tasks):
                block = total.reshape(tile.height, tile.width, 3)
                image[tile.y0 : tile.y0 + tile.height, tile.x0 : tile.x0 + tile.width] += block
        return RenderResult(image / spp, lanes, rays[0])


_NO_RECORDS = RecordBuffer()


def render_stream(
    scene: Scene,
    settings: RenderSettings,
    seed: int = 0,
    progress: ProgressCallback | None = None,
    simd_width: int = DEFAULT_SIMD_WIDTH,
    stream_size: tuple[int, int] = DEFAULT_STREAM_SIZE,
    threads: int | None = None,
) -> RenderResult:
    """Render with the stream tracer; ``progress(n)`` is told of every n pixel samples done."""
    tracer = StreamTracer(scene, settings, seed, simd_width, stream_size)
    return tracer.render(progress, threads)


__all__ = [
    "DEFAULT_SIMD_WIDTH",
    "DEFAULT_STREAM_SIZE",
    "GenerationRays",
    "PassResult",
    "RenderResult",
    "StreamTracer",
    "Tile",
    "check_settings",
    "image_tiles",
    "render_stream",
]
