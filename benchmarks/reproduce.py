"""The reproduction's up-front batch: `Runner.plan` on one scene's points at a full run's
settings, timed as whole processes, this checkout beside a peer's, interleaved.

The points are those a full run asks of a 64x64 population at N = 12: the three interconnects,
both integer-unit placements, 750 MHz and both stream assemblies (8 configurations: each
stream is measured at all of them, the case the runner's kept traces and task order are for).
Each process builds the population (a first phase of ``--first-phase`` traced streams, fewer
than a full run's 4,096 so that the batch dominates) and measures the first ``--streams``
streams of every point on ``--workers`` processes, whole, as `streamray reproduce` does
(``--quick``: at `--quick`'s settings, a 256x256 frame at 4 spp, each stream on sampled
windows). It prints its wall seconds, split into the first phase and the batch, and the
simulations run.

Figures are medians over ``--rounds`` rounds, one process of each checkout per round, after an
unmeasured warm-up round (numba's cache), so that load from other processes falls on both
(`benchmarks.startup.interleaved`, whose processes these are). ``--peer DIR``: another
checkout (``git worktree add --detach DIR COMMIT``), run with this interpreter and its sources
first on ``sys.path``.

    .venv/bin/python -m benchmarks.reproduce --peer ../peer --rounds 3 [--quick]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from benchmarks.startup import Run, interleaved

REPO = Path(__file__).resolve().parents[1]

#: Runs in the measured process (its checkout's `experiments.runner`).
CHILD = """
import json, sys, time
from dataclasses import replace
from experiments.runner import Runner, point, settings_for
scene = sys.argv[1]
first_phase, streams, workers, quick = (int(a) for a in sys.argv[2:6])
settings = replace(settings_for(bool(quick), workers, 0), first_phase=first_phase, streams=streams)
extras = [(), ("interconnect=simple",), ("interconnect=full",),
          ("integer_units=filter_engine",), ("afu.stream_assembly=in_place",),
          ("afu.stream_assembly=in_place", "interconnect=simple"),
          ("afu.stream_assembly=in_place", "integer_units=filter_engine")]
points = [point(scene, 12, "64x64", *e) for e in extras]
points.append(point(scene, 12, "64x64", preset="paper_750mhz"))
runner = Runner(settings, progress=False)
start = time.perf_counter()
runner.first_phase(points[0])
traced = time.perf_counter()
runner.plan(points)
done = time.perf_counter()
runner.close()
print(json.dumps({"first_phase_s": traced - start, "batch_s": done - traced,
                  "simulations": runner.simulations}))
"""


def _run(tree: Path, args: argparse.Namespace) -> Run:
    """The measured process of checkout `tree`."""
    argv = [str(args.first_phase), str(args.streams), str(args.workers), str(int(args.quick))]
    return [sys.executable, "-c", CHILD, args.scene, *argv], tree


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer", type=Path, help="another checkout, run interleaved")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--scene", default="conf")
    parser.add_argument("--first-phase", type=int, default=256, help="streams traced")
    parser.add_argument("--streams", type=int, default=4, help="streams measured per point")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument(
        "--quick", action="store_true",
        help="--quick's settings: its frame (256x256 at 4 spp), each stream on sampled windows",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.streams < 1 or args.first_phase < args.streams:
        parser.error("--rounds and --streams must be >= 1, --first-phase >= --streams")
    trees = {"this": REPO}
    if args.peer is not None:
        if not (args.peer / "experiments" / "runner.py").is_file():
            parser.error(f"--peer {args.peer}: no experiments/runner.py there")
        trees["peer"] = args.peer.resolve()
    samples = interleaved({name: _run(tree, args) for name, tree in trees.items()}, args.rounds)
    runs = {name: [json.loads(out.strip().splitlines()[-1]) for _, _, out in got]
            for name, got in samples.items()}  # fmt: skip
    for round_ in range(args.rounds):
        for name, results in runs.items():
            result = results[round_]
            print(
                f"round {round_ + 1} {name}: batch {result['batch_s']:.1f} s, first phase "
                f"{result['first_phase_s']:.1f} s, {result['simulations']} simulations"
            )
    measured = "64x64 streams on sampled windows (--quick)" if args.quick else "whole 64x64 streams"
    print(
        f"{args.scene}, 8 configurations x {args.streams} {measured} on "
        f"{args.workers} workers, {args.first_phase} traced; medians of {args.rounds}:"
    )
    for name, results in runs.items():
        batch = statistics.median(r["batch_s"] for r in results)
        first = statistics.median(r["first_phase_s"] for r in results)
        per = batch / results[0]["simulations"] * args.workers
        print(f"  {name:5s} ({trees[name]}): batch {batch:.1f} s ({per:.2f} worker-s per "
              f"simulation), first phase {first:.1f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
