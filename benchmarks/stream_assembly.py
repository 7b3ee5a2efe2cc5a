"""The stream-assembly and record-layout tables of `components/README.md`, measured.

    .venv/bin/python benchmarks/stream_assembly.py [--scenes conf rtrt]

Each row is one `streamray simulate SCENE --width 64 --height 64 --spp 1 --set ...` in fast
mode (one 64x64 stream on one core), with its N, interconnect, stream assembly and record
layout. Printed as the README's markdown tables:
- per scene, N = 8/12/16 under `neighbours` (in place, aligned) and N = 12 under `simple` and
  `full`: the frame's cycles and that core's bank-conflict, interconnect-conflict and
  hop-latency stall cycles as % of them; then Table 1's and Table 5's ratios from them;
- for the first scene at N = 12, each variant and assembly under both record layouts: cycles,
  bank copies, bank accesses and the operand stall cycles of traversal / intersection /
  shading (`stages.csv`).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from streamray_des.cli import main as streamray

#: (interconnect, stream assembly) of the rows; `simple` and `full` copy alike either way
VARIANTS = [
    ("neighbours", "in_place"),
    ("neighbours", "aligned"),
    ("simple", "in_place"),
    ("full", "in_place"),
]


def simulate(scene: str, simd: int, variant: str, assembly: str, layout: str) -> dict:
    """One fast run's figures: result.json, the counters and the stages' operand stalls."""
    with tempfile.TemporaryDirectory() as out:
        argv = [
            "simulate", scene, "--width", "64", "--height", "64", "--spp", "1",
            "--set", f"simd_width={simd}", "--set", f"interconnect={variant}",
            "--set", f"afu.stream_assembly={assembly}",
            "--set", f"ray_buffer.record_layout={layout}", "--out", out,
        ]  # fmt: skip
        with contextlib.redirect_stdout(io.StringIO()):
            if streamray(argv) != 0:
                raise SystemExit(f"streamray {' '.join(argv)} failed")
        result = json.loads((Path(out) / "result.json").read_text())
        with open(Path(out) / "counters.csv", newline="") as f:
            counters = {row["name"]: float(row["value"]) for row in csv.DictReader(f)}
        with open(Path(out) / "stages.csv", newline="") as f:
            stalls = {
                row["stage"]: float(row["operand_stall_cycles"])
                for row in csv.DictReader(f)
                if row["rays"] == "all"
            }
    result["bank_copies"] = sum(v for k, v in counters.items() if k.endswith(".bank_copies"))
    result["bank_accesses"] = sum(
        v for k, v in counters.items() if k.endswith("ray_buffer.bank_accesses")
    )
    result["operand_stalls"] = stalls
    return result


def share(run: dict, cause: str) -> str:
    """A stall cause's cycles as % of the frame's cycles."""
    return f"{100 * run['stall_cycles'][cause] / run['cycles']:.1f}"


def assembly_table(scene: str) -> dict:
    """The first table's rows for `scene`, printed; returns the runs by (N, variant, assembly)."""
    rows = [(n, "neighbours", a) for n in (8, 12, 16) for a in ("in_place", "aligned")]
    rows += [(12, "simple", "in_place"), (12, "full", "in_place")]
    rows.sort(key=lambda r: (r[0], r[1] != "neighbours", r[1], r[2]))
    runs = {}
    print(f"\n{scene}: | N | variant | assembly | cycles | bank_conflict | "
          "interconnect_conflict | hop_latency |")  # fmt: skip
    for simd, variant, assembly in rows:
        run = runs[simd, variant, assembly] = simulate(scene, simd, variant, assembly, "one_bank")
        shown = assembly if variant == "neighbours" else "(either)"
        print(
            f"| {simd} | {variant} | {shown} | {run['cycles']:,} | {share(run, 'bank_conflict')} "
            f"| {share(run, 'interconnect_conflict')} | {share(run, 'hop_latency')} |",
            flush=True,
        )
    base = {a: runs[12, "neighbours", a]["cycles"] for a in ("in_place", "aligned")}
    for variant in ("simple", "full"):
        other = runs[12, variant, "in_place"]["cycles"]
        print(
            f"Table 1 {variant}/neighbours (N = 12): {base['in_place'] / other:.3f} (in place) "
            f"/ {base['aligned'] / other:.3f} (aligned)"
        )
    for low, high in ((8, 12), (12, 16)):
        ratios = [
            runs[low, "neighbours", a]["cycles"] / runs[high, "neighbours", a]["cycles"]
            for a in ("in_place", "aligned")
        ]
        print(f"Table 5 fps({high})/fps({low}): {ratios[0]:.3f} / {ratios[1]:.3f}")
    return runs


def layout_table(scene: str, runs: dict) -> None:
    """The record-layout table at N = 12 (the one-bank rows are the first table's runs)."""
    print(f"\n{scene}, N = 12: | variant | assembly | layout | cycles | bank copies | "
          "bank accesses | operand stall T / I / S |")  # fmt: skip
    for variant, assembly in VARIANTS:
        for layout in ("one_bank", "across_banks"):
            run = (
                runs[12, variant, assembly]
                if layout == "one_bank"
                else simulate(scene, 12, variant, assembly, layout)
            )
            stalls = " / ".join(
                f"{run['operand_stalls'][s]:,.0f}" for s in ("traversal", "intersection", "shading")
            )
            shown = assembly if variant == "neighbours" else "(either)"
            print(
                f"| {variant} | {shown} | {layout} | {run['cycles']:,} | "
                f"{run['bank_copies']:,.0f} | {run['bank_accesses']:,.0f} | {stalls} |",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenes", nargs="+", default=["conf", "rtrt"])
    args = parser.parse_args()
    first = None
    for scene in args.scenes:
        runs = assembly_table(scene)
        first = first or (scene, runs)
    if first is not None:
        layout_table(*first)


if __name__ == "__main__":
    main()
