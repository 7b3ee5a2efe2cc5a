"""The paper's main grid: SIMD width N ∈ {8, 12, 16} × stream size {32², 64²} × scene, shared
by Table 4 (utilisation), Table 5 (fps at 500 MHz) and Table 8 (fps at 750 MHz)."""

from __future__ import annotations

from typing import Any

from experiments.runner import Point, Runner, point
from streamray_des.frame_estimate import FrameEstimate

SIMD_WIDTHS: tuple[int, ...] = (8, 12, 16)
STREAM_SIZES: tuple[str, ...] = ("32x32", "64x64")
STAGE_LETTERS: dict[str, str] = {"traversal": "T", "intersection": "I", "shading": "S"}


def grid_points(scenes: tuple[str, ...], *extra: str) -> dict[tuple[str, int, str], Point]:
    """{(scene, N, stream): point} over the grid, with `extra` overrides on every point."""
    return {
        (scene, n, stream): point(scene, n, stream, *extra)
        for stream in STREAM_SIZES
        for n in SIMD_WIDTHS
        for scene in scenes
    }


def run_grid(
    runner: Runner, *extra: str
) -> dict[tuple[str, int, str], tuple[Point, FrameEstimate]]:
    """The grid's estimates, keyed as `grid_points`."""
    points = grid_points(runner.settings.scenes, *extra)
    estimates = runner.run(list(points.values()))
    return {key: (p, estimates[p]) for key, p in points.items()}


def paper_lookup(table: Any, *keys: str) -> dict[tuple[Any, ...], dict[str, Any]]:
    """Rows of a paper table keyed by the given columns."""
    return {tuple(row[k] for k in keys): dict(row) for row in table.to_dict("records")}
