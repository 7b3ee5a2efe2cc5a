"""`Block`, the base of every hardware block, and `Simulation`, which owns one model run.

A block is built in a fixed order, which the base class enforces:
parameters (its config, set by the subclass) -> ports (`in_port`, `out_port`) -> children
(blocks constructed with this block as parent) -> processes (`process`). A block never builds
its neighbour; a builder wires blocks together with `streamray_des.kernel.link.connect`.

Every block has a dotted `full_name` (``filter_engine.lane3``), a `stats` scope for its
counters, a `timeline` (cycles by cause, intervals when tracing) and `tracker`s for
request/response bookkeeping. `Simulation.run` runs to completion under a max-cycle guard and
then checks that every request was answered.
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Generator, Iterable
from functools import cached_property
from typing import Any

import pandas as pd
import simpy
from simpy.events import Event, Process

from streamray_des.kernel.clock import Clock
from streamray_des.kernel.guard import run_until_done
from streamray_des.kernel.link import InPort, Link, OutPort, RequestTracker, connect
from streamray_des.kernel.model_errors import WiringError
from streamray_des.kernel.stats import StatsRegistry, StatsScope
from streamray_des.kernel.trace import Timeline

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

_PHASE_PARAMETERS, _PHASE_PORTS, _PHASE_CHILDREN, _PHASE_PROCESSES = range(4)
_PHASE_TEXT = ("parameters", "ports", "children", "processes")


class Simulation:
    """One model run: the SimPy environment, the core clock, statistics and all blocks.

    clock: the core clock (time unit of the whole simulation is one of its cycles).
    trace: which blocks record intervals: False (none), True (all), or an iterable of
        fnmatch patterns on full block names (``["filter_engine.*", "dram"]``).
    """

    def __init__(
        self,
        clock: Clock | None = None,
        *,
        trace: bool | Iterable[str] = False,
        env: simpy.Environment | None = None,
    ) -> None:
        self.env = env if env is not None else simpy.Environment()
        self.clock = clock if clock is not None else Clock(500)
        self.stats = StatsRegistry(self.env)
        self.blocks: dict[str, Block] = {}
        self.links: list[Link] = []
        self.trackers: list[RequestTracker] = []
        self._trace_all = trace is True
        self._trace_patterns: tuple[str, ...] = () if isinstance(trace, bool) else tuple(trace)

    # -- naming and tracing
    @property
    def full_name(self) -> str:
        return ""

    @property
    def sim(self) -> Simulation:
        return self

    def tracing_for(self, block_name: str) -> bool:
        """Whether a block of this full name records intervals by default."""
        return self._trace_all or any(
            fnmatch.fnmatchcase(block_name, pattern) for pattern in self._trace_patterns
        )

    def block(self, full_name: str) -> Block:
        """The block of this full dotted name."""
        try:
            return self.blocks[full_name]
        except KeyError:
            raise KeyError(f"no block named {full_name!r}") from None

    # -- wiring
    def connect(
        self,
        src: OutPort,
        dst: InPort,
        *,
        latency_cycles: int,
        width_bytes_per_cycle: int | None = None,
        capacity: int | None = None,
        stats: bool = True,
    ) -> Link:
        """Join `src` to `dst` by a new link; its counts are exported as ``link.<src>-><dst>``."""
        link = connect(
            src,
            dst,
            latency_cycles=latency_cycles,
            width_bytes_per_cycle=width_bytes_per_cycle,
            capacity=capacity,
        )
        self.links.append(link)
        if stats:
            link.register_stats(self.stats.scope(f"link.{src.full_name}->{dst.full_name}"))
        if self.tracing_for(src.full_name) or self.tracing_for(dst.full_name):
            link.depth_history = [(0, 0)]
        return link

    # -- running
    def live_processes(self) -> list[str]:
        """Names (``block.process``) of block processes that have not finished."""
        return [
            f"{block.full_name}.{name}"
            for block in self.blocks.values()
            for name, process in block.processes.items()
            if process.is_alive
        ]

    def _describe(self) -> str:
        live = self.live_processes()
        shown = ", ".join(live[:8]) + (f" and {len(live) - 8} more" if len(live) > 8 else "")
        return f"processes still running: {shown}" if live else "no block process is running"

    def run(self, max_cycles: int, done: Event | None = None, *, check: bool = True) -> int:
        """Run until no events are left (or `done` fires), then `finish`; return the end cycle.

        Raises `CycleLimitError` past `max_cycles`, `DeadlockError` if `done` never fires,
        and (when `check`) `UnansweredRequestError` if a tracked request was never answered.
        """
        end = run_until_done(self.env, max_cycles, done, self._describe)
        self.finish(check=check)
        return end

    def finish(self, *, check: bool = True) -> None:
        """Close every block's open timeline state; then check all requests were answered."""
        for timeline in self.stats.timelines:
            timeline.close()
        if check:
            self.check_all_answered()

    def check_all_answered(self) -> None:
        """Raise `UnansweredRequestError` (naming block and message) for any open request."""
        for tracker in self.trackers:
            tracker.check_all_answered()

    # -- results
    def counters_frame(self) -> pd.DataFrame:
        """Every statistic: columns name, value, unit, description."""
        return self.stats.counters_frame()

    def intervals_frame(self) -> pd.DataFrame:
        """Every traced interval: columns block, start, end, state."""
        return self.stats.intervals_frame()

    def levels_frame(self) -> pd.DataFrame:
        """Queue depths of the traced links: columns signal (``link.<src>-><dst>.depth``),
        cycle, value (messages held + senders waiting, from that cycle on)."""
        rows = [
            (f"link.{link.src.full_name}->{link.dst.full_name}.depth", cycle, depth)
            for link in self.links
            if link.depth_history is not None and link.src is not None and link.dst is not None
            for cycle, depth in link.depth_history
        ]
        return pd.DataFrame(rows, columns=["signal", "cycle", "value"])

    def seconds(self, cycles: int | None = None) -> float:
        """`cycles` (default: the current cycle) in seconds of the core clock."""
        return self.clock.cycles_to_seconds(self.env.now if cycles is None else cycles)


class Block:
    """Base of every hardware block.

    parent: the enclosing block, or the `Simulation` for a top-level block.
    name: a Python identifier, unique among its siblings (dots join the hierarchy).
    tracing: record this block's intervals; None takes the simulation's `trace` setting.
    """

    def __init__(
        self, parent: Block | Simulation, name: str, *, tracing: bool | None = None
    ) -> None:
        if not isinstance(name, str) or not _NAME.match(name):
            raise WiringError(f"block name {name!r} must be a Python identifier (no dots)")
        self.name = name
        self.sim: Simulation = parent.sim
        self.env: simpy.Environment = self.sim.env
        self.parent: Block | None = parent if isinstance(parent, Block) else None
        self.full_name: str = f"{parent.full_name}.{name}" if self.parent is not None else name
        if self.full_name in self.sim.blocks:
            raise WiringError(f"two blocks are named '{self.full_name}'")
        if self.parent is not None:
            self.parent._adopt(self)
        self.sim.blocks[self.full_name] = self
        self.stats: StatsScope = self.sim.stats.scope(self.full_name)
        self._tracing = self.sim.tracing_for(self.full_name) if tracing is None else tracing
        self.children: dict[str, Block] = {}
        self.in_ports: dict[str, InPort] = {}
        self.out_ports: dict[str, OutPort] = {}
        self.processes: dict[str, Process] = {}
        self._phase = _PHASE_PARAMETERS

    # -- construction, in order
    def _advance(self, phase: int, what: str) -> None:
        if phase < self._phase:
            raise WiringError(
                f"block '{self.full_name}': {what} after its {_PHASE_TEXT[self._phase]}; "
                "build in the order parameters -> ports -> children -> processes"
            )
        self._phase = phase

    def _check_port_name(self, name: str) -> None:
        if not _NAME.match(name):
            raise WiringError(f"block '{self.full_name}': port name {name!r} is not an identifier")
        if name in self.in_ports or name in self.out_ports:
            raise WiringError(f"block '{self.full_name}' has two ports named '{name}'")

    def in_port(self, name: str, message_type: type | None = None) -> InPort:
        """Declare a receiving port (optionally typed: other messages are rejected at wiring)."""
        self._advance(_PHASE_PORTS, f"port '{name}' declared")
        self._check_port_name(name)
        port = InPort(self, name, message_type)
        self.in_ports[name] = port
        return port

    def out_port(self, name: str, message_type: type | None = None) -> OutPort:
        """Declare a sending port (optionally typed: sending anything else raises)."""
        self._advance(_PHASE_PORTS, f"port '{name}' declared")
        self._check_port_name(name)
        port = OutPort(self, name, message_type)
        self.out_ports[name] = port
        return port

    def _adopt(self, child: Block) -> None:
        self._advance(_PHASE_CHILDREN, f"child '{child.name}' built")
        self.children[child.name] = child

    def process(self, generator: Generator[Event, Any, Any], name: str | None = None) -> Process:
        """Start a SimPy process of this block (the last construction step)."""
        self._advance(_PHASE_PROCESSES, "process started")
        key = name if name is not None else getattr(generator, "__name__", "process")
        if key in self.processes:
            key = f"{key}{len(self.processes)}"
        process = self.env.process(generator)
        self.processes[key] = process
        return process

    # -- bookkeeping
    @cached_property
    def timeline(self) -> Timeline:
        """Cycles by cause (counters ``<block>.<cause>_cycles``) and traced intervals."""
        return Timeline(self.env, self.full_name, self.stats, enabled=self._tracing)

    @property
    def tracing(self) -> bool:
        """Whether this block records its intervals (counters are always kept)."""
        return self._tracing

    @tracing.setter
    def tracing(self, enabled: bool) -> None:
        self._tracing = enabled
        if "timeline" in self.__dict__:
            self.timeline.enabled = enabled

    def tracker(self, name: str = "requests") -> RequestTracker:
        """A request tracker checked by `Simulation.run`/`check_all_answered`."""
        tracker = RequestTracker(self.full_name, name)
        self.sim.trackers.append(tracker)
        return tracker

    @property
    def now(self) -> int:
        """The current cycle."""
        return int(self.env.now)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.full_name})"
