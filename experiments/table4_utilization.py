"""Table 4: SIMD utilisation (T / I / S) of secondary rays over the grid in the paper's terms
(issued work plus the operand and partition stalls; drains and barriers left out:
`streamray_des.analysis.results`), beside the paper's figures, the stall-adjusted figure
(every held cycle) and the no-stall oracle of the same streams."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from experiments.grid import (
    SIMD_WIDTHS,
    STAGE_LETTERS,
    grid_points,
    legend_below,
    run_grid,
    sort_grid,
    trend_counts,
)
from experiments.output import (
    ExperimentResult,
    experiment_main,
    paper_lookup,
    paper_table,
    save_figure,
)
from experiments.runner import Point, Runner

#: The paper's oracle gaps (utilisation points lost to stalls, low and high), per stage.
PAPER_GAPS: dict[str, tuple[float, float]] = {
    "traversal": (5.0, 10.0),
    "intersection": (10.0, 21.0),
    "shading": (2.0, 5.0),
}
#: The paper's partition overhead against "an oracle scheme assuming no overhead for
#: partitioning" (Section 4.3: the filter engine "suffers by 2-4% for traversal, 7-12% for
#: intersection, and 1-2% for shading"), in utilisation points, low and high.
PAPER_PARTITION: dict[str, tuple[float, float]] = {
    "traversal": (2.0, 4.0),
    "intersection": (7.0, 12.0),
    "shading": (1.0, 2.0),
}


def experiment_points(scenes: tuple[str, ...]) -> dict[tuple[str, int, str], Point]:
    """The grid's points (`grid.grid_points`)."""
    return grid_points(scenes)


def run(runner: Runner, out: Path) -> ExperimentResult:
    # the table reports both utilisations: the target applies to each
    grid = run_grid(runner, figures=("utilization.*", "utilization_paper.*"))
    paper = paper_lookup(paper_table("table4_utilization_secondary"), "scene", "simd", "stream")
    rows = []
    parts: list[dict[str, object]] = []  # per cell and stage: the utilisation stall by stall
    for (scene, n, stream), (p, est) in grid.items():
        oracle = runner.oracle(p)
        row: dict[str, object] = {"scene": scene, "N": n, "stream": stream}
        ref = paper.get((scene, n, stream))
        for stage, letter in STAGE_LETTERS.items():
            u = est.utilization_paper[stage]
            row[f"{letter} model %"] = 100 * u.value
            row[f"{letter} ±"] = 100 * (u.high - u.low) / 2
            row[f"{letter} stall-adjusted %"] = 100 * est.utilization[stage].value
            row[f"{letter} oracle %"] = 100 * oracle[stage]
            free = 100 * est.utilization_no_stall[stage].value
            row[f"{letter} no-stall %"] = free
            parts.append({
                "stage": stage,
                "oracle": 100 * oracle[stage],
                "no stall": free,
                "partition in": 100 * est.utilization_no_operand_stall[stage].value,
                "model": 100 * u.value,
            })  # fmt: skip
            row[f"{letter} paper %"] = float(ref[f"{stage}_pct"]) if ref else None
            row[f"{letter} model−paper"] = (
                100 * u.value - float(ref[f"{stage}_pct"]) if ref else None
            )
        rows.append(row)
    table = sort_grid(pd.DataFrame(rows))
    result = ExperimentResult("table4_utilization", "Table 4: SIMD utilisation, secondary rays")
    result.tables[result.name] = table
    result.figures.append(_plot(table, out))
    result.notes.append(
        "model % is the paper's figure: useful lane-cycles / N x (issue cycles + operand "
        "and partition stalls), phase drains, barriers and the stream-control round trip "
        "left out; stall-adjusted % counts every cycle kernel control held the step"
    )
    result.notes += _errors(table)
    result.notes += _above_the_oracle(table)
    result.notes += _stall_by_stall(pd.DataFrame(parts))
    result.notes += _trends(table)
    result.notes.append(
        "Stall-adjusted below the paper's metric: kernel control drains its pipeline at every "
        "phase barrier (setup, test, partition, shade) of every filter step; most secondary "
        "steps hold a few SIMD groups, so the drain dominates (stall `kernel_dependency` in "
        "`simulate`). The paper does not say how its kernel control overlaps phases; nothing "
        "is tuned to it."
    )
    return result


def _errors(table: pd.DataFrame) -> list[str]:
    """The paper metric's mean absolute cell error and the oracle gaps beside the paper's."""
    notes = []
    errors = pd.concat(
        [table[f"{letter} model−paper"] for letter in STAGE_LETTERS.values()]
    ).dropna()
    if len(errors):
        oracle = pd.concat(
            [table[f"{letter} oracle %"] - table[f"{letter} paper %"]
             for letter in STAGE_LETTERS.values()]
        ).dropna()  # fmt: skip
        notes.append(
            f"mean absolute cell error against the paper: {errors.abs().mean():.1f} points "
            f"over {len(errors)} cells (target: at most 10); the no-stall oracle's own: "
            f"{oracle.abs().mean():.1f} points"
        )
    for stage, letter in STAGE_LETTERS.items():
        gap = table[f"{letter} oracle %"] - table[f"{letter} model %"]
        notes.append(_gap_note(stage, gap, "oracle"))
    return notes


def _gap_note(stage: str, gap: pd.Series, reference: str, paper_note: str = "") -> str:
    """`gap` (utilisation points from `reference` down to the model, per cell) against the
    paper's oracle gap for `stage`."""
    low, high = PAPER_GAPS[stage]
    inside = int(((gap >= low) & (gap <= high)).sum())
    return (
        f"{STAGE_LETTERS[stage]}: {reference} − model {gap.min():.1f} to {gap.max():.1f} "
        f"points (mean {gap.mean():.1f}; paper {low:g}–{high:g}{paper_note}), in the "
        f"paper's band in {inside} of {len(gap)} cells"
    )


def _above_the_oracle(table: pd.DataFrame) -> list[str]:
    """Cells whose paper figure exceeds the model's no-stall oracle: there no machine the
    model could build reaches the paper, since the traced streams' packing of rays into SIMD
    groups alone (Σn / ΣN⌈n/N⌉) bounds any utilisation of them."""
    notes = []
    for letter in STAGE_LETTERS.values():
        excess = (table[f"{letter} paper %"] - table[f"{letter} oracle %"]).dropna()
        above = excess[excess > 0]
        if len(above):
            notes.append(
                f"{letter}: the paper's figure is above the model's no-stall oracle in "
                f"{len(above)} of {len(excess)} cells (by {above.min():.1f} to "
                f"{above.max():.1f} points): the traced workload's rays per step, not the "
                "machine, keep the model below the paper there"
            )
    return notes


def _stall_by_stall(parts: pd.DataFrame) -> list[str]:
    """Per stage, mean over the cells: the workload's oracle, then this machine with no
    stall, with its partition slots, and with its operand stalls (the model's figure); and
    the gap the paper's "oracle system with no stalls" names, read as this machine's."""
    notes = []
    for stage, letter in STAGE_LETTERS.items():
        rows = parts[parts["stage"] == stage]
        if not len(rows):
            continue
        o, free, part, model = (
            float(rows[c].mean()) for c in ("oracle", "no stall", "partition in", "model")
        )
        p_low, p_high = PAPER_PARTITION[stage]
        notes.append(
            f"{letter}, mean over the cells, stall by stall: workload oracle {o:.1f}; this "
            f"machine with no stall {free:.1f} ({free - o:+.1f}: phases on fewer rays than "
            f"the step took in, step-wide groups); partition in {part:.1f} "
            f"({part - free:+.1f}; paper {p_low:g}–{p_high:g}); operand stalls in, the "
            f"model's figure {model:.1f} ({model - part:+.1f})"
        )
        gap = rows["no stall"] - rows["model"]
        notes.append(_gap_note(stage, gap, "no stall", " against its oracle system with no stalls"))
    return notes


def _trends(table: pd.DataFrame) -> list[str]:
    """Which of the paper's trends the model reproduces (computed, not asserted)."""
    notes = []
    for letter in STAGE_LETTERS.values():
        falls, rows, bigger, cells = trend_counts(table, f"{letter} model %", falling=True)
        notes.append(
            f"{letter}: utilisation falls with N in {falls} of {rows} (scene, stream) rows "
            f"(paper: all); 64x64 >= 32x32 in {bigger} of {cells} (scene, N) cells (paper: all)"
        )
    return notes


def _plot(table: pd.DataFrame, out: Path) -> Path:
    scenes = list(dict.fromkeys(table["scene"]))
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.4), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        rows = table[(table["scene"] == scene) & (table["stream"] == "64x64")].sort_values("N")
        for letter, colour in zip(STAGE_LETTERS.values(), ("C0", "C1", "C2"), strict=True):
            ax.plot(
                rows["N"], rows[f"{letter} model %"], "o-", color=colour, label=f"{letter} model"
            )
            ax.plot(rows["N"], rows[f"{letter} paper %"], "s--", color=colour, alpha=0.6,
                    label=f"{letter} paper")  # fmt: skip
            ax.plot(rows["N"], rows[f"{letter} oracle %"], ":", color=colour, alpha=0.6,
                    label=f"{letter} oracle")  # fmt: skip
        ax.set_title(f"{scene}, 64x64 streams")
        ax.set_xlabel("SIMD width N")
        ax.set_xticks(list(SIMD_WIDTHS))
        ax.set_ylim(0, 100)
    axes[0][0].set_ylabel("secondary-ray utilisation (%)")
    legend_below(fig, axes[0][-1], columns=3)
    return save_figure(fig, out, "table4_utilization")


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
