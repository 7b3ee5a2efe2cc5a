"""The Gantt shows a block's uncovered cycles as idle: the AGU lanes record only their busy
spans, and their rows must read like every other row's."""

from __future__ import annotations

import pandas as pd

from streamray_des.analysis.timeline import with_idle_gaps


def test_uncovered_cycles_become_idle_within_the_window() -> None:
    intervals = pd.DataFrame(
        [("afu.agu0", 2, 5, "busy"), ("afu.agu0", 7, 8, "busy"), ("kernel_control", 0, 10, "busy")],
        columns=["block", "start", "end", "state"],
    )
    filled = with_idle_gaps(intervals, 0, 10)
    agu = filled[filled.block == "afu.agu0"].sort_values("start")
    assert agu[["start", "end", "state"]].values.tolist() == [
        [0, 2, "idle"], [2, 5, "busy"], [5, 7, "idle"], [7, 8, "busy"], [8, 10, "idle"],
    ]  # fmt: skip
    assert len(filled[filled.block == "kernel_control"]) == 1  # a covered row is unchanged
    covered = (agu["end"] - agu["start"]).sum()
    assert covered == 10
