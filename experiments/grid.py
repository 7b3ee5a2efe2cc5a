"""The paper's main grid: SIMD width N ∈ {8, 12, 16} × stream size {32², 64²} × scene, shared
by Table 4 (utilisation), Table 5 (fps at 500 MHz) and Table 8 (fps at 750 MHz)."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from experiments.output import ci_text, paper_lookup, paper_table
from experiments.runner import PAPER_SCENES, Point, Runner, point
from streamray_des.analysis.frame_estimate import FrameEstimate

SIMD_WIDTHS: tuple[int, ...] = (8, 12, 16)
STREAM_SIZES: tuple[str, ...] = ("32x32", "64x64")
STAGE_LETTERS: dict[str, str] = {"traversal": "T", "intersection": "I", "shading": "S"}
Grid = dict[tuple[str, int, str], tuple[Point, FrameEstimate]]


def grid_points(
    scenes: tuple[str, ...], preset: str = "paper"
) -> dict[tuple[str, int, str], Point]:
    """{(scene, N, stream): point} over the grid, on `preset`."""
    return {
        (scene, n, stream): point(scene, n, stream, preset=preset)
        for stream in STREAM_SIZES
        for n in SIMD_WIDTHS
        for scene in scenes
    }


def run_grid(runner: Runner, preset: str = "paper", figures: tuple[str, ...] | None = None) -> Grid:
    """The grid's estimates, keyed as `grid_points` (the target on `figures`: `Runner.run`)."""
    points = grid_points(runner.settings.scenes, preset)
    estimates = runner.run(list(points.values()), figures)
    return {key: (p, estimates[p]) for key, p in points.items()}


def fps_rows(runner: Runner, paper_name: str, preset: str = "paper") -> tuple[pd.DataFrame, Grid]:
    """Frames per second over the grid on `preset`, beside the paper's table `paper_name`."""
    grid = run_grid(runner, preset, figures=("cycles",))
    paper = paper_lookup(paper_table(paper_name), "scene", "simd", "stream")
    rows = []
    for (scene, n, stream), (_, est) in grid.items():
        ref = paper.get((scene, n, stream))
        fps = est.fps
        rows.append({
            "scene": scene,
            "N": n,
            "stream": stream,
            "fps model": fps.value,
            "fps 95% CI": ci_text(fps.low, fps.high, 2),
            "fps paper": float(ref["fps"]) if ref else None,
            "model / paper": fps.value / float(ref["fps"]) if ref else None,
            # the model's cores scale fps linearly (balanced queue, no DRAM contention)
            "cores for paper fps": est.cores * float(ref["fps"]) / fps.value if ref else None,
            "streams": est.streams_simulated,
        })  # fmt: skip
    return sort_grid(pd.DataFrame(rows)), grid


def sort_grid(table: pd.DataFrame) -> pd.DataFrame:
    """Rows in the paper's order: scene (rtrt, conf, kala, others), stream size, N."""
    scenes = {name: i for i, name in enumerate(PAPER_SCENES)}
    streams = {name: i for i, name in enumerate(STREAM_SIZES)}
    keys = table.assign(
        _scene=table["scene"].map(lambda v: scenes.get(v, len(scenes))),
        _stream=table["stream"].map(lambda v: streams.get(v, len(streams))),
    )
    ordered = keys.sort_values(["_scene", "_stream", "N"]).drop(columns=["_scene", "_stream"])
    return ordered.reset_index(drop=True)


#: The SIMD width each fps series is shown relative to (the paper's optimum).
FPS_REFERENCE_N = 12


def relative_to(rows: pd.DataFrame, column: str, at: int = FPS_REFERENCE_N) -> pd.Series:
    """`column` over its value at N = `at` (the series' first value if it has none there)."""
    known = rows.loc[rows["N"] == at, column].dropna()
    values = rows[column].dropna()
    reference = known.iloc[0] if len(known) else (values.iloc[0] if len(values) else math.nan)
    return rows[column] / reference if reference else rows[column] * math.nan


def plot_fps(table: pd.DataFrame, out: Any, stem: str, title: str) -> Any:
    """fps against N per scene, each series over its own value at N = 12, so the model's
    trend reads against the paper's (their absolute fps differ about a hundredfold: the
    table gives them): the model solid, the paper dashed, one colour per stream size. The
    legend sits below the panels."""
    import matplotlib.pyplot as plt

    from experiments.output import save_figure

    scenes = list(dict.fromkeys(table["scene"]))
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.4), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        for stream, colour in zip(STREAM_SIZES, ("C0", "C1"), strict=True):
            rows = table[(table["scene"] == scene) & (table["stream"] == stream)].sort_values("N")
            ax.plot(rows["N"], relative_to(rows, "fps model"), "o-", color=colour,
                    label=f"{stream} model")  # fmt: skip
            if rows["fps paper"].notna().any():
                ax.plot(rows["N"], relative_to(rows, "fps paper"), "s--", color=colour,
                        alpha=0.6, label=f"{stream} paper")  # fmt: skip
        ax.axhline(1.0, color="0.8", linewidth=0.8, zorder=0)
        ax.set_title(scene)
        ax.set_xlabel("SIMD width N")
        ax.set_xticks(list(SIMD_WIDTHS))
    axes[0][0].set_ylabel(f"fps / fps at N = {FPS_REFERENCE_N}")
    legend_below(fig, axes[0][-1])
    fig.suptitle(f"{title}: each series relative to N = {FPS_REFERENCE_N}")
    return save_figure(fig, out, stem)


def legend_below(fig: Any, ax: Any, columns: int = 4) -> None:
    """One legend for the figure, below its panels (it covers no data)."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.0),
               ncol=columns, fontsize=7, frameon=False)  # fmt: skip


def trend_counts(
    table: pd.DataFrame, column: str, falling: bool = False
) -> tuple[int, int, int, int]:
    """(rows where `column` rises with N (falls, if `falling`), rows, cells where
    64x64 >= 32x32, cells)."""
    import itertools

    rows = [g.sort_values("N")[column].tolist() for _, g in table.groupby(["scene", "stream"])]
    sign = -1 if falling else 1
    rises = sum(all(sign * (b - a) >= 0 for a, b in itertools.pairwise(v)) for v in rows)
    cells = [
        dict(zip(g["stream"], g[column], strict=True)) for _, g in table.groupby(["scene", "N"])
    ]
    bigger = sum(c.get("64x64", 0) >= c.get("32x32", 0) for c in cells)
    return rises, len(rows), bigger, len(cells)
