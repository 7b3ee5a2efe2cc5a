"""The 4 x N multiplexer interconnect between the ray buffers, the scratchpad and the lanes.

Each lane ``q`` has one 4:1 mux selecting its own bank, its left neighbour, its right
neighbour, or the scratchpad. Positions are lane indices; a bank sits at its home lane
(`components.ray_buffer.home_lane_of_bank`). Timing rules:

- **One transfer per lane per cycle.** A transfer entering lane ``m``'s mux takes one slot of
  that mux (a cycle) and reaches the next stage `interconnect_delay_cycles` later (1; 2 with
  pipeline registers, Table 8). Transfers wanting a taken slot wait for the next free one;
  the waiting cycles are the mux's ``interconnect_conflict_cycles``. The slots serve both
  directions (bank -> lane data, lane -> bank results and addresses).
- **Routes** (`route`): from position ``p`` to ``q``:
  ``full`` (N x N crossbar): one transfer, into mux ``q``.
  ``neighbours``: ``h = |p - q|`` hops. ``h <= 1``: one transfer into mux ``q`` (own bank or
  a neighbour's). ``h >= 2``: multi-hop through the neighbours: one transfer into each mux
  ``p±1, p±2, ..., q`` in turn (h transfers, each a slot and a delay). No wrap-around: the
  lanes form a line (Figure 3 shows only adjacent neighbours; a wrap wire would span the
  whole datapath).
  ``simple`` (1:1): a lane reaches only its own bank (one transfer into mux ``q``); the AFU
  routes every other element through the lane's own bank with an explicit bank-to-bank copy
  first (`BankRequest.via_bank`), so the interconnect never sees a non-own bank.
- **Order:** every transfer entering in a cycle books its whole route then, in
  (step, group, lane) order; each hop takes the first free slot of its mux at or after the
  cycle it is ready (`take_slot`).
- **Broadcasts** (scene data from the scratchpad): one transfer into every lane's mux (each at
  its first free slot), delivered to all N lanes on their `scene{q}` ports.
- **Record blocks** (``record_layout = "across_banks"``, `components.ray_buffer.bank_of_block`):
  an element's read of k bank widths arrives as k `BankData`, one from each of k adjacent
  banks; each books its own route (from its bank, or from the lane's own bank after a copy)
  when it enters, and the lane gets one operand at the latest block's arrival, named by that
  block's wait. A result of k blocks books a route to each block's bank and reaches the AFU
  at the latest. Under ``one_bank`` every element is one block.
- **Placement** ``integer_units = "filter_engine"``: every `AddressToAfu` (one per element per
  gather/scatter access, sent by the filter lanes) takes one transfer into its lane's mux on
  its way to the AFU, so addresses share the slots with data.

Each rule is written once, as a numba function (`take_slot`, `book_transfer`, `book_route`,
`book_broadcast`, `operand_cause`): the fast path's compiled pricing inlines them, and
`InterconnectLogic` (both fidelities' host of the block) calls them compiled, one call a route.

Energy activity: ``mux_transfers`` (one per slot taken).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from components.messages import (
    AddressToAfu,
    LaneOperand,
    LaneResult,
    SceneBroadcast,
    TimedLaneOperand,
)
from components.ray_buffer import (
    BankData,
    bank_of_block,
    copy_reach,
    home_lane_of_bank,
    layout_code,
    record_blocks,
    via_lane,
)
from components.rule_counts import (
    COUNT_NAMES,
    HOP_LOG,
    I_CONFLICT,
    I_MULTI_HOP,
    I_MUX,
    LAST_SLOT,
    OVERFLOW,
    count_array,
)
from streamray_des.kernel.arbitration import ArbitratedBlock, ReservationTimeline
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.params import Config, ConfigError, param
from streamray_des.kernel.trace import Cause


@dataclass(frozen=True)
class InterconnectConfig(Config):
    """The mux network (field names follow CoreConfig)."""

    simd_width: int = param(12, "lanes", "CoreConfig.simd_width: N = 12 (Section 4.2)", min=1)
    banks: int = param(12, "banks per buffer", "Section 3: N banks, one per lane", min=1)
    interconnect: Literal["neighbours", "full", "simple"] = param(
        "neighbours", "variant", "Table 1: neighbours lose 4% to full N x N at a third the area"
    )
    interconnect_delay_cycles: int = param(
        1, "cycles", "Section 3: single-cycle mux transfer (2 with pipeline registers)", min=1
    )
    integer_units: Literal["ray_engine", "filter_engine"] = param(
        "ray_engine", "placement", "Section 3: addresses from the AGUs (Table 7 baseline: FE)"
    )
    stream_assembly: Literal["in_place", "aligned"] = param(
        "aligned", "policy", "AfuConfig.stream_assembly: which transfers the AFU copies"
    )
    record_layout: Literal["one_bank", "across_banks"] = param(
        "one_bank", "layout", "RayBufferConfig.record_layout: which banks a record's blocks use"
    )
    bank_width_bytes: int = param(
        32, "bytes per access", "RayBufferConfig.bank_width_bytes: one record block", min=4
    )

    def validate(self) -> None:
        if self.banks < self.simd_width:
            raise ConfigError(None, "banks", "must be >= simd_width (one bank per lane)")


def route(source: int, destination: int, variant: str) -> list[int]:
    """Mux positions a transfer from position `source` to lane `destination` enters, in order."""
    if source == destination or variant == "full":
        return [destination]
    if variant == "simple":
        raise ModelError(
            f"simple interconnect: lane {destination} cannot reach the bank at {source}; "
            "the element needs a bank-to-bank copy into the lane's own bank first"
        )
    step = 1 if destination > source else -1
    if abs(destination - source) == 1:
        return [destination]
    return list(range(source + step, destination + step, step))


def hops(source: int, destination: int, variant: str) -> int:
    """Transfers a `source` -> `destination` move takes (simple: 1 after its copy)."""
    if variant == "simple":
        return 1
    return len(route(source, destination, variant))


#: Slots per mux kept in the ring (a booking this far ahead of the oldest live one overflows).
RING_SLOTS = 1 << 16


# The timing rules, as numba functions that compiled callers (`components.fast_pricing`)
# inline and the Python hosts (`InterconnectLogic`) call compiled, one call a route. Helpers are
# inlined (``inline="always"``): a call between compiled functions increments and decrements
# every array argument's reference count, which costs more than a booking.
@njit(cache=True, inline="always")
def take_slot(booked: Any, counts: Any, lane: int, ready: int) -> int:
    """Book the first free slot of `lane`'s mux at or after `ready`; returns its cycle.

    The calendar is a ring of ``W`` slots per mux: ``booked[c % W, lane, 0]`` holds ``c + 1``
    when slot ``c`` is booked (0: never booked, so a fresh ring is all zeros), and
    ``booked[c % W, lane, 1]`` then a cycle ``d > c`` with every slot of ``[c, d)`` booked:
    "next free" pointers, compressed on every take, so a long run of booked slots costs little
    to skip. A booking ``W`` or more cycles after `ready` may have reused the ring's entry of
    a slot the walk needs (counted in ``OVERFLOW``, as is an entry holding a later cycle where
    the walk stops).
    """
    mask = booked.shape[0] - 1
    if counts[LAST_SLOT] > ready + mask:
        counts[OVERFLOW] += 1
    cycle = ready
    while booked[cycle & mask, lane, 0] == cycle + 1:
        cycle = booked[cycle & mask, lane, 1]
    if booked[cycle & mask, lane, 0] > cycle + 1:
        counts[OVERFLOW] += 1
    free = cycle + 1
    booked[cycle & mask, lane, 0] = free
    booked[cycle & mask, lane, 1] = free
    visited = ready
    while visited < cycle:  # every slot from `ready` to `cycle` is booked now
        following = booked[visited & mask, lane, 1]
        booked[visited & mask, lane, 1] = free
        visited = following
    if cycle > counts[LAST_SLOT]:
        counts[LAST_SLOT] = cycle
    return cycle


@njit(cache=True, inline="always")
def book_transfer(booked: Any, counts: Any, mux: int, ready: int, delay: int) -> int:
    """One transfer ready at `ready` entering `mux`: its slot, then `delay` cycles to the next
    stage. Returns the cycle it reaches that stage (its wait is ``arrival - delay - ready``)."""
    slot = take_slot(booked, counts, mux, ready)
    counts[I_MUX] += 1
    counts[I_CONFLICT] += slot - ready
    return slot + delay


@njit(cache=True, inline="always")
def book_route(
    booked: Any, counts: Any, routes: Any, lengths: Any, src: int, lane: int, ready: int, delay: int
) -> tuple[int, int]:
    """Route ``routes[src, lane]`` (its ``lengths[src, lane]`` muxes in order) booked hop by
    hop from `ready`, each hop ready when the one before it arrives: (arrival, waited cycles).
    A count array with a hop log (`count_array`) gets each hop's (ready, slot)."""
    length = lengths[src, lane]
    start = ready
    logged = counts.shape[0] >= HOP_LOG + 2 * length
    for hop in range(length):
        arrival = book_transfer(booked, counts, routes[src, lane, hop], ready, delay)
        if logged:
            counts[HOP_LOG + 2 * hop] = ready
            counts[HOP_LOG + 2 * hop + 1] = arrival - delay
        ready = arrival
    if length > 1:
        counts[I_MULTI_HOP] += 1
    return ready, ready - start - length * delay


@njit(cache=True)
def book_broadcast(booked: Any, counts: Any, ready: int, delay: int, arrivals: Any) -> None:
    """A scene broadcast entering at `ready`: one transfer into every lane's mux; lane ``q``'s
    copy reaches it at ``arrivals[q]``."""
    for lane in range(booked.shape[1]):
        arrivals[lane] = book_transfer(booked, counts, lane, ready, delay)


#: Operand causes by code (`operand_cause`'s values; `Cause` values, "" for none).
CAUSE_NONE, CAUSE_DRAM, CAUSE_BANK, CAUSE_MUX = 0, 1, 2, 3
CAUSE_NAMES = (
    "",
    Cause.DRAM_WAIT.value,
    Cause.BANK_CONFLICT.value,
    Cause.INTERCONNECT_CONFLICT.value,
)


@njit(cache=True, inline="always")
def operand_cause(bank_wait: int, mux_wait: int, dram_wait: int) -> int:
    """The cause code (`CAUSE_NAMES`) of an element's largest wait (`CAUSE_NONE` if none).

    Ties go to DRAM, then banks, then the interconnect (the order their waits happen in).
    """
    if dram_wait >= bank_wait and dram_wait >= mux_wait:
        return CAUSE_DRAM if dram_wait > 0 else CAUSE_NONE
    if bank_wait >= mux_wait:
        return CAUSE_BANK
    return CAUSE_MUX


@njit(cache=True, inline="always")
def latest_block(latest: int, latest_cause: int, arrival: int, cause: int) -> tuple[int, int]:
    """A record read of several blocks so far (its latest block's arrival at the lane and that
    block's cause code; -1 before the first) with one more block arriving at `arrival`: the
    operand reaches the lane with its latest block, named by that block's wait (the earlier
    block on a tie)."""
    if arrival > latest:
        return arrival, cause
    return latest, latest_cause


#: Cleared rings of finished runs, by lanes (`MuxCalendar.release`).
_FREE_RINGS: dict[int, list[Any]] = {}


class MuxCalendar:
    """Every lane's mux slots as a ring (`take_slot`'s calendar) and the count array the
    interconnect's rules count into (`components.rule_counts`, with a hop log per lane)."""

    __slots__ = ("booked", "counts", "delay")

    def __init__(self, lanes: int, delay_cycles: int) -> None:
        free = _FREE_RINGS.get(lanes)
        # a ring of an earlier run (cleared), else zeros (pages touched only where booked)
        self.booked = free.pop() if free else np.zeros((RING_SLOTS, lanes, 2), dtype=np.int64)
        self.counts = count_array(hops=lanes)
        self.delay = delay_cycles

    def release(self) -> None:
        """Clear the slots booked so far and keep the ring for the next run's calendar."""
        last = int(self.counts[LAST_SLOT])
        if last >= RING_SLOTS - 1:
            self.booked[:] = 0
        else:
            self.booked[: last + 1] = 0
        self.counts[LAST_SLOT] = 0
        rings = _FREE_RINGS.setdefault(self.booked.shape[1], [])
        if len(rings) < 4:
            rings.append(self.booked)
        self.booked = np.zeros((0, self.booked.shape[1], 2), dtype=np.int64)


def route_table(routes: Sequence[Sequence[list[int] | None]], lanes: int) -> tuple[Any, Any]:
    """`book_route`'s (sources, lanes, hops) positions, padded, and (sources, lanes) lengths
    (0: unreachable) of ``routes[source][lane]`` (None: unreachable)."""
    longest = max((len(r) for row in routes for r in row if r is not None), default=1)
    table = np.zeros((len(routes), lanes, longest), dtype=np.int64)
    lengths = np.zeros((len(routes), lanes), dtype=np.int64)
    for source, row in enumerate(routes):
        for lane, positions in enumerate(row):
            if positions is not None:
                table[source, lane, : len(positions)] = positions
                lengths[source, lane] = len(positions)
    return table, lengths


class InterconnectLogic:
    """What the mux network does with each transfer (shared by the block and the fast path).

    Hooks: ``emit(port, cycle, message)`` (``lane{q}``, ``to_afu``), ``now_cycle()``,
    ``deliver_scene(arrivals, message)`` and ``on_slot(mux, ready, slot)`` for statistics.
    The timing rules are the module's numba functions (`book_route`, `book_transfer`,
    `book_broadcast`), called on `calendar`; their counts are kept in ``calendar.counts``
    (`counted` adds them to `counts`).
    """

    def _init_logic(self, config: InterconnectConfig) -> None:
        self.config = config
        self.calendar = MuxCalendar(config.simd_width, config.interconnect_delay_cycles)
        self.last_wait = 0  # slot waits of the route booked last
        self._track_slots = type(self).on_slot is not InterconnectLogic.on_slot
        lanes, variant = config.simd_width, config.interconnect
        self._lane_ports = [f"lane{q}" for q in range(lanes)]
        self._scene_ports = [f"scene{q}" for q in range(lanes)]
        # routes by (bank, lane): bank data to its lane, a lane's result to the bank's side
        # (None: the AFU copies that bank's data through the lane's own bank, `via_lane`)
        reach = copy_reach(variant, config.stream_assembly)
        homes = [home_lane_of_bank(bank, lanes) for bank in range(config.banks)]
        operand_routes = [
            [
                None if _via_lane(home, q, reach) >= 0 else route(home, q, variant)
                for q in range(lanes)
            ]
            for home in homes
        ]
        result_routes: list[list[list[int] | None]] = [
            [result_route(q, home, variant, reach) for q in range(lanes)] for home in homes
        ]
        #: `route_table`s by (bank, lane): bank data to its lane, a result to the bank's side
        self.operand_routes = route_table(operand_routes, lanes)
        self.result_routes = route_table(result_routes, lanes)
        self._arrivals = np.zeros(lanes, dtype=np.int64)  # a broadcast's, per lane
        self._layout = layout_code(config.record_layout)
        #: reads of several blocks on their way: (step, group, lane) -> [blocks still to
        #: come, latest arrival at the lane, that block's cause code, bytes so far]
        self._partial: dict[tuple[int, int, int], list[Any]] = {}
        self.counts = dict.fromkeys(COUNT_DOCS, 0)

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        raise NotImplementedError

    def now_cycle(self) -> int:
        raise NotImplementedError

    def deliver_scene(self, arrivals: Any, msg: SceneBroadcast | None) -> None:
        """A scene broadcast's copies: lane ``q``'s reaches it at ``arrivals[q]``."""
        for lane, arrival in enumerate(arrivals.tolist()):
            self.emit(self._scene_ports[lane], arrival, msg)

    def on_slot(self, mux: int, ready: int, slot: int) -> None:
        """One slot of `mux` booked for a transfer ready at `ready` (block: statistics)."""

    def counted(self, name: str) -> int:
        """Count `name` (a `COUNT_DOCS` key): the logic's own plus the rules' not yet added."""
        index = _COUNT_INDEX.get(name)
        own = self.counts[name]
        return own if index is None else own + int(self.calendar.counts[index])

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, BankData):
            return (msg.step, msg.group, msg.lane, 0, msg.tag)
        if isinstance(msg, SceneBroadcast):
            return (msg.step, -1, -1, 0, msg.address)
        if isinstance(msg, AddressToAfu):
            return (msg.step, msg.group, msg.lane, 1, msg.access)
        if isinstance(msg, LaneResult):
            return (msg.step, msg.group, msg.lane, 2, msg.ray_id)
        raise ModelError(f"interconnect: unexpected message {msg}")

    def _book(self, table: tuple[Any, Any], source: int, lane: int, ready: int) -> int:
        """Book route ``table[source, lane]`` from `ready` (`book_route`): the arrival cycle
        (its waits in `last_wait`)."""
        routes, lengths = table
        calendar = self.calendar
        counts = calendar.counts
        arrival, self.last_wait = book_route(
            calendar.booked, counts, routes, lengths, source, lane, ready, calendar.delay
        )
        if counts[OVERFLOW]:
            self._overflowed()
        if self._track_slots:
            for hop in range(int(lengths[source, lane])):
                at = HOP_LOG + 2 * hop
                self.on_slot(int(routes[source, lane, hop]), int(counts[at]), int(counts[at + 1]))
        return int(arrival)

    def _book_one(self, mux: int, ready: int) -> int:
        """One transfer into `mux` from `ready` (`book_transfer`): the arrival cycle."""
        calendar = self.calendar
        arrival = int(book_transfer(calendar.booked, calendar.counts, mux, ready, calendar.delay))
        if calendar.counts[OVERFLOW]:
            self._overflowed()
        if self._track_slots:
            self.on_slot(mux, ready, arrival - calendar.delay)
        return arrival

    def _overflowed(self) -> None:
        raise ModelError(
            f"interconnect: mux bookings spanned more than {RING_SLOTS} cycles "
            "(raise components.interconnect.RING_SLOTS)"
        )

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        counts = self.counts
        lengths = self.operand_routes[1]
        for _key, msg in batch:
            kind = type(msg)
            if kind is BankData:
                if lengths[msg.bank, msg.lane] == 0:  # the AFU should have copied it
                    raise ModelError(
                        f"interconnect ({self.config.interconnect}, stream assembly "
                        f"{self.config.stream_assembly}): lane {msg.lane} cannot take bank "
                        f"{msg.bank}'s data directly; the AFU makes a bank-to-bank copy "
                        "into its own bank first"
                    )
                arrival = self._book(self.operand_routes, msg.bank, msg.lane, now)
                code = _operand_cause(msg.bank_wait_cycles, self.last_wait, msg.dram_wait_cycles)
                data_bytes = msg.data_bytes
                if msg.blocks > 1:  # one block of several: the operand waits for the last
                    key = (msg.step, msg.group, msg.lane)
                    partial = self._partial.get(key)
                    if partial is None:
                        partial = self._partial[key] = [msg.blocks, -1, CAUSE_NONE, 0]
                    partial[1], partial[2] = _latest_block(partial[1], partial[2], arrival, code)
                    partial[0] -= 1
                    partial[3] += data_bytes
                    if partial[0]:
                        continue
                    del self._partial[key]
                    arrival, code, data_bytes = partial[1], partial[2], partial[3]
                counts["operands"] += 1
                operand = TimedLaneOperand(
                    msg.step, msg.group, msg.lane, msg.ray_id, data_bytes, CAUSE_NAMES[code]
                )
                self.emit(self._lane_ports[msg.lane], arrival, operand)
            elif kind is SceneBroadcast:
                counts["broadcasts"] += 1
                self._broadcast(now, msg)
            elif kind is AddressToAfu:
                counts["addresses"] += 1
                self.emit("to_afu", self._book_one(msg.lane, now), msg)
            elif kind is LaneResult:  # to the bank side (own bank under simple, copied on)
                counts["results"] += 1
                self.emit("to_afu", self._book_result(msg, now), msg)
            else:
                raise ModelError(f"interconnect: unexpected message {msg}")

    def _book_result(self, msg: LaneResult, now: int) -> int:
        """Book a result's route(s) towards its block(s)' banks from `now`: the cycle the
        last reaches the AFU's side (`bank_of_block`; one block under ``one_bank``)."""
        config = self.config
        blocks = int(_record_blocks(msg.size_bytes, config.bank_width_bytes, self._layout))
        arrival = now
        for block in range(blocks):
            bank = int(_bank_of_block(msg.ray_id, block, config.banks, self._layout))
            arrival = max(arrival, self._book(self.result_routes, bank, msg.lane, now))
        return arrival

    def _broadcast(self, now: int, msg: SceneBroadcast | None) -> None:
        """A scene broadcast entering at `now` (`book_broadcast`), delivered to every lane."""
        calendar = self.calendar
        arrivals = self._arrivals
        book_broadcast(calendar.booked, calendar.counts, now, calendar.delay, arrivals)
        if calendar.counts[OVERFLOW]:
            self._overflowed()
        if self._track_slots:
            for lane, arrival in enumerate(arrivals.tolist()):
                self.on_slot(lane, now, arrival - calendar.delay)
        self.deliver_scene(arrivals, msg)


def result_route(lane: int, bank_lane: int, variant: str, reach: int) -> list[int]:
    """Mux positions a result from `lane` to the bank at `bank_lane` enters (the reverse hop;
    into the lane's own bank when the AFU copies it on, `via_lane` with `reach`)."""
    if lane == bank_lane or _via_lane(bank_lane, lane, reach) >= 0:
        return [lane]
    if variant == "full" or abs(lane - bank_lane) == 1:
        return [bank_lane]
    step = 1 if bank_lane > lane else -1
    return list(range(lane + step, bank_lane + step, step))


_via_lane = python_of(via_lane)
_operand_cause = python_of(operand_cause)
_latest_block = python_of(latest_block)
_bank_of_block = python_of(bank_of_block)
_record_blocks = python_of(record_blocks)
#: A count's slot in the rules' count array (`components.rule_counts`), by name.
_COUNT_INDEX = {name: index for block, name, index in COUNT_NAMES if block == "interconnect"}


class Mux(Block):
    """One lane's 4:1 mux: its slot timeline (busy / interconnect conflict) and counts."""

    def __init__(self, parent: Block, name: str) -> None:
        super().__init__(parent, name)
        # (not named "transfers": the block's total `mux_transfers` is the energy count)
        self.transfers = self.stats.counter("slots_used", "transfers", "slots this mux gave")
        self.waits = self.stats.counter(
            "wait_cycles", "transfer-cycles", "cycles transfers waited for this mux"
        )
        self.reservations = ReservationTimeline(self)


#: The block's activity counts: name -> (unit, description) (both modes; the fast
#: path's counters take theirs from here too).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "mux_transfers": ("transfers", "mux slots used, all lanes (energy activity)"),
    "conflict_wait_cycles": ("transfer-cycles", "cycles transfers waited for a slot"),
    "operands": ("transfers", "bank data delivered to lanes"),
    "broadcasts": ("broadcasts", "scratchpad broadcasts to all lanes"),
    "results": ("transfers", "lane results carried to the bank side"),
    "addresses": ("transfers", "filter-engine addresses carried to the AFU"),
    "multi_hop_transfers": ("transfers", "transfers needing two or more hops"),
}


class Interconnect(InterconnectLogic, ArbitratedBlock):
    """The 4 x N mux network as a block.

    In-ports: `bank_in` (BankData from the ray buffers' `bank_out{b}`; several links may feed
    it), `from_lane{q}` (LaneResult / AddressToAfu from accelerator lane q), `scratchpad`
    (SceneBroadcast). Out-ports: `lane{q}` (TimedLaneOperand to lane q), `scene{q}`
    (SceneBroadcast to lane q; optional: left unconnected, the broadcast still takes its mux
    slot but is not delivered, since the lanes' setup phase does not wait for it), `to_afu`
    (LaneResult / AddressToAfu towards the AFU).
    """

    def __init__(self, parent: Block | Simulation, name: str, config: InterconnectConfig) -> None:
        super().__init__(parent, name)
        self._init_logic(config)
        lanes = config.simd_width
        self.bank_in = self.in_port("bank_in", BankData)
        self.from_lane = [self.in_port(f"from_lane{q}") for q in range(lanes)]
        self.scratchpad = self.in_port("scratchpad", SceneBroadcast)
        self.out = {f"lane{q}": self.out_port(f"lane{q}", LaneOperand) for q in range(lanes)}
        self.lane_out = [self.out[f"lane{q}"] for q in range(lanes)]
        for q in range(lanes):
            self.out[f"scene{q}"] = self.out_port(f"scene{q}", SceneBroadcast)
        self.scene_out = [self.out[f"scene{q}"] for q in range(lanes)]
        self.out["to_afu"] = self.to_afu = self.out_port("to_afu")
        for key, (unit, text) in COUNT_DOCS.items():
            self.stats.probe(key, unit, text, functools.partial(self.counted, key))
        self.muxes = [Mux(self, f"mux{q}") for q in range(lanes)]
        self.arbitrated_ports = [self.bank_in, self.scratchpad, *self.from_lane]
        self.start_arbitration()

    def now_cycle(self) -> int:
        return self.now

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        out = self.out[port]
        if isinstance(msg, SceneBroadcast) and not out.connected:
            return  # the slot is booked; a lane that takes no scene input needs no delivery
        self.send_at(out, cycle, msg)

    def on_slot(self, mux: int, ready: int, slot: int) -> None:
        block = self.muxes[mux]
        block.transfers.value += 1
        block.reservations.reserve(slot, slot + 1)
        if slot > ready:
            block.waits.value += slot - ready
            block.reservations.waited(ready, slot, Cause.INTERCONNECT_CONFLICT)


class FastInterconnect(InterconnectLogic):
    """The interconnect's logic for the fast path (hooks from a `FastEngine`).

    A scene broadcast books its N slots and is not delivered (the lanes' setup phase does not
    wait for it, as `Interconnect` leaves its `scene{q}` ports unconnected); the scratchpad may
    hand it over without a message (`take_broadcast`).
    """

    def __init__(self, config: InterconnectConfig) -> None:
        self._init_logic(config)

    def deliver_scene(self, arrivals: Any, msg: SceneBroadcast | None) -> None:
        """Not delivered: no lane waits for it."""

    def take_broadcast(self, now: int) -> None:
        """A `SceneBroadcast` entering at `now`: its N slots booked (not delivered)."""
        self.counts["broadcasts"] += 1
        self._broadcast(now, None)


__all__ = [
    "FastInterconnect",
    "Interconnect",
    "InterconnectConfig",
    "InterconnectLogic",
    "Mux",
    "MuxCalendar",
    "book_broadcast",
    "book_route",
    "book_transfer",
    "hops",
    "latest_block",
    "operand_cause",
    "result_route",
    "route",
    "route_table",
    "take_slot",
]
