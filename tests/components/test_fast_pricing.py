"""Group pricing of the fast path (components.fast_pricing): hand-worked cycles."""

from __future__ import annotations

import numpy as np

from components import fast_pricing as fp
from components import interconnect as ic
from components import rule_counts as rc
from components.interconnect import InterconnectConfig, InterconnectLogic
from components.ray_buffer import NO_COPY_REACH, ONE_BANK, arbitration_order
from streamray_des.machine.topology import LinkConfig

#: `copy_reach` of an interconnect without bank copies (neighbours in place, full).
NO_COPY = NO_COPY_REACH
#: The default links: one cycle each.
WIRES = fp.wires_of(LinkConfig())


def _state(lanes: int, banks: int) -> tuple:
    agu_free = np.zeros(lanes, dtype=np.int64)
    ports = np.zeros((2, banks, 64), dtype=np.int64)  # each bank port's calendar
    booked = np.zeros((64, lanes, 2), dtype=np.int64)  # (held, next free) per slot
    counts = np.zeros(rc.COUNT_SLOTS, dtype=np.int64)
    return agu_free, ports, booked, counts


def busy_until(ports: np.ndarray, buffer: int) -> list[int]:
    """Per bank of `buffer`, the cycle after its last booked one (0: never booked)."""
    return ports[buffer].max(axis=1).tolist()


def gathers(
    agu_free: np.ndarray,
    ports: np.ndarray,
    booked: np.ndarray,
    counts: np.ndarray,
    lane_operands: np.ndarray,
    routes: np.ndarray,
    lengths: np.ndarray,
    slots: np.ndarray,
    now: int,
    occupancy: int,
    resident: int,
    lanes: int,
    reach: int,
    wires: np.ndarray,
    records: np.ndarray,
    miss_ready: np.ndarray,
) -> int:
    """`price_gathers_in_order` of a one-block step from buffer 0 on `lanes` banks, with no
    results pending, no port recovery, 1-cycle muxes and AGUs: the missing elements."""
    n = len(slots)
    missing, missed = fp.price_gathers_in_order(
        agu_free, ports, booked, counts, lane_operands, routes, lengths, slots, now, 0,
        occupancy, 0, resident, lanes, lanes, reach, 1, wires, 1, records, miss_ready,
        np.zeros(2 * n, dtype=np.int64), np.zeros(n, dtype=np.int64), 1, ONE_BANK,
        np.zeros((n, 3), dtype=np.int64), np.zeros((0, 5), dtype=np.int64), 0, 0, occupancy,
        np.zeros((0, 5), dtype=np.int64), np.zeros(0, dtype=np.int64),
        *fp.same_cycle_rank(n, 1, lanes),
    )  # fmt: skip
    assert missed == 0
    return int(missing)


def _routes(lanes: int, banks: int, variant: str = "neighbours") -> tuple:
    logic = InterconnectLogic()
    logic._init_logic(
        InterconnectConfig(simd_width=lanes, banks=banks, interconnect=variant)  # type: ignore[arg-type]
    )
    return logic.operand_routes, logic.result_routes


class FirstFreeSlot:
    """Brute-force reference of the mux rule: a set of booked slots per lane, scanned."""

    def __init__(self, lanes: int) -> None:
        self.booked: list[set[int]] = [set() for _ in range(lanes)]

    def take(self, lane: int, ready: int) -> int:
        cycle = ready
        while cycle in self.booked[lane]:
            cycle += 1
        self.booked[lane].add(cycle)
        return cycle


def test_take_slot_books_the_first_free_slot() -> None:
    _agu, _bank, booked, counts = _state(2, 2)
    for ready, expected in [(5, 5), (5, 6), (4, 4), (5, 7), (3, 3), (3, 8)]:
        assert ic.take_slot(booked, counts, 0, ready) == expected
    assert counts[rc.OVERFLOW] == 0


def test_take_slot_skips_runs_of_booked_slots_exactly_as_a_scan() -> None:
    """Random takes on 3 muxes, clustered so that long runs of booked slots form: the ring's
    next-free pointers give the brute-force scan's cycle at every take."""
    rng = np.random.default_rng(7)
    _agu, _bank, _ring, counts = _state(3, 3)
    booked = np.zeros((1024, 3, 2), dtype=np.int64)
    reference = FirstFreeSlot(3)
    for _ in range(600):
        lane, ready = int(rng.integers(3)), int(rng.integers(0, 40))
        assert ic.take_slot(booked, counts, lane, ready) == reference.take(lane, ready)
    assert counts[rc.OVERFLOW] == 0


def test_take_slot_counts_a_booking_a_ring_ahead_of_a_take() -> None:
    """Slot 70 is booked; a take at 3 (ring of 64) may need entries slot 70 has reused."""
    _agu, _bank, booked, counts = _state(1, 1)
    ic.take_slot(booked, counts, 0, 70)
    ic.take_slot(booked, counts, 0, 3)
    assert counts[rc.OVERFLOW] == 1


def test_take_slot_counts_a_ring_overflow() -> None:
    _agu, _bank, booked, counts = _state(1, 1)
    ic.take_slot(booked, counts, 0, 64 + 3)  # same ring entry as cycle 3
    ic.take_slot(booked, counts, 0, 3)
    assert counts[rc.OVERFLOW] > 0


def test_book_route_two_hops_waits_for_a_taken_slot() -> None:
    _agu, _bank, booked, counts = _state(4, 4)
    routes = np.array([[[1, 2]]], dtype=np.int64)
    lengths = np.array([[2]], dtype=np.int64)
    booked[11, 2] = 11 + 1  # mux 2's slot 11 is taken (entries hold cycle + 1, next free 12)
    arrival, waited = ic.book_route(booked, counts, routes, lengths, 0, 0, 10, 1)
    # mux 1 at 10 (ready 11), mux 2 at 12 (11 taken): arrives 13, one cycle waited
    assert (arrival, waited) == (13, 1)
    assert counts[rc.I_MUX] == 2 and counts[rc.I_CONFLICT] == 1 and counts[rc.I_MULTI_HOP] == 1


def test_gathers_two_elements_in_one_bank() -> None:
    """N = B = 2, slots 0 and 2 (both bank 0, AGU 0), 2-cycle port, 1-cycle links and muxes.

    element 0 (lane 0): AGU [0,1), buffer at 2, port [2,4), mux 0 at 5 -> 6, lane at 7.
    element 1 (lane 1): AGU [1,2), buffer at 3, port [4,6) (1 cycle waited), mux 1 at 7 -> 8,
    lane at 9: the group's last arrival, its cause the bank conflict.
    """
    agu_free, ports, booked, counts = _state(2, 2)
    (routes, lengths), _ = _routes(2, 2)
    lane_operands = np.zeros(2, dtype=np.int64)
    records = np.full((1, 4), 99, dtype=np.int64)  # rows are set by the call
    miss = np.zeros(2, dtype=np.int64)
    slots = np.array([0, 2], dtype=np.int64)
    missing = gathers(
        agu_free, ports, booked, counts, lane_operands, routes, lengths, slots, 0, 2, 1000, 2,
        NO_COPY, WIRES, records, miss,
    )  # fmt: skip
    assert missing == 0
    assert records.tolist() == [[2, 9, 1, ic.CAUSE_BANK]]
    assert miss.tolist() == [-1, -1]
    assert agu_free.tolist() == [2, 0]
    assert busy_until(ports, 0) == [6, 0]
    assert booked[5, 0, 0] == 5 + 1 and booked[7, 1, 0] == 7 + 1
    assert counts[rc.R_CONFLICT] == 1 and counts[rc.R_HITS] == 2
    assert counts[rc.A_COMPUTED] == 2 and counts[rc.I_OPERANDS] == 2


def test_gathers_crosses_each_link_with_its_own_latency() -> None:
    """The case above with links AFU -> buffer 3, bank -> interconnect 2, interconnect -> lane 4.

    element 0: AGU [0,1), buffer at 4, port [4,6), mux 0 at 8 -> 9, lane at 13.
    element 1: AGU [1,2), buffer at 5, port [6,8) (1 cycle waited), mux 1 at 10 -> 11, lane
    at 15.
    """
    agu_free, ports, booked, counts = _state(2, 2)
    (routes, lengths), _ = _routes(2, 2)
    records = np.full((1, 4), 99, dtype=np.int64)
    wires = fp.wires_of(LinkConfig(afu_to_buffer=3, bank_to_interconnect=2, interconnect_to_lane=4))
    gathers(
        agu_free, ports, booked, counts, np.zeros(2, dtype=np.int64), routes, lengths,
        np.array([0, 2], dtype=np.int64), 0, 2, 1000, 2, NO_COPY, wires, records,
        np.zeros(2, dtype=np.int64),
    )  # fmt: skip
    assert records.tolist() == [[2, 15, 1, ic.CAUSE_BANK]]
    assert booked[8, 0, 0] == 8 + 1 and booked[10, 1, 0] == 10 + 1


def test_results_cross_each_link_with_its_own_latency() -> None:
    """Lanes 0, 1 send results for slots 1, 0 at 10 with links lane -> interconnect 3 and
    interconnect -> AFU 2: mux 1 / mux 0 at 13 -> 14, AFU at 16."""
    _agu, _ports, booked, counts = _state(2, 2)
    _, (routes, lengths) = _routes(2, 2)
    pending = np.zeros((4, 5), dtype=np.int64)
    wires = fp.wires_of(LinkConfig(lane_to_interconnect=3, interconnect_to_afu=2))
    fp.route_results(
        booked, counts, np.zeros(2, dtype=np.int64), routes, lengths,
        np.array([1, 0], dtype=np.int64), 2, 7, 3, 10, 2, 1, wires, pending, 0, 1000,
    )  # fmt: skip
    assert pending[:2, 0].tolist() == [16, 16]


def test_gathers_leaves_a_capacity_miss_to_the_message_path() -> None:
    agu_free, ports, booked, counts = _state(2, 2)
    (routes, lengths), _ = _routes(2, 2)
    records = np.array([[0, -1, 0, 0]], dtype=np.int64)
    miss = np.zeros(2, dtype=np.int64)
    missing = gathers(
        agu_free, ports, booked, counts, np.zeros(2, dtype=np.int64), routes, lengths,
        np.array([0, 5], dtype=np.int64), 0, 2, 4, 2, NO_COPY, WIRES, records, miss,
    )  # fmt: skip
    assert missing == 1
    # slot 5 >= 4 resident slots: its address is ready at 1 (AGU 1), nothing else booked
    assert miss.tolist() == [-1, 1]
    assert records.tolist() == [[1, 7, 0, ic.CAUSE_NONE]]
    assert counts[rc.R_HITS] == 1 and counts[rc.A_BANK_REQUESTS] == 2


def test_a_bank_port_fills_a_gap_and_in_ready_order_is_busy_until() -> None:
    ring = np.zeros((2, 1, 16), dtype=np.int64)
    counts = np.zeros(rc.COUNT_SLOTS, dtype=np.int64)
    assert fp.book_bank(ring, counts, 0, 0, 10, 2, 0) == (12, 0)  # [10, 12)
    assert fp.book_bank(ring, counts, 0, 0, 4, 2, 0) == (6, 0)  # [4, 6): the gap before 10
    assert fp.book_bank(ring, counts, 0, 0, 9, 2, 0) == (14, 3)  # 10 is taken: [12, 14)
    assert fp.book_bank(ring, counts, 0, 0, 7, 3, 0) == (10, 0)  # [7, 10) fits before 10
    assert counts[rc.R_BANK_ACCESSES] == 4 and counts[rc.R_CONFLICT] == 3
    assert counts[rc.OVERFLOW] == 0
    fp.book_bank(ring, counts, 1, 0, 4, 1, 0)  # buffer 1 has its own calendar
    assert counts[rc.R_CONFLICT] == 3
    in_order = np.zeros((2, 1, 64), dtype=np.int64)
    free = 0  # busy-until, by hand: start = max(ready, free), free = start + 2
    for ready in (0, 1, 1, 6, 7, 20, 20):
        start = max(ready, free)
        free = start + 2
        assert fp.book_bank(in_order, counts, 0, 0, ready, 2, 0) == (free, start - ready)


def test_a_bank_port_calendar_counts_an_overflow() -> None:
    ring = np.zeros((2, 1, 16), dtype=np.int64)
    counts = np.zeros(rc.COUNT_SLOTS, dtype=np.int64)
    fp.book_bank(ring, counts, 0, 0, 16 + 3, 1, 0)  # same ring entry as cycle 3
    fp.book_bank(ring, counts, 0, 0, 3, 1, 0)
    assert counts[rc.OVERFLOW] == 1


def test_the_heap_pops_in_key_order() -> None:
    heap = np.zeros(8, dtype=np.int64)
    size = 0
    for key in (5, 1, 7, 3, 3, 0, 9, 2):
        size = fp._heap_push(heap, size, key)
    popped = []
    while size:
        popped.append(fp._heap_pop(heap, size))
        size -= 1
    assert popped == [0, 1, 2, 3, 3, 5, 7, 9]


def test_simple_gathers_book_each_access_when_it_is_ready() -> None:
    """N = B = 2, simple, slots [1, 3 | 0], 2-cycle ports, 1-cycle AGUs, links and muxes.

    AGUs: slots 1 and 3 on AGU 1 (ready 1, 2; at the buffer 2, 3), slot 0 on AGU 0 (ready
    1, at the buffer 2). In (cycle, element) order:
    2: element 0 reads bank 1 [2,4) (its lane 0 is not bank 1's home: a copy via bank 0);
       element 2 reads bank 0 [2,4), to the interconnect at 5;
    3: element 1 reads bank 1 [4,6) (1 cycle waited), to the interconnect at 7;
    4: element 0's copy into bank 0 [4,6); 6: its read out of bank 0 [6,8), interconnect at 9.
    Muxes: element 2 at 5 -> lane at 7, element 1 at 7 -> lane at 9 (bank conflict),
    element 0 at 9 -> lane at 11. Booking element 0's chain at once (as the other variants
    do) would have taken bank 0 for [4,8) first and made element 2 wait for it.
    """
    agu_free, _bank, booked, counts = _state(2, 2)
    ring = np.zeros((2, 2, 64), dtype=np.int64)
    (routes, lengths), _ = _routes(2, 2, "simple")
    lane_operands = np.zeros(2, dtype=np.int64)
    records = np.full((2, 4), 99, dtype=np.int64)
    miss = np.zeros(3, dtype=np.int64)
    heap, waits = np.zeros(3, dtype=np.int64), np.zeros(3, dtype=np.int64)
    missing, missed = fp.price_gathers_in_order(
        agu_free, ring, booked, counts, lane_operands, routes, lengths,
        np.array([1, 3, 0], dtype=np.int64), 0, 0, 2, 0, 1000, 2, 2, 0, 1, WIRES, 1, records,
        miss, heap, waits, 1, ONE_BANK, np.zeros((3, 3), dtype=np.int64),
        np.zeros((0, 5), dtype=np.int64), 0, 0, 2, np.zeros((0, 5), dtype=np.int64),
        np.zeros(0, dtype=np.int64), *fp.same_cycle_rank(3, 1, 2),
    )  # fmt: skip
    assert (missing, missed) == (0, 0)
    assert records.tolist() == [[2, 11, 0, ic.CAUSE_NONE], [1, 7, 0, ic.CAUSE_NONE]]
    bank0 = [c for c in range(64) if ring[0, 0, c] == c + 1]
    bank1 = [c for c in range(64) if ring[0, 1, c] == c + 1]
    assert bank0 == [2, 3, 4, 5, 6, 7] and bank1 == [2, 3, 4, 5]
    assert counts[rc.R_COPIES] == 1 and counts[rc.R_HITS] == 3
    assert counts[rc.R_BANK_ACCESSES] == 5 and counts[rc.R_CONFLICT] == 1
    assert lane_operands.tolist() == [2, 1]


def test_gathers_in_order_book_a_later_result_when_it_is_ready() -> None:
    """N = B = 2, simple; the step's gather of slot 1 to lane 0 accepted at 0 and a result for
    slot 0 from lane 0 reaching the AFU at 1 (after the gathers were accepted).

    Gather: AGU 1 ready 1, at the buffer 2: bank 1 [2,4), copy into bank 0 ready 4. Result:
    AGU 0 [1,2), at the buffer 3: bank 0 [3,5), so the copy waits to [5,7), its read out
    [7,9), interconnect at 10, lane at 12 (bank conflict). The message path books the same
    (the buffer takes each request when it arrives); booking the result after the whole
    gather chain (when the AFU next takes results) had it wait to [8,10) and the operand
    arrive at 11."""
    agu_free, _bank, booked, counts = _state(2, 2)
    ring = np.zeros((2, 2, 64), dtype=np.int64)
    (routes, lengths), _ = _routes(2, 2, "simple")
    records = np.zeros((1, 4), dtype=np.int64)
    pending = np.array([[1, 0, 0, 6, 0]], dtype=np.int64)  # [at the AFU, slot, lane, step, group]
    missing, missed = fp.price_gathers_in_order(
        agu_free, ring, booked, counts, np.zeros(2, dtype=np.int64), routes, lengths,
        np.array([1], dtype=np.int64), 0, 0, 2, 0, 1000, 2, 2, 0, 1, WIRES, 1, records,
        np.zeros(1, dtype=np.int64), np.zeros(2, dtype=np.int64), np.zeros(1, dtype=np.int64),
        1, ONE_BANK, np.zeros((1, 3), dtype=np.int64), pending, 1, 0, 2,
        np.zeros((1, 5), dtype=np.int64), np.zeros(1, dtype=np.int64),
        *fp.same_cycle_rank(1, 1, 2),
    )  # fmt: skip
    assert (missing, missed) == (0, 0)
    assert records[0].tolist() == [1, 12, 0, ic.CAUSE_BANK]
    bank0 = [c for c in range(64) if ring[0, 0, c] == c + 1]
    assert bank0 == [3, 4, 5, 6, 7, 8]
    assert agu_free.tolist() == [2, 1]
    assert counts[rc.R_BANK_ACCESSES] == 4 and counts[rc.R_CONFLICT] == 1


def test_results_wait_for_the_afu_then_write_in_arrival_order() -> None:
    """Lanes 0, 1 send results for slots 1, 0 at 10: mux 1 / mux 0 at 11 -> 12, AFU at 13;
    AGU 1 / AGU 0 [13,14), ports of bank 1 / bank 0 [15,17)."""
    agu_free, ports, booked, counts = _state(2, 2)
    _, (routes, lengths) = _routes(2, 2)
    pending = np.zeros((4, 5), dtype=np.int64)
    count, missing = fp.route_results(
        booked, counts, np.zeros(2, dtype=np.int64), routes, lengths,
        np.array([1, 0], dtype=np.int64), 2, 7, 3, 10, 2, 1, WIRES, pending, 0, 1000,
    )  # fmt: skip
    assert (count, missing) == (2, 0)
    assert pending[:2].tolist() == [[13, 1, 0, 7, 3], [13, 0, 1, 7, 3]]
    misses = np.zeros((4, 5), dtype=np.int64)
    order = np.zeros(4, dtype=np.int64)
    args = (0, 2, 0, 1000, 2, 2, NO_COPY, WIRES, 1, True, misses, order)
    assert fp.write_results(agu_free, ports, counts, pending, count, 12, *args) == (2, 0)
    assert fp.write_results(agu_free, ports, counts, pending, count, 13, *args) == (0, 0)
    assert agu_free.tolist() == [14, 14]
    assert busy_until(ports, 0) == [17, 17]
    assert counts[rc.I_RESULTS] == 2 and counts[rc.R_BANK_ACCESSES] == 2


def test_the_afu_takes_results_by_arrival_then_sending_order_and_keeps_the_rest() -> None:
    """Six pending rows (arrival cycles 9, 5, 12, 5, 7, 9; slot = row); taken by cycle 9, all
    misses (nothing resident), so `misses` lists them in the order taken: by arrival, ties
    in row order: rows 1, 3, 4, 0, 5. Row 2 stays, alone and first."""
    agu_free, ports, _booked, counts = _state(2, 2)
    arrivals = [9, 5, 12, 5, 7, 9]
    pending = np.array([[a, row, row % 2, 0, 0] for row, a in enumerate(arrivals)], np.int64)
    misses = np.zeros((6, 5), dtype=np.int64)
    order = np.full(6, -1, dtype=np.int64)
    left, missed = fp.write_results(
        agu_free, ports, counts, pending, 6, 9, 0, 2, 0, 0, 2, 2, NO_COPY, WIRES, 1, True, misses,
        order,
    )  # fmt: skip
    assert (left, missed) == (1, 5)
    assert misses[:5, 1].tolist() == [1, 3, 4, 0, 5]
    assert pending[0].tolist() == [12, 2, 0, 0, 0]


class _Dram:
    """A DRAM stub: every request answered 10 cycles after it arrives."""

    def __init__(self, engine) -> None:
        self.engine = engine
        self.requests: list[tuple[int, int]] = []

    def submit(self, cycle, request, reply) -> None:
        from components.dram import DramResponse

        self.requests.append((cycle, request.address))
        response = DramResponse(request.tag, request.address, False, cycle + 10, 10, 96)
        self.engine.push(cycle + 10, reply, response)


class _Control:
    def __init__(self) -> None:
        self.acks: list[tuple[int, int]] = []

    def key_of(self, msg):
        return (0, msg.tag)

    def handle(self, batch) -> None:
        self.acks.extend((self.fast_engine.now, msg.tag) for _key, msg in batch)


def test_fill_reads_dram_then_writes_each_record_and_acks_the_group() -> None:
    """N = B = 2, a 2-record fill of buffer 1 accepted at 0: AGUs 0 and 1 [0,1), the buffer has
    both at 2, the DRAM at 3 (answers at 13); 96-byte records hold a port 2 x 3 = 6 cycles:
    written [13,19) in banks 0 and 1; the group's ack reaches stream control at 20."""
    from types import SimpleNamespace

    from components.afu import AfuConfig, AfuRequest, FastAfu
    from components.ray_buffer import FastRayBuffer, RayBufferConfig
    from streamray_des.kernel.fast_engine import FastEngine

    engine = FastEngine()
    afu = engine.add(FastAfu(AfuConfig(simd_width=2, banks=2)), "afu")
    buffer = FastRayBuffer(RayBufferConfig(simd_width=2, banks=2, record_bytes=96))
    logic = InterconnectLogic()
    logic._init_logic(InterconnectConfig(simd_width=2, banks=2))
    compute = SimpleNamespace(use_pricer=lambda _pricer: None)  # no kernel control here
    pricer = fp.GroupPricer(afu, buffer, logic, compute, 16, links=LinkConfig())
    pricer.dram, pricer.fast_engine = _Dram(engine), engine
    engine.add(pricer.completions, "fills")
    control = engine.add(_Control(), "control")
    control.fast_engine = engine
    pricer.completions.fast_engine = engine
    pricer.completions.control = control
    engine.push(0, afu, AfuRequest(7, -1, 0, 1, "sequential", (), 0, 1, 2, True, 96))
    engine.run()
    base = buffer.config.record_address(1, 0)
    assert pricer.dram.requests == [(3, base), (3, base + 96)]
    assert control.acks == [(20, 7)]
    assert busy_until(buffer.schedule.ports, 1) == [19, 19]
    assert buffer.counts["hits"] == 2 and buffer.counts["bank_accesses"] == 2
    assert afu.counts["groups"] == 1


def test_a_recovering_bank_port_waits_after_each_access() -> None:
    """`port_recovery_cycles` = 1: an access holds its port 2 cycles and the port rests 1 more.
    Ready at 0, 0 and 5: [0, 2) rest 2, [3, 5) rest 5, [6, 8); the data is ready at 2, 5, 8."""
    ring = np.zeros((2, 1, 64), dtype=np.int64)
    counts = np.zeros(rc.COUNT_SLOTS, dtype=np.int64)
    assert fp.book_bank(ring, counts, 0, 0, 0, 2, 1) == (2, 0)
    assert fp.book_bank(ring, counts, 0, 0, 0, 2, 1) == (5, 3)
    assert fp.book_bank(ring, counts, 0, 0, 5, 2, 1) == (8, 1)


def test_a_steps_accesses_are_ranked_in_the_ray_buffers_same_cycle_order() -> None:
    # Three elements on two lanes (element 2 is group 1's lane 0), records of two blocks:
    # by group, lane, then every read before any write, then block (the ray buffer's
    # `arbitration_order`). Entry 2 * (element * blocks + block) + kind (read 0, write 1).
    rank, entry_at = fp.same_cycle_rank(3, 2, 2)
    expected = [0, 2, 1, 3, 4, 6, 5, 7, 8, 10, 9, 11]
    assert entry_at.tolist() == expected
    assert [rank[e] for e in expected] == list(range(12))
    by_order = sorted(
        range(12),
        key=lambda e: arbitration_order(
            0, (e // 2) // 2 // 2, (e // 2) // 2 % 2, ("read", "write")[e % 2], e // 2 % 2
        ),
    )
    assert by_order == expected
