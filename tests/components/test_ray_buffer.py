"""Ray buffer: bank-port timing, capacity misses, copies, acks, back-pressure, errors."""

from __future__ import annotations

import random
from collections.abc import Generator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.dram import DramRequest, DramResponse
from components.ray_buffer import (
    PORT_CALENDAR_CYCLES,
    BankData,
    BankRequest,
    BankSchedule,
    FastRayBuffer,
    GroupAck,
    RayBuffer,
    RayBufferConfig,
    bank_conflict_cycles,
    bank_of_slot,
    expected_hit_rate,
    home_lane_of_bank,
    lane_of_element,
)
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.kernel.model_errors import CycleLimitError, ModelError, UnansweredRequestError
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Source


class FixedDram(Block):
    """Test DRAM: answers each request `latency` cycles after it arrives (None: never)."""

    def __init__(self, parent: Simulation, name: str, latency: int | None) -> None:
        super().__init__(parent, name)
        self.latency = latency
        self.requests = self.in_port("requests", DramRequest)
        self.responses = self.out_port("responses", DramResponse)
        self.log: list[tuple[int, DramRequest]] = []
        self.process(self.serve())

    def serve(self) -> Generator[Any, Any, None]:
        while True:
            request = yield self.requests.recv()
            self.log.append((self.now, request))
            if self.latency is not None:
                self.env.process(self.answer(request))

    def answer(self, request: DramRequest) -> Generator[Any, Any, None]:
        assert self.latency is not None
        yield self.env.timeout(self.latency)
        done = self.now
        yield self.responses.send(DramResponse(request.tag, request.address, False, done, 0))


class Collector(Block):
    """Receives everything on one in-port fed by many links; logs (cycle, message)."""

    def __init__(self, parent: Simulation, name: str, gap_cycles: int = 0) -> None:
        super().__init__(parent, name)
        self.inp = self.in_port("inp")
        self.gap = gap_cycles
        self.log: list[tuple[int, Any]] = []
        self.process(self.run())

    def run(self) -> Generator[Any, Any, None]:
        while True:
            msg = yield self.inp.recv()
            self.log.append((self.now, msg))
            if self.gap:
                yield self.env.timeout(self.gap)


def build(
    requests: list[tuple[int, BankRequest]],
    config: RayBufferConfig,
    dram_latency: int | None = 10,
    trace: bool = False,
    data_capacity: int | None = 8,
) -> tuple[Simulation, RayBuffer, Collector, Collector, FixedDram]:
    """Source -> ray buffer -> (data collector, ack collector), with a fixed-latency DRAM."""
    sim = Simulation(trace=trace)
    source = Source(sim, "source", requests)
    buffer = RayBuffer(sim, "rb", config)
    data = Collector(sim, "data")
    acks = Collector(sim, "acks")
    dram = FixedDram(sim, "dram", dram_latency)
    sim.connect(source.out, buffer.requests, latency_cycles=1, capacity=64)
    for port in buffer.bank_out:
        sim.connect(port, data.inp, latency_cycles=1, capacity=data_capacity)
    sim.connect(buffer.acks, acks.inp, latency_cycles=1, capacity=8)
    sim.connect(buffer.dram_req, dram.requests, latency_cycles=1, capacity=64)
    sim.connect(dram.responses, buffer.dram_resp, latency_cycles=1, capacity=64)
    return sim, buffer, data, acks, dram


def read(tag: int, slot: int, lane: int = 0, **kw: Any) -> BankRequest:
    return BankRequest(tag, 0, 0, lane, 0, slot, **kw)


SMALL = RayBufferConfig(simd_width=4, banks=4)


def test_two_same_cycle_requests_to_one_bank_finish_two_cycles_apart() -> None:
    # Slots 0 and 4 are both in bank 0 (4 banks); slot 1 is in bank 1. All arrive at 1.
    # bank 0 serves slot 0 in [1,3) and slot 4 in [3,5); bank 1 serves slot 1 in [1,3).
    # Each BankData leaves at the end of its access and takes the 1-cycle link: 4, 6, 4.
    sim, _buffer, data, _acks, _dram = build(
        [(0, read(0, 0, lane=0)), (0, read(1, 4, lane=1)), (0, read(2, 1, lane=2))],
        SMALL,
        trace=True,
    )
    sim.run(max_cycles=100)
    assert sorted((cycle, msg.tag) for cycle, msg in data.log) == [(4, 0), (4, 2), (6, 1)]
    stats = sim.stats.to_dict()
    # bank 0 was busy 4 cycles; in [1,3) slot 4's request waited: 2 bank-conflict cycles.
    assert stats["rb.buf0_bank0.bank_conflict_cycles"] == 2
    assert stats["rb.buf0_bank0.busy_cycles"] == 2
    assert stats["rb.buf0_bank1.bank_conflict_cycles"] == 0
    assert stats["rb.bank_accesses"] == 3 and stats["rb.conflict_wait_cycles"] == 2
    intervals = sim.intervals_frame()
    bank0 = intervals[intervals.block == "rb.buf0_bank0"].values.tolist()
    assert bank0 == [
        ["rb.buf0_bank0", 0, 1, "idle"],
        ["rb.buf0_bank0", 1, 3, "bank_conflict"],
        ["rb.buf0_bank0", 3, 5, "busy"],
    ]


def test_access_occupancy_scales_with_bytes_and_access_cycles() -> None:
    # 3-cycle access, 64 B through a 32 B port = 2 accesses = 6 cycles: [1,7), data at 8.
    config = RayBufferConfig(simd_width=4, banks=4, buffer_access_cycles=3)
    sim, _buffer, data, _acks, _dram = build([(0, read(0, 0, data_bytes=64))], config)
    sim.run(max_cycles=100)
    assert [cycle for cycle, _msg in data.log] == [8]


def test_bank_mapping_rules() -> None:
    assert [bank_of_slot(i, 12) for i in (0, 11, 12, 25)] == [0, 11, 0, 1]
    assert [home_lane_of_bank(b, 8) for b in (0, 7, 8, 15)] == [0, 7, 0, 7]  # 16 banks, 8 lanes
    assert [lane_of_element(k, 12) for k in (0, 11, 12)] == [0, 11, 0]


def test_capacity_against_working_set_gives_the_hit_rate() -> None:
    # 1 KB of 128-byte records holds 8 slots; a working set of 16 (2x capacity) read once each
    # hits slots 0..7 and misses 8..15: hit rate 0.5, as expected_hit_rate predicts.
    config = RayBufferConfig(simd_width=4, banks=4, buffer_kb=1, record_bytes=128)
    assert config.resident_slots == 8
    requests = [(cycle, read(cycle, cycle)) for cycle in range(16)]
    sim, buffer, data, _acks, dram = build(requests, config)
    sim.run(max_cycles=1000)
    assert buffer.hit_rate() == 0.5 == expected_hit_rate(config, 16)
    assert len(data.log) == 16 and len(dram.log) == 8
    assert sorted(request.address for _c, request in dram.log) == [
        config.ray_region_base + slot * 128 for slot in range(8, 16)
    ]
    # the paper's sizes, default 96-byte records, 64x64 = 4096-ray working set:
    assert expected_hit_rate(RayBufferConfig(buffer_kb=512), 4096) == 1.0
    assert expected_hit_rate(RayBufferConfig(buffer_kb=256), 4096) == pytest.approx(2730 / 4096)


def test_read_miss_waits_for_dram_then_returns_through_its_bank() -> None:
    # Slot 9 >= 8 resident slots: the request arrives at 1, the DRAM read leaves at 1 and
    # reaches the DRAM at 2; answered 10 cycles later (12), back at the buffer at 13; the data
    # passes bank 1's port in [13,15) and reaches the collector at 16.
    config = RayBufferConfig(simd_width=4, banks=4, buffer_kb=1, record_bytes=128)
    sim, _buffer, data, _acks, dram = build([(0, read(0, 9))], config)
    sim.run(max_cycles=100)
    assert [cycle for cycle, _msg in data.log] == [16]
    assert [cycle for cycle, _req in dram.log] == [2]
    assert data.log[0][1].bank == 1
    assert (data.log[0][1].dram_wait_cycles, data.log[0][1].bank_wait_cycles) == (12, 0)


def test_fill_and_scatter_groups_are_acknowledged_once() -> None:
    # A fill of slots 0 and 1 (group 7, 96 B records): arrive 1, DRAM reads reach the DRAM at
    # 2, return at 13; bank 0 and bank 1 each write 96 B = 3 accesses = 6 cycles [13,19); the
    # ack leaves at 19, arrives 20. A scatter (group 8) of slot 2 arrives 1, writes [1,3), ack
    # arrives 4. A fill of a non-resident slot completes at once (ack at 1 + 1 + 1 = 3).
    config = RayBufferConfig(simd_width=4, banks=4, buffer_kb=1)  # 10 slots of 96 B
    fill: dict[str, Any] = {"kind": "fill", "data_bytes": 96, "group_tag": 7, "group_size": 2}
    requests = [
        (0, read(0, 0, **fill)),
        (0, read(1, 1, lane=1, **fill)),
        (0, read(2, 2, kind="write", group_tag=8, group_size=1)),
        (0, read(3, 50, kind="fill", data_bytes=96, group_tag=9, group_size=1)),
    ]
    sim, _buffer, data, acks, _dram = build(requests, config)
    sim.run(max_cycles=100)
    assert data.log == []
    assert sorted((cycle, ack.tag) for cycle, ack in acks.log) == [(3, 9), (4, 8), (20, 7)]
    assert all(isinstance(ack, GroupAck) for _c, ack in acks.log)


def test_simple_interconnect_copy_goes_through_the_lanes_own_bank() -> None:
    # Slot 1 (bank 1) for lane 0 under `simple`: read bank 1 [1,3), write bank 0 [3,5), read
    # bank 0 [5,7); the data leaves bank 0 at 7 and arrives at 8. Three accesses, one copy.
    sim, buffer, data, _acks, _dram = build([(0, read(0, 1, lane=0, via_bank=0))], SMALL)
    sim.run(max_cycles=100)
    assert [(cycle, msg.bank) for cycle, msg in data.log] == [(8, 0)]
    assert buffer.counts["bank_accesses"] == 3 and buffer.counts["bank_copies"] == 1


def test_back_pressure_on_a_full_data_link_delays_delivery() -> None:
    # Slots 0, 4, 8 all in bank 0: accesses end at 3, 5, 7. The data link holds one message
    # (capacity 1); the collector takes one, then sleeps 10 cycles. Data 0 arrives 4 and is
    # taken; data 1 is accepted at 5 and waits in the port (link full); data 2's send at 7 is
    # blocked. At 14 the collector takes data 1, which frees the link: data 2 enters, arrives
    # 15 and is taken at 24. Logged: 4, 14, 24; one blocked send.
    sim, _buffer, data, _acks, _dram = build(
        [(0, read(t, 4 * t, lane=t)) for t in range(3)], SMALL, data_capacity=1
    )
    data.gap = 10
    sim.run(max_cycles=200)
    assert [cycle for cycle, _msg in data.log] == [4, 14, 24]
    assert sim.stats.to_dict()["link.rb.bank_out0->data.inp.blocked_sends"] == 1


def test_max_cycle_guard_fails_instead_of_hanging() -> None:
    sim, *_ = build([(0, read(0, 0))], SMALL)
    with pytest.raises(CycleLimitError):
        sim.run(max_cycles=2)


def test_a_dram_that_never_answers_is_reported() -> None:
    config = RayBufferConfig(simd_width=4, banks=4, buffer_kb=1)
    sim, *_ = build([(0, read(0, 99))], config, dram_latency=None)
    with pytest.raises(UnansweredRequestError, match="rb"):
        sim.run(max_cycles=100)


@pytest.mark.parametrize(
    ("values", "field"),
    [
        ({"banks": 8, "simd_width": 12}, "banks"),
        ({"banks": 65}, "banks"),
        ({"record_bytes": 72}, "record_bytes"),
        ({"buffer_kb": 0}, "buffer_kb"),
        ({"buffer_access_cycles": 0}, "buffer_access_cycles"),
    ],
)
def test_config_errors_name_the_field(values: dict[str, int], field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        RayBufferConfig(**values)


def fast_reads(config: RayBufferConfig, requests: list[tuple[int, BankRequest]]) -> list[Any]:
    engine = FastEngine()
    logic = engine.add(FastRayBuffer(config), "rb")

    def dram(cycle: int, request: DramRequest) -> None:  # 1 + 10 + 1 cycles, as `build`
        response = DramResponse(request.tag, request.address, False, cycle, 0)
        engine.push(cycle + 12, logic, response)

    engine.route("rb", "dram_req", dram, 0)
    for cycle, request in requests:
        engine.push(cycle + 1, logic, request)
    engine.run()
    out = [
        (cycle + 1, msg.tag)
        for (name, port), items in engine.outputs.items()
        if port.startswith("bank_out")
        for cycle, msg in items
    ]
    acks = [(cycle + 1, msg.tag) for cycle, msg in engine.outputs.get(("rb", "acks"), [])]
    return sorted(out) + sorted(acks)


def test_fast_path_matches_the_worked_example() -> None:
    ends, waited = bank_conflict_cycles([0, 4, 1], SMALL, ready=1)
    assert ends == [3, 5, 3] and waited == 2


requests_strategy = st.lists(
    st.tuples(
        st.integers(0, 6),  # send cycle
        st.integers(0, 23),  # slot (resident below 10)
        st.sampled_from(["read", "write", "fill"]),
        st.sampled_from([-1, 0, 1, 2, 3]),  # via bank
        st.sampled_from([8, 32, 96]),
    ),
    min_size=1,
    max_size=12,
)


@settings(max_examples=60, deadline=None)
@given(requests_strategy)
def test_every_request_gets_exactly_one_response_and_fast_agrees(items: list[Any]) -> None:
    config = RayBufferConfig(simd_width=4, banks=4, buffer_kb=1)  # 10 resident slots
    requests = []
    # tags follow the drawn order, arrivals the drawn cycles: any order of tags over time
    timed = sorted(enumerate(items), key=lambda pair: pair[1][0])
    for tag, (cycle, slot, kind, via, size) in timed:
        group = {"group_tag": 100 + tag} if kind != "read" else {}
        via_bank = via if kind != "fill" else -1
        requests.append(
            (
                cycle,
                read(
                    tag,
                    slot,
                    lane=tag % 4,
                    kind=kind,
                    via_bank=via_bank,
                    data_bytes=size,
                    **group,
                ),
            )
        )
    sim, _buffer, data, acks, _dram = build(requests, config)
    sim.run(max_cycles=10_000)  # raises if any request or DRAM access went unanswered
    reads = sorted(msg.tag for _c, msg in data.log if isinstance(msg, BankData))
    assert reads == sorted(r.tag for _c, r in requests if r.kind == "read")
    assert sorted(ack.tag for _c, ack in acks.log) == sorted(
        r.group_tag for _c, r in requests if r.kind != "read"
    )
    detailed = sorted((c, m.tag) for c, m in data.log) + sorted((c, m.tag) for c, m in acks.log)
    assert detailed == fast_reads(config, requests)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 63), min_size=1, max_size=12))
def test_fast_bank_schedule_agrees_with_the_block_on_random_groups(slots: list[int]) -> None:
    sim, _buffer, data, _acks, _dram = build(
        [(0, read(k, slot, lane=k)) for k, slot in enumerate(slots)], SMALL
    )
    sim.run(max_cycles=1000)
    ends, _waited = bank_conflict_cycles(slots, SMALL, ready=1)
    assert sorted((c, m.tag) for c, m in data.log) == sorted(
        (end + 1, k) for k, end in enumerate(ends)
    )


class _Logic:
    """A `FastEngine` logic of a given lookahead that checks `horizon` as it handles its
    batches: against a scan of everything still pending (`pending`: (cycle, lookahead)
    per item), after pushing the later items `echo` asks for."""

    def __init__(self, lookahead: int, pending: list[tuple[int, int]], echo: Any) -> None:
        self.lookahead = lookahead
        self.pending = pending
        self.echo = echo
        self.handled = 0

    fast_engine: Any

    def key_of(self, msg: Any) -> Any:
        return msg

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        engine = self.fast_engine
        for _key, _item in batch:
            self.pending.remove((engine.now, self.lookahead))
            self.handled += 1
            for delay, logic in self.echo(self):
                self.pending.append((engine.now + delay, logic.lookahead))
                engine.push(engine.now + delay, logic, 0)
        expected = min((cycle + ahead for cycle, ahead in self.pending), default=NEVER)
        assert engine.horizon() == expected


def _logics(engine: FastEngine, echo: Any) -> tuple[list[_Logic], list[tuple[int, int]]]:
    pending: list[tuple[int, int]] = []
    logics = []
    for lookahead in (5, 1, 0, 3):
        logic = _Logic(lookahead, pending, echo)
        logic.fast_engine = engine
        logics.append(engine.add(logic, f"ahead{lookahead}"))
    return logics, pending


def test_horizon_is_the_least_pending_cycle_plus_its_logics_lookahead() -> None:
    engine = FastEngine()
    (slow, quick, immediate, _), _ = _logics(engine, lambda logic: ())
    assert engine.horizon() == NEVER
    engine.push(10, slow, 0)
    engine.push(13, quick, 0)
    assert engine.horizon() == 14  # 13 + 1 beats 10 + 5
    engine.push(12, slow, 0)
    engine.push(9, quick, 0)
    assert engine.horizon() == 10
    engine.push(11, immediate, 0)  # lookahead 0: the horizon is its cycle, if the earliest
    assert engine.horizon() == 10
    engine.push(9, immediate, 0)
    assert engine.horizon() == 9


@given(
    st.lists(st.tuples(st.integers(0, 60), st.integers(0, 3)), min_size=1, max_size=40),
    st.integers(0, 2**16),
)
@settings(max_examples=60, deadline=None)
def test_horizon_agrees_with_a_scan_of_every_pending_batch(
    pushes: list[tuple[int, int]], seed: int
) -> None:
    """Items pushed at random cycles to logics of lookaheads 5, 1, 0 and 3, each handled item
    pushing up to two more a few cycles on: at every batch, `horizon` equals the minimum over
    all that is still pending, the current cycle's remaining batches included."""
    rng = random.Random(seed)
    engine = FastEngine()
    budget = [60]

    def echo(_logic: _Logic) -> list[tuple[int, _Logic]]:
        count = min(budget[0], rng.choice((0, 1, 2)))
        budget[0] -= count
        return [(rng.choice((0, 1, 4, 9)), rng.choice(logics)) for _ in range(count)]

    logics, pending = _logics(engine, echo)
    for cycle, which in pushes:
        pending.append((cycle, logics[which].lookahead))
        engine.push(cycle, logics[which], 0)
    engine.run()
    assert not pending and sum(logic.handled for logic in logics) == len(pushes) + 60 - budget[0]


class _Seen:
    """A `FastEngine` logic noting (engine cycle, engine rank, message) for each item it
    handles, and emitting each message that is a number on its port ``out`` one cycle on."""

    def __init__(self) -> None:
        self.seen: list[tuple[int, int, Any]] = []

    fast_engine: Any
    emit: Any

    def key_of(self, msg: Any) -> Any:
        return 0

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        engine = self.fast_engine
        for _key, msg in batch:
            self.seen.append((engine.now, engine.rank, msg))
            if isinstance(msg, int):
                self.emit("out", engine.now, msg + 1)


def test_an_eager_route_is_handled_at_once_as_of_its_delivery_cycle() -> None:
    """A (rank 0) sends 7 on an eager 2-cycle route to B (rank 1) in its batch of cycle 5: B
    handles it during A's batch, seeing cycle 7 and its own rank, and what B sends then
    leaves as of cycle 7 (C has 8 at 8). A's cycle and rank are back after; B's later item
    of cycle 7 is a batch of its own."""
    engine = FastEngine()
    a, b, c = (engine.add(_Seen(), name) for name in "abc")
    for logic in (a, b, c):
        logic.fast_engine = engine
    engine.route("a", "out", b, 2, eager=True)
    engine.route("b", "out", c, 1)
    engine.push(5, a, 6)
    engine.push(7, b, "later")
    order: list[tuple[str, int, int]] = []  # (logic, engine cycle, rank) after each batch
    for name, logic in (("a", a), ("b", b), ("c", c)):
        handle = logic.handle

        def noted(batch: Any, name: str = name, handle: Any = handle) -> None:
            handle(batch)
            order.append((name, engine.now, engine.rank))

        logic.handle = noted
    engine.run()
    assert a.seen == [(5, 0, 6)]
    assert b.seen == [(7, 1, 7), (7, 1, "later")]
    assert c.seen == [(8, 2, 8)]
    # b's eager item inside a's batch (a's cycle and rank back after), then b's own batch
    assert order == [("b", 7, 1), ("a", 5, 0), ("b", 7, 1), ("c", 8, 2)]


def test_a_batch_is_claimed_only_when_it_would_run_next() -> None:
    """With C's (rank 2) item pending at cycle 10: a batch of C at 10 or of B (rank 1) at 11
    would run after it, B's at 10 before it (claimed: the engine moves to cycle 10, rank 1,
    and C's item still waits). Never during an eager route's handling, nor past the guard."""
    engine = FastEngine()
    a, b, c = (engine.add(_Seen(), name) for name in "abc")
    for logic in (a, b, c):
        logic.fast_engine = engine
    engine.push(10, c, "c10")
    assert not engine.claim_next(10, c)
    assert not engine.claim_next(11, b)
    assert (engine.now, engine.rank) == (0, -1)
    assert engine.claim_next(10, b)
    assert (engine.now, engine.rank) == (10, 1)
    assert engine.claim_next(9, a) and (engine.now, engine.rank) == (9, 0)
    claimed: list[bool] = []

    class _Claiming(_Seen):
        def handle(self, batch: list[tuple[Any, Any]]) -> None:
            claimed.append(engine.claim_next(3, b))

    eager = engine.add(_Claiming(), "eager")
    engine.route("a", "now", eager, 0, eager=True)
    a.emit("now", 2, "x")
    assert claimed == [False]
    engine.max_cycles = 5
    assert not engine.claim_next(6, a) and engine.claim_next(5, a)
    engine.run()
    assert c.seen == [(10, 2, "c10")]


def test_an_eager_route_as_the_last_act_moves_the_engine_on_and_may_hand_on() -> None:
    """A (rank 0) sends 7, as its batch's last act, on an eager `last` route to B (rank 1),
    2 cycles on: B handles it at once, as of cycle 7, and the engine stays there (not restored
    to A's cycle 5). B's own last act, `emit_last` on a function route whose target can
    ``take``, hands 8 on at cycle 8, where it may claim C's batch (nothing is pending before
    it). An ordinary function route, or one whose target cannot take, just calls it."""
    engine = FastEngine()
    a, b, c = (engine.add(_Seen(), name) for name in "abc")
    for logic in (a, b, c):
        logic.fast_engine = engine
    handed: list[tuple[int, Any, bool]] = []

    class _Door:
        def __call__(self, cycle: int, msg: Any) -> None:
            handed.append((cycle, msg, False))

        def take(self, cycle: int, msg: Any) -> None:
            claimed = engine.claim_next(cycle, c)
            handed.append((cycle, msg, claimed))
            if claimed:
                c.handle([(None, msg)])

    class _Handing(_Seen):
        def handle(self, batch: list[tuple[Any, Any]]) -> None:
            super().handle(batch)
            self.emit_last("door", engine.now, batch[-1][1] + 1)

    b = engine.add(_Handing(), "b2")
    b.fast_engine = engine
    engine.route("a", "out", b, 2, eager=True, last=True)
    engine.route("b2", "door", _Door(), 1)
    engine.push(5, a, 6)
    engine.push(9, c, "later")
    engine.run()
    assert a.seen == [(5, 0, 6)]
    assert b.seen == [(7, 3, 7)]  # as of cycle 7, its own rank
    assert handed == [(8, 8, True)]  # C's batch of cycle 9 comes after
    assert c.seen == [(8, 2, 8), (9, 2, "later")]
    assert engine.outputs[("b2", "out")] == [(7, 8)]  # B's ordinary emit: unrouted
    # with C's batch pending at cycle 20, one at 21 cannot be claimed (the door does not)
    engine.push(20, c, "first")
    b.emit_last("door", 20, 21)
    assert handed[-1] == (21, 21, False)


def test_an_eager_last_route_inside_an_eager_handling_is_not_last() -> None:
    """A's batch sends on a plain eager route to B, whose handling sends on an eager `last`
    route to C: C handles it at once, but it is not the last act of A's batch, so C may not
    claim a batch, and A's cycle and rank are back after."""
    engine = FastEngine()
    a, b = (engine.add(_Seen(), name) for name in "ab")
    claimed: list[bool] = []

    class _Claiming(_Seen):
        def handle(self, batch: list[tuple[Any, Any]]) -> None:
            super().handle(batch)
            claimed.append(engine.claim_next(engine.now + 1, a))

    c = engine.add(_Claiming(), "c")
    for logic in (a, b, c):
        logic.fast_engine = engine
    engine.route("a", "out", b, 1, eager=True)
    engine.route("b", "out", c, 1, eager=True, last=True)
    after: list[tuple[int, int]] = []
    handle = a.handle
    a.handle = lambda batch: (handle(batch), after.append((engine.now, engine.rank)))  # type: ignore[method-assign]
    engine.push(5, a, 6)
    engine.run()
    assert (b.seen, c.seen) == ([(6, 1, 7)], [(7, 2, 8)])
    assert claimed == [False]
    assert after == [(5, 0)]


def test_the_bank_schedule_books_the_one_port_rule_and_refuses_an_aliased_calendar() -> None:
    """`BankSchedule.reserve` is `book_bank_port` on the buffer's calendar: two same-cycle
    32-byte accesses to bank 0 take [5, 7) and [7, 9); bank 1 is free; buffer 1 has its own
    ports. A booking a whole calendar later than another on one port is a model error."""
    schedule = BankSchedule(SMALL)
    assert schedule.reserve(0, 0, 5, 32) == (5, 7)
    assert schedule.reserve(0, 0, 5, 32) == (7, 9)
    assert schedule.reserve(0, 1, 5, 32) == (5, 7)
    assert schedule.reserve(1, 0, 5, 32) == (5, 7)
    schedule.reserve(0, 2, PORT_CALENDAR_CYCLES + 3, 32)
    with pytest.raises(ModelError, match="PORT_CALENDAR_CYCLES"):
        schedule.reserve(0, 2, 3, 32)
