"""The two banked ray buffers (double buffering): single-ported banks, capacity misses to DRAM.

Geometry (shared by the AFU and the interconnect, defined here once):
- **Slot -> bank:** ray slot ``i`` of a buffer lives in bank ``i mod B`` at row ``i // B``
  (`bank_of_slot`). A stream's ray ids are its buffer slots (stream-local, 0..n-1), so a
  sequential stream spreads over all banks.
- **Record block -> bank** (`RayBufferConfig.record_layout`, the rule `bank_of_block`):
  ``one_bank`` (default), the whole record in bank ``i mod B``, so an access of ``k`` bank
  widths is one access holding the port ``k`` times as long; ``across_banks``, block ``j``
  (bytes ``j * bank_width_bytes`` onwards) in bank ``(i + j) mod B``, so it is ``k``
  accesses of one block each on adjacent banks (`record_blocks`, `block_bytes`), each
  requested, copied (`via_lane`) and routed on its own. A fill writes the whole record, one
  access per block.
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

The port rule is `book_bank_port`, written once: the block books through `BankSchedule`, and
the fast path's compiled pricing (`components.fast_pricing`) calls the same function on the
same calendar array. The record-layout rule `bank_of_block` is written once too: the AFU, the
buffer, the interconnect and the compiled pricing call it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numba import njit

from components.dram import DramRequest, DramResponse
from streamray_des.kernel.arbitration import ArbitratedBlock, ReservationTimeline
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.fast_engine import count_probe
from streamray_des.kernel.link import Message, message
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.params import Config, ConfigError, param
from streamray_des.kernel.trace import Cause
from workloads.ray_layout import RAY_RECORD_BYTES

#: Bytes of DRAM address space reserved for each buffer's ray records (64 MiB: 699,050 slots).
RAY_REGION_BYTES = 1 << 26


# =============================================================================== geometry
#: `RayBufferConfig.record_layout` values, by code (the code is what compiled rules take).
RECORD_LAYOUTS = ("one_bank", "across_banks")
ONE_BANK, ACROSS_BANKS = 0, 1


def layout_code(record_layout: str) -> int:
    """The code of a `RayBufferConfig.record_layout` value (`ONE_BANK`, `ACROSS_BANKS`)."""
    return RECORD_LAYOUTS.index(record_layout)


@njit(cache=True, inline="always")
def bank_of_block(slot: int, block: int, banks: int, layout: int) -> int:
    """The record-layout rule, the one definition both fidelities call: the bank holding
    block `block` (bytes ``block * bank_width_bytes`` onwards) of the ray record in slot
    `slot` of a buffer of `banks` banks.

    ``ONE_BANK``: the whole record lives in bank ``slot mod B`` (every block there).
    ``ACROSS_BANKS``: block ``j`` lives in bank ``(slot + j) mod B``, so a read of more than
    one bank width of a record reads adjacent banks, one access on each. Block 0 is in bank
    ``slot mod B`` under both layouts.
    """
    if layout == ACROSS_BANKS:
        return (slot + block) % banks
    return slot % banks


@njit(cache=True, inline="always")
def record_blocks(data_bytes: int, bank_width_bytes: int, layout: int) -> int:
    """Bank accesses one element's access of `data_bytes` of its record makes: ``ONE_BANK``,
    one (holding the port ``ceil(bytes / width)`` times the access cycles); ``ACROSS_BANKS``,
    one per bank width (``ceil(bytes / width)``, blocks 0, 1, ... on adjacent banks)."""
    if layout == ACROSS_BANKS:
        return max(1, -(-data_bytes // bank_width_bytes))
    return 1


@njit(cache=True, inline="always")
def block_bytes(data_bytes: int, bank_width_bytes: int, layout: int, block: int) -> int:
    """Bytes block `block` of an element's access of `data_bytes` moves through its bank's
    port (``ONE_BANK``: all of them in its one access; ``ACROSS_BANKS``: one bank width, the
    last block the remainder)."""
    if layout == ACROSS_BANKS:
        return min(bank_width_bytes, data_bytes - block * bank_width_bytes)
    return data_bytes


_bank_of_block = python_of(bank_of_block)
_record_blocks = python_of(record_blocks)
_block_bytes = python_of(block_bytes)


def bank_of_slot(slot: int, banks: int) -> int:
    """Bank holding block 0 of ray slot `slot` (slot mod B, under either layout:
    `bank_of_block`)."""
    return int(_bank_of_block(slot, 0, banks, ONE_BANK))


def home_lane_of_bank(bank: int, lanes: int) -> int:
    """Lane whose own bank `bank` is (bank mod N; needs B >= N)."""
    return bank % lanes


def lane_of_element(element: int, lanes: int) -> int:
    """Lane that processes element `element` of a SIMD group (k mod N)."""
    return element % lanes


#: `copy_reach` of a pair that never needs a bank copy (any lane reaches any bank directly).
NO_COPY_REACH = 1 << 30


def copy_reach(interconnect: str, stream_assembly: str) -> int:
    """How many interconnect hops an operand or result may travel between a bank and a lane
    before the AFU moves it through the lane's own bank instead (`via_lane`).

    ``simple`` (1:1 lane-bank wiring): 0, every other bank's data is copied (Section 3:
    "explicit bank-to-bank copies have to be performed before the data can be used").
    ``neighbours`` with ``stream_assembly = "aligned"``: 1, the AFU assembles each step's
    operands into the lane's own bank unless they sit in it or a neighbour's (Section 3: "each
    of the AGUs fetch data to one bank"; neighbours "transmit data in a single cycle to either
    of the left or right neighbors"). Otherwise (``full``; ``neighbours`` in place): no copy.
    """
    if interconnect == "simple":
        return 0
    if interconnect == "neighbours" and stream_assembly == "aligned":
        return 1
    return NO_COPY_REACH


@njit(cache=True, inline="always")
def via_lane(bank_lane: int, lane: int, reach: int) -> int:
    """The stream-assembly rule, the one definition both fidelities call: the lane whose own
    bank a transfer between the bank at `bank_lane` and `lane` is copied through (`lane`,
    when the two are more than `reach` hops apart, `copy_reach`), or -1 (no copy: the
    interconnect carries it directly)."""
    if abs(bank_lane - lane) > reach:
        return lane
    return -1


def accesses_for(data_bytes: int, bank_width_bytes: int) -> int:
    """Bank accesses needed to move `data_bytes` through a port `bank_width_bytes` wide."""
    return max(1, -(-data_bytes // bank_width_bytes))


# =============================================================================== messages
#: Request kinds by code, in their same-cycle order (`same_cycle_order`).
READ, WRITE, FILL = 0, 1, 2
_KIND_ORDER = {"read": READ, "write": WRITE, "fill": FILL}


@message
class BankRequest(Message):
    """One element's access to a ray buffer: read (to a lane), write (scatter) or fill.

    `via_bank` (simple interconnect) routes the element through lane's own bank with an
    explicit bank-to-bank copy: a read is read at its bank, written to `via_bank`, read there;
    a write is written to `via_bank`, read there, written to its bank. `group_tag` and
    `group_size` let the buffer acknowledge a whole write/fill group with one `GroupAck`.
    `block` is the record block the access moves (its bank: `bank_of_block`) and `blocks`
    how many block accesses the element's read or write makes in all (`record_blocks`: 1
    under ``one_bank``; the interconnect hands a read's operand to the lane when all of them
    have arrived).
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
    block: int = 0
    blocks: int = 1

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
    blocks: int = 1  # block accesses of the element's read (`BankRequest.blocks`)


@message
class GroupAck(Message):
    """Every element of the write/fill group `tag` has completed."""

    tag: int


@njit(cache=True, inline="always")
def same_cycle_order(
    step: int, group: int, lane: int, kind: int, tag: int
) -> tuple[int, int, int, int, int]:
    """The order in which the ray buffer serves requests that reach it in the same cycle, the
    one definition both fidelities call: by filter step (fills are step -1, first), SIMD
    group, lane, then kind (`READ` before `WRITE` before `FILL`), then tag (a block's
    index among its record's accesses, in the order the AFU issues them). The ray buffer and
    the fast path's fills sort by it (`arbitration_order`), the compiled gather pricing ranks
    a step's accesses by it (`components.fast_pricing.price_gathers_in_order`)."""
    return (step, group, lane, kind, tag)


_same_cycle_order = python_of(same_cycle_order)


def arbitration_order(
    step: int, group: int, lane: int, kind: str, tag: int
) -> tuple[int, int, int, int, int]:
    """`same_cycle_order` of a request kind given by name (an unknown one after them all)."""
    return _same_cycle_order(step, group, lane, _KIND_ORDER.get(kind, 3), tag)


def request_key(msg: BankRequest) -> tuple[int, int, int, int, int]:
    """A request's place in the same-cycle order (`arbitration_order`)."""
    return arbitration_order(msg.step, msg.group, msg.lane, msg.kind, msg.tag)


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
    port_recovery_cycles: int = param(
        0,
        "cycles",
        "Table 2 gives a 2-cycle access and nothing between accesses; > 0: a bank port that "
        "recovers (precharges) that long before its next access",
        min=0,
        max=16,
    )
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
    record_layout: Literal["one_bank", "across_banks"] = param(
        "one_bank",
        "layout",
        "Section 3's AFU: N addresses for N rays, each AGU fetching to one bank (one_bank: "
        "a record in bank slot mod B); across_banks: block j in bank (slot + j) mod B, its "
        "account of the simple interconnect (components/README.md, 'Record layout')",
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

    @property
    def layout(self) -> int:
        """`record_layout`'s code (`ONE_BANK`, `ACROSS_BANKS`), as compiled rules take it."""
        return layout_code(self.record_layout)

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


#: Cycles a fill of a slot beyond the buffer's capacity takes to finish: the record stays in
#: DRAM and nothing moves, so the request is done the cycle after it is accepted.
UNMOVED_FILL_CYCLES = 1

# =============================================================================== the bank-port rule
#: Cycles each bank port's calendar holds (`book_bank_port`): bookings of one port more than
#: this far apart alias, which a host refuses (detailed) or counts as an overflow (fast).
PORT_CALENDAR_CYCLES = 1 << 13


@njit(cache=True, inline="always")
def book_bank_port(
    ports: Any, buffer: int, bank: int, ready: int, occupancy: int, recovery: int
) -> tuple[int, bool]:
    """The bank-port rule, the one definition both fidelities call (detailed mode through
    `BankSchedule`, fast mode from its compiled pricing).

    A bank has one port (Table 2: single-ported banks). An access ready at `ready` holds it for
    `occupancy` consecutive cycles (`RayBufferConfig.occupancy_cycles`: not pipelined) and then
    `recovery` more (`RayBufferConfig.port_recovery_cycles`, 0 by default) before the port takes
    another, from the first cycle at or after `ready` that starts such a free run; its data is
    ready `occupancy` cycles after it starts. ``ports[buffer, bank, c % W]``
    holds ``c + 1`` while cycle ``c`` is booked (a calendar of W cycles). Accesses booked in
    ready order, as the blocks book them, are served first come, first served (busy-until); an
    access booked after one ready later may use a gap left before it. Returns (start cycle,
    whether a booking W or more cycles away aliased the calendar).
    """
    mask = ports.shape[2] - 1
    held_cycles = occupancy + recovery
    start = ready
    aliased = False
    k = 0
    while k < held_cycles:
        cycle = start + k
        held = ports[buffer, bank, cycle & mask]
        if held == cycle + 1:
            start = cycle + 1
            k = 0
            continue
        if held > cycle + 1:
            aliased = True
        k += 1
    for cycle in range(start, start + held_cycles):
        ports[buffer, bank, cycle & mask] = cycle + 1
    return start, aliased


class BankSchedule:
    """The bank ports of both buffers: their calendar (`book_bank_port`) and the cycles an
    access of a given size holds a port. One schedule serves both fidelities; the fast path's
    compiled pricing books on the same `ports` array."""

    __slots__ = ("_occupancy", "_resident", "config", "ports")

    def __init__(self, config: RayBufferConfig) -> None:
        self.config = config
        self.ports = np.zeros((2, config.banks, PORT_CALENDAR_CYCLES), dtype=np.int64)
        self._occupancy: dict[int, int] = {}  # data bytes -> port cycles (memoised)
        self._resident = config.resident_slots

    def occupancy(self, data_bytes: int) -> int:
        """Cycles one access of `data_bytes` holds its bank port (memoised)."""
        cycles = self._occupancy.get(data_bytes)
        if cycles is None:
            cycles = self._occupancy[data_bytes] = self.config.occupancy_cycles(data_bytes)
        return cycles

    def reserve(self, buffer: int, bank: int, ready: int, data_bytes: int) -> tuple[int, int]:
        """Book bank `bank` of `buffer` for an access ready at `ready`: (start, end) cycles."""
        occupancy = self.occupancy(data_bytes)
        recovery = self.config.port_recovery_cycles
        start, aliased = book_bank_port(self.ports, buffer, bank, ready, occupancy, recovery)
        if aliased:
            raise ModelError(
                f"ray buffer: bank {bank} booked {PORT_CALENDAR_CYCLES} or more cycles apart "
                "(raise components.ray_buffer.PORT_CALENDAR_CYCLES)"
            )
        return start, start + occupancy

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
                self._finish(request, now + UNMOVED_FILL_CYCLES)
            return
        if request.kind == "write" and request.via_bank >= 0:
            flight.stage = "copy_in"
            self._access(flight, request.via_bank, now, write=True)
            return
        if not resident:
            self._dram(flight, is_write=request.kind == "write", now=now)
            return
        self._access(flight, self._bank(request), now, write=request.kind == "write")

    def _bank(self, request: BankRequest) -> int:
        """The bank holding the block `request` moves (`bank_of_block`)."""
        config = self.config
        return int(_bank_of_block(request.slot, request.block, config.banks, config.layout))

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
                    self._access(flight, self._bank(request), now, write=True)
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
            request.blocks,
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
        if request.kind == "write":
            self._finish(request, now + 1)
        elif request.kind == "fill":
            self._fill_blocks(request, now)
        else:  # a read miss returns through its block's bank port
            self._access(flight, self._bank(request), now, write=False)

    def _fill_blocks(self, request: BankRequest, now: int) -> None:
        """A fill's record, back from DRAM at `now`, written into its bank(s): one access of
        the whole record (``one_bank``) or one per block on adjacent banks (``across_banks``,
        all ready at `now`); the fill is done when the last ends."""
        config = self.config
        layout, width = config.layout, config.bank_width_bytes
        done = now
        for block in range(int(_record_blocks(request.data_bytes, width, layout))):
            bank = int(_bank_of_block(request.slot, block, config.banks, layout))
            data_bytes = int(_block_bytes(request.data_bytes, width, layout, block))
            start, end = self.schedule.reserve(request.buffer, bank, now, data_bytes)
            self.counts["bank_accesses"] += 1
            self.counts["conflict_wait_cycles"] += start - now
            self.on_access(request.buffer, bank, now, start, end, True)
            done = max(done, end)
        self._finish(request, done)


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
    "ACROSS_BANKS",
    "ONE_BANK",
    "PORT_CALENDAR_CYCLES",
    "READ",
    "RECORD_LAYOUTS",
    "UNMOVED_FILL_CYCLES",
    "WRITE",
    "BankData",
    "BankPort",
    "BankRequest",
    "BankSchedule",
    "FastRayBuffer",
    "GroupAck",
    "RayBuffer",
    "RayBufferConfig",
    "RayBufferLogic",
    "accesses_for",
    "arbitration_order",
    "bank_conflict_cycles",
    "bank_of_block",
    "bank_of_slot",
    "block_bytes",
    "book_bank_port",
    "expected_hit_rate",
    "home_lane_of_bank",
    "lane_of_element",
    "layout_code",
    "record_blocks",
    "request_key",
    "same_cycle_order",
]
