"""Busy/stall intervals per block, each tagged with a cause; recording is switchable per block.

A `Timeline` always adds each interval's length to a per-cause counter
(``<block>.<cause>_cycles``, e.g. ``ray_buffer.bank3.bank_conflict_cycles``), and keeps the
interval itself only when tracing is enabled for its block. The kept intervals feed the
timeline plots and VCD/Perfetto exports. Nothing here prints.

Two ways to use it:
- transaction level: ``timeline.record(start, end, Cause.BUSY)`` once the span is known;
- state machine: ``timeline.enter(Cause.DRAM_WAIT)`` at the current cycle closes the
  previous state's interval and opens a new one; ``timeline.close()`` ends the last one.
"""

from __future__ import annotations

from enum import StrEnum
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import simpy

    from streamray_des.kernel.stats import Counter, StatsScope


class Cause(StrEnum):
    """What a block spends a cycle on: useful work or a named kind of stall."""

    BUSY = "busy"
    BANK_CONFLICT = "bank_conflict"
    INTERCONNECT_CONFLICT = "interconnect_conflict"
    DRAM_WAIT = "dram_wait"
    KERNEL_DEPENDENCY = "kernel_dependency"
    PARTITION = "partition"
    BUFFER_SWAP_WAIT = "buffer_swap_wait"
    HOP_LATENCY = "hop_latency"
    IDLE = "idle"


_CAUSE_TEXT = {
    Cause.BUSY: "doing useful work",
    Cause.BANK_CONFLICT: "stalled on a ray-buffer bank conflict",
    Cause.INTERCONNECT_CONFLICT: "stalled on an interconnect (mux) conflict",
    Cause.DRAM_WAIT: "stalled waiting for DRAM",
    Cause.KERNEL_DEPENDENCY: "stalled on a kernel data dependency or phase barrier",
    Cause.PARTITION: "partitioning a group into active and inactive rays",
    Cause.BUFFER_SWAP_WAIT: "stalled waiting for the ray-buffer swap",
    Cause.HOP_LATENCY: (
        "stalled on an operand that waited at no bank or mux slot: its path's latency (mux "
        "hops, links, AGU and bank time) outlasted the issue slots before it"
    ),
    Cause.IDLE: "idle, with no work",
}

#: Every cause, in declaration order (for stable tables).
CAUSES: tuple[Cause, ...] = tuple(Cause)


class Timeline:
    """Cycles by cause for one block (always) and its intervals (only while `enabled`)."""

    __slots__ = (
        "_counters",
        "_env",
        "_state",
        "_state_start",
        "block_name",
        "enabled",
        "intervals",
    )

    def __init__(
        self, env: simpy.Environment, block_name: str, stats: StatsScope, enabled: bool = False
    ) -> None:
        self._env = env
        self.block_name = block_name
        self.enabled = enabled
        self.intervals: list[tuple[int, int, Cause]] = []
        self._counters: dict[Cause, Counter] = {
            cause: stats.counter(f"{cause.value}_cycles", "cycles", f"cycles {_CAUSE_TEXT[cause]}")
            for cause in CAUSES
        }
        self._state: Cause | None = None
        self._state_start = 0
        stats.registry._add_timeline(self)

    def record(self, start: int, end: int, cause: Cause) -> None:
        """Account the span [start, end) cycles to `cause`; keep it if tracing is enabled.

        A span that continues the previous one in the same state extends it.
        """
        length = end - start
        if length < 0:
            raise ValueError(f"{self.block_name}: interval ends before it starts ({start}, {end})")
        if length == 0:
            return
        self._counters[cause].value += length
        if self.enabled:
            intervals = self.intervals
            if intervals and intervals[-1][1] == start and intervals[-1][2] is cause:
                intervals[-1] = (intervals[-1][0], end, cause)  # extend: same state continues
            else:
                intervals.append((start, end, cause))

    def enter(self, cause: Cause) -> None:
        """Switch the block to state `cause` at the current cycle (closing the previous state)."""
        now = int(self._env.now)
        if self._state is not None:
            if self._state is cause:
                return
            self.record(self._state_start, now, self._state)
        self._state = cause
        self._state_start = now

    def close(self) -> None:
        """End the current state at the current cycle (call once at the end of simulation)."""
        if self._state is not None:
            self.record(self._state_start, int(self._env.now), self._state)
            self._state = None

    @property
    def state(self) -> Cause | None:
        """The state opened by the last `enter`, or None."""
        return self._state

    def cycles(self, cause: Cause) -> int:
        """Cycles accounted to `cause` so far (closed intervals only)."""
        return int(self._counters[cause].value)
