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
  cycle it is ready (`MuxCalendar`).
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

Energy activity: ``mux_transfers`` (one per slot taken).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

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
from streamray_des.kernel.arbitration import ArbitratedBlock, ReservationTimeline
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.fast_engine import count_probe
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
        "in_place", "policy", "AfuConfig.stream_assembly: which transfers the AFU copies"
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


class RouteBooking:
    """Booking a route hop by hop on a calendar of mux slots (`take`), each hop `delay`
    cycles after the slot before it: shared by both calendars."""

    __slots__ = ()
    delay: int

    def take(self, lane: int, ready: int) -> int:
        raise NotImplementedError

    def transfer(self, positions: list[int], ready: int) -> tuple[int, list[tuple[int, int, int]]]:
        """Book a route: (arrival cycle, [(mux, ready, slot) per slot taken])."""
        booked: list[tuple[int, int, int]] = []
        for mux in positions:
            slot = self.take(mux, ready)
            booked.append((mux, ready, slot))
            ready = slot + self.delay
        return ready, booked


class MuxCalendar(RouteBooking):
    """Reserved slots (cycles) of every lane's mux: the shared timing rule of both paths.

    Per lane, one dict maps every booked slot to the next slot that may be free ("next free"
    pointers with path compression), so a long run of booked slots costs little to skip.
    """

    __slots__ = ("_limit", "_next", "delay")

    def __init__(self, lanes: int, delay_cycles: int) -> None:
        self._next: list[dict[int, int]] = [{} for _ in range(lanes)]
        self._limit = [1024] * lanes
        self.delay = delay_cycles

    def take(self, lane: int, ready: int) -> int:
        """Book the first free slot of `lane`'s mux at or after `ready`; returns its cycle."""
        following = self._next[lane]
        cycle = following.get(ready)
        if cycle is None:
            following[ready] = ready + 1
            return ready
        path = [ready]
        after = following.get(cycle)
        while after is not None:
            path.append(cycle)
            cycle = after
            after = following.get(cycle)
        free = cycle + 1
        for visited in path:
            following[visited] = free
        following[cycle] = free
        return cycle

    def forget_before(self, cycle: int) -> None:
        """Drop bookings before `cycle` (no later request can be ready that early)."""
        for lane, following in enumerate(self._next):
            if len(following) > self._limit[lane]:
                kept = self._next[lane] = {c: n for c, n in following.items() if c >= cycle}
                self._limit[lane] = max(1024, 2 * len(kept))


def operand_cause(bank_wait: int, mux_wait: int, dram_wait: int) -> str:
    """The `Cause` value of an element's largest wait ("" if it never waited).

    Ties go to DRAM, then banks, then the interconnect (the order their waits happen in).
    """
    if dram_wait >= bank_wait and dram_wait >= mux_wait:
        return Cause.DRAM_WAIT.value if dram_wait > 0 else ""
    if bank_wait >= mux_wait:
        return Cause.BANK_CONFLICT.value
    return Cause.INTERCONNECT_CONFLICT.value


class InterconnectLogic:
    """What the mux network does with each transfer (shared by the block and the fast path).

    Hooks: ``emit(port, cycle, message)`` (``lane{q}``, ``to_afu``), ``now_cycle()`` and
    ``on_slot(mux, ready, slot)`` for statistics.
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
        self._operand_routes = [
            [
                None if _via_lane(home, q, reach) >= 0 else route(home, q, variant)
                for q in range(lanes)
            ]
            for home in homes
        ]
        self._result_routes = [
            [result_route(q, home, variant, reach) for q in range(lanes)] for home in homes
        ]
        self._layout = layout_code(config.record_layout)
        #: reads of several blocks on their way: (step, group, lane) -> [blocks still to
        #: come, latest arrival at the lane, that block's cause, bytes so far]
        self._partial: dict[tuple[int, int, int], list[Any]] = {}
        self.counts = dict.fromkeys(
            (
                "mux_transfers",
                "conflict_wait_cycles",
                "operands",
                "broadcasts",
                "results",
                "addresses",
                "multi_hop_transfers",
            ),
            0,
        )

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        raise NotImplementedError

    def now_cycle(self) -> int:
        raise NotImplementedError

    def on_slot(self, mux: int, ready: int, slot: int) -> None:
        """One slot of `mux` booked for a transfer ready at `ready` (block: statistics)."""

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

    def _book(self, positions: list[int], ready: int) -> int:
        """Book a route's slots from `ready`: the arrival cycle (its waits in `last_wait`)."""
        take = self.calendar.take
        delay = self.calendar.delay
        counts = self.counts
        waited = 0
        for mux in positions:
            slot = take(mux, ready)
            waited += slot - ready
            if self._track_slots:
                self.on_slot(mux, ready, slot)
            ready = slot + delay
        counts["mux_transfers"] += len(positions)
        counts["conflict_wait_cycles"] += waited
        self.last_wait = waited
        if len(positions) > 1:
            counts["multi_hop_transfers"] += 1
        return ready

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        self.calendar.forget_before(now)
        counts = self.counts
        book = self._book
        emit = self.emit
        for _key, msg in batch:
            kind = type(msg)
            if kind is BankData:
                positions = self._operand_routes[msg.bank][msg.lane]
                if positions is None:  # the AFU should have copied it into the lane's bank
                    raise ModelError(
                        f"interconnect ({self.config.interconnect}, stream assembly "
                        f"{self.config.stream_assembly}): lane {msg.lane} cannot take bank "
                        f"{msg.bank}'s data directly; the AFU makes a bank-to-bank copy "
                        "into its own bank first"
                    )
                arrival = book(positions, now)
                cause = operand_cause(msg.bank_wait_cycles, self.last_wait, msg.dram_wait_cycles)
                data_bytes = msg.data_bytes
                if msg.blocks > 1:  # one block of several: the operand waits for the last
                    key = (msg.step, msg.group, msg.lane)
                    partial = self._partial.get(key)
                    if partial is None:
                        partial = self._partial[key] = [msg.blocks, arrival, cause, 0]
                    elif arrival > partial[1]:
                        partial[1], partial[2] = arrival, cause
                    partial[0] -= 1
                    partial[3] += data_bytes
                    if partial[0]:
                        continue
                    del self._partial[key]
                    arrival, cause, data_bytes = partial[1], partial[2], partial[3]
                counts["operands"] += 1
                operand = TimedLaneOperand(
                    msg.step, msg.group, msg.lane, msg.ray_id, data_bytes, cause
                )
                emit(self._lane_ports[msg.lane], arrival, operand)
            elif kind is SceneBroadcast:
                counts["broadcasts"] += 1
                for lane, port in enumerate(self._scene_ports):
                    emit(port, book([lane], now), msg)
            elif kind is AddressToAfu:
                counts["addresses"] += 1
                emit("to_afu", book([msg.lane], now), msg)
            elif kind is LaneResult:  # to the bank side (own bank under simple, copied on)
                counts["results"] += 1
                emit("to_afu", self._book_result(msg, now), msg)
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
            arrival = max(arrival, self._book(self._result_routes[bank][msg.lane], now))
        return arrival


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
_bank_of_block = python_of(bank_of_block)
_record_blocks = python_of(record_blocks)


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
            self.stats.probe(key, unit, text, count_probe(self.counts, key))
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

    With a `components.fast_pricing.GroupPricer` attached (`pricer`, the system's fast path), a
    scene broadcast books its N slots in one call and is not delivered (the lanes' setup
    phase does not wait for it, as `Interconnect` leaves its `scene{q}` ports unconnected).
    """

    pricer: Any = None

    def __init__(self, config: InterconnectConfig) -> None:
        self._init_logic(config)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        if self.pricer is None:
            super().handle(batch)
            return
        now = self.now_cycle()
        run: list[tuple[Any, Any]] = []
        for pair in batch:
            if type(pair[1]) is SceneBroadcast:
                if run:
                    super().handle(run)
                    run = []
                self.take_broadcast(now)
            else:
                run.append(pair)
        if run:
            super().handle(run)

    def take_broadcast(self, now: int) -> None:
        """A `SceneBroadcast` entering at `now`: its N slots booked (not delivered)."""
        self.counts["broadcasts"] += 1
        self.pricer.broadcast(now)


__all__ = [
    "FastInterconnect",
    "Interconnect",
    "InterconnectConfig",
    "InterconnectLogic",
    "Mux",
    "MuxCalendar",
    "hops",
    "operand_cause",
    "result_route",
    "route",
]
