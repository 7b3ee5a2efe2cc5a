"""AFU: N addresses per cycle, AGU serialisation, modes, placements, fast-vs-detailed."""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.afu import AddressFetchUnit, AfuConfig, AfuRequest, reserve_agu
from components.interconnect import InterconnectConfig
from components.messages import AddressToAfu
from components.ray_buffer import BankRequest, RayBufferConfig
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.model_errors import CycleLimitError, ModelError
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink, Source
from tests.components.memory_side_rig import build_memory_side
from tests.components.pricer_rig import gather_records, pricer_side

LANES = 4


class Collector(Block):
    """Logs every message arriving on its in-port as (cycle, message)."""

    def __init__(self, parent: Simulation, name: str) -> None:
        super().__init__(parent, name)
        self.inp = self.in_port("inp")
        self.log: list[tuple[int, Any]] = []
        self.process(self.run())

    def run(self) -> Generator[Any, Any, None]:
        while True:
            msg = yield self.inp.recv()
            self.log.append((self.now, msg))


def afu_alone(
    requests: list[tuple[int, Any]], **kw: Any
) -> tuple[Simulation, AddressFetchUnit, Collector]:
    """Source -> AFU -> collector of BankRequests (links of 1 cycle)."""
    sim = Simulation(trace=True)
    source = Source(sim, "source", requests)
    afu = AddressFetchUnit(sim, "afu", AfuConfig(simd_width=LANES, banks=LANES, **kw))
    out = Collector(sim, "out")
    sim.connect(source.out, afu.requests, latency_cycles=1, capacity=64)
    sim.connect(afu.to_buffer, out.inp, latency_cycles=1, capacity=64)
    return sim, afu, out


def gather(tag: int, slots: list[int], group: int = 0, **kw: Any) -> AfuRequest:
    return AfuRequest(tag, 0, group, 0, "gather", tuple(slots), **kw)


def test_n_addresses_per_cycle() -> None:
    # Slots 0..3 are in banks 0..3, so each AGU computes one address in [1,2): all four bank
    # requests leave at 2 and arrive at 3, one per lane, in the same cycle.
    sim, _afu, out = afu_alone([(0, gather(1, [0, 1, 2, 3]))])
    sim.run(max_cycles=100)
    assert [(c, m.slot, m.lane) for c, m in out.log] == [(3, s, s) for s in range(4)]
    stats = sim.stats.to_dict()
    assert stats["afu.address_computations"] == 4
    assert [stats[f"afu.agu{a}.busy_cycles"] for a in range(4)] == [1, 1, 1, 1]


def test_elements_of_one_bank_share_its_agu() -> None:
    # Slots 0, 4, 8 are all in bank 0: AGU 0 computes them in [1,2), [2,3), [3,4).
    sim, _afu, out = afu_alone([(0, gather(1, [0, 4, 8]))])
    sim.run(max_cycles=100)
    assert [(c, m.slot, m.lane) for c, m in out.log] == [(3, 0, 0), (4, 4, 1), (5, 8, 2)]
    assert fast_agu_cycles([0, 4, 8], ready=1) == [2, 3, 4]


def fast_agu_cycles(slots: list[int], ready: int) -> list[int]:
    """The cycle each slot's address is ready on its bank's AGU (ray engine, 4 banks, one
    cycle an address), by the AGU rule the fast path's pricing runs (`reserve_agu`)."""
    free = np.zeros(LANES, dtype=np.int64)
    return [int(reserve_agu(free, (slot % LANES) % LANES, ready, 1)) for slot in slots]


def test_modes_sequential_strided_scatter_fill_and_accesses() -> None:
    requests: list[tuple[int, Any]] = [
        (0, AfuRequest(1, 0, 0, 1, "sequential", base=8, count=4)),
        (0, AfuRequest(2, 0, 1, 0, "strided", base=1, stride=4, count=3)),
        (0, AfuRequest(3, 0, 2, 0, "scatter", (2,))),
        (0, AfuRequest(4, -1, 3, 1, "sequential", base=0, count=2, fill=True, data_bytes=96)),
        (0, AfuRequest(5, 0, 4, 0, "gather", (3,), accesses=2)),
    ]
    sim, _afu, out = afu_alone(requests)
    sim.run(max_cycles=100)
    by_group: dict[int, list[BankRequest]] = {}
    for _c, request in out.log:
        by_group.setdefault(request.group, []).append(request)
    assert [r.slot for r in by_group[0]] == [8, 9, 10, 11] and by_group[0][0].buffer == 1
    assert [c for c, r in out.log if r.group == 0] == [3, 3, 3, 3]  # fills go after it
    assert [r.slot for r in by_group[1]] == [1, 5, 9]
    assert [(r.kind, r.group_tag, r.group_size) for r in by_group[2]] == [("write", 3, 1)]
    assert [(r.kind, r.data_bytes, r.group_size) for r in by_group[3]] == [("fill", 96, 2)] * 2
    assert [(r.slot, r.kind) for r in by_group[4]] == [(3, "read"), (3, "read")]
    # strided slots 1, 5, 9 all live in bank 1: AGU 1 does them one per cycle. Group order
    # (step, group) puts group 0 (slot 9 in bank 1) first, so group 1's addresses are at 3..5.
    assert [c for c, r in out.log if r.group == 1] == [4, 5, 6]


def test_simple_interconnect_routes_non_own_elements_through_the_lanes_bank() -> None:
    sim, _afu, out = afu_alone([(0, gather(1, [0, 2, 2, 3]))], interconnect="simple")
    sim.run(max_cycles=100)
    assert [r.via_bank for _c, r in out.log] == [-1, 1, -1, -1]


@pytest.mark.parametrize(
    ("interconnect", "assembly", "via"),
    [
        # reversed group 3,2,1,0: lanes 0 and 3 are three lanes from their banks, 1 and 2 one
        ("neighbours", "in_place", [-1, -1, -1, -1]),
        ("neighbours", "aligned", [0, -1, -1, 3]),  # beyond a neighbour: the lane's own bank
        ("full", "aligned", [-1, -1, -1, -1]),  # one hop from any bank: nothing to align
        ("simple", "in_place", [0, 1, 2, 3]),  # every non-own bank, either way
        ("simple", "aligned", [0, 1, 2, 3]),
    ],
)
def test_stream_assembly_copies_into_the_lanes_bank_what_its_mux_cannot_reach(
    interconnect: str, assembly: str, via: list[int]
) -> None:
    sim, _afu, out = afu_alone(
        [(0, gather(1, [3, 2, 1, 0]))], interconnect=interconnect, stream_assembly=assembly
    )
    sim.run(max_cycles=100)
    assert [r.via_bank for _c, r in out.log] == via


def configs(
    placement: str, access_cycles: int = 1, assembly: str = "in_place"
) -> tuple[AfuConfig, RayBufferConfig, InterconnectConfig]:
    """In place by default: the hand-worked chains below read each operand where its ray
    lives; ``aligned`` copies what lies more than one hop away through the lane's bank."""
    kw: dict[str, Any] = {"simd_width": LANES, "banks": LANES, "integer_units": placement}
    return (
        AfuConfig(**kw, stream_assembly=assembly),  # type: ignore[arg-type]
        RayBufferConfig(simd_width=LANES, banks=LANES, buffer_access_cycles=access_cycles),
        InterconnectConfig(**kw, stream_assembly=assembly),  # type: ignore[arg-type]
    )


def group_slots(groups: int) -> list[list[int]]:
    """Group g's own-bank slots: 4g, 4g + 1, ... (lane q's element in bank q)."""
    return [[4 * g + q for q in range(LANES)] for g in range(groups)]


def chain(
    placement: str,
    groups: int,
    access_cycles: int = 1,
    spacing: int = 0,
    assembly: str = "in_place",
    slots: list[list[int]] | None = None,
) -> tuple[list[list[tuple[int, Any]]], Simulation]:
    """Stream control's gathers (own banks unless `slots` gives each group's, all sent at 0)
    through the SimPy chain under a placement; under filter_engine the lanes (Sources) send
    group g's addresses at ``spacing * g``. Returns each lane's (cycle, operand) log and the
    simulation."""
    afu_cfg, rb_cfg, ic_cfg = configs(placement, access_cycles, assembly)
    slot_groups = group_slots(groups) if slots is None else slots
    requests = [(0, gather(g, group, group=g)) for g, group in enumerate(slot_groups)]
    sim = Simulation()
    control = Source(sim, "control", requests)
    afu, _rb, ic = build_memory_side(sim, afu_cfg, rb_cfg, ic_cfg)
    sinks = [Sink(sim, f"lane{q}", count=groups) for q in range(LANES)]
    sim.connect(control.out, afu.requests, latency_cycles=1, capacity=64)
    addresses = [
        [(spacing * g, AddressToAfu(0, "test", g, q, 0)) for g in range(groups)]
        for q in range(LANES)
    ]
    for q in range(LANES):
        sim.connect(ic.lane_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
        if placement == "filter_engine":
            lane = Source(sim, f"filter{q}", addresses[q])
            sim.connect(lane.out, ic.from_lane[q], latency_cycles=1, capacity=64)
    sim.run(max_cycles=10_000)
    return [list(s.log) for s in sinks], sim


def priced(
    placement: str,
    groups: int,
    access_cycles: int = 1,
    spacing: int = 0,
    assembly: str = "in_place",
    slots: list[list[int]] | None = None,
) -> list[tuple[int, int, str]]:
    """The same gathers priced by the production fast path (`GroupPricer`): per group
    (operands, the cycle the last reaches its lane, its cause)."""
    pricer, compute = pricer_side(*configs(placement, access_cycles, assembly))
    slot_groups = group_slots(groups) if slots is None else slots
    slots = [slot for group in slot_groups for slot in group]
    sends = [spacing * g for g in range(groups)] if placement == "filter_engine" else None
    return gather_records(pricer, compute, slots, 1, sends)


def last_arrivals(logs: list[list[tuple[int, Any]]]) -> list[tuple[int, str]]:
    """Per group, the cycle its last operand reached its lane and the cause it carries (of
    the lowest lane's, when several arrive then; each lane's log in group order)."""
    last = []
    for g in range(len(logs[0])):
        latest = max(log[g][0] for log in logs)
        cause = next(log[g][1].cause for log in logs if log[g][0] == latest)
        last.append((latest, cause))
    return last


def test_throughput_under_each_placement() -> None:
    # 1-cycle banks, 8 groups of own-bank elements, all requested at 0.
    # ray_engine: group g's address on each AGU in [1+g, 2+g), bank [3+g, 4+g), interconnect
    # slot 5+g, lane at 7+g: one group per cycle, the last at 14.
    # filter_engine: the lanes' addresses take mux slots 1..8 (group order), reach the AFU at
    # 3+g, are forwarded in [3+g, 4+g), bank [5+g, 6+g), data ready at the mux at 7+g; slots
    # 7 and 8 are taken by addresses, so group 0 gets 9 and each later group the next slot:
    # lanes at 11..18. The address traffic halves the mux's data rate.
    ray, ray_sim = chain("ray_engine", 8)
    fe, fe_sim = chain("filter_engine", 8)
    assert [c for c, _m in ray[0]] == list(range(7, 15))
    assert [c for c, _m in fe[0]] == list(range(11, 19))
    ray_stats, fe_stats = ray_sim.stats.to_dict(), fe_sim.stats.to_dict()
    assert ray_stats["afu.address_computations"] == 32 and ray_stats["afu.addresses_received"] == 0
    assert fe_stats["afu.address_computations"] == 0 and fe_stats["afu.addresses_received"] == 32
    assert ray_stats["interconnect.mux_transfers"] == 32
    assert fe_stats["interconnect.mux_transfers"] == 64
    # the production fast path prices the ray engine's gathers the same, group by group
    assert priced("ray_engine", 8) == [(LANES, 7 + g, "") for g in range(8)]


def test_one_group_latency_under_each_placement() -> None:
    # 2-cycle banks, one group: ray_engine lane at 8 (AFU 1, AGU [1,2), bank [3,5), mux 6);
    # filter_engine: address slot 1, AFU 3, forward [3,4), bank [5,7), mux 8, lane at 10.
    assert [log[0][0] for log in chain("ray_engine", 1, access_cycles=2)[0]] == [8] * LANES
    assert [log[0][0] for log in chain("filter_engine", 1, access_cycles=2)[0]] == [10] * LANES
    assert priced("ray_engine", 1, access_cycles=2) == [(LANES, 8, "")]
    assert priced("filter_engine", 1, access_cycles=2) == [(LANES, 10, "")]


def test_lane_sent_addresses_copy_through_the_lanes_bank_in_time_order() -> None:
    """N = B = 4, neighbours with aligned stream assembly (one hop at most), 2-cycle banks;
    one group, lanes 0..3 reading slots 3, 0, 4, 2 (banks 3, 0, 0, 2): lane 0's (3 hops)
    and lane 2's (2 hops) are copied through their own banks, lanes 1 and 3 read directly.

    Each address: mux slot 1, AFU at 3, its lane's AGU [3,4), the ray buffer at 5. Bank 0 at
    5: lane 1's read [5,7), lane 2's [7,9) (the buffer's same-cycle order: lane). Lane 0's
    read of bank 3 [5,7) then copies into bank 0 when it is ready, at 7: [9,11), read back
    [11,13), at the interconnect at 14, its lane at 16 (bank conflict). Lane 2's copy into
    bank 2 (free since lane 3's read [5,7)) [9,11), back [11,13), its lane at 16 too; lanes
    1 and 3 at 10 (mux at 8). Booking lane 0's chain at once (lane order) would have taken
    bank 0 for [7,11) before lane 2's read, which then waited to [11,13) (its lane at 20)."""
    slots = [[3, 0, 4, 2]]
    logs, _sim = chain("filter_engine", 1, 2, assembly="aligned", slots=slots)
    assert [log[0][0] for log in logs] == [16, 10, 16, 10]
    assert priced("filter_engine", 1, 2, assembly="aligned", slots=slots) == [
        (LANES, 16, "bank_conflict")
    ]


@pytest.mark.xfail(strict=True, reason="the pricer books a group's data before later groups' "
                   "addresses: a known difference, kept visible")  # fmt: skip
def test_fast_path_agrees_when_addresses_come_one_cycle_apart_on_one_cycle_banks() -> None:
    # Measured: SimPy chain [9, 11, 13, 14, 15, 16, 17, 18]; GroupPricer [9, 10, 11, 12, 13,
    # 14, 21, 22] (the first groups' data take the mux slots the later addresses take in
    # the chain). Reachable only with lanes that send a group's addresses every cycle.
    logs, _sim = chain("filter_engine", 8, 1, spacing=1)
    assert [latest for _n, latest, _c in priced("filter_engine", 8, 1, spacing=1)] == [
        latest for latest, _cause in last_arrivals(logs)
    ]


def test_filter_engine_address_without_a_gather_is_only_forwarded() -> None:
    # A scatter's address (no announced gather for step 0 group 5) and a second field block
    # (access 1) of an announced one-access gather each occupy their lane's AGU for a cycle
    # and start no bank access; access 0 of the gather starts one (AFU 1, AGU [2,3) after the
    # scatter address took [1,2) on AGU 2; the request arrives at 4).
    sim = Simulation()
    control = Source(sim, "control", [(0, gather(1, [10, 11, 6], group=6))])
    lane = Source(
        sim,
        "lane",
        [
            (0, AddressToAfu(0, "shade", 5, 2, 0)),
            (0, AddressToAfu(0, "test", 6, 2, 0)),
            (0, AddressToAfu(0, "test", 6, 2, 1)),
        ],
    )
    afu = AddressFetchUnit(
        sim, "afu", AfuConfig(simd_width=LANES, banks=LANES, integer_units="filter_engine")
    )
    out = Collector(sim, "out")
    sim.connect(control.out, afu.requests, latency_cycles=1)
    sim.connect(lane.out, afu.from_interconnect, latency_cycles=1, capacity=8)
    sim.connect(afu.to_buffer, out.inp, latency_cycles=1)
    sim.run(max_cycles=100)
    assert [(c, m.slot, m.lane) for c, m in out.log] == [(4, 6, 2)]
    assert afu.counts["addresses_received"] == 3
    assert sim.stats.to_dict()["afu.agu2.busy_cycles"] == 3


def test_placement_errors() -> None:
    sim, *_ = afu_alone(
        [(0, AfuRequest(1, 0, 0, 0, "scatter", (1,)))], integer_units="filter_engine"
    )
    with pytest.raises(ModelError, match="scatter"):
        sim.run(max_cycles=100)
    sim, *_ = afu_alone([(0, AfuRequest(1, 0, 0, 0, "spiral", (1,)))])
    with pytest.raises(ModelError, match="mode"):
        sim.run(max_cycles=100)


def test_guard_and_config_errors() -> None:
    sim, *_ = afu_alone([(0, gather(1, [0, 4, 8, 12]))])
    with pytest.raises(CycleLimitError):
        sim.run(max_cycles=3)
    with pytest.raises(ConfigError, match="banks"):
        AfuConfig(simd_width=16, banks=8)
    with pytest.raises(ConfigError, match="agu_cycles_per_address"):
        AfuConfig(agu_cycles_per_address=0)
    with pytest.raises(ConfigError, match="integer_units"):
        AfuConfig(integer_units="gpu")  # type: ignore[arg-type]


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, 5), st.lists(st.integers(0, 40), min_size=1, max_size=LANES)),
        min_size=1,
        max_size=5,
    )
)
def test_every_element_gets_exactly_one_bank_request_and_fast_agrees(
    timed: list[tuple[int, list[int]]],
) -> None:
    timed = sorted(timed, key=lambda item: item[0])
    requests: list[tuple[int, Any]] = [
        (cycle, gather(g, slots, group=g)) for g, (cycle, slots) in enumerate(timed)
    ]
    sim, _afu, out = afu_alone(requests)
    sim.run(max_cycles=10_000)
    got = sorted((m.group, m.lane, m.slot) for _c, m in out.log)
    assert got == sorted(
        (g, k, s) for g, (_c, slots) in enumerate(timed) for k, s in enumerate(slots)
    )
    if len({cycle for cycle, _s in timed}) == 1:  # one batch: the fast AGU rule applies
        cycle = timed[0][0] + 1
        flat = [s for _c, slots in timed for s in slots]
        expected = sorted(t + 1 for t in fast_agu_cycles(flat, cycle))
        assert sorted(c for c, _m in out.log) == expected


@settings(max_examples=30, deadline=None)
@given(
    st.integers(1, 8),
    st.sampled_from(["ray_engine", "filter_engine"]),
    st.sampled_from([1, 2]),
    st.sampled_from([2, 3, 5]),
)
def test_fast_path_agrees_under_each_placement(
    groups: int, placement: str, access: int, spacing: int
) -> None:
    """The production fast path (`GroupPricer`) gets every group's operands to its lanes when
    the SimPy chain does (the last one; the lanes send a group's addresses an initiation
    interval of 2 or more apart, as a kernel that gathers must)."""
    logs, _sim = chain(placement, groups, access, spacing)
    assert all(len(log) == groups for log in logs)
    assert priced(placement, groups, access, spacing) == [
        (LANES, latest, cause) for latest, cause in last_arrivals(logs)
    ]
