"""The paper's main grid: SIMD width N ∈ {8, 12, 16} × stream size {32², 64²} × scene, shared
by Table 4 (utilisation), Table 5 (fps at 500 MHz) and Table 8 (fps at 750 MHz)."""

from __future__ import annotations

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


def plot_fps(table: pd.DataFrame, out: Any, stem: str, title: str) -> Any:
    """fps against N per scene: the model (solid, with its 95% interval) and the paper
    (dashed), one line per stream size."""
    import matplotlib.pyplot as plt

    from experiments.output import save_figure

    scenes = list(dict.fromkeys(table["scene"]))
    fig, axes = plt.subplots(1, len(scenes), figsize=(4.2 * len(scenes), 3.4), squeeze=False)
    for ax, scene in zip(axes[0], scenes, strict=True):
        for stream, colour in zip(STREAM_SIZES, ("C0", "C1"), strict=True):
            rows = table[(table["scene"] == scene) & (table["stream"] == stream)].sort_values("N")
            ax.plot(rows["N"], rows["fps model"], "o-", color=colour, label=f"{stream} model")
            if rows["fps paper"].notna().any():
                ax.plot(rows["N"], rows["fps paper"], "s--", color=colour, alpha=0.6,
                        label=f"{stream} paper")  # fmt: skip
        ax.set_title(scene)
        ax.set_xlabel("SIMD width N")
        ax.set_xticks(list(SIMD_WIDTHS))
        ax.set_ylim(bottom=0)
    axes[0][0].set_ylabel("frames per second")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle(title)
    return save_figure(fig, out, stem)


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
