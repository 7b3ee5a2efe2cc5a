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
