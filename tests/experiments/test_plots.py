"""The report's plots show the comparison: Table 5's fps series each relative to N = 12 (the
model's trend readable beside the paper's a hundred times larger), legends below the panels."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

import experiments.output as output
from experiments import table4_utilization
from experiments.grid import SIMD_WIDTHS, STREAM_SIZES, plot_fps


@pytest.fixture
def captured(monkeypatch) -> list[Any]:
    """The figures the plots save (kept open for inspection)."""
    figures: list[Any] = []

    def keep(fig: Any, out: Path, stem: str) -> Path:
        figures.append(fig)
        return out / f"{stem}.png"

    monkeypatch.setattr(output, "save_figure", keep)
    monkeypatch.setattr(table4_utilization, "save_figure", keep)
    return figures


def _grid(columns: dict[str, Any]) -> pd.DataFrame:
    rows = []
    for scene in ("conf", "kala"):
        for stream in STREAM_SIZES:
            for n in SIMD_WIDTHS:
                rows.append({"scene": scene, "stream": stream, "N": n,
                             **{k: f(n) for k, f in columns.items()}})  # fmt: skip
    return pd.DataFrame(rows)


def test_fps_series_are_each_relative_to_n_12(captured, tmp_path: Path) -> None:
    table = _grid({"fps model": lambda n: 0.1 + 0.01 * n, "fps paper": lambda n: 10.0 + n})
    plot_fps(table, tmp_path, "table5_fps", "500 MHz")
    (fig,) = captured
    for ax in fig.axes:
        for line in ax.get_lines():
            x, y = (np.asarray(v, float) for v in line.get_data())
            if len(x) == len(SIMD_WIDTHS):  # a series (not the reference line)
                assert y[list(x).index(12)] == pytest.approx(1.0)
                assert y.min() > 0.5 and y.max() < 1.5  # both scales in one readable range
        assert ax.get_legend() is None
    assert len(fig.legends) == 1


def test_table4_legend_sits_outside_the_panels(captured, tmp_path: Path) -> None:
    columns = {f"{x} {k} %": (lambda n: 30.0) for x in "TIS" for k in ("model", "paper", "oracle")}
    table4_utilization._plot(_grid(columns), tmp_path)
    (fig,) = captured
    assert all(ax.get_legend() is None for ax in fig.axes) and len(fig.legends) == 1
    legend = fig.legends[0]
    fig.canvas.draw()
    box = legend.get_window_extent()
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent())
