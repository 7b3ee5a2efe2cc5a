"""How often the fast path's gather pricing agrees with the SimPy chain, on random steps.

    .venv/bin/python -m benchmarks.gather_agreement [--steps 3000] [--seed 7] [--assembly in_place]

Draws random steps (1..4N distinct slots of 32, N = 4 lanes and banks, 2-cycle banks) and,
for each, a variant (neighbours, full, simple) and a hop delay (1 or 2); runs the step's
gathers through the SimPy AFU -> ray buffer -> interconnect -> lanes and through the
production fast path (`tests/components/test_interconnect.py`'s `chain`), and prints how
many one-group and multi-group steps differ in any group's last arrival or its cause, with
the first few differences.
"""

from __future__ import annotations

import argparse
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.components.test_interconnect import LANES, chain, last_arrivals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--assembly", choices=["in_place", "aligned"], default="in_place")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    variants = ["neighbours"] if args.assembly == "aligned" else ["neighbours", "full", "simple"]
    seen = {"one-group": [0, 0], "multi-group": [0, 0]}  # [steps, differing]
    for _ in range(args.steps):
        variant, delay = rng.choice(variants), rng.choice([1, 2])
        step = rng.sample(range(32), rng.randint(1, 4 * LANES))
        detailed, fast, _sim = chain(variant, step, delay, assembly=args.assembly)
        expected = last_arrivals(detailed, -(-len(step) // LANES))
        kind = "one-group" if len(step) <= LANES else "multi-group"
        seen[kind][0] += 1
        if fast != expected:
            seen[kind][1] += 1
            if sum(d for _n, d in seen.values()) <= 5:
                print(f"differs: {variant} delay {delay} {step}: fast {fast}, detailed {expected}")
    for kind, (steps, differing) in seen.items():
        print(f"{kind} steps: {differing} of {steps} differ")


if __name__ == "__main__":
    main()
