"""Tiny traced workloads shared by the system tests (traced once per session)."""

from __future__ import annotations

import functools
from typing import Any

from streamray_des.machine.replay import StreamJob, stream_job, traced_workload
from workloads.utilization import LaneTally


@functools.cache
def tiny_jobs(scene: str, side: int = 16, spp: int = 1, seed: int = 0) -> tuple[StreamJob, ...]:
    """The streams of a `side` x `side` frame of `scene` at `spp`, one stream per sample."""
    source = traced_workload(scene, (side, side), width=side, height=side, spp=spp, seed=seed)
    jobs = []
    base = 0
    for steps in source.streams:
        job = stream_job(steps, source.address_map, base)
        base += len(job.steps)
        jobs.append(job)
    return tuple(jobs)


@functools.cache
def tiny_tally(scene: str, side: int = 16, spp: int = 1, seed: int = 0) -> LaneTally:
    source = traced_workload(scene, (side, side), width=side, height=side, spp=spp, seed=seed)
    tally = LaneTally((8, 12, 16))
    for steps in source.streams:
        tally.add(steps)
    return tally


def assert_agrees_with_truth(pairs: list[tuple[Any, float]], error: float = 0.03) -> None:
    """Each (estimate interval, true value): the truth inside the interval and the relative
    error at most `error` (printed first, for the log)."""
    for est, truth in pairs:
        print(f"{est.value / truth - 1:+.4f}  ±{est.relative_halfwidth:.4f}")
    for est, truth in pairs:
        assert est.low <= truth <= est.high
        assert abs(est.value / truth - 1) <= error


def idle_from_the_log(run: Any) -> dict[int, int]:
    """Per core, its idle cycles as its stream control's log shows them: the run's cycles
    less the first fill, the swap waits and every step kernel control held (request
    received to `KernelDone` sent, a link's latency inside the log's send and receipt)."""
    links = run.arch.links
    idle = {}
    for core in run.cores:
        log = core.log
        held = sum(
            (done - links.kernel_to_control) - (sent + links.control_to_kernel)
            for _step, sent, done in log.steps
        )
        idle[core.core] = run.cycles - log.first_fill_wait - log.swap_wait - held
    return idle


def assert_idle_is_the_logs_gaps(run: Any, result: Any) -> None:
    """`summarize`'s idle cycles, per core and in all, are those of `idle_from_the_log`, and
    none is negative (`summarize` takes idle as what the causes leave over: this holds only
    if kernel control's causes cover exactly the cycles it held each step)."""
    stalls = result.frames["stalls"]
    idle = stalls[stalls.cause == "idle"].groupby("core")["core_cycles"].sum().to_dict()
    expected = idle_from_the_log(run)
    assert all(v >= 0 for v in expected.values()), expected
    assert {core: int(idle.get(core, 0)) for core in expected} == expected
    assert result.stall_cycles["idle"] == sum(expected.values())


def assert_intervals_hold(data: dict[str, Any], truth: dict[str, Any]) -> None:
    """Each 95% interval of a sampled run (`data`) holds the whole frame's figure (`truth`)."""
    intervals = data["ci95"]
    for figure in ("cycles", "fps", "energy_pj"):
        low, high = intervals[figure]
        assert low <= truth[figure] <= high, (figure, low, truth[figure], high)
    for stage, (low, high) in intervals["utilization"].items():
        assert low <= truth["utilization"][stage] <= high, (stage, low, high)
