"""Simulation speed: SIMD-group operations per wall second, fast and detailed, on conf streams.

    .venv/bin/python benchmarks/simulate.py [--simd 16] [--stream 64x64] [--steps 3000]
                                            [--repeat 5] [--profile] [--logics] [--whole]

Traces one conf stream (a 64x64 frame at 1 spp = one 64x64 stream), replays its first
`--steps` filter steps in both modes on one N = 16 core, and prints, per mode: SIMD groups
issued by kernel control per wall second (a "group operation" is one group issue, the strict
reading of the issue's "a SIMD group per event"; a group issue reads ~6.5 micro-code words,
counter ``microcode_reads``), and element messages (every message crossing a link, detailed
mode) per wall second. In the same run it prints SimPy's raw rate on this machine as
the ceiling: a loop of ``yield env.timeout(1)``, and a Store ping-pong between two processes.
`--logics` adds a fast run that times each fast-path logic's batches (its share of the wall
time; the rest is the engine's own events). `--whole` adds fast runs of the whole stream (its
first fill and every step; after the slice's runs, so on warm plans): group ops/s, and the
wall time per filter step beside the groups per step, the two that make the rate.
Targets (issue 7): fast >= 100k group ops/s; detailed >= 1/10 of the ping-pong rate in element
messages/s. `--profile` prints cProfile's top entries for each mode. A short fast run before
the timed ones loads the fast path's numba functions (a one-off per process).

Fast mode runs `--repeat` times: the first on a cold plan cache (kernel control compiles each
new request's plan, then keeps it for the process: `components.fast_compute._PlanCache`), the
others warm, as every stream after the first of a sampled frame runs; it prints both, the
warm figure as the median. The issue's targets were set where SimPy did 1.3M timeouts/s.
The last column is the rate in those terms: group ops per SimPy timeout times 1.3M, each fast
run's rate divided by a timeout probe (100k timeouts) taken just before it, so that the two
share the machine's moment (on a shared machine the probe alone swings by half); the median
over the runs. It is an allowance for this machine's speed, not a measurement.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import simpy

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from components.kernel_control import ComputeParams
from streamray_des.machine.config import load_config
from streamray_des.machine.replay import stream_job, traced_workload
from streamray_des.machine.system import microcode_for, run_machine

#: SimPy timeouts per second on the machine the issue's targets were set on.
REFERENCE_TIMEOUTS = 1.3e6


def simpy_timeouts(count: int) -> float:
    """Timeouts per wall second of a bare ``yield env.timeout(1)`` loop."""
    env = simpy.Environment()

    def loop():
        for _ in range(count):
            yield env.timeout(1)

    env.process(loop())
    start = time.perf_counter()
    env.run()
    return count / (time.perf_counter() - start)


def simpy_ping_pong(count: int) -> float:
    """Messages per wall second between two processes over two Stores (one each way)."""
    env = simpy.Environment()
    ping, pong = simpy.Store(env), simpy.Store(env)

    def player(inbox, outbox, serve):
        if serve:
            yield outbox.put(0)
        for _ in range(count // 2):
            value = yield inbox.get()
            yield outbox.put(value + 1)

    env.process(player(ping, pong, True))
    env.process(player(pong, ping, False))
    start = time.perf_counter()
    env.run()
    return count / (time.perf_counter() - start)


def logic_shares(arch: Any, job: Any) -> None:
    """Print the wall time each fast-path logic spends handling its batches, in one fast run
    (a batch an eager route delivers inside another's is its own logic's time, not the
    other's; so is work handed on at once, `FastEngine.claim_next`: the AFU's gathers, the
    DRAM's stage reads, the scratchpad's stage answers, the interconnect's broadcasts, each
    counted as a batch)."""
    from components.fast_dram import FastDram
    from components.fast_pricing import GroupPricer
    from components.interconnect import FastInterconnect
    from components.scratchpad import FastScratchpad
    from streamray_des.kernel.fast_engine import FastEngine

    spent: dict[str, float] = {}
    batches: dict[str, int] = {}
    nested = [0.0]  # time of the batches handled inside the one being timed

    def timed(name: str, function: Any) -> Any:
        def run(*args: Any) -> Any:
            outer, nested[0] = nested[0], 0.0
            start = time.perf_counter()
            result = function(*args)
            took = time.perf_counter() - start
            spent[name] = spent.get(name, 0.0) + took - nested[0]
            nested[0] = outer + took
            batches[name] = batches.get(name, 0) + 1
            return result

        return run

    add = FastEngine.add

    def timed_add(engine: Any, logic: Any, name: str) -> Any:
        added = add(engine, logic, name)
        logic.handle = timed(name, logic.handle)
        return added

    patched = [
        (FastEngine, "add", timed_add),
        (GroupPricer, "take_gathers", timed("afu", GroupPricer.take_gathers)),
        (FastDram, "take_request", timed("dram", FastDram.take_request)),
        (FastScratchpad, "take_answer", timed("scratchpad", FastScratchpad.take_answer)),
        (
            FastInterconnect,
            "take_broadcast",
            timed("interconnect", FastInterconnect.take_broadcast),
        ),
    ]
    originals = [(owner, name, getattr(owner, name)) for owner, name, _ in patched]
    for owner, name, replacement in patched:
        setattr(owner, name, replacement)  # methods, patched for this run
    try:
        start = time.perf_counter()
        run_machine(arch, [job], "fast")
        wall = time.perf_counter() - start
    finally:
        for owner, name, original in originals:
            setattr(owner, name, original)
    for name, seconds in sorted(spent.items(), key=lambda item: -item[1]):
        print(
            f"  {name:<16} {seconds:6.2f} s {100 * seconds / wall:5.1f}%  "
            f"{batches[name]:>8,} batches {1e6 * seconds / batches[name]:7.1f} us/batch"
        )
    rest = wall - sum(spent.values())
    print(f"  {'(engine, rest)':<16} {rest:6.2f} s {100 * rest / wall:5.1f}%")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="conf")
    parser.add_argument("--simd", type=int, default=16)
    parser.add_argument("--stream", default="64x64")
    parser.add_argument("--steps", type=int, default=3000, help="filter steps replayed")
    parser.add_argument("--repeat", type=int, default=5, help="fast runs (first: cold plans)")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--logics", action="store_true", help="time each fast-path logic")
    parser.add_argument("--whole", action="store_true", help="also the whole stream, fast")
    args = parser.parse_args()
    width, height = (int(v) for v in args.stream.split("x"))

    timeouts = statistics.median(simpy_timeouts(300_000) for _ in range(3))
    print(f"SimPy timeouts      {timeouts:>12,.0f} /s  (median of 3)")
    ping_pong = simpy_ping_pong(200_000)
    print(f"SimPy Store msgs    {ping_pong:>12,.0f} /s  (detailed target: {ping_pong / 10:,.0f})")

    arch = load_config(
        overrides=["cores=1", f"simd_width={args.simd}", f"stream_size={args.stream}"]
    )
    start = time.perf_counter()
    source = traced_workload(args.scene, (width, height), width=width, height=height, spp=1)
    steps = next(iter(source.streams))
    whole = stream_job(steps, source.address_map, 0)
    job = replace(whole, steps=whole.steps[: args.steps])
    print(
        f"traced {args.scene} {args.stream}: {len(steps.n_in)} steps, replaying "
        f"{len(job.steps)} ({sum(len(s.ray_ids) for s in job.steps):,} ray ids) "
        f"[{time.perf_counter() - start:.1f} s]"
    )
    microcode_for(ComputeParams.from_arch(arch))  # build the micro-code store before timing
    # load the fast path's numba functions (compiled once, cached on disk) before timing
    run_machine(arch, [replace(job, steps=job.steps[:20])], "fast")
    for mode in ("fast", "detailed"):
        profiler = cProfile.Profile() if args.profile else None
        run, walls, per_timeout = timed_runs(
            arch, job, mode, args.repeat if mode == "fast" else 1, profiler
        )
        counters = run.counter_values()
        groups = counters["kernel_control.groups_issued"]
        messages = sum(v for k, v in counters.items() if str(k).endswith(".messages"))
        # (label, wall, group ops per timeout of the probe before each run)
        runs = [("cold", walls[0], per_timeout[:1])]
        if len(walls) > 1:
            label = f"warm, median of {len(walls) - 1}"
            runs.append((label, statistics.median(walls[1:]), per_timeout[1:]))
        for label, wall, ratios in runs:
            line = (
                f"{mode:<9} {run.cycles:>10,} cycles  {wall:7.2f} s  "
                f"{groups / wall:>10,.0f} group ops/s"
            )
            if messages:
                line += f"  {messages / wall:>10,.0f} element messages/s"
            else:
                scaled = REFERENCE_TIMEOUTS * statistics.median(ratios)
                line += f"  (at 1.3M timeouts/s: {scaled:>8,.0f})"
            print(f"{line}  [{label}]" if mode == "fast" else line)
        if profiler is not None:
            text = io.StringIO()
            pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(12)
            print("\n".join(text.getvalue().splitlines()[:30]))
        if mode == "fast" and args.logics:
            logic_shares(arch, job)
        if mode == "fast" and args.whole:
            whole_stream(arch, whole, min(args.repeat, 3))


def timed_runs(
    arch: Any, job: Any, mode: str, repeat: int, profiler: cProfile.Profile | None = None
) -> tuple[Any, list[float], list[float]]:
    """`repeat` runs of `job`, each after a SimPy timeout probe: the last run, the walls (s),
    and each run's group ops per timeout of its probe."""
    walls, per_timeout = [], []
    for _ in range(repeat):
        probe = simpy_timeouts(100_000)
        start = time.perf_counter()
        if profiler is not None:
            profiler.enable()
        run = run_machine(arch, [job], mode)
        if profiler is not None:
            profiler.disable()
        wall = time.perf_counter() - start
        groups = run.counter_values()["kernel_control.groups_issued"]
        walls.append(wall)
        per_timeout.append(groups / wall / probe)
    return run, walls, per_timeout


def whole_stream(arch: Any, job: Any, repeat: int) -> None:
    """Fast runs of a whole stream: the median's group ops/s, time per step, groups per step."""
    run, walls, per_timeout = timed_runs(arch, job, "fast", repeat)
    counters = run.counter_values()
    groups, steps = counters["kernel_control.groups_issued"], len(job.steps)
    wall = statistics.median(walls)
    scaled = REFERENCE_TIMEOUTS * statistics.median(per_timeout)
    print(
        f"fast      {run.cycles:>10,} cycles  {wall:7.2f} s  {groups / wall:>10,.0f} group ops/s"
        f"  (at 1.3M timeouts/s: {scaled:>8,.0f})  [whole stream, median of {repeat}: "
        f"{steps:,} steps, {1e6 * wall / steps:.0f} us and {groups / steps:.1f} groups per step]"
    )


if __name__ == "__main__":
    main()
