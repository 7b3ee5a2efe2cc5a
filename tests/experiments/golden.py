"""The golden figures of a small deterministic `reproduce` run (Tables 6 and 7 on the test
suite's tiny cornell frame), kept in ``data/golden_reproduce.json``.

Regenerate after a deliberate change to the model, and read what moved:

    .venv/bin/python -m tests.experiments.golden

It runs the same reproduce, prints every figure that changed (old -> new) and rewrites the
file; commit it with the change that moved the figures, saying why.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd

GOLDEN = Path(__file__).parent / "data" / "golden_reproduce.json"
TABLES = ["6", "7"]
STEMS = ["table6_op_mix", "table7_address_separation"]


def figures(out: Path) -> dict[str, list[dict[str, Any]]]:
    """The reproduce run's tables in `out`, as {stem: rows} (NaN as None)."""
    found = {}
    for stem in STEMS:
        frame = pd.read_csv(out / f"{stem}.csv")
        found[stem] = [
            {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in row.items()}
            for row in json.loads(frame.to_json(orient="records", double_precision=15))
        ]
    return found


def changes(old: dict[str, Any], new: dict[str, Any], rel: float = 1e-9) -> list[str]:
    """Every figure that differs (numbers beyond `rel`), as "table row column: old -> new"."""
    lines = []
    for stem in sorted(set(old) | set(new)):
        a, b = old.get(stem, []), new.get(stem, [])
        if len(a) != len(b):
            lines.append(f"{stem}: {len(a)} rows -> {len(b)}")
            continue
        for index, (row_a, row_b) in enumerate(zip(a, b, strict=True)):
            for column in sorted(set(row_a) | set(row_b)):
                x, y = row_a.get(column), row_b.get(column)
                same = x == y or (
                    isinstance(x, int | float) and isinstance(y, int | float)
                    and math.isclose(x, y, rel_tol=rel, abs_tol=1e-12)
                )  # fmt: skip
                if not same:
                    lines.append(f"{stem} row {index} {column!r}: {x} -> {y}")
    return lines


def main() -> int:
    from dataclasses import replace

    from experiments.report import reproduce
    from tests.experiments.test_experiments import TINY

    with tempfile.TemporaryDirectory() as directory:
        reproduce(replace(TINY), Path(directory), TABLES, progress=False)
        new = figures(Path(directory))
    old = json.loads(GOLDEN.read_text())["tables"] if GOLDEN.is_file() else {}
    moved = changes(old, new)
    print("\n".join(moved) if moved else "no figure changed", file=sys.stderr)
    document = {
        "about": "tests/experiments/golden.py: streamray reproduce, tables 6 and 7, on the "
        "suite's TINY settings (cornell 32x32 at 2 spp, 2 streams, seed 0)",
        "tables": new,
    }
    GOLDEN.write_text(json.dumps(document, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
