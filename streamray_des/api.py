"""The Python API: load a configuration, trace or record a workload, simulate it, compare two
configurations. What the command line does, as functions (`examples/api.py` runs them)::

    from streamray_des import api

    arch = api.load_config(overrides=["cores=1", "stream_size=16x16"])
    work = api.trace("cornell", arch, width=32, height=32, spp=1)
    result = api.simulate(work, arch)               # a full run of every stream
    print(result.cycles, result.fps, result.config.core.simd_width)
    wide = api.load_config(overrides=["cores=1", "stream_size=16x16", "simd_width=16"])
    retrace = lambda a: api.trace("cornell", a, width=32, height=32, spp=1)  # each N its own
    print(api.compare(retrace, {"N=12": arch, "N=16": wide}))   # side by side

`trace` and `load_workload` give a `Workload` that can be simulated any number of times (its
streams are traced or read again for each run). `record` writes a workload directory
(`streamray workload`); `estimate` samples a frame's streams (`simulate --streams K`).
Bad input raises `streamray_des.kernel.errors.BadInputError` (what the command line prints on one
line), e.g. a workload recorded with another stream size than ``core.stream_size``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from streamray_des.machine.config import ArchConfig
from streamray_des.machine.config import load_config as _load_config


def load_config(
    path: str | Path | None = None, *, preset: str = "paper", overrides: Iterable[str] = ()
) -> ArchConfig:
    """The `ArchConfig` of a preset, overlaid by a TOML file and ``key=value`` overrides."""
    return _load_config(path, preset_name=preset, overrides=overrides)


@dataclass(frozen=True)
class Workload:
    """Streams to simulate: `open()` gives a fresh `streamray_des.machine.replay.WorkloadSource`
    each time (its streams are a one-pass iterator)."""

    scene: str
    stream_size: str
    open: Callable[[], Any]
    description: str

    def __iter__(self) -> Iterator[Any]:
        return iter(self.open().streams)


def trace(
    scene: str | Path,
    arch: ArchConfig,
    *,
    width: int = 64,
    height: int = 64,
    spp: int = 1,
    max_depth: int | None = None,
    seed: int = 0,
) -> Workload:
    """`scene`'s frame (every tile, `spp` samples), traced with recording on when simulated,
    in ``arch``'s stream size and SIMD width."""
    from streamray_des.machine.replay import traced_workload

    stream = (arch.core.stream_width, arch.core.stream_height)

    def open_source() -> Any:
        return traced_workload(
            str(scene), stream, width=width, height=height, spp=spp, max_depth=max_depth,
            seed=seed, simd_width=arch.core.simd_width, leaf_size=arch.frame.bvh_leaf_size,
        )  # fmt: skip

    description = f"{width}x{height} px at {spp} spp of {scene}, traced with seed {seed}"
    return Workload(str(scene), arch.core.stream_size, open_source, description)


def record(
    scene: str | Path,
    arch: ArchConfig,
    out: str | Path,
    *,
    width: int = 64,
    height: int = 64,
    spp: int = 1,
    max_depth: int | None = None,
    seed: int = 0,
    threads: int | None = 1,
) -> Workload:
    """Trace `scene`'s frame on a BVH of ``arch.frame.bvh_leaf_size`` triangles per leaf and
    write it as a workload directory `out` (as `streamray workload`); the `Workload` it
    returns reads it back."""
    from scenes import load_scene
    from scenes.model import RenderSettings
    from workloads.bvh import build_bvh
    from workloads.tracer import check_settings
    from workloads.workload_format import record_workload

    loaded = load_scene(scene)
    depth = max_depth if max_depth is not None else loaded.render.max_depth
    settings = RenderSettings(width=width, height=height, spp=spp, max_depth=depth)
    check_settings(settings)
    stream = (arch.core.stream_width, arch.core.stream_height)
    bvh = build_bvh(loaded.triangles, max_leaf_size=arch.frame.bvh_leaf_size)
    record_workload(
        loaded, settings, arch.core.simd_width, stream, None, seed, out, None, threads, bvh=bvh
    )
    return load_workload(out)


def load_workload(directory: str | Path) -> Workload:
    """A workload directory written by `record` or `streamray workload`."""
    from streamray_des.kernel.errors import BadInputError
    from streamray_des.machine.replay import recorded_workload

    path = Path(directory)
    if not (path / "manifest.json").is_file():
        raise BadInputError(path, "manifest.json", "not a workload directory")
    source = recorded_workload(path)
    size = str(source.settings.get("stream_size", ""))
    return Workload(source.scene, size, lambda: recorded_workload(path), f"workload {path}")


def simulate(
    workload: Workload, arch: ArchConfig, *, mode: str = "fast", streams: int | None = None
) -> Any:
    """Simulate the workload's first `streams` streams (all if None) on `arch`: a
    `streamray_des.analysis.results.SimulationResult` (``.cycles``, ``.fps``, ``.config`` the
    `ArchConfig`, ``.frames`` the tables, ``.to_dict()`` the ``--json`` object)."""
    from streamray_des.analysis.results import simulate_workload

    return simulate_workload(workload.open(), arch, mode=mode, streams=streams)


def estimate(
    scene: str | Path,
    arch: ArchConfig,
    *,
    streams: int,
    first_phase: int = 0,
    mode: str = "fast",
    sample_seed: int = 0,
    seed: int = 0,
) -> Any:
    """A sampled estimate of ``arch.frame`` (`simulate --streams K [--first-phase M]`): a
    `streamray_des.analysis.frame_estimate.FrameEstimate` with 95% intervals."""
    from streamray_des.analysis.frame_estimate import estimate_frame, traced_population

    frame = arch.frame
    population = traced_population(
        str(scene), (arch.core.stream_width, arch.core.stream_height),
        width=frame.width_px, height=frame.height_px, spp=frame.samples_per_pixel,
        seed=seed, simd_width=arch.core.simd_width, leaf_size=frame.bvh_leaf_size,
    )  # fmt: skip
    return estimate_frame(
        population, arch, mode=mode, streams=streams, seed=sample_seed, first_phase=first_phase
    )


def compare(
    workload: Workload | Callable[[ArchConfig], Workload],
    configs: Mapping[str, ArchConfig],
    *,
    mode: str = "fast",
) -> str:
    """Simulate each named configuration and return their figures side by side (the text of
    `simulate --compare-config`). `workload` is one `Workload`, or a function giving the
    workload for a configuration (tracing depends on its stream size and SIMD width)."""
    from streamray_des.analysis.summary_text import format_comparison

    runs = {}
    for name, arch in configs.items():
        work = workload if isinstance(workload, Workload) else workload(arch)
        runs[name] = simulate(work, arch, mode=mode).to_dict()
    return format_comparison(runs)


__all__ = [
    "Workload",
    "compare",
    "estimate",
    "load_config",
    "load_workload",
    "record",
    "simulate",
    "trace",
]
