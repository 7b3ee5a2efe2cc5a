"""The report's cycle account: groups, shares and changes, hand-worked."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from experiments.cycle_account import (
    GROUPS,
    change,
    change_text,
    group_cycles,
    mean_change,
    mean_shares,
    ratio_without,
    shares,
    shares_text,
)
from streamray_des.kernel.trace import Cause


def estimate(busy: float, **stalls: float) -> SimpleNamespace:
    return SimpleNamespace(busy_cycles=busy, stall_cycles=stalls)


def test_every_cause_falls_in_one_group() -> None:
    one_each = estimate(1.0, **{c.value: 1.0 for c in Cause if c is not Cause.BUSY})
    cycles = group_cycles(one_each)
    assert tuple(cycles) == GROUPS
    assert sum(cycles.values()) == len(Cause)  # nothing lost or counted twice
    # operand waits: bank, mux, DRAM, buffer swap and the path's latency
    assert cycles == {"busy": 1, "drains": 1, "partition": 1, "operand": 5, "idle": 1}


def test_shares_and_changes_by_hand() -> None:
    before = estimate(400, kernel_dependency=300, partition=100, bank_conflict=150, hop_latency=50)
    after = estimate(300, kernel_dependency=330, partition=90, bank_conflict=40)
    assert shares(before) == {
        "busy": 0.4, "drains": 0.3, "partition": 0.1, "operand": 0.2, "idle": 0.0
    }  # fmt: skip
    moved = change(before, after)
    assert moved == pytest.approx(
        {"busy": -0.1, "drains": 0.03, "partition": -0.01, "operand": -0.16, "idle": 0.0}
    )
    # the groups' changes sum to the total change: 760 / 1000 - 1
    assert sum(moved.values()) == pytest.approx(-0.24)
    assert change_text(moved) == "busy -10.0%, drains +3.0%, partition -1.0%, operand -16.0%"
    assert shares_text(shares(before)) == "busy 40.0%, drains 30.0%, partition 10.0%, operand 20.0%"
    both = mean_shares([before, estimate(100, idle=100)])
    assert both == pytest.approx(
        {"busy": 0.45, "drains": 0.15, "partition": 0.05, "operand": 0.1, "idle": 0.25}
    )
    assert mean_change([(before, after), (after, after)]) == pytest.approx(
        {g: v / 2 for g, v in moved.items()}
    )


def test_the_ratio_without_the_drains_by_hand() -> None:
    """Before: 400 busy + 300 drains + 100 partition + 200 operand = 1000; after: 300 + 330 +
    90 + 40 = 760. With the drains out of both: 700 / 430 = 1.628 (with them: 1000 / 760 =
    1.316); with the operand waits out instead: 800 / 720."""
    before = estimate(400, kernel_dependency=300, partition=100, bank_conflict=150, hop_latency=50)
    after = estimate(300, kernel_dependency=330, partition=90, bank_conflict=40)
    assert ratio_without(before, after) == pytest.approx(700 / 430)
    assert ratio_without(before, after, "operand") == pytest.approx(800 / 720)
    assert math.isnan(ratio_without(before, estimate(0, kernel_dependency=5)))
    with pytest.raises(AssertionError):
        ratio_without(before, after, "drain")
