"""Table 4's notes that say why the model misses the paper, on a hand-made table."""

from __future__ import annotations

import pandas as pd

from experiments.table4_utilization import _above_the_oracle, _errors, _stall_by_stall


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


def test_the_utilisation_stall_by_stall() -> None:
    # shading in two cells: oracle 98 / 96 (mean 97), no stall 80 / 70 (75), partition in
    # 70 / 64 (67), model 50 / 46 (48); no stall - model 30 and 24, outside the paper's 2-5
    parts = pd.DataFrame(
        [
            {"stage": "shading", "oracle": 98.0, "no stall": 80.0, "partition in": 70.0,
             "model": 50.0},
            {"stage": "shading", "oracle": 96.0, "no stall": 70.0, "partition in": 64.0,
             "model": 46.0},
        ]
    )  # fmt: skip
    assert _stall_by_stall(parts) == [
        "S, mean over the cells, stall by stall: workload oracle 97.0; this machine with no "
        "stall 75.0 (-22.0: phases on fewer rays than the step took in, step-wide groups); "
        "partition in 67.0 (-8.0; paper 1–2); operand stalls in, the model's figure 48.0 "
        "(-19.0)",
        "S: no stall − model 24.0 to 30.0 points (mean 27.0; paper 2–5 against its oracle "
        "system with no stalls), in the paper's band in 0 of 2 cells",
    ]
