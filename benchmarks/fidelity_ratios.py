"""The ratios the experiments report, fast mode over detailed mode, on cornell tiles.

    .venv/bin/python -m benchmarks.fidelity_ratios [--simd 8 12 16]

For each N and each ratio of `tests/system/test_fidelity.py`'s `RATIOS` (full/neighbours,
simple/neighbours, Table 7's filter-engine/ray-engine, Table 8's 750 MHz speedup), runs the
test suite's cornell tiles in both modes and prints both ratios and how far fast is from
detailed, in percent (the test asserts 0.5%).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests.system.test_fidelity import RATIOS, runs, steady_cycles


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--simd", type=int, nargs="+", default=[8, 12, 16])
    args = parser.parse_args()
    for simd in args.simd:
        base = runs("cornell", f"simd_width={simd}")
        for name, (overrides, of) in RATIOS.items():
            if name == "table8 speedup":
                other = runs("cornell", f"simd_width={simd}", preset="paper_750mhz")
            else:
                other = runs("cornell", f"simd_width={simd}", *overrides)
            fast, detailed = (
                of(steady_cycles(b), steady_cycles(o)) for b, o in zip(base, other, strict=True)
            )
            print(
                f"N = {simd:2d}  {name:34s} fast {fast:.4f}  detailed {detailed:.4f}  "
                f"fast/detailed {100 * (fast / detailed - 1):+.2f}%",
                flush=True,
            )


if __name__ == "__main__":
    main()
