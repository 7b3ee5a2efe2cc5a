"""Frame estimates for the experiments: many configurations, the same sampled streams.

Every experiment asks for frame estimates (`streamray_des.analysis.frame_estimate`) at a set of
`Point`s (a scene and `--set` overrides). The runner groups the points by *population* (scene,
stream size and the BVH the frame is traced on, ``frame.bvh_leaf_size``: the filter sequence
does not depend on the machine) and samples it in two
phases. The first phase traces `Settings.first_phase` streams (a stratified sample) and keeps
each one's `StepProfile`, from which every point's auxiliary figures (`streamray_des.
auxiliary`: work, issue cycles, exact useful lane-cycles) follow without simulation. The
second phase simulates a subsample of those streams, whole or in equal-work windows
(`Settings.windows`), at every point: common random numbers, so that ratios between
configurations (speedups, relative performance) are far tighter than either figure's own
interval. The frame's figures are two-phase ratio estimates (`frame_estimate.FirstPhase`).
Tracing and measuring run on `Settings.workers` processes (each traces what it measures: a
stream's configurations are handed out in a row, so a worker traces a stream about once for
them, and compiles kernel control's plans about once for those that share them), or on any
`concurrent.futures.Executor` the runner is given (`streamray reproduce --scheduler`: a Dask
cluster's); each task is a function of its arguments alone, so where it runs changes no
figure. A measurement is kept per (scene, full `ArchConfig`, stream): every experiment
asking for the same point, however its overrides are spelled, shares one simulation of each
stream, and so do points that differ only in what a stream's simulation does not read (their
cores and energy figures, `frame_estimate.simulated_config`: one run, priced at each).
`Runner.plan` measures the first streams of every experiment's points in one batch before any
experiment runs (one wait for the workers instead of one per experiment).

Each point simulates a prefix of its population's draw order (the first `Settings.streams`
to begin with, or `Settings.ratio_streams` for a point no experiment reads but in paired
ratios: a stratified subsample of the first phase, as any prefix is). With
`Settings.target_ci`, a point whose chosen headline figures are wider than the target
simulates the next batch of that order, up to `Settings.max_streams`; the population's other
points keep theirs. A ratio between two points is paired on the prefix both have simulated
(the shorter of the two, and a point's own figures keep its whole prefix), and with a target
grows that shared prefix in batches until the ratio is narrow enough: a ratio on common
random numbers is far tighter than either figure, so a configuration compared against a
well-sampled baseline need not simulate as many streams as the baseline did.
"""

from __future__ import annotations

import functools
import gc
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from typing import Any

import numpy as np

from streamray_des.analysis.auxiliary import StepProfile, step_profile
from streamray_des.analysis.frame_estimate import (
    FirstPhase,
    FrameEstimate,
    FramePopulation,
    Interval,
    StratifiedSampler,
    StreamMeasure,
    WindowPlan,
    estimate,
    first_phase_figures,
    measure_each,
    paired_ratio,
    plan_config,
    second_phase,
    simulated_config,
    stream_windows,
    traced_population,
)
from streamray_des.machine.config import ArchConfig, load_config
from streamray_des.machine.replay import StreamJob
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
    # Once the auxiliary figures predict a stage's offered lane-cycles within ~0.5%, the
    # first phase's own sampling is what is left of a utilisation interval: 24 rtrt 64x64
    # streams at N = 8 gave intersection ±2.8% with 2,048 traced (a stream's intersection
    # utilisation ranges 7–42%), all of it the first phase's. 4,096 shrink that by 1/√2.2
    # for ~40 s more tracing per population (~100 streams/s on two workers).
    first_phase: int = 4096  # streams traced per population for the auxiliary figures
    # Two strata: with two simulated streams per stratum (8 in 4), Satterthwaite's degrees
    # of freedom fell to about 1.5 and Student's t to about 6.
    strata: int = 2  # contiguous tile groups (both phases)
    streams: int = 8  # streams simulated per population before the first look
    # A point read only through paired ratios (`Runner.plan`'s `paired`) starts on fewer:
    # with a target, `Runner.ratio` grows the shared prefix until the ratio is narrow, and on
    # common random numbers most are narrow on 4 (Table 8's speedups: ±0.1% on 8 streams).
    ratio_streams: int = 4  # streams a point only ever compared in paired ratios starts on
    target_ci: float | None = 0.03  # relative 95% half-width every headline figure must reach
    # 4, not 8: a point that needs a few more streams overshoots by less (half as much).
    batch: int = 4  # streams a point (or a ratio's pair) adds while too wide
    # 32: at 24, kala's 64x64 shading at N = 32 stayed at ±3.4% (its held cycles vary 6% per
    # stream around the best fit found); the better auxiliary figures let most points stop
    # at 8-12, which pays for it.
    max_streams: int = 32  # simulated per population
    # Whole streams: windows cost 1/3.5 as much, but their sampling noise on secondary-ray
    # figures (23–35% per conf stream) would swamp the auxiliary figures' gain.
    windows: WindowPlan | None = None  # None: simulate whole streams
    seed: int = 0
    workers: int = 2  # measuring processes (1: in this process)

    def describe(self) -> str:
        sample = (
            f"two-phase sampling in {self.strata} strata of tiles: {self.first_phase} streams "
            f"traced per scene, stream size and BVH leaf size (or all, if fewer), "
            f"{self.streams} of them simulated"
        )
        if self.target_ci is not None:
            sample += (
                f", more in batches of {self.batch} until every headline 95% half-width is "
                f"<= {100 * self.target_ci:.0f}% (at most {self.max_streams}; a configuration "
                f"read only in paired ratios starts on {self.ratio_streams}, and its ratios "
                "grow it as they need)"
            )
        w = self.windows
        measured = (
            "each simulated stream measured whole"
            if w is None
            else f"each simulated stream measured on {w.per_stream} traversal/intersection "
            f"and {w.shading_per_stream} shading windows of ~{w.work:,} cycles of work, "
            f"drawn with probability proportional to work ({w.warmup}-step warm-up)"
        )
        return (
            f"{'quick' if self.quick else 'full'} run: frames of {self.width}x{self.height} px "
            f"at {self.spp} spp (fps scaled to 1024x1024 at 64 spp by camera rays); {sample}; "
            f"{measured}; sampling seed {self.seed}"
        )


QUICK = Settings(
    quick=True,
    width=256,
    height=256,
    spp=4,
    first_phase=256,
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

    def identity(self) -> tuple[str, ArchConfig]:
        """What its figures depend on: the scene and the full configuration (two points
        spelled differently but configured alike are the same point)."""
        return self.scene, self.arch()

    def simulation(self) -> tuple[str, ArchConfig]:
        """What its simulations depend on: the scene and the configuration as a stream's
        simulation reads it (`simulated_config`: points differing only in their cores or
        energy figures share their runs)."""
        return self.scene, _simulated(self.preset, self.overrides)


@functools.lru_cache(maxsize=256)
def _arch(preset: str, overrides: tuple[str, ...]) -> ArchConfig:
    return load_config(preset_name=preset, overrides=list(overrides))


@functools.lru_cache(maxsize=256)
def _simulated(preset: str, overrides: tuple[str, ...]) -> ArchConfig:
    return simulated_config(_arch(preset, overrides))


@dataclass(frozen=True)
class _Source:
    """A population's frame, as a worker rebuilds it to trace its streams (cached)."""

    scene: str
    stream_size: tuple[int, int]
    width: int
    height: int
    spp: int
    seed: int
    leaf_size: int  # most triangles per BVH leaf (``frame.bvh_leaf_size``)

    def population(self) -> FramePopulation:
        return _traced(self)


@functools.lru_cache(maxsize=8)
def _traced(source: _Source) -> FramePopulation:
    return traced_population(
        source.scene, source.stream_size, width=source.width, height=source.height,
        spp=source.spp, seed=source.seed, leaf_size=source.leaf_size,
    )  # fmt: skip


@dataclass
class _Population:
    """One scene, stream size and BVH leaf size: its frame, the first phase's profiles and the
    drawn (simulated) streams."""

    source: _Source
    first: StratifiedSampler  # the first phase: strata of the frame, drawn units
    profiles: dict[int, StepProfile]  # first-phase unit -> profile
    second: StratifiedSampler  # the second phase: strata of first-phase units
    drawn: list[tuple[int, int]] = field(default_factory=list)  # (stratum, unit) simulated

    @property
    def population(self) -> FramePopulation:
        return self.source.population()


def _profile_task(task: tuple[_Source, list[int]]) -> list[StepProfile]:
    """Trace `units` of a population and keep their step profiles (first phase)."""
    source, units = task
    steps_of = source.population().steps_of
    assert steps_of is not None
    return [step_profile(steps_of(unit)) for unit in units]


def _stream_order(
    stream: tuple[_Source, int, WindowPlan | None],
) -> tuple[str, int, int, int, int]:
    """A measuring task's place in a batch: by population (scene, stream size, BVH leaf
    size), then stream."""
    source, unit, _windows = stream
    return source.scene, *source.stream_size, source.leaf_size, unit


#: A measuring worker's garbage-collector thresholds (allocations before a generation-0
#: collection, then generation-0 collections per generation-1 one, generation-1 per
#: generation-2): a worker keeps ~10^6 long-lived objects (kernel control's compiled plans, its
#: traced streams) that every generation-2 collection walks, and at Python's default
#: (700, 10, 10) collecting took about a tenth of its time (`benchmarks/HISTORY.md`). When
#: garbage is collected changes no figure.
WORKER_GC_THRESHOLDS = (50_000, 20, 10)


def _start_worker() -> None:
    """A measuring worker's set-up (`WORKER_GC_THRESHOLDS`)."""
    gc.set_threshold(*WORKER_GC_THRESHOLDS)


@functools.lru_cache(maxsize=2)
def _job(source: _Source, unit: int) -> StreamJob:
    """One stream of a population, traced (a worker keeps its last two for its next tasks:
    `Runner._measure` hands out a stream's configurations one after another, and tracing one
    is 10–25% of simulating it; an executor that reorders tasks only traces more)."""
    return source.population().job_of(unit)


def _measure_task(
    task: tuple[tuple[_Source, int, WindowPlan | None], list[tuple[str, tuple[str, ...]]]],
) -> list[StreamMeasure]:
    """One stream of a population measured at each (preset, overrides): configurations that
    simulate alike (`simulated_config`), so the stream is simulated once."""
    (source, unit, windows), configs = task
    job = _job(source, unit)
    pieces = job if windows is None else stream_windows(job, windows)
    return measure_each(pieces, [_arch(preset, overrides) for preset, overrides in configs])


class Runner:
    """Frame estimates at many points on shared samples (module docstring)."""

    def __init__(
        self, settings: Settings, *, progress: bool = True, executor: Executor | None = None
    ) -> None:
        """`executor`: where tracing and measuring run (its owner shuts it down); None: on
        `Settings.workers` local processes."""
        self.settings = settings
        self.progress = progress
        self.executor = executor
        self._populations: dict[tuple[str, str, int], _Population] = {}
        # keyed by `Point.identity`: points configured alike share everything below
        self._measures: dict[tuple[tuple[str, ArchConfig], int], StreamMeasure] = {}
        self._first_phases: dict[tuple[str, ArchConfig], FirstPhase] = {}
        #: (identity, the (stratum, unit) streams) -> the estimate on them
        self._estimates: dict[tuple[Any, tuple[tuple[int, int], ...]], FrameEstimate] = {}
        #: streams of its population's draw order each point simulates
        self._counts: dict[tuple[str, ArchConfig], int] = {}
        #: stream simulations run (each stream at most once per `simulated_config`)
        self.simulations = 0
        self._paired: dict[tuple[Point, Point], int] = {}  # (top, bottom) -> ratio's streams
        #: identities `plan` started on `Settings.ratio_streams` (read only in paired ratios)
        self.paired_only: set[tuple[str, ArchConfig]] = set()
        self._pool: ProcessPoolExecutor | None = None

    # ------------------------------------------------------------------ populations
    def _key(self, point: Point) -> tuple[str, str, int]:
        """Its population: scene, stream size and the BVH the workload is traced on."""
        arch = point.arch()
        return point.scene, arch.core.stream_size, arch.frame.bvh_leaf_size

    def _population(self, point: Point) -> _Population:
        key = self._key(point)
        if key not in self._populations:
            s = self.settings
            arch = point.arch()
            size = (arch.core.stream_width, arch.core.stream_height)
            leaf = arch.frame.bvh_leaf_size
            source = _Source(point.scene, size, s.width, s.height, s.spp, s.seed, leaf)
            population = source.population()
            strata = max(1, min(population.tiles, s.strata, s.streams // 2))
            first = StratifiedSampler.for_frame(population.tiles, population.spp, strata, s.seed)
            draws = first.draw(max(s.first_phase, s.streams))
            self._say(f"tracing {len(draws)} streams of {population.scene} (first phase)")
            profiles = self._trace(source, [unit for _, unit in draws])
            pop = _Population(source, first, profiles, second_phase(draws, len(first.strata)))
            self._populations[key] = pop
            self._draw(pop, s.streams)
        return self._populations[key]

    def _trace(self, source: _Source, units: list[int]) -> dict[int, StepProfile]:
        """The step profiles of `units` of `source`, traced on the workers."""
        chunks = [units[i : i + 64] for i in range(0, len(units), 64)]
        tasks = [(source, chunk) for chunk in chunks]
        profiles = self._map(_profile_task, tasks, "streams traced", len(units), len)
        return {p.stream_id: p for chunk in profiles for p in chunk}

    def _draw(self, pop: _Population, count: int) -> None:
        pop.drawn += pop.second.draw(count)

    def _units(self, point: Point, count: int | None = None) -> list[tuple[int, int]]:
        """The (stratum, unit) draws `point` simulates: a prefix of its population's (its
        first `count`, None: all it simulates)."""
        pop = self._population(point)
        start = min(self.settings.streams, len(pop.drawn))
        simulated = self._counts.setdefault(point.identity(), start)
        if simulated > len(pop.drawn):
            self._draw(pop, simulated - len(pop.drawn))
        return pop.drawn[: simulated if count is None else min(count, simulated)]

    def _limit(self, point: Point) -> int:
        """The most streams `point` may simulate (`Settings.max_streams`, and the first
        phase's size)."""
        return min(self.settings.max_streams, self._population(point).first.sampled)

    def _room(self, point: Point) -> int:
        """How many more streams `point` may simulate."""
        return self._limit(point) - len(self._units(point))

    def first_phase(self, point: Point) -> FirstPhase:
        """The point's auxiliary figures of every first-phase stream, per stratum."""
        key = point.identity()
        if key not in self._first_phases:
            pop = self._population(point)
            figures = first_phase_figures(pop.second, pop.profiles.__getitem__, point.arch())
            self._first_phases[key] = figures
        return self._first_phases[key]

    def plan(self, points: Iterable[Point], paired: Iterable[Point] = ()) -> int:
        """Measure the first `Settings.streams` streams of every distinct point of `points`
        (`Point.identity`) in one batch, before the experiments ask for them; returns how
        many distinct points. The figures are those of measuring them as asked: each
        measurement is a function of its point and stream alone. `paired`: points of
        `points` no experiment reads but through paired ratios (`ratio`); with a target, they
        start on `Settings.ratio_streams` instead, and their ratios grow them as far as they
        need (`paired_only` lists them; without a target nothing grows, and every point
        keeps `Settings.streams`)."""
        s = self.settings
        if s.target_ci is not None and s.ratio_streams < s.streams:
            for p in {q.identity(): q for q in paired}.values():
                drawn = len(self._population(p).drawn)
                if self._counts.setdefault(p.identity(), min(s.ratio_streams, drawn)) < s.streams:
                    self.paired_only.add(p.identity())
        distinct = list({p.identity(): p for p in points}.values())
        self._measure([(p, unit) for p in distinct for _, unit in self._units(p)])
        return len(distinct)

    # ------------------------------------------------------------------ measuring
    def _measure(self, tasks: list[tuple[Point, int]]) -> None:
        keyed = {(p.identity(), unit): (p, unit) for p, unit in tasks}
        todo = [task for key, task in keyed.items() if key not in self._measures]
        if not todo:
            return
        # points that differ only in what the simulation does not read (their cores, their
        # energy figures) share one simulation of each stream, priced at each
        alike: dict[tuple[tuple[str, ArchConfig], int], list[Point]] = {}
        for point, unit in todo:
            alike.setdefault((point.simulation(), unit), []).append(point)
        windows = self.settings.windows
        if windows is not None:
            windows = replace(windows, seed=self.settings.seed)
        batch: list[tuple[Any, list[Point]]] = []  # (a measuring task, the points it serves)
        for (_, unit), points in alike.items():
            stream = (self._population(points[0]).source, unit, windows)
            batch.append(((stream, [(p.preset, p.overrides) for p in points]), points))
        # a stream's configurations in a row, a worker traces it about once for them (`_job`);
        # among them, those whose kernel-control plans coincide in a row, so that a worker
        # compiles a stream's plans about once for them (`plan_config`)
        plans: dict[Any, int] = {}  # plan group -> its rank (first appearance in the batch)
        ranks = [plans.setdefault(plan_config(points[0].arch()), len(plans)) for _, points in batch]
        order = sorted(range(len(batch)), key=lambda i: (*_stream_order(batch[i][0][0]), ranks[i]))
        batch = [batch[i] for i in order]
        payload = [task for task, _ in batch]
        results = self._map(_measure_task, payload, "streams measured", len(payload))
        self.simulations += len(payload)
        for ((stream, _configs), points), measures in zip(batch, results, strict=True):
            unit = stream[1]
            for point, measure in zip(points, measures, strict=True):
                self._measures[(point.identity(), unit)] = measure

    def _map(self, task: Callable[[Any], Any], payload: list[Any], what: str, total: int,
             streams: Callable[[Any], int] = lambda _: 1) -> list[Any]:  # fmt: skip
        """`task` over `payload` on the workers, with a progress bar of `total` `what`
        (`streams(result)` of them done per result)."""
        from tqdm import tqdm

        bar = tqdm(
            total=total, desc=what, unit="stream", file=sys.stderr,
            disable=not self.progress, leave=False,
        )  # fmt: skip
        if self.executor is not None:
            results: Iterable[Any] = self.executor.map(task, payload)
        elif self.settings.workers <= 1:
            results = map(task, payload)
        else:
            results = self._executor().map(task, payload)
        out = []
        for result in results:
            out.append(result)
            bar.update(streams(result))
        bar.close()
        return out

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            # spawn: the parent has numba's threads running; forking them is unsafe
            self._pool = ProcessPoolExecutor(
                self.settings.workers, mp_context=get_context("spawn"), initializer=_start_worker
            )
        return self._pool

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def _estimate(self, point: Point, count: int | None = None) -> FrameEstimate:
        """The point's estimate on the first `count` streams it simulates (None: all): a
        function of its identity and those streams, computed once."""
        units = tuple(self._units(point, count))
        key = (point.identity(), units)
        if key not in self._estimates:
            self._estimates[key] = self._estimate_on(point, units)
        return self._estimates[key]

    def _estimate_on(self, point: Point, units: Sequence[tuple[int, int]]) -> FrameEstimate:
        pop = self._population(point)
        measures: list[list[StreamMeasure]] = [[] for _ in pop.first.strata]
        for h, unit in units:
            measures[h].append(self._measures[(point.identity(), unit)])
        return estimate(
            measures,
            pop.first.sizes,
            point.arch(),
            scene=pop.population.scene,
            mode="fast",
            camera_rays=pop.population.camera_rays,
            description=pop.population.description,
            first_phase=self.first_phase(point),
        )

    def run(
        self, points: Sequence[Point], figures: Sequence[str] | None = None
    ) -> dict[Point, FrameEstimate]:
        """Estimates at every point (the points of a population simulate prefixes of one draw
        order). With a target, each point grows until its `figures` (keys of
        `FrameEstimate.headline`, a trailing ``*`` matching any; None: all) are narrow
        enough."""
        while True:
            tasks = [(p, unit) for p in points for _, unit in self._units(p)]
            self._measure(tasks)
            estimates = {p: self._estimate(p) for p in points}
            target = self.settings.target_ci
            wide = [p for p, e in estimates.items() if _too_wide(e, figures, target)]
            if not self._grow(wide):
                return estimates

    def _grow(self, points: Iterable[Point]) -> bool:
        """Let `points` simulate another batch of their draw order (False: none had room)."""
        if self.settings.target_ci is None:
            return False
        grew = False
        for p in {q.identity(): q for q in points}.values():
            room = self._room(p)
            if room > 0:
                self._counts[p.identity()] += min(self.settings.batch, room)
                grew = True
        return grew

    # ------------------------------------------------------------------ derived figures
    def oracle(self, point: Point, rays: str = "secondary") -> dict[str, float]:
        """The no-stall utilisation Σn / ΣN⌈n/N⌉ of the point's first-phase streams (whole
        streams, every step), at its SIMD width."""
        pop = self._population(point)
        width = point.arch().core.simd_width
        tally = LaneTally((width,))
        for p in pop.profiles.values():
            tally.add_counts(p.stage, p.secondary.astype(np.int64), p.n_in, p.count)
        return tally.utilization(width, rays)

    def ratio(self, top: Point, bottom: Point, get: Callable[[StreamMeasure], float]) -> Interval:
        """Σ get over the frame at `top` / at `bottom`, paired on the streams both simulate
        (with a target: on more of them, simulated as needed until the ratio's interval is
        narrow enough, `settle`). `paired_streams` says on how many."""
        self.settle([(top, bottom, get)])
        shared = min(len(self._units(top)), len(self._units(bottom)))
        self._measure([(p, unit) for p in (top, bottom) for _, unit in self._units(p)])
        self._paired[(top, bottom)] = shared
        return paired_ratio(self._estimate(top, shared), self._estimate(bottom, shared), get)

    def settle(self, pairs: Iterable[RatioTerms]) -> None:
        """Grow the streams of every `ratio` in `pairs`, all in one batch of simulations per
        round (so that the workers stay busy and a stream's configurations run in a row):
        while a ratio on the prefix both its points simulated is wider than the target, both
        simulate the next `Settings.batch` streams of the draw order, up to their limit; a
        ratio stops at the first prefix narrow enough. Without a target nothing grows."""
        pending = list(pairs)
        for top, bottom, _get in pending:
            if self._key(top) != self._key(bottom):
                raise ValueError(f"{top} and {bottom} do not share a population")
        target = self.settings.target_ci
        if target is None:
            return
        while pending:
            points = {p.identity(): p for terms in pending for p in terms[:2]}.values()
            self._measure([(p, unit) for p in points for _, unit in self._units(p)])
            growing = []
            for top, bottom, get in pending:
                shared = min(len(self._units(top)), len(self._units(bottom)))
                limit = min(self._limit(top), self._limit(bottom))
                pair = self._estimate(top, shared), self._estimate(bottom, shared)
                if paired_ratio(*pair, get).relative_halfwidth <= target or shared >= limit:
                    continue
                grown = min(shared + self.settings.batch, limit)
                for p in (top, bottom):
                    self._counts[p.identity()] = max(self._counts[p.identity()], grown)
                growing.append((top, bottom, get))
            pending = growing

    def paired_streams(self, top: Point, bottom: Point) -> int:
        """How many streams the last `ratio(top, bottom, ...)` was paired on."""
        return self._paired[(top, bottom)]

    def _say(self, text: str) -> None:
        if self.progress:
            print(text, file=sys.stderr, flush=True)


#: A paired ratio's terms, as `Runner.ratio` takes them: (top, bottom, the figure per stream).
RatioTerms = tuple[Point, Point, Callable[[StreamMeasure], float]]


def _too_wide(estimate: FrameEstimate, figures: Sequence[str] | None, target: float | None) -> bool:
    """Whether any of `figures` of `estimate` is wider than `target` (relative half-width)."""
    if target is None:
        return False
    for name, value in estimate.headline.items():
        chosen = figures is None or any(
            name == f or (f.endswith("*") and name.startswith(f[:-1])) for f in figures
        )
        width = value.relative_halfwidth
        if chosen and not width <= target:  # NaN: too wide
            return True
    return False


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


def settings_for(quick: bool, workers: int, seed: int) -> Settings:
    """The quick or full `Settings` with the given workers and seed."""
    return replace(QUICK if quick else FULL, workers=workers, seed=seed)
