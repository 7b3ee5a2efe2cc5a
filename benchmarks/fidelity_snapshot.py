"""Snapshot every figure of the fidelity suite's reference configurations, to show that a
refactoring moved nothing (or exactly what it moved).

    python -m benchmarks.fidelity_snapshot --out before.json      # on the old head
    python -m benchmarks.fidelity_snapshot --compare before.json  # on the new head

Each reference configuration (three scenes x neighbours/simple x both integer-unit placements
at N = 12, a 3-core machine and a capacity-miss config, on 8x8-ray streams of a traced 8x8
frame) runs in both fidelities; the snapshot keeps the cycles, every counter, and the stall
causes with their order. `--compare` prints each difference and exits 1 if there is one.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path
from typing import Any

from streamray_des.analysis.results import summarize
from streamray_des.machine.config import load_config
from streamray_des.machine.replay import stream_jobs, traced_workload
from streamray_des.machine.system import run_machine

SIDE = 8
REFERENCE: list[tuple[str, list[str]]] = [
    (f"{scene}/{interconnect}/{placement}", [
        f"interconnect={interconnect}", f"integer_units={placement}", "simd_width=12",
    ])
    for scene, interconnect, placement in itertools.product(
        ["cornell", "conf", "rtrt"], ["neighbours", "simple"], ["ray_engine", "filter_engine"]
    )
]  # fmt: skip
REFERENCE += [
    ("conf/3-cores", ["cores=3", "simd_width=8"]),
    ("conf/misses", ["ray_buffer.buffer_kb=1", "simd_width=16"]),
]


def _jobs(scene: str) -> list[Any]:
    return stream_jobs(traced_workload(scene, (SIDE, SIDE), width=SIDE, height=SIDE, spp=1))


def snapshot() -> dict[str, Any]:
    """{config/mode: {cycles, stall_causes: [[cause, cycles]...], counters: {name: value}}}."""
    out: dict[str, Any] = {}
    jobs: dict[str, list[Any]] = {}
    for name, overrides in REFERENCE:
        scene = name.split("/")[0]
        jobs.setdefault(scene, _jobs(scene))
        cores = [o for o in overrides if o.startswith("cores=")] or ["cores=1"]
        rest = [o for o in overrides if not o.startswith("cores=")]
        config = load_config(overrides=[*cores, f"stream_size={SIDE}x{SIDE}", *rest])
        for mode in ("fast", "detailed"):
            run = run_machine(config, jobs[scene], mode)
            summary = summarize(run, scene=scene, streams_total=len(jobs[scene]))
            names, values = run.counters["name"], run.counters["value"]
            counters = {str(n): float(v) for n, v in zip(names, values, strict=True)}
            out[f"{name}/{mode}"] = {
                "cycles": int(run.cycles),
                "stall_causes": [[str(k), float(v)] for k, v in summary.stall_cycles.items()],
                "counters": counters,
            }
            print(f"{name:32s} {mode:9s} {run.cycles:>9,} cycles", file=sys.stderr)
    return out


def compare(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Every difference between two snapshots, one line each."""
    lines = []
    for key in sorted(set(old) | set(new)):
        if key not in old or key not in new:
            lines.append(f"{key}: only in {'new' if key in new else 'old'}")
            continue
        a, b = old[key], new[key]
        if a["cycles"] != b["cycles"]:
            lines.append(f"{key}: cycles {a['cycles']} -> {b['cycles']}")
        if a["stall_causes"] != b["stall_causes"]:
            lines.append(f"{key}: stall causes {a['stall_causes']} -> {b['stall_causes']}")
        for name in sorted(set(a["counters"]) | set(b["counters"])):
            va, vb = a["counters"].get(name), b["counters"].get(name)
            if va != vb:
                lines.append(f"{key}: {name} {va} -> {vb}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the snapshot here")
    parser.add_argument("--compare", type=Path, help="compare with this earlier snapshot")
    args = parser.parse_args(argv)
    snap = snapshot()
    if args.out:
        args.out.write_text(json.dumps(snap, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    if args.compare:
        lines = compare(json.loads(args.compare.read_text(encoding="utf-8")), snap)
        print("\n".join(lines) if lines else f"no difference in {len(snap)} runs")
        return 1 if lines else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
