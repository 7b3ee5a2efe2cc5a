"""Table 1: relative performance and area of the interconnect variants (fully connected,
neighbours, simple 1:1) at N = 12 and 64×64 streams, beside the paper."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from components.energy import mux_inputs
from experiments.cycle_account import (
    change_text,
    mean_change,
    mean_shares,
    pct,
    ratio_without,
    shares_text,
)
from experiments.output import (
    ExperimentResult,
    ci_text,
    experiment_main,
    paper_lookup,
    paper_table,
)
from experiments.runner import Point, RatioTerms, Runner, point, steady_cycles
from streamray_des.analysis.frame_estimate import Interval

VARIANTS: tuple[str, ...] = ("full", "neighbours", "simple")
SIMD = 12
BASE = "neighbours"


def experiment_points(scenes: tuple[str, ...]) -> dict[tuple[str, str], Point]:
    """{(scene, interconnect): point}: the points the table simulates."""
    return {(s, v): point(s, SIMD, "64x64", f"interconnect={v}") for s in scenes for v in VARIANTS}


def relative_performance_terms(base: Point, variant: Point) -> RatioTerms:
    """fps(variant) / fps(base) = cycles(base) / cycles(variant), as `Runner.ratio` takes it."""
    return base, variant, steady_cycles


def relative_performance(runner: Runner, base: Point, variant: Point) -> Interval:
    """fps(variant) / fps(base), paired on the same simulated streams (the table's figure)."""
    return runner.ratio(*relative_performance_terms(base, variant))


def run(runner: Runner, out: Path) -> ExperimentResult:
    scenes = runner.settings.scenes
    points = experiment_points(scenes)
    estimates = runner.run(list(points.values()), figures=())  # the table's figures are ratios
    runner.settle(
        relative_performance_terms(points[(scene, BASE)], points[(scene, variant)])
        for variant in VARIANTS
        for scene in scenes
    )
    paper = paper_lookup(paper_table("table1_interconnect"), "interconnect")
    rows = []
    for variant in VARIANTS:
        row: dict[str, object] = {"interconnect": variant}
        values = []
        for scene in scenes:
            rel = relative_performance(runner, points[(scene, BASE)], points[(scene, variant)])
            row[f"{scene} perf"] = rel.value
            row[f"{scene} 95% CI"] = ci_text(rel.low, rel.high)
            row[f"{scene} streams"] = runner.paired_streams(
                points[(scene, BASE)], points[(scene, variant)]
            )
            values.append(rel.value)
        row["mean perf model"] = sum(values) / len(values)
        row["perf paper"] = float(paper[(variant,)]["relative_performance"])
        row["area model"] = mux_inputs(variant, SIMD) / mux_inputs(BASE, SIMD)
        row["area paper"] = str(paper[(variant,)]["relative_area"])
        rows.append(row)
    table = pd.DataFrame(rows)
    result = ExperimentResult("table1_interconnect", "Table 1: interconnect variants")
    result.tables[result.name] = table
    result.notes += [
        f"Relative performance = cycles with {BASE} / cycles with the variant, paired on the "
        "same simulated streams (N = 12, 64x64).",
        "Area model = multiplexer inputs per lane relative to neighbours (4): full has N, "
        "simple 2 (own bank + scratchpad); wiring is not modelled beyond that count.",
    ]
    by_variant = {v: [estimates[points[(s, v)]] for s in scenes] for v in VARIANTS}
    result.notes += _why(rows, by_variant)
    for row in rows:
        result.headline.append((
            f"{row['interconnect']} interconnect, relative performance (Table 1)",
            f"{row['mean perf model']:.3f}",
            f"{row['perf paper']:.2f}",
        ))  # fmt: skip
    return result


def _why(rows: list[dict[str, Any]], estimates: dict[str, list[Any]]) -> list[str]:
    """Why the variants move so little, in the estimates' own core-cycles (`cycle_account`;
    `estimates`: per variant, one estimate per scene)."""
    base = estimates[BASE]
    share = mean_shares(base)
    notes = [
        f"A core's cycles with {BASE} (mean over the scenes): {shares_text(share)}. An "
        "interconnect changes only the operand waits (and the copies' bank time): "
        f"removing them all would give at most {1 / (1 - share['operand']):.3f}.",
    ]
    for row in rows:
        variant = row["interconnect"]
        if variant == BASE:
            continue
        pairs = list(zip(base, estimates[variant], strict=True))
        mean = mean_change(pairs)
        drainless = sum(ratio_without(b, v) for b, v in pairs) / len(pairs)
        notes.append(
            f"{variant}: {row['mean perf model']:.3f} (paper {row['perf paper']:.2f}, which "
            f"needs core-cycles {1 / row['perf paper'] - 1:+.0%} against {BASE}); the "
            f"model's change, mean over the scenes: {pct(sum(mean.values()))}, by group "
            f"{change_text(mean)}; with the drains taken out of both machines' frame cycles (the "
            f"other groups as measured), {drainless:.3f}."
        )
    return notes


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
