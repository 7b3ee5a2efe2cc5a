"""Timelines of a finished simulation: Gantt chart, stall breakdown, VCD and Perfetto trace.

Every exporter works from the kernel's frames, so it serves a live `Simulation` and a saved
run alike:
- intervals: DataFrame(block, start, end, state), cycles, ``end`` exclusive
  (`Simulation.intervals_frame()`);
- counters: DataFrame(name, value, ...) with ``<block>.<cause>_cycles`` rows
  (`Simulation.counters_frame()`);
- levels (optional): DataFrame(signal, cycle, value), a level's value from ``cycle`` until
  its next change: how many blocks of a group are busy (`busy_count_levels`, derived from
  the intervals) and every traced link's queue depth, messages held plus senders waiting
  (`Simulation.levels_frame`, recorded by the links of traced blocks).

A window is a half-open cycle range [start, end); intervals are clipped to it. Times stay
absolute cycles in every output, so the Gantt axis, the VCD and the Perfetto trace agree.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, cast

import numpy as np
import pandas as pd

from streamray_des.kernel.clock import Clock
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.trace import CAUSES, Cause

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: Every state a block can be in: busy, each stall cause, idle (the kernel's order).
STATES: tuple[str, ...] = tuple(cause.value for cause in CAUSES)
#: The stall causes alone (neither busy nor idle).
STALLS: tuple[str, ...] = tuple(s for s in STATES if s not in (Cause.BUSY, Cause.IDLE))

#: One fixed colour per state: the Okabe-Ito palette (safe for the common colour-vision
#: deficiencies), idle in light grey so that work and stalls stand out.
STATE_COLOURS: dict[str, str] = {
    Cause.BUSY.value: "#009E73",  # bluish green
    Cause.BANK_CONFLICT.value: "#D55E00",  # vermillion
    Cause.INTERCONNECT_CONFLICT.value: "#E69F00",  # orange
    Cause.DRAM_WAIT.value: "#0072B2",  # blue
    Cause.KERNEL_DEPENDENCY.value: "#CC79A7",  # reddish purple
    Cause.PARTITION.value: "#F0E442",  # yellow
    Cause.BUFFER_SWAP_WAIT.value: "#56B4E9",  # sky blue
    Cause.HOP_LATENCY.value: "#000000",  # black
    Cause.IDLE.value: "#DDDDDD",  # light grey
}

#: VCD integer code of each state (0 = idle, so an all-zero trace reads as "nothing to do").
STATE_CODES: dict[str, int] = {
    Cause.IDLE.value: 0,
    Cause.BUSY.value: 1,
    **{stall: 2 + index for index, stall in enumerate(STALLS)},
}

#: Width of a VCD ``state`` signal (bits): room for every code.
STATE_BITS = max(STATE_CODES.values()).bit_length()

#: Row groups of a core, top to bottom: control first, then the data path from the address
#: generators through the banks and muxes to the lanes, then the scratchpad; DRAM last.
BLOCK_GROUPS: tuple[str, ...] = (
    "stream_control",
    "kernel_control",
    "afu",
    "ray_buffer",
    "interconnect",
    "filter_engine",
    "scratchpad",
    "ray_buffer_dram_port",
    "scratchpad_dram_port",
    "dram",
)
_SHARED_GROUPS = frozenset({"dram"})
_CORE_PREFIX = re.compile(r"core(\d+)\.(.+)")
_DIGITS = re.compile(r"(\d+)")


# =============================================================================== windows
@dataclass(frozen=True)
class Window:
    """A half-open cycle range [start, end); ``end=None`` runs to the end of the data."""

    start: int = 0
    end: int | None = None

    def __post_init__(self) -> None:
        if self.start < 0:
            raise ValueError(f"window start must be >= 0 cycles, got {self.start}")
        if self.end is not None and self.end <= self.start:
            raise ValueError(f"window [{self.start}, {self.end}) is empty")

    def resolve(self, intervals: pd.DataFrame) -> tuple[int, int]:
        """(start, end) cycles, ``end`` defaulting to the last interval's end (at least start+1)."""
        if self.end is not None:
            return self.start, self.end
        last = int(intervals["end"].max()) if len(intervals) else 0
        return self.start, max(last, self.start + 1)

    def label(self, intervals: pd.DataFrame) -> str:
        start, end = self.resolve(intervals)
        return f"cycles [{start:,}, {end:,})"


def parse_window(text: str | None, source: str = "--window") -> Window:
    """``START:END`` (either side may be empty: ``:5000``, ``1000:``) as a `Window` of cycles."""
    if text is None or text.strip() in ("", ":"):
        return Window()
    parts = text.split(":")
    if len(parts) != 2:
        raise BadInputError(None, source, f"expected START:END in cycles, got {text!r}")
    try:
        start = int(parts[0]) if parts[0].strip() else 0
        end = int(parts[1]) if parts[1].strip() else None
    except ValueError:
        raise BadInputError(
            None, source, f"expected whole cycles START:END, got {text!r}"
        ) from None
    try:
        return Window(start, end)
    except ValueError as error:
        raise BadInputError(None, source, str(error)) from None


def clip_intervals(intervals: pd.DataFrame, window: Window | None = None) -> pd.DataFrame:
    """The intervals overlapping `window`, cut to it (empty pieces dropped), index reset."""
    if window is None or (window.start == 0 and window.end is None):
        return intervals.reset_index(drop=True)
    start, end = window.resolve(intervals)
    inside = intervals[(intervals["end"] > start) & (intervals["start"] < end)].copy()
    inside["start"] = inside["start"].clip(lower=start)
    inside["end"] = inside["end"].clip(upper=end)
    return inside.reset_index(drop=True)


def clip_levels(levels: pd.DataFrame, window: Window, end: int) -> pd.DataFrame:
    """Level changes inside [window.start, end), each signal's value at the start included."""
    start = window.start
    before = levels[levels["cycle"] <= start]
    at_start = before.sort_values("cycle", kind="stable").groupby("signal", sort=False).tail(1)
    at_start = at_start.assign(cycle=start)
    inside = levels[(levels["cycle"] > start) & (levels["cycle"] < end)]
    out = pd.concat([at_start, inside], ignore_index=True)
    return out.sort_values(["cycle"], kind="stable").reset_index(drop=True)


# =============================================================================== ordering
def block_sort_key(name: str) -> tuple[Any, ...]:
    """Display order of a block: by core, then `BLOCK_GROUPS`, then numeric lane/bank order.

    Shared blocks (DRAM) come after every core; names are compared with their numbers as
    numbers (``lane2`` before ``lane10``).
    """
    match = _CORE_PREFIX.fullmatch(name)
    local = match.group(2) if match else name
    group = local.split(".", 1)[0]
    core = int(match.group(1)) if match else (1 << 30 if group in _SHARED_GROUPS else -1)
    rank = BLOCK_GROUPS.index(group) if group in BLOCK_GROUPS else BLOCK_GROUPS.index("dram") - 0.5
    natural = tuple(int(part) if part.isdigit() else part for part in _DIGITS.split(local))
    return (core, rank, tuple((isinstance(p, str), p) for p in natural))


def ordered_blocks(names: Iterable[str]) -> list[str]:
    """Distinct block names in display order (`block_sort_key`)."""
    return sorted(set(names), key=block_sort_key)


def block_group(name: str) -> str:
    """``core0.filter_engine.lane3`` -> ``core0.filter_engine``; ``dram`` -> ``dram``."""
    match = _CORE_PREFIX.fullmatch(name)
    local = match.group(2) if match else name
    group = local.split(".", 1)[0]
    return f"core{match.group(1)}.{group}" if match else group


def active_blocks(intervals: pd.DataFrame) -> list[str]:
    """Blocks with at least one non-idle interval in `intervals`, in display order."""
    working = intervals[intervals["state"] != Cause.IDLE.value]
    return ordered_blocks(working["block"].unique())


# =============================================================================== sources
def busy_count_levels(intervals: pd.DataFrame, state: str = Cause.BUSY.value) -> pd.DataFrame:
    """How many blocks of each group (``core0.filter_engine``...) are in `state`, over time.

    Returns DataFrame(signal, cycle, value) with signal ``<group>.<state>_blocks``; only groups
    of more than one block (lanes, banks, muxes, AGUs, ports). A value holds until the next row.
    """
    rows = []
    groups = intervals["block"].map(block_group)
    for group, members in intervals.groupby(groups, sort=False):
        if members["block"].nunique() < 2:
            continue
        selected = members[members["state"] == state]
        starts = selected["start"].to_numpy(np.int64)
        ends = selected["end"].to_numpy(np.int64)
        cycles = np.concatenate([starts, ends, [int(members["start"].min())]])
        steps = np.concatenate([np.ones_like(starts), -np.ones_like(ends), [0]])
        order = np.argsort(cycles, kind="stable")
        cycles, steps = cycles[order], steps[order]
        unique, first = np.unique(cycles, return_index=True)
        totals = np.add.reduceat(steps, first)
        values = np.cumsum(totals)
        keep = np.concatenate([[True], values[1:] != values[:-1]])
        signal = f"{group}.{state}_blocks"
        rows.append(pd.DataFrame({"signal": signal, "cycle": unique[keep], "value": values[keep]}))
    if not rows:
        return pd.DataFrame({"signal": [], "cycle": [], "value": []}).astype(
            {"signal": object, "cycle": "int64", "value": "int64"}
        )
    return pd.concat(rows, ignore_index=True)


# =============================================================================== stall breakdown
def stall_breakdown(counters: pd.DataFrame, blocks: Iterable[str] | None = None) -> pd.DataFrame:
    """Cycles by state per block from the ``<block>.<cause>_cycles`` counters.

    Returns a DataFrame indexed by block (display order) with one column per state in
    `STATES` (busy, stalls, idle), in cycles. `blocks` restricts the rows.
    """
    pattern = re.compile(rf"(.+)\.({'|'.join(map(re.escape, STATES))})_cycles")
    table: dict[str, dict[str, float]] = {}
    for name, value in zip(counters["name"], counters["value"], strict=True):
        match = pattern.fullmatch(str(name))
        if match:
            table.setdefault(match.group(1), {})[match.group(2)] = float(value)
    wanted = set(blocks) if blocks is not None else None
    names = [b for b in ordered_blocks(table) if wanted is None or b in wanted]
    frame = pd.DataFrame([table[b] for b in names], index=pd.Index(names, name="block"))
    return frame.reindex(columns=list(STATES), fill_value=0.0).fillna(0.0)


def interval_breakdown(intervals: pd.DataFrame, window: Window | None = None) -> pd.DataFrame:
    """Cycles by state per block from the (clipped) intervals; same shape as `stall_breakdown`."""
    clipped = clip_intervals(intervals, window)
    lengths = clipped.assign(cycles=clipped["end"] - clipped["start"])
    table = lengths.pivot_table(
        index="block", columns="state", values="cycles", aggfunc="sum", fill_value=0
    )
    table = table.reindex(index=ordered_blocks(table.index), columns=list(STATES), fill_value=0)
    table.index.name = "block"
    table.columns.name = None
    return table.astype(float)


# =============================================================================== Gantt chart
#: Drawing order of the Gantt bars: idle under busy under the stalls, so that a stall shorter
#: than a pixel still shows when many cycles share one pixel column.
_DRAW_ORDER: tuple[str, ...] = (Cause.IDLE.value, Cause.BUSY.value, *STALLS)


def _legend_handles() -> list[Any]:
    """One patch per state (a row's unrecorded cycles are drawn idle: `with_idle_gaps`)."""
    from matplotlib.patches import Patch

    return [Patch(facecolor=STATE_COLOURS[s], label=s.replace("_", " ")) for s in STATES]


def _cycle_axis(ax: Any) -> None:
    from matplotlib.ticker import FuncFormatter

    ax.xaxis.set_major_formatter(FuncFormatter(lambda value, _pos: f"{value:,.0f}"))


def with_idle_gaps(intervals: pd.DataFrame, start: int, end: int) -> pd.DataFrame:
    """`intervals` with every block's uncovered cycles in [start, end) as ``idle`` intervals:
    a block that records only its busy spans (``Timeline.record``, e.g. the AGU lanes) then
    shows idle as the state-machine blocks do."""
    gaps = []
    for block, rows in intervals.groupby("block", sort=False):
        cursor = start
        for lo, hi in sorted(zip(rows["start"], rows["end"], strict=True)):
            if lo > cursor:
                gaps.append((block, cursor, int(lo), Cause.IDLE.value))
            cursor = max(cursor, int(hi))
        if cursor < end:
            gaps.append((block, cursor, end, Cause.IDLE.value))
    if not gaps:
        return intervals
    extra = pd.DataFrame(gaps, columns=["block", "start", "end", "state"])
    return pd.concat([intervals, extra], ignore_index=True)


def plot_gantt(
    intervals: pd.DataFrame,
    *,
    window: Window | None = None,
    blocks: Sequence[str] | None = None,
    hide_idle_blocks: bool = False,
    title: str | None = None,
) -> Figure:
    """A Gantt chart: one row per block (display order), each interval a bar coloured by state.

    `window` clips the intervals (default: the whole run); `blocks` picks the rows (default:
    every block with intervals); `hide_idle_blocks` drops rows idle throughout the window and
    says how many in the subtitle. The title names the window and its length in µs if known.
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    window = window or Window()
    start, end = window.resolve(intervals)
    clipped = clip_intervals(intervals, Window(start, end))
    rows = ordered_blocks(blocks if blocks is not None else intervals["block"].unique())
    hidden = 0
    if hide_idle_blocks:
        working = set(active_blocks(clipped))
        hidden = sum(1 for r in rows if r not in working)
        rows = [r for r in rows if r in working]
    row_of = {name: index for index, name in enumerate(rows)}
    shown = with_idle_gaps(clipped[clipped["block"].isin(row_of)], start, end)

    height = 1.2 + 0.2 * max(len(rows), 1)
    figure = Figure(figsize=(13, height), dpi=110, layout="constrained")
    ax = figure.add_subplot()
    y = shown["block"].map(row_of).to_numpy(float)
    x0 = shown["start"].to_numpy(float)
    x1 = shown["end"].to_numpy(float)
    states = shown["state"].to_numpy()
    for state in _DRAW_ORDER:
        mask = states == state
        if not mask.any():
            continue
        top, bottom = y[mask] - 0.4, y[mask] + 0.4
        verts = np.stack(
            [
                np.column_stack([x0[mask], top]),
                np.column_stack([x1[mask], top]),
                np.column_stack([x1[mask], bottom]),
                np.column_stack([x0[mask], bottom]),
            ],
            axis=1,
        )
        ax.add_collection(
            PolyCollection(
                cast(Any, verts),
                facecolors=STATE_COLOURS[state],
                edgecolors="none",
                linewidths=0,
                antialiaseds=False,
            ),
            autolim=False,
        )
    groups = [block_group(name) for name in rows]
    for index in range(1, len(rows)):
        if groups[index] != groups[index - 1]:
            ax.axhline(index - 0.5, color="#555555", linewidth=0.6)
    ax.set_xlim(start, end)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    ax.set_xlabel("core clock cycle")
    _cycle_axis(ax)
    ax.grid(axis="x", color="#BBBBBB", linewidth=0.4)
    ax.set_axisbelow(True)
    ax.legend(
        handles=_legend_handles(),
        loc="upper left",
        bbox_to_anchor=(1.005, 1.0),
        fontsize=8,
        frameon=False,
        title="state",
    )
    heading = title or "block timeline"
    subtitle = Window(start, end).label(intervals)
    if hidden:
        subtitle += f"; {hidden} block(s) idle throughout not shown"
    ax.set_title(f"{heading}\n{subtitle}", fontsize=10)
    return figure


def plot_stalls(
    breakdown: pd.DataFrame, *, include_idle: bool = False, title: str | None = None
) -> Figure:
    """Stacked horizontal bars of cycles by state per block (rows with nothing drawn dropped).

    `breakdown` is `stall_breakdown` or `interval_breakdown`; idle is left out unless
    `include_idle`, so that stalls are not dwarfed by idle time.
    """
    from matplotlib.figure import Figure

    states = [s for s in STATES if include_idle or s != Cause.IDLE.value]
    table = breakdown.reindex(columns=states, fill_value=0.0)
    table = table[table.sum(axis=1) > 0]
    height = 1.4 + 0.2 * max(len(table), 1)
    figure = Figure(figsize=(11, height), dpi=110, layout="constrained")
    ax = figure.add_subplot()
    y = np.arange(len(table))
    left = np.zeros(len(table))
    for state in states:
        values = table[state].to_numpy(float)
        if values.any():
            ax.barh(
                y,
                values,
                left=left,
                height=0.8,
                color=STATE_COLOURS[state],
                label=state.replace("_", " "),
            )
        left += values
    ax.set_yticks(y, list(table.index), fontsize=7)
    ax.set_ylim(len(table) - 0.5, -0.5)
    ax.set_xlabel("cycles")
    _cycle_axis(ax)
    ax.grid(axis="x", color="#BBBBBB", linewidth=0.4)
    ax.set_axisbelow(True)
    ax.legend(
        loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False, title="state"
    )
    note = "" if include_idle else " (idle not shown)"
    ax.set_title(f"{title or 'cycles by cause per block'}{note}", fontsize=10)
    return figure


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Write `figure` (format from the suffix, e.g. .png, .svg, .pdf); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path)
    return path


# =============================================================================== VCD
def vcd_timescale(clock: Clock) -> tuple[str, Fraction]:
    """(VCD timescale, VCD ticks per core cycle): the coarsest of 1 ns / 1 ps / 1 fs in which
    a cycle is a whole number of ticks (500 MHz: 1 ns, 2 ticks); else 1 fs, rounded."""
    period_ns = Fraction(1000) / Fraction(str(clock.freq_mhz))
    for unit, per_ns in (("1 ns", 1), ("1 ps", 1000), ("1 fs", 1_000_000)):
        ticks = period_ns * per_ns
        if ticks.denominator == 1:
            return unit, ticks
    return "1 fs", period_ns * 1_000_000


def _state_code_table() -> str:
    return ", ".join(f"{code} {state}" for state, code in STATE_CODES.items())


def write_vcd(
    file: str | Path | IO[str],
    intervals: pd.DataFrame,
    clock: Clock,
    *,
    levels: pd.DataFrame | None = None,
    window: Window | None = None,
    scope: str = "streamray",
) -> None:
    """A VCD file: per block a 4-bit ``state`` signal (codes in `STATE_CODES`, listed in the
    header comment; ``x`` where no interval covers the time), per level an integer signal
    (a real one if any value is fractional). Scopes follow the block names
    (``streamray.core0.afu.agu3.state``); level ``dram.outstanding`` is
    ``streamray.dram.outstanding``. Times are absolute core cycles scaled by `vcd_timescale`.
    """
    from vcd import VCDWriter

    window = window or Window()
    start, end = window.resolve(intervals)
    clipped = clip_intervals(intervals, Window(start, end))
    unit, ticks_per_cycle = vcd_timescale(clock)

    numerator, denominator = ticks_per_cycle.numerator, ticks_per_cycle.denominator

    def ticks(cycles: np.ndarray) -> np.ndarray:
        """Cycles as VCD ticks, exact when a cycle is whole ticks, else rounded half up."""
        return (2 * cycles * numerator + denominator) // (2 * denominator)

    def tick(cycle: int) -> int:
        return int(ticks(np.array([cycle], dtype=np.int64))[0])

    comment = (
        f"streamray-des block states, cycles [{start}, {end}); one core cycle = "
        f"{clock.period_ns:g} ns ({clock}) = {ticks_per_cycle} x {unit}. "
        f"state codes: {_state_code_table()}; x = not traced."
    )
    variables_spec: list[tuple[str, str, str, int]] = []  # (scope, name, var type, size)
    blocks = ordered_blocks(clipped["block"].unique())
    for block in blocks:
        variables_spec.append((f"{scope}.{block}", "state", "reg", STATE_BITS))
    block_var = {block: index for index, block in enumerate(blocks)}
    ordered = clipped.assign(var=clipped["block"].map(block_var)).sort_values(
        ["var", "start"], kind="stable"
    )
    var = ordered["var"].to_numpy(np.int64)
    first = ordered["start"].to_numpy(np.int64)
    last = ordered["end"].to_numpy(np.int64)
    code = ordered["state"].map(STATE_CODES).to_numpy(np.float64)
    same_block = np.concatenate([[False], var[1:] == var[:-1]])
    previous_end = np.concatenate([[0], last[:-1]])
    gap = same_block & (previous_end < first)  # no state recorded between two intervals
    final = np.concatenate([var[1:] != var[:-1], [True]]) if len(var) else np.zeros(0, bool)
    final &= last < end
    # each change: (cycle, order, variable, value); order 0 (an "x") sorts before order 1
    pieces = [
        (first, np.ones_like(first), var, code),
        (previous_end[gap], np.zeros(gap.sum(), np.int64), var[gap], np.full(gap.sum(), -1.0)),
        (last[final], np.zeros(final.sum(), np.int64), var[final], np.full(final.sum(), -1.0)),
    ]
    if levels is not None and len(levels):
        level_frame = clip_levels(levels, Window(start, end), end)
        for signal, rows in level_frame.groupby("signal", sort=False):
            values = rows["value"].to_numpy(np.float64)
            integral = bool(np.all(values == np.round(values)))
            path, _, leaf = f"{scope}.{signal}".rpartition(".")
            index = len(variables_spec)
            variables_spec.append(
                (path, leaf, "integer" if integral else "real", 32 if integral else 64)
            )
            cycles = rows["cycle"].to_numpy(np.int64)
            pieces.append((cycles, np.ones_like(cycles), np.full(len(cycles), index), values))
    cycle_all, order_all, var_all, value_all = (
        np.concatenate([piece[column] for piece in pieces]) for column in range(4)
    )
    sort = np.lexsort((order_all, cycle_all))
    change_ticks = ticks(cycle_all[sort]).tolist()
    change_vars = var_all[sort].tolist()
    change_values = value_all[sort].tolist()

    own = isinstance(file, str | Path)
    handle: IO[str] = open(file, "w") if isinstance(file, str | Path) else file  # noqa: SIM115
    try:
        with VCDWriter(
            handle,
            timescale=unit,
            comment=comment,
            init_timestamp=tick(start),
            version="streamray-des",
        ) as writer:
            variables = [
                writer.register_var(path, name, kind, size=size, init="x" if kind == "reg" else 0)
                for path, name, kind, size in variables_spec
            ]
            kinds = [kind for _path, _name, kind, _size in variables_spec]
            for timestamp, index, value in zip(
                change_ticks, change_vars, change_values, strict=True
            ):
                kind = kinds[index]
                if kind == "reg":
                    written: Any = "x" if value < 0 else int(value)
                else:
                    written = int(value) if kind == "integer" else value
                writer.change(variables[index], timestamp, written)
            writer.flush(tick(end))
    finally:
        if own:
            handle.close()


# =============================================================================== Perfetto
def _core_of(name: str) -> int | None:
    match = _CORE_PREFIX.fullmatch(name)
    return int(match.group(1)) if match else None


def _microseconds(cycles: np.ndarray, clock: Clock) -> list[float]:
    """Cycles as µs (cycles / MHz), correctly rounded for a clock whose MHz is a float."""
    return (cycles.astype(np.float64) / float(clock.freq_mhz)).tolist()


def perfetto_events(
    intervals: pd.DataFrame,
    clock: Clock,
    *,
    levels: pd.DataFrame | None = None,
    window: Window | None = None,
    include_idle: bool = False,
    name: str = "streamray",
) -> Iterator[dict[str, Any]]:
    """The trace events of `perfetto_trace`, one at a time (metadata first)."""
    window = window or Window()
    start, end = window.resolve(intervals)
    clipped = clip_intervals(intervals, Window(start, end))
    blocks = ordered_blocks(clipped["block"].unique())

    def pid_of(block: str) -> int:
        core = _core_of(block)
        return 1 if core is None else core + 2

    pids: dict[int, str] = {1: name}
    for block in blocks:
        core = _core_of(block)
        if core is not None:
            pids[core + 2] = f"core{core}"
    for pid, label in sorted(pids.items()):
        yield {"ph": "M", "name": "process_name", "pid": pid, "tid": 0, "args": {"name": label}}
        yield {
            "ph": "M",
            "name": "process_sort_index",
            "pid": pid,
            "tid": 0,
            "args": {"sort_index": pid},
        }
    tid_of: dict[str, int] = {}
    for index, block in enumerate(blocks, start=1):
        tid_of[block] = index
        match = _CORE_PREFIX.fullmatch(block)
        local = match.group(2) if match else block
        pid = pid_of(block)
        yield {"ph": "M", "name": "thread_name", "pid": pid, "tid": index, "args": {"name": local}}
        yield {
            "ph": "M",
            "name": "thread_sort_index",
            "pid": pid,
            "tid": index,
            "args": {"sort_index": index},
        }

    shown = clipped if include_idle else clipped[clipped["state"] != Cause.IDLE.value]
    starts = shown["start"].to_numpy(np.int64)
    ends = shown["end"].to_numpy(np.int64)
    ts = _microseconds(starts, clock)
    dur = _microseconds(ends - starts, clock)
    category = {state: "stall" for state in STALLS} | {"busy": "busy", "idle": "idle"}
    pid_by_block = {block: pid_of(block) for block in blocks}
    for block, state, first, last, t, d in zip(
        shown["block"].tolist(),
        shown["state"].tolist(),
        starts.tolist(),
        ends.tolist(),
        ts,
        dur,
        strict=True,
    ):
        yield {
            "name": state,
            "cat": category[state],
            "ph": "X",
            "ts": t,
            "dur": d,
            "pid": pid_by_block[block],
            "tid": tid_of[block],
            "args": {"start_cycle": first, "end_cycle": last},
        }
    if levels is not None and len(levels):
        clipped_levels = clip_levels(levels, Window(start, end), end)
        cycles = clipped_levels["cycle"].to_numpy(np.int64)
        for signal, t, value in zip(
            clipped_levels["signal"].tolist(),
            _microseconds(cycles, clock),
            clipped_levels["value"].tolist(),
            strict=True,
        ):
            yield {
                "name": signal,
                "cat": "level",
                "ph": "C",
                "ts": t,
                "pid": pid_of(str(signal)),
                "args": {"value": value},
            }


def _perfetto_header(
    intervals: pd.DataFrame, clock: Clock, window: Window | None
) -> dict[str, Any]:
    start, end = (window or Window()).resolve(intervals)
    return {
        "displayTimeUnit": "ns",
        "otherData": {
            "clock_mhz": float(clock.freq_mhz),
            "window_cycles": [start, end],
            "state_colours": STATE_COLOURS,
        },
    }


def perfetto_trace(
    intervals: pd.DataFrame,
    clock: Clock,
    *,
    levels: pd.DataFrame | None = None,
    window: Window | None = None,
    include_idle: bool = False,
    name: str = "streamray",
) -> dict[str, Any]:
    """A Chrome/Perfetto trace-event document ``{"traceEvents": [...]}``.

    One process per core (``core{c}``, pid c + 2; shared and single-core blocks in pid 1,
    named `name`), one thread per block (tid in display order, named by its local block name,
    sorted by `thread_sort_index`). Each interval is a complete event (``ph: "X"``) named by
    its state, category ``busy`` / ``stall`` / ``idle``, with ``ts``/``dur`` in µs
    (cycles / MHz) and the cycles in ``args``; idle intervals only if `include_idle`. Each
    level is a counter track (``ph: "C"``) in the process of its block.
    """
    events = perfetto_events(
        intervals, clock, levels=levels, window=window, include_idle=include_idle, name=name
    )
    return {"traceEvents": list(events), **_perfetto_header(intervals, clock, window)}


def write_perfetto(
    path: str | Path,
    intervals: pd.DataFrame,
    clock: Clock,
    *,
    levels: pd.DataFrame | None = None,
    window: Window | None = None,
    include_idle: bool = False,
    name: str = "streamray",
) -> Path:
    """Write `perfetto_trace` as compact JSON, event by event (a long run never sits in memory
    as one document); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    encode = json.JSONEncoder(separators=(",", ":")).encode
    header = encode(_perfetto_header(intervals, clock, window))
    events = perfetto_events(
        intervals, clock, levels=levels, window=window, include_idle=include_idle, name=name
    )
    with path.open("w") as handle:
        handle.write(header[:-1] + ',"traceEvents":[')
        for index, event in enumerate(events):
            if index:
                handle.write(",")
            handle.write(encode(event))
        handle.write("]}\n")
    return path


__all__ = [
    "BLOCK_GROUPS",
    "STALLS",
    "STATES",
    "STATE_CODES",
    "STATE_COLOURS",
    "Window",
    "active_blocks",
    "block_group",
    "block_sort_key",
    "busy_count_levels",
    "clip_intervals",
    "clip_levels",
    "interval_breakdown",
    "ordered_blocks",
    "parse_window",
    "perfetto_events",
    "perfetto_trace",
    "plot_gantt",
    "plot_stalls",
    "save_figure",
    "stall_breakdown",
    "vcd_timescale",
    "write_perfetto",
    "write_vcd",
]
