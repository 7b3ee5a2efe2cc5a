"""Table 4's notes that say why the model misses the paper, on a hand-made table."""

from __future__ import annotations

import pandas as pd

from experiments.table4_utilization import _above_the_oracle, _errors


def table() -> pd.DataFrame:
    rows = []
    for n, (t_model, t_oracle, t_paper) in zip((8, 12), ((30, 50, 60), (20, 45, 40)), strict=True):
        row: dict[str, object] = {"scene": "conf", "N": n, "stream": "64x64"}
        for letter, (model, oracle, paper) in {
            "T": (t_model, t_oracle, t_paper), "I": (20, 30, 25), "S": (50, 98, 96)
        }.items():  # fmt: skip
            row.update({
                f"{letter} model %": model, f"{letter} oracle %": oracle,
                f"{letter} paper %": paper, f"{letter} model−paper": model - paper,
            })  # fmt: skip
        rows.append(row)
    return pd.DataFrame(rows)


def test_the_oracle_bounds_the_cells_the_paper_is_above() -> None:
    # T: paper 60 above the oracle 50 at N = 8 only; I and S: never above
    assert _above_the_oracle(table()) == [
        "T: the paper's figure is above the model's no-stall oracle in 1 of 2 cells (by 10.0 "
        "to 10.0 points): the traced workload's rays per step, not the machine, keep the "
        "model below the paper there"
    ]


def test_the_errors_beside_the_oracles_own() -> None:
    # model - paper: T -30, -20; I -5, -5; S -46, -46: mean 25.33; oracle - paper: T -10,
    # +5; I +5, +5; S +2, +2: mean 4.83
    first = _errors(table())[0]
    assert first == (
        "mean absolute cell error against the paper: 25.3 points over 6 cells (target: at "
        "most 10); the no-stall oracle's own: 4.8 points"
    )
