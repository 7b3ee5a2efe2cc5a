"""Where a point's core-cycles go: the numbers behind the report's "why the model misses the
paper" notes.

A frame estimate's core-cycles are its busy cycles plus every stall cause's
(`streamray_des.kernel.trace.Cause`). They are grouped as Table 4's paper metric groups them
(`streamray_des.analysis.results.NOT_OPERAND_CAUSES`): ``busy`` (issued work), ``drains``
(`kernel_dependency`: phase drains, barriers and the stream-control round trip),
``partition``, ``idle``, and ``operand`` (every other cause: bank, mux and DRAM waits and the
path's latency). Shares and changes are fractions of a point's (or the earlier point's)
core-cycles; the figures are the estimates' frame totals, not paired per stream.
"""

from __future__ import annotations

import math
from typing import Any

from streamray_des.analysis.results import NOT_OPERAND_CAUSES
from streamray_des.kernel.trace import Cause

#: The groups, in the order the notes give them.
GROUPS: tuple[str, ...] = ("busy", "drains", "partition", "operand", "idle")
_GROUP_OF_CAUSE: dict[str, str] = {
    Cause.BUSY.value: "busy",
    Cause.KERNEL_DEPENDENCY.value: "drains",
    Cause.PARTITION.value: "partition",
    Cause.IDLE.value: "idle",
}
assert set(_GROUP_OF_CAUSE) == NOT_OPERAND_CAUSES  # the rest are operand waits


def group_cycles(estimate: Any) -> dict[str, float]:
    """The estimate's core-cycles by group (`GROUPS`)."""
    out = dict.fromkeys(GROUPS, 0.0)
    out["busy"] = float(estimate.busy_cycles)
    for cause, cycles in estimate.stall_cycles.items():
        out[_GROUP_OF_CAUSE.get(cause, "operand")] += float(cycles)
    return out


def shares(estimate: Any) -> dict[str, float]:
    """Each group's fraction of the estimate's core-cycles."""
    cycles = group_cycles(estimate)
    total = sum(cycles.values())
    return {g: v / total if total else 0.0 for g, v in cycles.items()}


def change(before: Any, after: Any) -> dict[str, float]:
    """Each group's change from `before` to `after`, as a fraction of `before`'s core-cycles
    (the values sum to the total change)."""
    old, new = group_cycles(before), group_cycles(after)
    total = sum(old.values())
    return {g: (new[g] - old[g]) / total if total else 0.0 for g in GROUPS}


def ratio_without(before: Any, after: Any, group: str = "drains") -> float:
    """`before`'s core-cycles over `after`'s with `group` taken out of both: the speedup
    (fps ratio, relative performance) the two points would show if that group's cycles were
    gone and every other group stayed as measured (first order: removing drains would also
    change how the rest overlap)."""
    assert group in GROUPS, group
    old, new = group_cycles(before), group_cycles(after)
    kept_old = sum(v for g, v in old.items() if g != group)
    kept_new = sum(v for g, v in new.items() if g != group)
    return kept_old / kept_new if kept_new else math.nan


def mean_change(pairs: list[tuple[Any, Any]]) -> dict[str, float]:
    """`change` averaged over (before, after) pairs (one per scene or grid cell)."""
    each = [change(before, after) for before, after in pairs]
    return {g: sum(c[g] for c in each) / len(each) for g in GROUPS}


def mean_shares(estimates: list[Any]) -> dict[str, float]:
    """`shares` averaged over `estimates` (one per scene)."""
    each = [shares(e) for e in estimates]
    return {g: sum(s[g] for s in each) / len(each) for g in GROUPS}


def pct(value: float) -> str:
    """A fraction as a signed percentage, one decimal."""
    return f"{100 * value:+.1f}%"


def change_text(delta: dict[str, float]) -> str:
    """``busy -12.3%, drains +4.0%, ...`` for the groups that moved by 0.05% or more."""
    moved = [f"{g} {pct(v)}" for g, v in delta.items() if abs(v) >= 0.0005]
    return ", ".join(moved) or "no group moved"


def shares_text(share: dict[str, float]) -> str:
    """``busy 40.1%, drains 35.0%, ...`` (every group but idle, and idle if above 0.05%)."""
    return ", ".join(f"{g} {100 * v:.1f}%" for g, v in share.items() if g != "idle" or v >= 0.0005)


__all__ = [
    "GROUPS",
    "change",
    "change_text",
    "group_cycles",
    "mean_change",
    "mean_shares",
    "pct",
    "ratio_without",
    "shares",
    "shares_text",
]
