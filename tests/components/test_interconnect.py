"""Interconnect: neighbour vs non-neighbour transfers in each variant, conflicts, broadcasts."""

from __future__ import annotations

import random
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.afu import AfuConfig, AfuRequest
from components.interconnect import (
    CAUSE_NAMES,
    Interconnect,
    InterconnectConfig,
    book_route,
    hops,
    operand_cause,
    result_route,
    route,
)
from components.messages import AddressToAfu, LaneOperand, LaneResult, SceneBroadcast
from components.ray_buffer import (
    NO_COPY_REACH,
    BankData,
    RayBufferConfig,
    copy_reach,
    via_lane,
)
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.model_errors import CycleLimitError, ModelError
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink, Source
from tests.components.memory_side_rig import build_memory_side
from tests.components.pricer_rig import gather_records, pricer_side

LANES = 4


def config(variant: str = "neighbours", delay: int = 1, **kw: Any) -> InterconnectConfig:
    """A 4-lane interconnect; in place unless `stream_assembly` is given (these tests follow
    operands over every hop; aligned assembly copies the far ones instead)."""
    kw.setdefault("stream_assembly", "in_place")
    return InterconnectConfig(
        simd_width=LANES,
        banks=LANES,
        interconnect=variant,  # type: ignore[arg-type]
        interconnect_delay_cycles=delay,
        **kw,
    )


def run_interconnect(
    messages: list[tuple[int, Any]],
    cfg: InterconnectConfig,
    port: str = "bank_in",
    counts: list[int] | None = None,
    afu_count: int = 0,
) -> tuple[Simulation, Interconnect, list[Sink], Sink]:
    """Source -> interconnect port -> one Sink per lane (and one for to_afu); links of 1."""
    sim = Simulation(trace=True)
    source = Source(sim, "source", messages)
    ic = Interconnect(sim, "ic", cfg)
    counts = counts if counts is not None else [0] * LANES
    sinks = [Sink(sim, f"lane{q}", count=counts[q]) for q in range(LANES)]
    afu = Sink(sim, "afu", count=afu_count)
    target = getattr(ic, port) if port != "from_lane" else None
    if target is None:
        raise AssertionError
    sim.connect(source.out, target, latency_cycles=1, capacity=64)
    for q in range(LANES):
        sim.connect(ic.lane_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
        sim.connect(ic.scene_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
    sim.connect(ic.to_afu, afu.inp, latency_cycles=1, capacity=64)
    return sim, ic, sinks, afu


def data(bank: int, lane: int, group: int = 0) -> BankData:
    return BankData(group * 10 + lane, 0, group, lane, bank, bank)


def arrival(sinks: list[Sink], lane: int) -> list[int]:
    return [cycle for cycle, _msg in sinks[lane].log]


def test_routes_of_each_variant() -> None:
    assert route(2, 2, "neighbours") == [2]  # own bank
    assert route(1, 2, "neighbours") == [2]  # left neighbour
    assert route(3, 2, "neighbours") == [2]  # right neighbour
    assert route(0, 3, "neighbours") == [1, 2, 3]  # three hops
    assert route(3, 0, "neighbours") == [2, 1, 0]
    assert route(0, 3, "full") == [3]
    assert route(2, 2, "simple") == [2]
    with pytest.raises(ModelError, match="bank-to-bank copy"):
        route(1, 2, "simple")
    assert [hops(0, 3, v) for v in ("neighbours", "full", "simple")] == [3, 1, 1]
    assert result_route(3, 0, "neighbours", NO_COPY_REACH) == [2, 1, 0]
    assert result_route(1, 0, "neighbours", NO_COPY_REACH) == [0]
    assert result_route(1, 0, "simple", 0) == [1]
    # aligned stream assembly: a result two or more lanes from its bank leaves through the
    # lane's own bank (the AFU copies it on); a neighbour's bank is one hop
    assert result_route(3, 0, "neighbours", 1) == [3]
    assert result_route(1, 0, "neighbours", 1) == [0]


def test_stream_assembly_rule_copies_what_the_interconnect_cannot_carry_in_reach() -> None:
    assert copy_reach("simple", "in_place") == copy_reach("simple", "aligned") == 0
    assert copy_reach("neighbours", "aligned") == 1
    assert copy_reach("neighbours", "in_place") == NO_COPY_REACH
    assert copy_reach("full", "aligned") == NO_COPY_REACH  # any bank is one hop away
    rule = python_of(via_lane)
    for compiled in (via_lane, rule):
        assert [compiled(bank, 1, 1) for bank in range(4)] == [-1, -1, -1, 1]
        assert [compiled(bank, 1, 0) for bank in range(4)] == [1, -1, 1, 1]
        assert [compiled(bank, 1, NO_COPY_REACH) for bank in range(4)] == [-1] * 4


@pytest.mark.parametrize(
    ("variant", "bank", "lane", "expected"),
    [
        # IC receives at 1; one slot at 1, +1 delay: sent at 2, arrives at the lane at 3.
        ("neighbours", 2, 2, 3),  # own
        ("neighbours", 1, 2, 3),  # neighbour
        # bank 0 -> lane 3: slots on muxes 1, 2, 3 at cycles 1, 2, 3; sent 4, arrives 5.
        ("neighbours", 0, 3, 5),
        ("full", 0, 3, 3),
        ("full", 2, 2, 3),
        ("simple", 2, 2, 3),
    ],
)
def test_neighbour_and_non_neighbour_transfers(
    variant: str, bank: int, lane: int, expected: int
) -> None:
    counts = [1 if q == lane else 0 for q in range(LANES)]
    sim, ic, sinks, _afu = run_interconnect([(0, data(bank, lane))], config(variant), counts=counts)
    sim.run(max_cycles=100)
    assert arrival(sinks, lane) == [expected]
    assert isinstance(sinks[lane].log[0][1], LaneOperand)
    assert ic.counted("mux_transfers") == len(route(bank, lane, variant))


def test_simple_rejects_a_non_own_bank() -> None:
    sim, *_ = run_interconnect([(0, data(1, 2))], config("simple"), counts=[0, 0, 1, 0])
    with pytest.raises(ModelError, match="bank-to-bank copy"):
        sim.run(max_cycles=100)


def test_pipeline_registers_double_each_hop() -> None:
    # delay 2: own transfer slot 1, arrives at the next stage 3, at the lane 4. Three hops:
    # slots 1, 3, 5, ready 7, arrives 8.
    sim, _ic, sinks, _afu = run_interconnect(
        [(0, data(2, 2)), (0, data(0, 3))], config(delay=2), counts=[0, 0, 1, 1]
    )
    sim.run(max_cycles=100)
    assert arrival(sinks, 2) == [4] and arrival(sinks, 3) == [8]


def test_two_transfers_into_one_mux_serialise() -> None:
    # Group 0 lane 2 from bank 1 and group 1 lane 2 from bank 3 both need mux 2 at cycle 1:
    # group 0 (first in order) takes slot 1 (arrives 3), group 1 slot 2 (arrives 4).
    sim, _ic, sinks, _afu = run_interconnect(
        [(0, data(3, 2, group=1)), (0, data(1, 2, group=0))], config(), counts=[0, 0, 2, 0]
    )
    sim.run(max_cycles=100)
    assert [(c, m.group) for c, m in sinks[2].log] == [(3, 0), (4, 1)]
    stats = sim.stats.to_dict()
    assert stats["ic.mux2.interconnect_conflict_cycles"] == 1
    assert stats["ic.mux2.slots_used"] == 2 and stats["ic.conflict_wait_cycles"] == 1


def test_multi_hop_transfers_take_slots_on_the_way() -> None:
    # bank 0 -> lane 3 (muxes 1,2,3 at 1,2,3) and bank 2 -> lane 2 (mux 2 at 1): no clash at
    # mux 2 (cycle 1 vs 2), so lane 2 gets its data at 3 and lane 3 at 5.
    # bank 0 -> lane 3 and bank 1 -> lane 2 (mux 2 at cycle 1) also pass; but bank 3 -> lane 2
    # in group 1 wants mux 2 at 1 after group 0's lane 2: slot 2 is taken by the multi-hop
    # transfer, so it gets slot 3 and arrives at 5.
    sim, _ic, sinks, _afu = run_interconnect(
        [(0, data(0, 3)), (0, data(2, 2)), (0, data(3, 2, group=1))],
        config(),
        counts=[0, 0, 2, 1],
    )
    sim.run(max_cycles=100)
    assert arrival(sinks, 3) == [5]
    assert arrival(sinks, 2) == [3, 5]


def test_broadcast_reaches_every_lane() -> None:
    # One SceneBroadcast: one slot on every mux at 1, delivered to all lanes at 3.
    sim, ic, sinks, _afu = run_interconnect(
        [(0, SceneBroadcast(0, 0x40))], config(), port="scratchpad", counts=[1] * LANES
    )
    sim.run(max_cycles=100)
    assert [arrival(sinks, q) for q in range(LANES)] == [[3]] * LANES
    assert ic.counted("mux_transfers") == LANES and ic.counts["broadcasts"] == 1


def test_broadcast_to_lanes_without_a_scene_input_still_takes_the_slots() -> None:
    sim = Simulation()
    source = Source(sim, "source", [(0, SceneBroadcast(0, 0x40))])
    ic = Interconnect(sim, "ic", config())
    sim.connect(source.out, ic.scratchpad, latency_cycles=1)
    sim.run(max_cycles=100)
    assert ic.counted("mux_transfers") == LANES and ic.counts["broadcasts"] == 1


def test_lane_results_and_addresses_go_to_the_afu() -> None:
    # A result from lane 3 for ray 0 (bank 0): muxes 2, 1, 0 at 1, 2, 3; to the AFU at 4,
    # arriving 5 (its address, under filter_engine, travels as its own AddressToAfu, which
    # takes one slot of its lane's mux: arrives at 3).
    for placement, expected in (("ray_engine", 5), ("filter_engine", 5)):
        sim = Simulation()
        ic = Interconnect(sim, "ic", config(integer_units=placement))
        lane3 = Source(sim, "lane3", [(0, LaneResult(0, 0, 3, 0, True))])
        afu = Sink(sim, "afu", count=1)
        sim.connect(lane3.out, ic.from_lane[3], latency_cycles=1)
        sim.connect(ic.to_afu, afu.inp, latency_cycles=1)
        sim.run(max_cycles=100)
        assert [c for c, _m in afu.log] == [expected]
        assert ic.counted("mux_transfers") == 3
    sim = Simulation()
    ic = Interconnect(sim, "ic", config(integer_units="filter_engine"))
    lane1 = Source(sim, "lane1", [(0, AddressToAfu(0, "test", 0, 1, 0))])
    afu = Sink(sim, "afu", count=1)
    sim.connect(lane1.out, ic.from_lane[1], latency_cycles=1)
    sim.connect(ic.to_afu, afu.inp, latency_cycles=1)
    sim.run(max_cycles=100)
    assert [c for c, _m in afu.log] == [3]


def chain(
    variant: str, step: list[int], delay: int = 1, assembly: str = "in_place"
) -> tuple[list[list[tuple[int, Any]]], list[tuple[int, int, str]], Simulation]:
    """A step's gathers (its slots in stream order; a group per N, each sent at 0) through
    the SimPy AFU -> ray buffer -> interconnect -> lanes, and through the production fast
    path (`GroupPricer`). Returns each lane's (cycle, operand) log, the fast path's per-group
    (operands, last arrival at a lane, its cause) and the simulation."""
    afu_cfg = AfuConfig(
        simd_width=LANES,
        banks=LANES,
        interconnect=variant,  # type: ignore[arg-type]
        stream_assembly=assembly,  # type: ignore[arg-type]
    )
    rb_cfg = RayBufferConfig(simd_width=LANES, banks=LANES)
    ic_cfg = config(variant, delay, stream_assembly=assembly)
    slots = [step[g : g + LANES] for g in range(0, len(step), LANES)]
    requests = [(0, AfuRequest(g, 0, g, 0, "gather", tuple(s))) for g, s in enumerate(slots)]
    sim = Simulation()
    source = Source(sim, "source", requests)
    afu, _rb, ic = build_memory_side(sim, afu_cfg, rb_cfg, ic_cfg)
    counts = [sum(1 for s in slots for k in range(len(s)) if k == q) for q in range(LANES)]
    sinks = [Sink(sim, f"lane{q}", count=counts[q]) for q in range(LANES)]
    sim.connect(source.out, afu.requests, latency_cycles=1, capacity=64)
    for q in range(LANES):
        sim.connect(ic.lane_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
    sim.run(max_cycles=10_000)
    pricer, compute = pricer_side(afu_cfg, rb_cfg, ic_cfg)
    fast = gather_records(pricer, compute, step, 1)
    return [list(sink.log) for sink in sinks], fast, sim


def last_arrivals(logs: list[list[tuple[int, Any]]], groups: int) -> list[tuple[int, int, str]]:
    """Per group: (operands, the cycle the last reached its lane, that operand's cause; of
    the lowest lane's when several arrive then)."""
    out = []
    for g in range(groups):
        got = sorted((c, m.lane, m.cause) for log in logs for c, m in log if m.group == g)
        latest = got[-1][0]
        cause = next(cause for c, _lane, cause in got if c == latest)
        out.append((len(got), latest, cause))
    return out


@pytest.mark.parametrize(
    ("variant", "shifted"),
    [
        # Own banks (group 0,1,2,3), every variant: AFU 1, AGU [1,2), buffer 3, bank [3,5),
        # interconnect 6, one slot at 6, lane at 8.
        # Shifted group 5,6,7,0: lanes 0-2 read their right neighbour's bank, lane 3 reads
        # bank 0, three lanes away.
        #   neighbours: lanes 0-2 one slot each at 6 (lane 8); lane 3 (last in order) needs
        #   muxes 1, 2, 3: mux 1 is taken at 6 -> 7, mux 2 at 8, mux 3 at 9; lane at 11.
        #   full: one slot each, all at 8.
        #   simple: each element is copied into its lane's own bank: read [3,5), write the own
        #   bank [5,7), read it [7,9); interconnect 10, slot 10, lane 12.
        ("neighbours", [8, 8, 8, 11]),
        ("full", [8, 8, 8, 8]),
        ("simple", [12, 12, 12, 12]),
    ],
)
def test_end_to_end_neighbour_vs_far_elements(variant: str, shifted: list[int]) -> None:
    detailed, fast, _sim = chain(variant, [0, 1, 2, 3])
    assert [log[0][0] for log in detailed] == [8] * LANES
    assert fast == [(LANES, 8, "")]
    detailed, fast, _sim = chain(variant, [5, 6, 7, 0])
    assert [log[0][0] for log in detailed] == shifted
    # the fast path's last arrival, and its cause (neighbours: lane 3 waited for mux 1)
    cause = "interconnect_conflict" if variant == "neighbours" else ""
    assert fast == [(LANES, max(shifted), cause)]


def test_operands_say_why_they_were_late() -> None:
    # Group 0, 4, 2, 3: slot 4 shares bank 0 (and AGU 0) with slot 0, so it reaches the bank
    # at 4 while slot 0 holds it in [3,5): one cycle of bank conflict. In the shifted group,
    # lane 3 waited one cycle for mux 1 (test above): an interconnect conflict.
    detailed, _fast, _sim = chain("neighbours", [0, 4, 2, 3])
    assert [log[0][1].cause for log in detailed] == ["", "bank_conflict", "", ""]
    detailed, _fast, _sim = chain("neighbours", [5, 6, 7, 0])
    assert [log[0][1].cause for log in detailed] == ["", "", "", "interconnect_conflict"]
    assert CAUSE_NAMES[operand_cause(0, 0, 0)] == ""
    assert CAUSE_NAMES[operand_cause(2, 2, 2)] == "dram_wait"
    assert CAUSE_NAMES[operand_cause(1, 1, 0)] == "bank_conflict"
    assert CAUSE_NAMES[operand_cause(1, 2, 0)] == "interconnect_conflict"


def test_simple_interconnect_loses_to_neighbours_on_a_shuffled_group() -> None:
    # Reversed group 3,2,1,0: lanes 0 and 3 are three lanes from their data, lanes 1 and 2
    # one. Under neighbours (data at the interconnect at 6, in lane order): lane 0 takes
    # muxes 2, 1, 0 at 6, 7, 8 (lane 10); lane 1 mux 1 at 6 (lane 8); lane 2 mux 2, taken at
    # 6, at 7 (lane 9); lane 3 muxes 1, 2, 3: 1 is taken at 6 and 7 -> 8, 2 at 9, 3 at 10
    # (lane 12). Full: all 8. Simple: four copies, all 12.
    arrivals = {
        v: [log[0][0] for log in chain(v, [3, 2, 1, 0])[0]]
        for v in ("full", "neighbours", "simple")
    }
    assert arrivals == {
        "full": [8, 8, 8, 8],
        "neighbours": [10, 8, 9, 12],
        "simple": [12, 12, 12, 12],
    }


@pytest.mark.parametrize(
    ("step", "in_place", "aligned"),
    [
        # Shifted group 5,6,7,0 (AFU 1, AGU [1,2), buffer 3, bank [3,5), interconnect 6):
        # lanes 0-2 read their right neighbour's bank, one slot at 6, lane 8, either way.
        # Lane 3's data is in bank 0, three lanes away. In place: muxes 1 (taken at 6 -> 7),
        # 2 at 8, 3 at 9, lane 11. Aligned: the AFU copies it into bank 3 (free from 5, after
        # lane 2's read): write [5,7), read [7,9), interconnect 10, mux 3 at 10, lane 12.
        ([5, 6, 7, 0], [8, 8, 8, 11], [8, 8, 8, 12]),
        # Reversed group 3,2,1,0: lanes 1 and 2 read a neighbour's bank (lane 8 both, aligned;
        # in place lane 2 waits a cycle for mux 2, which lane 0's three-hop route took).
        # Lanes 0 and 3 are three lanes from their data: aligned, each is copied into its own
        # bank (banks 0 and 3 read [3,5) for the other lane, write [5,7), read [7,9)): lane 12.
        ([3, 2, 1, 0], [10, 8, 9, 12], [12, 8, 8, 12]),
    ],
)
def test_aligned_stream_assembly_brings_every_operand_from_its_own_or_a_neighbours_bank(
    step: list[int], in_place: list[int], aligned: list[int]
) -> None:
    detailed, fast, sim = chain("neighbours", step)
    assert [log[0][0] for log in detailed] == in_place
    assert fast == last_arrivals(detailed, 1)
    detailed, fast, sim = chain("neighbours", step, assembly="aligned")
    assert [log[0][0] for log in detailed] == aligned
    assert fast == [(LANES, max(aligned), "")]  # no wait anywhere: the copies' own time
    stats = sim.stats.to_dict()
    assert stats["interconnect.mux_transfers"] == LANES  # one transfer per operand
    far = sum(abs(slot % LANES - lane) > 1 for lane, slot in enumerate(step))
    assert stats["ray_buffer.bank_copies"] == far


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(0, 31), min_size=1, max_size=4 * LANES, unique=True))
def test_aligned_assembly_delivers_each_operand_once_within_one_hop_in_both_fidelities(
    step: list[int],
) -> None:
    """Aligned stream assembly on neighbours: every element reaches its lane exactly once,
    in one mux transfer (its own bank's or a neighbour's), and the fast path's per-group last
    arrival and cause are the SimPy chain's."""
    detailed, fast, sim = chain("neighbours", step, assembly="aligned")
    got = sorted((m.lane, m.ray_id) for log in detailed for _c, m in log)
    assert got == sorted((k % LANES, slot) for k, slot in enumerate(step))
    stats = sim.stats.to_dict()
    assert stats["interconnect.mux_transfers"] == len(step)
    assert stats["interconnect.multi_hop_transfers"] == 0
    assert fast == last_arrivals(detailed, -(-len(step) // LANES))


#: A step's slots: distinct ray ids, in stream order (groups of N but the last)
steps = st.lists(st.integers(0, 31), min_size=1, max_size=4 * LANES, unique=True)


@settings(max_examples=50, deadline=None)
@given(steps, st.sampled_from(["neighbours", "full", "simple"]), st.sampled_from([1, 2]))
def test_fast_path_agrees_with_the_detailed_chain(
    step: list[int], variant: str, delay: int
) -> None:
    """Per group, the production fast path gets the last operand to its lane when the SimPy
    chain does, with the same cause, in every variant (it books each access when it is
    ready, a route when its data reaches the interconnect)."""
    detailed, fast, _sim = chain(variant, step, delay)
    assert sum(len(log) for log in detailed) == len(step)  # every element exactly once
    assert fast == last_arrivals(detailed, -(-len(step) // LANES))


@pytest.mark.parametrize("delay", [1, 2])
def test_multi_group_steps_agree_exactly_on_seeded_random_steps(delay: int) -> None:
    """300 seeded random steps of 5..16 elements in each variant: every group's last arrival
    and cause, fast as detailed. (Measured on 3,000 random steps of 1..16 elements, seed 7,
    and 1,500 under aligned assembly: no difference.)"""
    rng = random.Random(20261224 + delay)
    for _ in range(300):
        step = rng.sample(range(32), rng.randint(LANES + 1, 4 * LANES))
        variant = rng.choice(["neighbours", "full", "simple"])
        detailed, fast, _sim = chain(variant, step, delay)
        assert fast == last_arrivals(detailed, -(-len(step) // LANES)), (variant, step)


def test_a_gather_that_waited_for_its_bank_books_its_route_after_later_lanes() -> None:
    # Group 1, 10, 2, 0 (banks 1, 2, 2, 0; AFU 1, AGUs [1,2) and bank 2's second [2,3)).
    # Lanes 0, 1 and 3 read banks [3,5) and reach the interconnect at 6; lane 2's read of
    # bank 2 waits for lane 1's: [5,7), interconnect at 8. Lane 0 (bank 1) mux 0 at 6 and
    # lane 1 (bank 2) mux 1 at 6: lane at 8. Lane 3 (bank 0: muxes 1, 2, 3) entered at 6:
    # mux 1 at 7, mux 2 at 8, mux 3 at 9, lane at 11. Lane 2 then finds mux 2 taken at 8:
    # 9, lane at 11 (a bank wait and a mux wait: bank conflict). Booked in lane order,
    # lane 2 would take mux 2 at 8 and push lane 3 to 12.
    detailed, fast, _sim = chain("neighbours", [1, 10, 2, 0])
    assert [log[0][0] for log in detailed] == [8, 8, 11, 11]
    assert [log[0][1].cause for log in detailed] == [
        "",
        "",
        "bank_conflict",
        "interconnect_conflict",
    ]
    assert fast == [(4, 11, "bank_conflict")]


def test_neighbours_routes_are_booked_in_the_order_elements_enter_the_interconnect() -> None:
    # Step 0, 4, 1, 2, 3 (groups 0, 4, 1, 2 and 3), 2-cycle banks. Slot 4 waits for bank 0
    # (held by slot 0 in [3, 5)) and enters the interconnect at 8, bound for lane 1 (mux 1).
    # Group 1's slot 3 (bank 3 -> lane 0: muxes 2, 1, 0) entered at 6 and booked mux 2 at 7,
    # mux 1 at 8, mux 0 at 9: slot 4 gets mux 1 at 9, its lane at 11; slot 3 reaches lane 0
    # at 11. Both fidelities.
    detailed, fast, _sim = chain("neighbours", [0, 4, 1, 2, 3])
    assert last_arrivals(detailed, 2) == [
        (4, 11, "bank_conflict"),
        (1, 11, "interconnect_conflict"),
    ]
    assert fast == last_arrivals(detailed, 2)


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, LANES - 1), st.integers(0, LANES - 1)), max_size=8),
    st.sampled_from(["neighbours", "full"]),
)
def test_route_booking_agrees_with_the_block(pairs: list[tuple[int, int]], variant: str) -> None:
    # elements entering together, group g = index (so their order is the list order)
    messages = [(0, data(bank, lane, group=g)) for g, (bank, lane) in enumerate(pairs)]
    counts = [sum(1 for _b, lane in pairs if lane == q) for q in range(LANES)]
    sim, _ic, sinks, _afu = run_interconnect(messages, config(variant), counts=counts)
    sim.run(max_cycles=1000)
    # the production fast path's route booking (`book_route` on the pricer's calendar)
    pricer, _compute = pricer_side(
        AfuConfig(simd_width=LANES, banks=LANES, interconnect=variant, stream_assembly="in_place"),  # type: ignore[arg-type]
        RayBufferConfig(simd_width=LANES, banks=LANES),
        config(variant),
    )
    routes, lengths = pricer.operand_routes
    arrivals = [
        book_route(pricer.booked, pricer.counts, routes, lengths, bank, lane, 1, pricer.delay)[0]
        for bank, lane in pairs
    ]
    got = sorted((c, m.group) for q in range(LANES) for c, m in sinks[q].log)
    assert got == sorted((a + 1, g) for g, a in enumerate(arrivals))


def test_guard_and_config_errors() -> None:
    sim, *_ = run_interconnect([(0, data(0, 3))], config(), counts=[0, 0, 0, 1])
    with pytest.raises(CycleLimitError):
        sim.run(max_cycles=3)
    with pytest.raises(ConfigError, match="interconnect"):
        InterconnectConfig(interconnect="ring")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="interconnect_delay_cycles"):
        InterconnectConfig(interconnect_delay_cycles=0)
    with pytest.raises(ConfigError, match="banks"):
        InterconnectConfig(simd_width=16, banks=8)
