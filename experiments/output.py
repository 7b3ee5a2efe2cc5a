"""What an experiment returns and writes: tables (model | paper | difference) as CSV and
Markdown, plots as PNG, and notes on where and why the model disagrees with the paper."""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

PAPER_DIR = Path(__file__).resolve().parent / "paper"


def paper_table(name: str) -> pd.DataFrame:
    """One of the paper's tables (`experiments/paper/NAME.csv`, copied from the paper)."""
    return pd.read_csv(PAPER_DIR / f"{name}.csv")


def paper_lookup(table: pd.DataFrame, *keys: str) -> dict[tuple[Any, ...], dict[str, Any]]:
    """Rows of a paper table as dicts, keyed by the given columns' values."""
    return {
        tuple(row[k] for k in keys): {str(k): v for k, v in row.items()}
        for row in table.to_dict("records")
    }


@dataclass
class ExperimentResult:
    """One experiment's output: titled tables, figure files and notes (Markdown lines)."""

    name: str
    title: str
    tables: dict[str, pd.DataFrame] = field(default_factory=dict)
    figures: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0
    #: the figures the report's headline table shows: (figure, model, paper)
    headline: list[tuple[str, str, str]] = field(default_factory=list)

    def write(self, out: Path) -> list[Path]:
        """Each table as ``out/NAME[_TABLE].csv``; returns the paths."""
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for key, table in self.tables.items():
            stem = self.name if key == self.name else f"{self.name}_{key}"
            path = out / f"{stem}.csv"
            table.to_csv(path, index=False)
            paths.append(path)
        return paths

    def markdown(self, relative_to: Path | None = None) -> str:
        """The report section: title, tables, figures, notes."""
        lines = [f"## {self.title}", ""]
        for key, table in self.tables.items():
            if key != self.name:
                lines += [f"**{key.replace('_', ' ')}**", ""]
            lines += [markdown_table(table), ""]
        for path in self.figures:
            shown = path.relative_to(relative_to) if relative_to else path
            lines += [f"![{path.stem}]({shown.as_posix()})", ""]
        lines += [f"- {note}" for note in self.notes]
        lines += ["", f"*({self.seconds:.0f} s)*", ""]
        return "\n".join(lines)


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        return f"{value:,.3f}" if abs(value) < 100 else f"{value:,.1f}"
    return str(value)


def markdown_table(table: pd.DataFrame) -> str:
    """A GitHub pipe table (floats to 3 decimals below 100, 1 above; NaN as –)."""
    header = "| " + " | ".join(str(c) for c in table.columns) + " |"
    rule = "|" + "|".join("---" for _ in table.columns) + "|"
    rows = ["| " + " | ".join(_cell(v) for v in row) + " |" for row in table.itertuples(False)]
    return "\n".join([header, rule, *rows])


def ci_text(low: float | None, high: float | None, digits: int = 3) -> str:
    """``[low, high]`` or ``–`` when the interval is unknown."""
    if low is None or high is None or not (math.isfinite(low) and math.isfinite(high)):
        return "–"
    return f"[{low:.{digits}f}, {high:.{digits}f}]"


def save_figure(fig: Any, out: Path, stem: str) -> Path:
    """Write a matplotlib figure as ``out/STEM.png`` and close it."""
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.png"
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def experiment_main(
    run: Callable[[Any, Path], ExperimentResult], argv: Sequence[str] | None = None
) -> int:
    """The command line every experiment script shares:
    ``python -m experiments.NAME [--quick] [--out DIR] [--workers K]``; prints the tables."""
    import matplotlib

    matplotlib.use("Agg")
    from experiments.runner import Runner, settings_for

    doc = (sys.modules[run.__module__].__doc__ or "").strip().splitlines()
    parser = argparse.ArgumentParser(description=doc[0] if doc else None)
    parser.add_argument("--quick", action="store_true", help="small frame, few samples")
    parser.add_argument("--out", type=Path, default=Path("report"), help="output directory")
    parser.add_argument("--workers", type=int, default=2, help="measuring processes")
    args = parser.parse_args(argv)
    settings = settings_for(args.quick, args.workers, seed=0)
    runner = Runner(settings)
    try:
        start = time.perf_counter()
        result = run(runner, args.out)
        result.seconds = time.perf_counter() - start
    finally:
        runner.close()
    result.write(args.out)
    print(settings.describe())
    print(result.markdown(args.out))
    return 0
