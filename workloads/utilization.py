"""Oracle SIMD utilisation (no stalls) of the recorded filter steps, for any SIMD width N.

A filter step that takes n_in rays occupies ceil(n_in / N) SIMD groups of N lanes, so a stage's
oracle utilisation is U_N = Σ n_in / Σ N·ceil(n_in / N) over its steps. It is computed for all
rays and for secondary rays only (generation >= 1, the paper's Table 4).

**One recording serves every N.** The tracer's filter sequence (which steps run, on which
rays, in which order) does not depend on N: each test is element-wise and each partition is
stable over the whole sub-stream, so N only says how the work is grouped into lanes. The
records made at one width therefore give U_N for every N from n_in alone; a test checks that
recording at N = 8 and N = 16 yields identical steps.

What holds by construction, and what does not:
- U_N <= 1, and U_1 = 1.
- If N divides M then U_N >= U_M for any set of steps: N·ceil(n/N) is the least multiple of N
  that is >= n, and M·ceil(n/M) is such a multiple. So U_8 >= U_16, but U_8 vs U_12 and U_12
  vs U_16 may go either way (one step of 12 rays: U_8 = 0.75, U_12 = 1).
- Larger streams do not raise utilisation by construction (the sub-streams are different
  rays); the paper observes it, and `streamray utilization` prints it.

`PAPER_TABLE4` and `PAPER_TABLE3` hold the paper's figures, copied here so the product runs on
its own.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from workloads.recorder import COL_COUNT, COL_GENERATION, COL_STAGE, STAGE_NAMES, StepRecords
from workloads.workload_format import FIRST_SECONDARY_GENERATION, StreamSteps

if TYPE_CHECKING:
    from scenes.model import RenderSettings, Scene
    from workloads.frame_sampling import FrameSample

RAY_CLASSES: tuple[str, ...] = ("all", "secondary")

#: Paper Table 4 (from table4_utilization_secondary.csv): SIMD utilisation, percent, of
#: secondary rays, keyed (scene, SIMD width, stream size) -> (traversal, intersection, shading).
PAPER_TABLE4: dict[tuple[str, int, str], tuple[int, int, int]] = {
    ("rtrt", 8, "32x32"): (70, 47, 86),
    ("conf", 8, "32x32"): (57, 23, 90),
    ("kala", 8, "32x32"): (56, 26, 96),
    ("rtrt", 8, "64x64"): (77, 55, 93),
    ("conf", 8, "64x64"): (70, 31, 95),
    ("kala", 8, "64x64"): (67, 31, 95),
    ("rtrt", 12, "32x32"): (60, 38, 82),
    ("conf", 12, "32x32"): (45, 17, 89),
    ("kala", 12, "32x32"): (45, 19, 92),
    ("rtrt", 12, "64x64"): (70, 46, 92),
    ("conf", 12, "64x64"): (61, 24, 96),
    ("kala", 12, "64x64"): (56, 25, 97),
    ("rtrt", 16, "32x32"): (52, 34, 81),
    ("conf", 16, "32x32"): (38, 13, 87),
    ("kala", 16, "32x32"): (38, 14, 91),
    ("rtrt", 16, "64x64"): (65, 42, 89),
    ("conf", 16, "64x64"): (54, 18, 94),
    ("kala", 16, "64x64"): (49, 20, 96),
}

#: Paper Table 3 (from table3_scenes.csv): per-frame statistics of the 1024×1024, 64 spp
#: frame: rays, and traversal / intersection / shading operations (the paper's "ops").
PAPER_TABLE3: dict[str, dict[str, float]] = {
    "rtrt": {"rays": 1.18e8, "traversal": 9.77e6, "intersection": 1.26e6, "shading": 2.72e5},
    "conf": {"rays": 1.62e8, "traversal": 3.25e8, "intersection": 6.51e7, "shading": 8.74e4},
    "kala": {"rays": 1.57e8, "traversal": 7.63e8, "intersection": 9.01e7, "shading": 8.11e4},
}


def lanes_offered(n_in: np.ndarray, simd_width: int) -> np.ndarray:
    """N·ceil(n_in / N) per step (int64)."""
    if simd_width < 1:
        raise ValueError(f"SIMD width must be >= 1, got {simd_width}")
    n = np.asarray(n_in, np.int64)
    return simd_width * ((n + simd_width - 1) // simd_width)


def step_utilization(n_in: np.ndarray, simd_width: int) -> float:
    """Σ n_in / Σ N·ceil(n_in / N) over the given steps (1.0 for no steps)."""
    offered = int(lanes_offered(n_in, simd_width).sum())
    return int(np.asarray(n_in, np.int64).sum()) / offered if offered else 1.0


@dataclass
class LaneTally:
    """Lanes used and offered per (ray class, stage), for several SIMD widths at once.

    ``used[c, s]`` = Σ n_in; ``offered[c, s, w]`` = Σ N_w·ceil(n_in / N_w); ``steps[c, s]`` the
    step count; c indexes `RAY_CLASSES`, s the stages, w ``simd_widths``.
    """

    simd_widths: tuple[int, ...]
    used: np.ndarray = field(init=False)
    offered: np.ndarray = field(init=False)
    steps: np.ndarray = field(init=False)
    groups: np.ndarray = field(init=False)  # [c, s, w]: SIMD operations Σ ceil(n_in / N_w)

    def __post_init__(self) -> None:
        if not self.simd_widths or min(self.simd_widths) < 1:
            raise ValueError(f"SIMD widths must be >= 1, got {self.simd_widths}")
        classes, stages, widths = len(RAY_CLASSES), len(STAGE_NAMES), len(self.simd_widths)
        self.used = np.zeros((classes, stages), np.int64)
        self.steps = np.zeros((classes, stages), np.int64)
        self.offered = np.zeros((classes, stages, widths), np.int64)
        self.groups = np.zeros((classes, stages, widths), np.int64)

    def add_counts(
        self,
        stage: np.ndarray,
        generation: np.ndarray,
        n_in: np.ndarray,
        repeats: np.ndarray | None = None,
    ) -> None:
        """Account steps given by their stage codes, generations and input counts (each
        step `repeats` times, when given)."""
        stage = np.asarray(stage, np.int64)
        n_in = np.asarray(n_in, np.int64)
        times = np.ones_like(n_in) if repeats is None else np.asarray(repeats, np.int64)
        secondary = np.asarray(generation) >= FIRST_SECONDARY_GENERATION
        for c, selected in enumerate((np.ones_like(secondary), secondary)):
            for s in range(len(STAGE_NAMES)):
                chosen = selected & (stage == s)
                n, k = n_in[chosen], times[chosen]
                self.used[c, s] += int(n @ k)
                self.steps[c, s] += int(k.sum())
                for w, width in enumerate(self.simd_widths):
                    groups = int(((n + width - 1) // width) @ k)
                    self.groups[c, s, w] += groups
                    self.offered[c, s, w] += width * groups

    def add(self, steps: StreamSteps) -> None:
        """Account every step of one stream's records."""
        self.add_counts(steps.stage, steps.generation, steps.n_in)

    def add_recorded(self, records: StepRecords) -> None:
        """Account the tracer's step table (`workloads.recorder.StepRecords`) directly."""
        table = records.steps
        self.add_counts(table[:, COL_STAGE], table[:, COL_GENERATION], table[:, COL_COUNT])

    def merge(self, other: LaneTally) -> None:
        if other.simd_widths != self.simd_widths:
            raise ValueError("tallies of different SIMD widths")
        self.used += other.used
        self.offered += other.offered
        self.steps += other.steps
        self.groups += other.groups

    def utilization(self, simd_width: int, rays: str = "secondary") -> dict[str, float]:
        """{stage: U_N} for one width and ray class (1.0 for a stage with no steps)."""
        w = self.simd_widths.index(simd_width)
        c = RAY_CLASSES.index(rays)
        return {
            name: (float(self.used[c, s] / self.offered[c, s, w]) if self.offered[c, s, w]
                   else 1.0)
            for s, name in enumerate(STAGE_NAMES)
        }  # fmt: skip


def tally_streams(streams: Iterable[StreamSteps], simd_widths: Sequence[int]) -> LaneTally:
    """A `LaneTally` over every stream of an iterable (e.g. a `WorkloadReader`)."""
    tally = LaneTally(tuple(int(w) for w in simd_widths))
    for steps in streams:
        tally.add(steps)
    return tally


def paper_table4(scene: str, simd_width: int, stream: str) -> dict[str, float] | None:
    """The paper's secondary-ray utilisation (fractions) for a scene and setting, or None."""
    figures = PAPER_TABLE4.get((scene, int(simd_width), stream))
    if figures is None:
        return None
    return {name: value / 100.0 for name, value in zip(STAGE_NAMES, figures, strict=True)}


#: Per-frame statistics of Table 3, in `UtilizationStudy.per_frame` order.
FRAME_STATISTICS: tuple[str, ...] = ("rays", *STAGE_NAMES)


def stream_label(stream_size: tuple[int, int]) -> str:
    """``"64x64"`` for (64, 64)."""
    return f"{stream_size[0]}x{stream_size[1]}"


@dataclass
class UtilizationStudy:
    """Oracle utilisation over a (sampled) frame for several SIMD widths and stream sizes.

    ``tallies[stream]``: the `LaneTally` of that stream size; ``tile_totals[stream]``: (K, 4)
    per sampled tile: rays traced and traversal / intersection / shading steps, the figures
    `per_frame` extrapolates (`workloads.frame_sampling.extrapolate`).
    """

    scene: str
    settings: RenderSettings
    seed: int
    simd_widths: tuple[int, ...]
    sample: FrameSample
    tallies: dict[str, LaneTally]
    tile_totals: dict[str, np.ndarray]

    def per_frame(self, stream: str) -> dict[str, Any]:
        """{statistic: FrameEstimate} per frame for one stream size (`FRAME_STATISTICS`)."""
        from workloads.frame_sampling import extrapolate

        pixels = [tile.pixel_count for tile in self.sample.tiles]
        totals = self.tile_totals[stream]
        return {
            name: extrapolate(totals[:, k], pixels, self.sample)
            for k, name in enumerate(FRAME_STATISTICS)
        }

    def rows(self) -> list[dict[str, Any]]:
        """The `streamray utilization --json` records: one per (N, stream, ray class)."""
        rows: list[dict[str, Any]] = []
        for width in self.simd_widths:
            for stream, tally in self.tallies.items():
                for rays in RAY_CLASSES:
                    row: dict[str, Any] = {"scene": self.scene, "simd": width,
                                           "stream": stream, "rays": rays}  # fmt: skip
                    row.update(tally.utilization(width, rays))
                    paper = paper_table4(self.scene, width, stream)
                    if paper is not None and rays == "secondary":
                        row.update({f"paper_{k}": v for k, v in paper.items()})
                    c = RAY_CLASSES.index(rays)
                    row["steps"] = {s: int(tally.steps[c, i]) for i, s in enumerate(STAGE_NAMES)}
                    row["tiles_traced"] = len(self.sample.tiles)
                    row["tiles_total"] = self.sample.total_tiles
                    rows.append(row)
        return rows


def measure_utilization(
    scene: Scene,
    settings: RenderSettings,
    simd_widths: Sequence[int],
    stream_sizes: Sequence[tuple[int, int]],
    tiles: int | None,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
    threads: int | None = None,
) -> UtilizationStudy:
    """Trace the sampled tiles of a frame once per stream size (recording on, at the first
    width: the filter sequence does not depend on N) and tally utilisation for every width.

    ``tiles``: sampling tiles (None = the whole frame); every stream size traces the same
    pixels (`workloads.frame_sampling`). ``progress(n)``: n passes done.
    """
    from workloads.frame_sampling import choose_tiles, sampling_tile_size, trace_passes
    from workloads.tracer import StreamTracer

    widths = tuple(int(w) for w in simd_widths)
    tile_size = sampling_tile_size(stream_sizes)
    sample = choose_tiles(settings.width, settings.height, tile_size, tiles, seed)
    position = {(t.x0 // tile_size[0], t.y0 // tile_size[1]): k
                for k, t in enumerate(sample.tiles)}  # fmt: skip
    tallies: dict[str, LaneTally] = {}
    tile_totals: dict[str, np.ndarray] = {}
    bvh = None
    for stream_size in stream_sizes:
        tracer = StreamTracer(scene, settings, seed, widths[0], stream_size, bvh=bvh)
        bvh = tracer.bvh
        label = stream_label(stream_size)
        tally = LaneTally(widths)
        totals = np.zeros((len(sample.tiles), len(FRAME_STATISTICS)), np.int64)
        streams = sample.streams(stream_size)
        for _, _, result in trace_passes(tracer, streams, settings.spp, True, threads):
            assert result.recorder is not None
            records = result.recorder.records()
            tally.add_recorded(records)
            k = position[(result.tile.x0 // tile_size[0], result.tile.y0 // tile_size[1])]
            stage = records.steps[:, COL_STAGE]
            totals[k, 0] += sum(result.generation_rays)
            totals[k, 1:] += np.bincount(stage, minlength=len(STAGE_NAMES))[: len(STAGE_NAMES)]
            if progress is not None:
                progress(1)
        tallies[label] = tally
        tile_totals[label] = totals
    return UtilizationStudy(scene.name, settings, int(seed), widths, sample, tallies,
                            tile_totals)  # fmt: skip


__all__ = [
    "FRAME_STATISTICS",
    "PAPER_TABLE3",
    "PAPER_TABLE4",
    "RAY_CLASSES",
    "LaneTally",
    "UtilizationStudy",
    "lanes_offered",
    "measure_utilization",
    "paper_table4",
    "step_utilization",
    "stream_label",
    "tally_streams",
]
