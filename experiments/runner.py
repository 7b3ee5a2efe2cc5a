"""Frame estimates for the experiments: many configurations, the same sampled streams.

Every experiment asks for frame estimates (`streamray_des.frame_estimate`) at a set of
`Point`s (a scene and `--set` overrides). The runner groups the points by *population* (scene
and stream size: the filter sequence does not depend on the machine), draws one stratified
sample of streams per population, cuts each drawn stream into equal-work windows once
(`WindowPlan`), and measures every point on those same windows: common random numbers, so that
ratios between configurations (speedups, relative performance) are far tighter than either
figure's own interval. Measurements run on `Settings.workers` processes; a measurement is kept
per (point, stream), so a later experiment asking for a point again costs nothing.

With `Settings.target_ci`, a population whose points' headline figures are wider than the
target draws another batch of streams (for all its points), up to `Settings.max_streams`.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from typing import Any

import numpy as np

from streamray_des.config import ArchConfig, load_config
from streamray_des.frame_estimate import (
    FrameEstimate,
    FramePopulation,
    Interval,
    StratifiedSampler,
    StreamMeasure,
    WindowPlan,
    estimate,
    measure_windows,
    paired_ratio,
    stream_windows,
    traced_population,
)
from streamray_des.replay import StreamJob
from workloads.utilization import LaneTally

#: The paper's scenes, in its tables' order.
PAPER_SCENES: tuple[str, ...] = ("rtrt", "conf", "kala")


@dataclass(frozen=True)
class Settings:
    """How much to simulate. The frame traced (width × height at spp) is the population;
    fps is scaled to the paper's 1024 × 1024 at 64 spp by camera rays (`frame_estimate`)."""

    quick: bool = False
    scenes: tuple[str, ...] = PAPER_SCENES
    width: int = 1024  # pixels
    height: int = 1024  # pixels
    spp: int = 64  # samples per pixel
    streams: int = 8  # streams drawn per population before the first look
    target_ci: float | None = 0.03  # relative 95% half-width every headline figure must reach
    batch: int = 8  # streams added per population while too wide
    max_streams: int = 16  # per population
    windows: WindowPlan = field(
        default_factory=lambda: WindowPlan(per_stream=16, shading_per_stream=8)
    )
    seed: int = 0
    workers: int = 2  # measuring processes (1: in this process)

    def describe(self) -> str:
        sample = f"{self.streams} streams per scene and stream size"
        if self.target_ci is not None:
            sample += (
                f", more in batches of {self.batch} until every headline 95% half-width is "
                f"<= {100 * self.target_ci:.0f}% (at most {self.max_streams})"
            )
        w = self.windows
        return (
            f"{'quick' if self.quick else 'full'} run: frames of {self.width}x{self.height} px "
            f"at {self.spp} spp (fps scaled to 1024x1024 at 64 spp by camera rays); {sample}; "
            f"each stream measured on {w.per_stream} traversal/intersection and "
            f"{w.shading_per_stream} shading windows of ~{w.work:,} cycles of work, drawn "
            f"with probability proportional to work ({w.warmup}-step warm-up); sampling seed "
            f"{self.seed}"
        )


QUICK = Settings(
    quick=True,
    width=256,
    height=256,
    spp=4,
    streams=4,
    target_ci=None,
    windows=WindowPlan(per_stream=12, shading_per_stream=6),
)
FULL = Settings()


@dataclass(frozen=True)
class Point:
    """One configuration of one scene: `--set` overrides on a preset (`config.PRESETS`)."""

    scene: str
    overrides: tuple[str, ...] = ()
    preset: str = "paper"

    def arch(self) -> ArchConfig:
        return _arch(self.preset, self.overrides)


@functools.lru_cache(maxsize=256)
def _arch(preset: str, overrides: tuple[str, ...]) -> ArchConfig:
    return load_config(preset_name=preset, overrides=list(overrides))


@dataclass
class _Population:
    """One scene and stream size: its traced frame, its sampler and the drawn streams."""

    population: FramePopulation
    sampler: StratifiedSampler
    drawn: list[tuple[int, int]] = field(default_factory=list)  # (stratum, unit)
    pieces: dict[int, StreamJob | Any] = field(default_factory=dict)  # unit -> windows
    steps: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)


def _measure_task(task: tuple[Any, str, tuple[str, ...]]) -> StreamMeasure:
    pieces, preset, overrides = task
    return measure_windows(pieces, _arch(preset, overrides), "fast")


class Runner:
    """Frame estimates at many points on shared samples (module docstring)."""

    def __init__(self, settings: Settings, *, progress: bool = True) -> None:
        self.settings = settings
        self.progress = progress
        self._populations: dict[tuple[str, str], _Population] = {}
        self._measures: dict[tuple[Point, int], StreamMeasure] = {}
        self._pool: ProcessPoolExecutor | None = None

    # ------------------------------------------------------------------ populations
    def _key(self, point: Point) -> tuple[str, str]:
        return point.scene, point.arch().core.stream_size

    def _population(self, point: Point) -> _Population:
        key = self._key(point)
        if key not in self._populations:
            s = self.settings
            arch = point.arch()
            size = (arch.core.stream_width, arch.core.stream_height)
            population = traced_population(
                point.scene, size, width=s.width, height=s.height, spp=s.spp, seed=s.seed
            )
            strata = max(1, min(population.tiles, s.streams // 2))
            sampler = StratifiedSampler.for_frame(population.tiles, population.spp, strata, s.seed)
            self._populations[key] = _Population(population, sampler)
            self._draw(self._populations[key], s.streams)
        return self._populations[key]

    def _draw(self, pop: _Population, count: int) -> None:
        plan = replace(self.settings.windows, seed=self.settings.seed)
        for h, unit in pop.sampler.draw(count):
            self._say(f"tracing {pop.population.scene} stream {unit}")
            job = pop.population.job_of(unit)
            pop.pieces[unit] = stream_windows(job, plan)
            pop.steps[unit] = (
                np.array([s.stage for s in job.steps], np.int64),
                np.array([s.generation for s in job.steps], np.int64),
                np.array([len(s.ray_ids) for s in job.steps], np.int64),
            )
            pop.drawn.append((h, unit))

    # ------------------------------------------------------------------ measuring
    def _measure(self, tasks: list[tuple[Point, int]]) -> None:
        todo = [t for t in dict.fromkeys(tasks) if t not in self._measures]
        if not todo:
            return
        payload = [
            (self._population(point).pieces[unit], point.preset, point.overrides)
            for point, unit in todo
        ]
        from tqdm import tqdm

        bar = tqdm(
            total=len(todo), desc="streams measured", unit="stream", file=sys.stderr,
            disable=not self.progress, leave=False,
        )  # fmt: skip
        if self.settings.workers <= 1:
            results: Iterable[StreamMeasure] = map(_measure_task, payload)
        else:
            results = self._executor().map(_measure_task, payload)
        for task, measure in zip(todo, results, strict=True):
            self._measures[task] = measure
            bar.update()
        bar.close()

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            # spawn: the parent has numba's threads running; forking them is unsafe
            self._pool = ProcessPoolExecutor(self.settings.workers, mp_context=get_context("spawn"))
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def _estimate(self, point: Point) -> FrameEstimate:
        pop = self._population(point)
        measures: list[list[StreamMeasure]] = [[] for _ in pop.sampler.strata]
        for h, unit in pop.drawn:
            measures[h].append(self._measures[(point, unit)])
        return estimate(
            measures,
            pop.sampler.sizes,
            point.arch(),
            scene=pop.population.scene,
            mode="fast",
            camera_rays=pop.population.camera_rays,
            description=pop.population.description,
        )

    def run(self, points: Sequence[Point]) -> dict[Point, FrameEstimate]:
        """Estimates at every point (all points of a population share its streams)."""
        s = self.settings
        while True:
            tasks = [(p, unit) for p in points for _, unit in self._population(p).drawn]
            self._measure(tasks)
            estimates = {p: self._estimate(p) for p in points}
            if s.target_ci is None:
                return estimates
            wide = {
                self._key(p)
                for p, e in estimates.items()
                if not e.max_relative_halfwidth <= s.target_ci
            }
            grew = False
            for key in wide:
                pop = self._populations[key]
                room = min(s.max_streams, pop.sampler.population) - len(pop.drawn)
                if room > 0:
                    self._draw(pop, min(s.batch, room))
                    grew = True
            if not grew:
                return estimates

    # ------------------------------------------------------------------ derived figures
    def oracle(self, point: Point, rays: str = "secondary") -> dict[str, float]:
        """The no-stall utilisation Σn / ΣN⌈n/N⌉ of the point's sampled streams (whole
        streams, every step), at its SIMD width."""
        pop = self._population(point)
        width = point.arch().core.simd_width
        tally = LaneTally((width,))
        for _, unit in pop.drawn:
            tally.add_counts(*pop.steps[unit])
        return tally.utilization(width, rays)

    def ratio(self, top: Point, bottom: Point, get: Callable[[StreamMeasure], float]) -> Interval:
        """Σ get over the frame at `top` / at `bottom`, paired on the same streams."""
        if self._key(top) != self._key(bottom):
            raise ValueError(f"{top} and {bottom} do not share a population")
        estimates = self.run([top, bottom])
        return paired_ratio(estimates[top], estimates[bottom], get)

    def _say(self, text: str) -> None:
        if self.progress:
            print(text, file=sys.stderr, flush=True)


def steady_cycles(m: StreamMeasure) -> float:
    """A stream's steady cycles (the frame-time figure ratios are taken of)."""
    return m.steady_cycles


def point(
    scene: str, simd: int = 12, stream: str = "64x64", *extra: str, preset: str = "paper"
) -> Point:
    """The point of `scene` at SIMD width `simd`, stream size `stream` and further `--set`
    overrides, written in one canonical order and without overrides that change nothing (so
    ``buffer_kb=512`` is the default point itself, and experiments share measurements)."""
    base = (f"simd_width={simd}", f"stream_size={stream}")
    kept = tuple(o for o in extra if _arch(preset, (*base, o)) != _arch(preset, base))
    return Point(scene, (*base, *kept), preset)
