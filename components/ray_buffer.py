"""The two banked ray buffers (double buffering): single-ported banks, capacity misses to DRAM.

Geometry (shared by the AFU and the interconnect, defined here once):
- **Slot -> bank:** ray slot ``i`` of a buffer lives in bank ``i mod B`` at row ``i // B``
  (`bank_of_slot`). A stream's ray ids are its buffer slots (stream-local, 0..n-1), so a
  sequential stream spreads over all banks.
- **Bank -> home lane:** bank ``b`` sits beside lane ``b mod N`` (`home_lane_of_bank`); with
  B = N (the paper's choice) bank ``b`` is lane ``b``'s own bank. B >= N is required (each AGU
  lane feeds at least one bank, Section 3).
- **Element -> lane:** element ``k`` of a SIMD group is processed by lane ``k mod N``.

Timing rules of one bank port: one access at a time, each occupying the port for
``buffer_access_cycles * ceil(bytes / bank_width_bytes)`` cycles (not pipelined), requests served
in arrival order; requests arriving in the same cycle are ordered by (step, group, lane). Two
same-cycle requests to one bank therefore finish ``buffer_access_cycles`` apart; to two banks,
together. Cycles in which a request waits for its busy bank are that bank's
``bank_conflict_cycles`` (`Cause.BANK_CONFLICT`).

Capacity rule: a buffer of ``buffer_kb`` KB holds ``buffer_kb * 1024 // record_bytes`` ray
records; slots ``0 .. resident_slots - 1`` are resident, and every access to a higher slot misses
to DRAM (a read fetches the element's bytes, a write goes to DRAM, a fill leaves the record in
DRAM). A stream whose working set is W records therefore hits ``min(1, resident_slots / W)`` of
uniformly spread accesses (`expected_hit_rate`): capacity against working set, no fitted
constant. Miss data returns through its bank's port (one access occupancy) before it leaves
for the interconnect.

`BankSchedule` holds the busy-until arithmetic; the block and the fast (transaction-level) path
both use it, so they agree by construction.
"""

from __future__ import annotations

import bisect
import heapq
from collections import deque
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

import simpy
from simpy.events import Event

from components.dram import DramRequest, DramResponse
from components.dram_engine import NEVER
from streamray_des.block import Block, Simulation
from streamray_des.link import InPort, Message, OutPort, message
from streamray_des.model_errors import ModelError
from streamray_des.params import Config, ConfigError, param
from streamray_des.trace import Cause
from workloads.ray_layout import RAY_RECORD_BYTES

#: Bytes of DRAM address space reserved for each buffer's ray records (64 MiB: 699,050 slots).
RAY_REGION_BYTES = 1 << 26
#: SimPy priority of end-of-cycle arbitration: after every normal event of the same cycle.
END_OF_CYCLE_PRIORITY = 2


# =============================================================================== geometry
def bank_of_slot(slot: int, banks: int) -> int:
    """Bank holding ray slot `slot` (slot mod B)."""
    return slot % banks


def row_of_slot(slot: int, banks: int) -> int:
    """Row of ray slot `slot` inside its bank (slot // B)."""
    return slot // banks


def home_lane_of_bank(bank: int, lanes: int) -> int:
    """Lane whose own bank `bank` is (bank mod N; needs B >= N)."""
    return bank % lanes


def lane_of_element(element: int, lanes: int) -> int:
    """Lane that processes element `element` of a SIMD group (k mod N)."""
    return element % lanes


def accesses_for(data_bytes: int, bank_width_bytes: int) -> int:
    """Bank accesses needed to move `data_bytes` through a port `bank_width_bytes` wide."""
    return max(1, -(-data_bytes // bank_width_bytes))


# =============================================================================== kernel helpers
def end_of_cycle(env: simpy.Environment) -> Event:
    """An event processed after every normal event of the current cycle (for arbitration).

    Blocks that arbitrate among same-cycle requests wait on it, so that every message arriving
    in this cycle (on any link, even of latency 0) is seen before the choice is made.
    """
    event = Event(env)
    event._ok = True
    event._value = None
    env.schedule(event, priority=END_OF_CYCLE_PRIORITY)  # type: ignore[arg-type]
    return event


def _interval_start(item: list[Any]) -> int:
    return int(item[0])


def _interval_end(item: list[Any]) -> int:
    return int(item[1])


class ReservationTimeline:
    """Busy intervals of one resource reserved ahead of time, recorded once they are past.

    `reserve` books [start, end) as busy; `waited` relabels the booked cycles a request spent
    waiting as `cause` (a conflict: the resource was busy with someone else). Intervals reach
    the block's `Timeline` (counters and, when tracing, intervals) when the cycle passes, with
    idle gaps between them recorded as `Cause.IDLE`.
    """

    __slots__ = ("_env", "_pending", "_recorded_until", "timeline")

    def __init__(self, block: Block) -> None:
        self.timeline = block.timeline
        self._env = block.env
        self._pending: list[list[Any]] = []  # [start, end, cause], sorted, disjoint
        self._recorded_until = 0

    def reserve(self, start: int, end: int) -> None:
        """Book [start, end) as busy; record it when `end` has passed."""
        pending = self._pending
        if pending and pending[-1][1] == start and pending[-1][2] is Cause.BUSY:
            pending[-1][1] = end  # continues the last booking
        elif not pending or pending[-1][0] <= start:
            pending.append([start, end, Cause.BUSY])
        else:
            bisect.insort(pending, [start, end, Cause.BUSY], key=_interval_start)
        self._env.timeout(end - int(self._env.now)).callbacks.append(self._flush)

    def waited(self, ready: int, start: int, cause: Cause) -> None:
        """A request ready at `ready` got the resource only at `start`: label [ready, start)."""
        if start <= ready:
            return
        pending = self._pending
        first = bisect.bisect_right(pending, ready, key=_interval_end)
        last = first
        replaced: list[list[Any]] = []

        def put(begin: int, end: int, state: Cause) -> None:
            if replaced and replaced[-1][1] == begin and replaced[-1][2] is state:
                replaced[-1][1] = end  # merge: the relabelled run stays one interval
            else:
                replaced.append([begin, end, state])

        while last < len(pending) and pending[last][0] < start:
            begin, end, state = pending[last]
            if state is cause:
                put(begin, end, state)
            else:
                if begin < ready:
                    put(begin, ready, state)
                put(max(begin, ready), min(end, start), cause)
                if end > start:
                    put(start, end, state)
            last += 1
        pending[first:last] = replaced

    def _flush(self, _event: Event | None = None) -> None:
        now = int(self._env.now)
        pending = self._pending
        count = 0
        for begin, end, state in pending:
            if end > now:
                break
            if begin > self._recorded_until:
                self.timeline.record(self._recorded_until, begin, Cause.IDLE)
            self.timeline.record(begin, end, state)
            self._recorded_until = end
            count += 1
        if count:
            del pending[:count]


class ArbitratedBlock(Block):
    """A block that collects every message arriving in a cycle and handles them in key order.

    Subclasses list their in-ports in `arbitrated_ports` and implement `handle(batch)`, where
    `batch` holds (key, message) pairs sorted by key; `key_of` gives a message's key. They may
    schedule internal work for a later cycle with `at(cycle, key, item)` (it joins that cycle's
    batch) and timed sends with `send_at(port, cycle, message)` (sent in order, waiting when the
    link is full). Every handled action lies at least one cycle ahead, so no same-cycle order
    between blocks matters.
    """

    arbitrated_ports: list[InPort]

    def start_arbitration(self) -> None:
        """Start the arbitration process (call in the processes phase)."""
        self._internal: list[tuple[int, Any, int, Any]] = []
        self._internal_seq = 0
        self._outboxes: dict[str, tuple[OutPort, deque[Any], list[Event | None]]] = {}
        self.process(self._arbitrate(), "arbitrate")

    key_of: Callable[[Any], Any]  # a message's arbitration key (subclass)
    handle: Callable[[list[tuple[Any, Any]]], None]  # one cycle's sorted batch (subclass)

    def at(self, cycle: int, key: Any, item: Any) -> None:
        """Add `item` (with sort `key`) to the batch of cycle `cycle` (> now)."""
        if cycle <= self.now:
            raise ModelError(f"{self.full_name}: internal work scheduled at {cycle} <= now")
        self._internal_seq += 1
        heapq.heappush(self._internal, (cycle, key, self._internal_seq, item))
        if self._wake is not None and not self._wake.triggered:
            self._wake.succeed()

    def send_at(self, port: OutPort, cycle: int, msg: Any) -> None:
        """Send `msg` on `port` at `cycle` (>= now), after the port's earlier messages."""
        delay = cycle - self.now
        if delay < 0:
            raise ModelError(f"{self.full_name}: send scheduled in the past ({cycle})")
        self.env.timeout(delay, msg).callbacks.append(lambda event: self._enqueue(port, event))

    def _enqueue(self, port: OutPort, event: Event) -> None:
        box = self._outboxes.get(port.name)
        if box is None:
            box = (port, deque(), [None])
            self._outboxes[port.name] = box
            self.process(self._sender(box), f"send_{port.name}")
        box[1].append(event._value)
        kick = box[2][0]
        if kick is not None and not kick.triggered:
            kick.succeed()

    def _sender(
        self, box: tuple[OutPort, deque[Any], list[Event | None]]
    ) -> Generator[Event, Any, None]:
        port, queue, kick = box
        while True:
            while not queue:
                event = Event(self.env)
                kick[0] = event
                yield event
            yield port.send(queue.popleft())

    def _arbitrate(self) -> Generator[Event, Any, None]:
        ports = [port for port in self.arbitrated_ports if port.connected]
        self._wake: Event | None = None
        env = self.env
        while True:
            waits: list[Event] = [port.arrival() for port in ports]
            if self._internal:
                waits.append(env.timeout(self._internal[0][0] - self.now))
            else:
                self._wake = Event(env)
                waits.append(self._wake)
            yield env.any_of(waits)
            self._wake = None
            yield end_of_cycle(env)
            now = self.now
            batch: list[tuple[Any, Any]] = []
            for port in ports:
                while port.pending:
                    msg = port.try_recv()
                    batch.append((self.key_of(msg), msg))
            internal = self._internal
            while internal and internal[0][0] <= now:
                _cycle, key, _seq, item = heapq.heappop(internal)
                batch.append((key, item))
            if batch:
                batch.sort(key=lambda pair: pair[0])
                self.handle(batch)


def count_probe(counts: dict[str, int], name: str) -> Callable[[], float]:
    """A probe function reading ``counts[name]`` at export time."""
    return lambda: counts[name]


class FastEngine:
    """The fast path's event loop: block logics without SimPy, batched exactly as the blocks.

    Each logic (registered with `add`) gets the hooks ``at``, ``emit``, ``emit_last`` and
    ``now_cycle``.
    Messages a logic emits on a routed port reach the destination logic ``latency`` cycles
    later; every (cycle, logic) batch is handled in key order, as `ArbitratedBlock` does.
    Unrouted emits are collected in `outputs[(logic name, port)]` as (cycle, message).

    Pending work is kept per cycle (a heap of cycles, each holding one arrival-ordered list per
    logic): batches run in (cycle, registration order), ties within a batch in arrival order,
    which is the order a heap of (cycle, rank, sequence) entries would give, at one list append
    per message.

    A route may be *eager* (`route`): its messages are handled by the destination at once, as
    a batch of their own at the delivery cycle (`now` and `rank` read the delivery cycle and
    the destination's rank meanwhile), not in the destination's batch of that cycle. That is
    the same only for a message whose handling commutes with everything else the destination
    handles from the cycle it is sent to its delivery; the route's caller says so.

    A batch's last act may hand a logic its next batch directly (`claim_next`): when a batch
    of that logic at that cycle would be the next to run, the engine moves on to it and the
    caller has the logic handle it at once, without a message or a wait in the heap (the same
    order by construction). A logic's ``emit_last`` is such an act on a function route whose
    target can ``take`` it (a `components.fast_dram.DramDoor`); an eager route may be its
    sender's last act too (`route`'s `last`).
    """

    def __init__(self) -> None:
        self.now = 0
        self.rank = -1  # the rank of the logic whose batch is being handled
        self._cycles: list[int] = []
        self._pending: dict[int, dict[int, list[tuple[Any, Any]]]] = {}
        self._logics: list[Any] = []
        self._lookahead: list[int] = []  # per rank: the logic's ``lookahead`` (cycles)
        self._routes_of: dict[str, dict[str, tuple[Any, int, bool]]] = {}
        self.outputs: dict[tuple[str, str], list[tuple[int, Any]]] = {}
        self.max_cycles = 10**9  # `run`'s guard
        self._eager = False  # an eager route's message is being handled

    def add(self, logic: Any, name: str) -> Any:
        """Register `logic` under `name`; returns it."""
        logic.fast_rank = len(self._logics)
        self._logics.append(logic)
        self._lookahead.append(getattr(logic, "lookahead", 0))
        logic.fast_name = name
        routes = self._routes_of.setdefault(name, {})
        push = self.push
        outputs = self.outputs

        def emit(port: str, cycle: int, msg: Any) -> None:
            target = routes.get(port)
            if target is None:
                outputs.setdefault((name, port), []).append((cycle, msg))
                return
            dst, latency, function = target
            if function:
                dst(cycle + latency, msg)
            else:
                push(cycle + latency, dst, msg)

        def emit_last(port: str, cycle: int, msg: Any) -> None:
            target = routes.get(port)
            if target is not None and target[2] and hasattr(target[0], "take"):
                target[0].take(cycle + target[1], msg)
            else:
                emit(port, cycle, msg)

        logic.at = lambda cycle, key, item: push(cycle, logic, item, key)
        logic.emit = emit
        logic.emit_last = emit_last
        logic.now_cycle = lambda: self.now
        return logic

    def route(
        self,
        src: str,
        port: str,
        dst: Any,
        latency_cycles: int = 1,
        eager: bool = False,
        last: bool = False,
    ) -> None:
        """Messages `src` emits on `port` reach logic `dst` after `latency_cycles` (`eager`:
        handled at once, as of then; `last`: also as the sender's last act, so the engine
        moves on to it; the class docstring says when that is the same)."""
        function = callable(dst) and not hasattr(dst, "handle")
        if eager:
            logic = dst
            dst, function = (lambda cycle, msg: self.handle_now(cycle, logic, msg, last)), True
        self._routes_of.setdefault(src, {})[port] = (dst, latency_cycles, function)

    def target(self, src: str, port: str) -> tuple[Any, int, bool]:
        """The route of `src`'s `port`: (destination, latency in cycles, is a function)."""
        return self._routes_of[src][port]

    def handle_now(self, cycle: int, logic: Any, msg: Any, last: bool = False) -> None:
        """`logic` handles `msg` now, as a batch of its own at `cycle` (an eager route); if
        it is the `last` act of the batch sending it, the engine moves on to it (nothing is
        restored, and its own last act may hand work on: `claim_next`; inside an eager
        route's handling it may not, and that handling restores the cycle and rank)."""
        if last:
            self.now, self.rank = cycle, logic.fast_rank
            logic.handle([(None, msg)])
            return
        now, rank, eager = self.now, self.rank, self._eager
        self.now, self.rank, self._eager = cycle, logic.fast_rank, True
        try:
            logic.handle([(None, msg)])
        finally:
            self.now, self.rank, self._eager = now, rank, eager

    def claim_next(self, cycle: int, logic: Any) -> bool:
        """Called as the last act of the batch being handled: if a batch of `logic` at
        `cycle` would be the next to run (nothing pending at an earlier cycle, nor at `cycle`
        for `logic`'s rank or a lower one), move on to it (`now` and `rank` read it) and
        return True: the caller then has `logic` handle it at once. False (nothing changed)
        otherwise, during an eager route's handling (its sender's batch outlives it) and past
        `run`'s guard (`run` reports it)."""
        if self._eager or cycle > self.max_cycles:
            return False
        cycles, pending = self._cycles, self._pending
        rank = logic.fast_rank
        while cycles:
            first = cycles[0]
            by_logic = pending[first]
            if by_logic:
                if cycle > first or (cycle == first and rank >= min(by_logic)):
                    return False
                break
            heapq.heappop(cycles)  # a handled cycle's empty entry (as `run` drops it)
            del pending[first]
        self.now, self.rank = cycle, rank
        return True

    def push(self, cycle: int, logic: Any, item: Any, key: Any = None) -> None:
        """Deliver `item` to `logic` in the batch of `cycle` (sort key: `key`, else its
        ``key_of(item)``, asked only if the batch holds more than one item: a logic's key of
        an item must not change while the item waits)."""
        by_logic = self._pending.get(cycle)
        if by_logic is None:  # a new cycle (most pushes)
            self._pending[cycle] = {logic.fast_rank: [(key, item)]}
            heapq.heappush(self._cycles, cycle)
            return
        entries = by_logic.get(logic.fast_rank)
        if entries is None:
            by_logic[logic.fast_rank] = [(key, item)]
        else:
            entries.append((key, item))

    def horizon(self) -> int:
        """The earliest cycle anything still pending can make reach the logic asking (`NEVER`
        if none): min over pending batches of their cycle + their logic's ``lookahead``, the
        cycles (at least 0) from handling a batch to the earliest arrival it can cause there.
        With every lookahead 0 it is the earliest cycle with a batch still to run, the current
        cycle included. One pass over the heap's cycles, in its order (the first is the
        earliest, so a later cycle past the answer so far costs one comparison; a few cycles
        are pending at a time, so this beats pruning the heap's subtrees)."""
        pending, lookahead = self._pending, self._lookahead
        best = NEVER
        for cycle in self._cycles:
            if cycle < best:
                for rank in pending[cycle]:  # only the current cycle's dict can be empty
                    if cycle + lookahead[rank] < best:
                        best = cycle + lookahead[rank]
        return best

    def run(self, max_cycles: int = 10**9) -> int:
        """Process every batch in cycle order; returns the last cycle handled."""
        cycles = self._cycles
        pending = self._pending
        logics = self._logics
        self.max_cycles = max_cycles
        while cycles:
            cycle = cycles[0]
            by_logic = pending[cycle]
            if not by_logic:
                heapq.heappop(cycles)
                del pending[cycle]
                continue
            if cycle > max_cycles:
                raise ModelError(f"fast path still busy at the guard of {max_cycles} cycles")
            self.now = cycle
            rank = self.rank = min(by_logic)
            batch = by_logic.pop(rank)
            logic = logics[rank]
            if len(batch) > 1:
                key_of = logic.key_of
                batch = [(key_of(item) if key is None else key, item) for key, item in batch]
                batch.sort(key=_batch_key)
            logic.handle(batch)
        return self.now


def _batch_key(pair: tuple[Any, Any]) -> Any:
    return pair[0]


# =============================================================================== messages
Kind = Literal["read", "write", "fill"]
_KIND_ORDER = {"read": 0, "write": 1, "fill": 2}


@message
class BankRequest(Message):
    """One element's access to a ray buffer: read (to a lane), write (scatter) or fill.

    `via_bank` (simple interconnect) routes the element through lane's own bank with an
    explicit bank-to-bank copy: a read is read at its bank, written to `via_bank`, read there;
    a write is written to `via_bank`, read there, written to its bank. `group_tag` and
    `group_size` let the buffer acknowledge a whole write/fill group with one `GroupAck`.
    """

    tag: int
    step: int
    group: int
    lane: int  # destination lane (reads) or source lane (writes)
    buffer: int  # 0 or 1
    slot: int  # ray slot in the buffer (= stream-local ray id)
    kind: str = "read"
    data_bytes: int = 32
    via_bank: int = -1
    group_tag: int = -1
    group_size: int = 1
    size_bytes: int = 8  # one address on the wire (writes carry data_bytes; set by sender)

    def __str__(self) -> str:
        return f"{self.kind}(b{self.buffer}:{self.slot},s{self.step}g{self.group}l{self.lane})"


@message
class BankData(Message):
    """Read data leaving bank `bank` for lane `lane` (through the interconnect)."""

    tag: int
    step: int
    group: int
    lane: int
    ray_id: int
    bank: int
    data_bytes: int = 32
    size_bytes: int = 32
    bank_wait_cycles: int = 0  # cycles the element waited for busy banks (copies included)
    dram_wait_cycles: int = 0  # cycles it waited for DRAM (a capacity miss)


@message
class GroupAck(Message):
    """Every element of the write/fill group `tag` has completed."""

    tag: int


def request_key(msg: BankRequest) -> tuple[int, int, int, int, int]:
    """Arbitration order of same-cycle requests: (step, group, lane, kind, tag)."""
    return (msg.step, msg.group, msg.lane, _KIND_ORDER.get(msg.kind, 3), msg.tag)


# =============================================================================== config
def _bank_range(value: int) -> str | None:
    return None if 1 <= value <= 64 else "must be 1..64 banks (Table 2 sweeps 8..64)"


@dataclass(frozen=True)
class RayBufferConfig(Config):
    """Two ray buffers of `banks` single-ported banks each (field names follow CoreConfig)."""

    simd_width: int = param(12, "lanes", "CoreConfig.simd_width: N = 12 (Section 4.2)", min=1)
    buffer_kb: int = param(
        512, "KB per buffer", "Section 3: best hit rate/area for 64x64 streams", min=1
    )
    banks: int = param(
        12, "banks per buffer", "Section 3: N single-ported banks", check=_bank_range
    )
    buffer_access_cycles: int = param(2, "cycles", "Table 2: 2-cycle ray-buffer access", min=1)
    record_bytes: int = param(
        RAY_RECORD_BYTES,
        "bytes per ray record",
        "workloads.ray_layout's record: the fields the kernels read, padded to 16 B; "
        "4096 such rays fit 512 KB (5461 slots) but not 256 KB (2730)",
        min=16,
    )
    bank_width_bytes: int = param(
        32,
        "bytes per access",
        "paper silent; one 256-bit port word = a LaneOperand (the fields one kernel reads)",
        min=4,
    )
    ray_region_base: int = param(
        0x1000_0000,
        "byte address",
        "ray records' DRAM home, above any scene's node/triangle regions (kala: ~140 MB)",
        min=0,
    )

    def validate(self) -> None:
        if self.banks < self.simd_width:
            raise ConfigError(
                None,
                "banks",
                f"{self.banks} < simd_width {self.simd_width}: each AGU lane "
                "feeds at least one bank (Section 3)",
            )
        if self.record_bytes % 16:
            raise ConfigError(None, "record_bytes", "must be a multiple of 16 bytes")

    @property
    def resident_slots(self) -> int:
        """Ray records one buffer holds: buffer_kb * 1024 // record_bytes."""
        return self.buffer_kb * 1024 // self.record_bytes

    def occupancy_cycles(self, data_bytes: int) -> int:
        """Cycles one access of `data_bytes` holds its bank port."""
        return self.buffer_access_cycles * accesses_for(data_bytes, self.bank_width_bytes)

    def record_address(self, buffer: int, slot: int) -> int:
        """DRAM byte address of a slot's ray record (each buffer has its own region)."""
        return self.ray_region_base + buffer * RAY_REGION_BYTES + slot * self.record_bytes


def expected_hit_rate(config: RayBufferConfig, working_set_records: int) -> float:
    """Hit rate of uniformly spread accesses to a working set of that many ray records."""
    if working_set_records <= 0:
        return 1.0
    return min(1.0, config.resident_slots / working_set_records)


# =============================================================================== schedule
class BankSchedule:
    """Busy-until state of every bank port of both buffers (the timing rule, shared)."""

    __slots__ = ("_occupancy", "_resident", "config", "free_at")

    def __init__(self, config: RayBufferConfig) -> None:
        self.config = config
        self.free_at = [[0] * config.banks for _ in range(2)]
        self._occupancy: dict[int, int] = {}  # data bytes -> port cycles (memoised)
        self._resident = config.resident_slots

    def reserve(self, buffer: int, bank: int, ready: int, data_bytes: int) -> tuple[int, int]:
        """Book bank `bank` of `buffer` for an access ready at `ready`: (start, end) cycles."""
        occupancy = self._occupancy.get(data_bytes)
        if occupancy is None:
            occupancy = self._occupancy[data_bytes] = self.config.occupancy_cycles(data_bytes)
        free = self.free_at[buffer]
        start = max(ready, free[bank])
        end = start + occupancy
        free[bank] = end
        return start, end

    def resident(self, slot: int) -> bool:
        """Whether `slot` is held in the buffer (else it lives in DRAM only)."""
        return slot < self._resident


class _Flight:
    """An element access in progress inside the buffer (the stage it has reached)."""

    __slots__ = ("bank_wait", "dram_issued", "dram_wait", "request", "stage")

    def __init__(self, request: BankRequest, stage: str) -> None:
        self.request = request
        self.stage = stage  # "first", "copy_in", "copy_out", "last", "dram"
        self.bank_wait = 0  # cycles waited for busy banks so far
        self.dram_wait = 0  # cycles waited for DRAM so far
        self.dram_issued = 0


@dataclass(frozen=True)
class DramTag:
    """Tag of a buffer's DRAM request: a unique number plus the element flight it serves."""

    number: int
    flight: _Flight = field(compare=False)

    def __str__(self) -> str:
        return f"rb{self.number}"


class RayBufferLogic:
    """What the ray buffer does with each request, stage by stage (shared by both paths).

    Hooks a host provides: ``at(cycle, key, item)`` (an internal event joining that cycle's
    batch), ``emit(port, cycle, message)`` (a timed send: ``bank_out{b}``, ``acks``,
    ``dram_req``), ``on_access(buffer, bank, ready, start, end, write)`` and ``now``.
    Counts (plain ints) live in `counts`.
    """

    config: RayBufferConfig
    schedule: BankSchedule

    def _init_logic(self, config: RayBufferConfig) -> None:
        self.config = config
        self.schedule = BankSchedule(config)
        self.counts = dict.fromkeys(
            (
                "hits",
                "misses",
                "bank_accesses",
                "bank_copies",
                "dram_reads",
                "dram_writes",
                "conflict_wait_cycles",
            ),
            0,
        )
        self._group_left: dict[int, int] = {}
        self._dram_serial = 0

    at: Callable[[int, Any, Any], None]  # hook: internal work for a later cycle's batch

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        raise NotImplementedError

    def on_access(
        self, buffer: int, bank: int, ready: int, start: int, end: int, write: bool
    ) -> None:
        """Account one bank access (stats and timelines); the fast path ignores it."""

    def on_accept(self, request: BankRequest) -> None:
        """A request entered the buffer (the block tracks it until it is answered)."""

    def on_answer(self, request: BankRequest) -> None:
        """A request is complete (its data sent or its write done)."""

    def on_dram(self, tag: DramTag, issued: bool) -> None:
        """A DRAM request was issued (True) or answered (False)."""

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, DramResponse):
            return request_key(msg.tag.flight.request)
        return request_key(msg)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        for _key, item in batch:
            if isinstance(item, BankRequest):
                self._accept(item, now)
            elif isinstance(item, DramResponse):
                self.on_dram(item.tag, False)
                self._dram_done(item.tag.flight, now)
            else:
                self._stage_done(item, now)

    def now_cycle(self) -> int:
        raise NotImplementedError

    # stages
    def _accept(self, request: BankRequest, now: int) -> None:
        if request.buffer not in (0, 1) or request.slot < 0 or request.kind not in _KIND_ORDER:
            raise ModelError(f"ray buffer: bad request {request}")
        self.on_accept(request)
        flight = _Flight(request, "first")
        resident = self.schedule.resident(request.slot)
        self.counts["hits" if resident else "misses"] += 1
        if request.kind == "fill":
            if resident:
                self._dram(flight, is_write=False, now=now)
            else:
                self._finish(request, now + 1)  # the record stays in DRAM: nothing to move
            return
        if request.kind == "write" and request.via_bank >= 0:
            flight.stage = "copy_in"
            self._access(flight, request.via_bank, now, write=True)
            return
        if not resident:
            self._dram(flight, is_write=request.kind == "write", now=now)
            return
        self._access(
            flight,
            bank_of_slot(request.slot, self.config.banks),
            now,
            write=request.kind == "write",
        )

    def _final(self, flight: _Flight) -> bool:
        """Whether the access about to be booked is the element's last one."""
        request = flight.request
        if request.kind == "fill":
            return True
        if request.kind == "read":
            return request.via_bank < 0 or flight.stage == "copy_out"
        return request.via_bank < 0 or flight.stage == "last"

    def _access(self, flight: _Flight, bank: int, ready: int, *, write: bool) -> None:
        request = flight.request
        start, end = self.schedule.reserve(request.buffer, bank, ready, request.data_bytes)
        self.counts["bank_accesses"] += 1
        self.counts["conflict_wait_cycles"] += start - ready
        flight.bank_wait += start - ready
        self.on_access(request.buffer, bank, ready, start, end, write)
        if not self._final(flight):
            self.at(end, request_key(request), (flight, bank))
        elif request.kind == "read":
            self._deliver(flight, bank, end)
        else:
            self._finish(request, end)

    def _stage_done(self, item: tuple[_Flight, int], now: int) -> None:
        """A non-final access (or a copy step) has finished at `now`: book the next one."""
        flight, _bank = item
        request = flight.request
        if request.kind == "read":
            if flight.stage in ("first", "dram"):
                self.counts["bank_copies"] += 1
                flight.stage = "copy_in"
                self._access(flight, request.via_bank, now, write=True)
            else:  # copy_in done: read it back out of the lane's own bank
                flight.stage = "copy_out"
                self._access(flight, request.via_bank, now, write=False)
        else:  # write through the lane's own bank: copy_in -> copy_out -> last
            if flight.stage == "copy_in":
                flight.stage = "copy_out"
                self._access(flight, request.via_bank, now, write=False)
            else:
                self.counts["bank_copies"] += 1
                flight.stage = "last"
                if self.schedule.resident(request.slot):
                    target = bank_of_slot(request.slot, self.config.banks)
                    self._access(flight, target, now, write=True)
                else:
                    self._dram(flight, is_write=True, now=now)

    def _deliver(self, flight: _Flight, bank: int, cycle: int) -> None:
        request = flight.request
        self.on_answer(request)
        data = BankData(
            request.tag,
            request.step,
            request.group,
            request.lane,
            request.slot,
            bank,
            request.data_bytes,
            request.data_bytes,
            flight.bank_wait,
            flight.dram_wait,
        )
        self.emit(f"bank_out{bank}", cycle, data)

    def _finish(self, request: BankRequest, cycle: int) -> None:
        self.on_answer(request)
        if request.group_tag < 0:
            return
        left = self._group_left.get(request.group_tag, request.group_size) - 1
        if left:
            self._group_left[request.group_tag] = left
        else:
            self._group_left.pop(request.group_tag, None)
            self.emit("acks", cycle, GroupAck(request.group_tag))

    def _dram(self, flight: _Flight, *, is_write: bool, now: int) -> None:
        request = flight.request
        self._dram_serial += 1
        tag = DramTag(self._dram_serial, flight)
        self.on_dram(tag, True)
        flight.stage = "dram" if flight.stage == "first" else flight.stage
        flight.dram_issued = now
        self.counts["dram_writes" if is_write else "dram_reads"] += 1
        address = self.config.record_address(request.buffer, request.slot)
        self.emit("dram_req", now, DramRequest(address, is_write, request.data_bytes, tag, "rb"))

    def _dram_done(self, flight: _Flight, now: int) -> None:
        request = flight.request
        flight.dram_wait += now - flight.dram_issued
        bank = bank_of_slot(request.slot, self.config.banks)
        if request.kind == "write":
            self._finish(request, now + 1)
        else:  # a fill writes the record into its bank; a read miss returns through the port
            self._access(flight, bank, now, write=request.kind == "fill")


class BankPort(Block):
    """One single-ported bank: its busy/conflict timeline and access counters."""

    def __init__(self, parent: Block, name: str) -> None:
        super().__init__(parent, name)
        self.reads = self.stats.counter("reads", "accesses", "read accesses served")
        self.writes = self.stats.counter("writes", "accesses", "write accesses served")
        self.waits = self.stats.counter(
            "wait_cycles", "request-cycles", "cycles requests waited for this busy bank"
        )
        self.reservations = ReservationTimeline(self)


#: The block's activity counts: name -> (unit, description) (both modes; the fast
#: path's counters take theirs from here too).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "hits": ("accesses", "element accesses to resident slots"),
    "misses": ("accesses", "element accesses missing to DRAM (beyond capacity)"),
    "bank_accesses": ("accesses", "bank port accesses (energy activity)"),
    "bank_copies": ("copies", "explicit bank-to-bank copies (simple interconnect)"),
    "dram_reads": ("requests", "DRAM reads issued (misses and fills)"),
    "dram_writes": ("requests", "DRAM writes issued (write misses)"),
    "conflict_wait_cycles": ("request-cycles", "cycles requests waited for busy banks"),
}


class RayBuffer(RayBufferLogic, ArbitratedBlock):
    """Both ray buffers: 2 x B bank ports, capacity misses to DRAM, copies for `simple`.

    Ports: `requests` (BankRequest, from the AFU or interconnect; several links may feed it),
    `bank_out{b}` (BankData read from bank b of either buffer, to the interconnect), `acks`
    (GroupAck for write/fill groups), `dram_req`/`dram_resp` (DramRequest/DramResponse).
    Energy activity: ``bank_accesses`` (every read or write access of a bank port).
    """

    def __init__(self, parent: Block | Simulation, name: str, config: RayBufferConfig) -> None:
        super().__init__(parent, name)
        self._init_logic(config)
        self.requests = self.in_port("requests", BankRequest)
        self.dram_resp = self.in_port("dram_resp", DramResponse)
        self.out = {
            f"bank_out{b}": self.out_port(f"bank_out{b}", BankData) for b in range(config.banks)
        }
        self.out["acks"] = self.acks = self.out_port("acks", GroupAck)
        self.out["dram_req"] = self.dram_req = self.out_port("dram_req", DramRequest)
        self.bank_out = [self.out[f"bank_out{b}"] for b in range(config.banks)]
        stats = self.stats
        for name_, (unit, text) in COUNT_DOCS.items():
            stats.probe(name_, unit, text, count_probe(self.counts, name_))
        stats.probe("hit_rate", "fraction", "hits / (hits + misses)", self.hit_rate)
        self.pending = self.tracker("accesses")
        self.dram_pending = self.tracker("dram")
        self.ports = [
            [BankPort(self, f"buf{buffer}_bank{b}") for b in range(config.banks)]
            for buffer in range(2)
        ]
        self.arbitrated_ports = [self.requests, self.dram_resp]
        self.start_arbitration()

    def hit_rate(self) -> float:
        """Fraction of element accesses that hit a resident slot (1.0 before any access)."""
        total = self.counts["hits"] + self.counts["misses"]
        return 1.0 if total == 0 else self.counts["hits"] / total

    def now_cycle(self) -> int:
        return self.now

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        self.send_at(self.out[port], cycle, msg)

    def on_access(
        self, buffer: int, bank: int, ready: int, start: int, end: int, write: bool
    ) -> None:
        port = self.ports[buffer][bank]
        port.reservations.reserve(start, end)
        if start > ready:
            port.reservations.waited(ready, start, Cause.BANK_CONFLICT)
            port.waits.value += start - ready
        (port.writes if write else port.reads).value += 1

    def on_accept(self, request: BankRequest) -> None:
        self.pending.register(request)

    def on_answer(self, request: BankRequest) -> None:
        self.pending.answer(request.tag)

    def on_dram(self, tag: DramTag, issued: bool) -> None:
        if issued:
            self.dram_pending.register(tag, tag=tag.number)
        else:
            self.dram_pending.answer(tag.number)


class FastRayBuffer(RayBufferLogic):
    """The ray buffer's logic for the fast path (hooks supplied by a `FastEngine`)."""

    def __init__(self, config: RayBufferConfig) -> None:
        self._init_logic(config)


# =============================================================================== fast path
def bank_conflict_cycles(
    slots: Iterable[int], config: RayBufferConfig, data_bytes: int = 32, ready: int = 0
) -> tuple[list[int], int]:
    """Fast path: finish cycles of one group's same-cycle resident reads, and its wait cycles.

    The elements, in (lane) order, all reach the bank ports at `ready`; each bank serves its
    requests back to back (`BankSchedule`). Returns (end cycle per element, summed wait).
    """
    schedule = BankSchedule(config)
    ends: list[int] = []
    waited = 0
    for slot in slots:
        start, end = schedule.reserve(0, bank_of_slot(slot, config.banks), ready, data_bytes)
        waited += start - ready
        ends.append(end)
    return ends, waited


__all__ = [
    "END_OF_CYCLE_PRIORITY",
    "ArbitratedBlock",
    "BankData",
    "BankPort",
    "BankRequest",
    "BankSchedule",
    "FastEngine",
    "FastRayBuffer",
    "GroupAck",
    "RayBuffer",
    "RayBufferConfig",
    "RayBufferLogic",
    "ReservationTimeline",
    "accesses_for",
    "bank_conflict_cycles",
    "bank_of_slot",
    "count_probe",
    "end_of_cycle",
    "expected_hit_rate",
    "home_lane_of_bank",
    "lane_of_element",
    "request_key",
    "row_of_slot",
]
