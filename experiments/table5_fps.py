"""Table 5: frames per second at 500 MHz over the grid (1024×1024, 64 spp), beside the paper."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from experiments.cycle_account import change, change_text, ratio_without
from experiments.grid import Grid, fps_rows, grid_points, plot_fps, trend_counts
from experiments.output import ExperimentResult, experiment_main
from experiments.runner import Point, Runner


def experiment_points(scenes: tuple[str, ...]) -> dict[tuple[str, int, str], Point]:
    """The grid's points (`grid.grid_points`)."""
    return grid_points(scenes)


def run(runner: Runner, out: Path) -> ExperimentResult:
    table, grid = fps_rows(runner, "table5_fps_500mhz")
    result = ExperimentResult("table5_fps", "Table 5: frames per second at 500 MHz")
    result.tables[result.name] = table
    result.figures.append(plot_fps(table, out, "table5_fps", "500 MHz"))
    arch = next(iter(grid.values()))[0].arch()
    rises, rows, bigger, cells = trend_counts(table, "fps model")
    ratio = table["model / paper"].dropna()
    result.notes += [
        f"fps rises with N in {rises} of {rows} (scene, stream) rows (paper: all); 64x64 >= "
        f"32x32 in {bigger} of {cells} (scene, N) cells (paper: all).",
        f"Absolute fps rests on unstated parameters: {arch.core.cores} cores (assumed), "
        f"{arch.core.clock_mhz:.0f} MHz, DDR3-1600 DRAM shared by the cores; model / paper "
        f"ranges {ratio.min():.2f}–{ratio.max():.2f} (median {ratio.median():.2f}).",
        "Frame cycles = mean first fill + Σ streams' steady cycles / cores: the cores are "
        "assumed balanced and not to slow each other through DRAM (frame_estimate.py), so "
        "fps scales with the core count; 'cores for paper fps' is the count that would match "
        "the paper under that rule.",
        "Why the model is slower per core: a filter step costs its kernel's issue cycles plus "
        "a pipeline drain at every phase barrier and the stream-control round trip, and most "
        "secondary steps hold one or two SIMD groups (see Table 4's stalls).",
    ]
    paper = table.set_index(["scene", "N", "stream"])["fps paper"].to_dict()
    result.notes += trend_why(grid, paper, 8, 12)
    for scene in dict.fromkeys(table["scene"]):
        row = table[(table["scene"] == scene) & (table["N"] == 16) & (table["stream"] == "64x64")]
        if len(row):
            paper = row["fps paper"].iloc[0]
            result.headline.append((
                f"fps {scene}, N=16, 64x64 (Table 5)",
                f"{row['fps model'].iloc[0]:.2f} {row['fps 95% CI'].iloc[0]}",
                "–" if paper is None or paper != paper else f"{paper:.2f}",
            ))  # fmt: skip
    return result


def trend_why(grid: Grid, paper: dict[Any, Any], low: int, high: int) -> list[str]:
    """Per (scene, stream) row: fps(high) / fps(low), the paper's, and where the core-cycles
    went between the two widths, by group (`cycle_account`: fractions of N = `low`'s)."""
    notes = []
    for (scene, n, stream), (_, est) in grid.items():
        if n != low or (scene, high, stream) not in grid:
            continue
        wide = grid[(scene, high, stream)][1]
        ratio = f"fps({high}) / fps({low}) {wide.fps.value / est.fps.value:.3f}"
        ref_low, ref_high = paper.get((scene, low, stream)), paper.get((scene, high, stream))
        if ref_low and ref_high and ref_low == ref_low and ref_high == ref_high:
            ratio += f" (paper {ref_high / ref_low:.2f}: core-cycles {ref_low / ref_high - 1:+.1%})"
        notes.append(
            f"{scene} {stream}: {ratio}; the model's core-cycles from N = {low} to {high}, by "
            f"group: {change_text(change(est, wide))}; with the drains taken out of both frames "
            f"(the other groups as measured), fps({high}) / fps({low}) "
            f"{ratio_without(est, wide):.3f}."
        )
    return notes


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
