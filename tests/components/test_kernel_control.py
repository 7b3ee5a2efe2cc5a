"""Kernel control: hand-worked dispatch cycles, barriers, operand stalls, guards, errors, and
agreement of the detailed SimPy path with the fast path production runs (`FastCompute` and its
compiled loop, beside the `GroupPricer`)."""

from __future__ import annotations

import random
from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from components import kernel_control
from components.filter_accelerator import FilterAcceleratorConfig
from components.kernel_control import (
    ComputeParams,
    KernelControl,
    KernelControlConfig,
    KernelRequestError,
    MicroCodeStore,
    build_compute_side,
    plan_request,
    useful_lane_cycles,
)
from components.kernel_schedule import DagNode, ExecutionUnitsConfig
from components.messages import (
    AddressToAfu,
    KernelDone,
    KernelRequest,
    LaneOperand,
    MaskedKernelRequest,
    TimedLaneOperand,
)
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.link import message
from streamray_des.kernel.model_errors import CycleLimitError, ModelError
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink, Source
from tests.components.fast_compute_rig import operands_at, run_fast

# One adder, one multiplier, two comparators (so a coherent group partitions at II 2).
UNITS = ExecutionUnitsConfig(add_sub_units=1, mul_units=1, comparator_units=2)

# test phase: two independent adds (one adder: II 2) and a multiply fed by the first add.
# List/modulo schedule: add0 @0, add1 @1, mul @2 (needs add0 at 2) -> latency 2 + 3 = 5.
TEST_II2_L5 = [
    DagNode(0, "add_sub", (), "test"),
    DagNode(1, "add_sub", (), "test"),
    DagNode(2, "mul", (0,), "test"),
]
# shade phase: one multiply (II 1, latency 3).
SHADE_MUL = [DagNode(10, "mul", (), "shade")]
# test phase with a gather of the element's ray data: AGU address (1) -> gather (3) -> add (2):
# latency 6, II 1 (one op on each of the AGU, the memory port and the adder).
TEST_GATHER = [
    DagNode(0, "scatter_gather", (), "test", access=0),
    DagNode(1, "add_sub", (0,), "test"),
]


def store(dags, units=UNITS, integer_units="ray_engine"):
    return MicroCodeStore.from_dags(dags, units, integer_units)


def run_requests(params, microcode, requests, *, operands=None, max_cycles=10_000, trace=True):
    """Source -> kernel control (+ filter engine) -> sink; returns (sim, sink, control, engine)."""
    sim = Simulation(trace=trace)
    source = Source(sim, "stream_control", requests)
    control, engine = build_compute_side(sim, params, microcode)
    sink = Sink(sim, "sink", count=len(requests))
    sim.connect(source.out, control.request, latency_cycles=0)
    sim.connect(control.done, sink.inp, latency_cycles=0)
    if operands is not None:
        for lane, messages in enumerate(operands):
            feeder = Source(sim, f"operands{lane}", messages)
            sim.connect(feeder.out, engine.lanes[lane].operand, latency_cycles=0, capacity=64)
    sim.run(max_cycles=max_cycles)
    return sim, sink, control, engine


def assert_fast_path(params, microcode, requests, done, by_cause, *, operands=None, **counts):
    """The fast path (its compiled loop, lane-sent addresses and spill passes done by its
    host between calls) sends `done` ((cycle, KernelDone)) and counts `by_cause` (kernel
    control's cycles by cause) and `counts`."""
    sent, compute = run_fast(params, microcode, requests, operands=operands)
    assert sent == done
    assert {k: v for k, v in compute.by_cause.items() if v} == by_cause
    for name, value in counts.items():
        assert compute.counts[name] == value, name


def test_three_groups_ii2_latency5_then_partition_worked_by_hand():
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5}})
    # 12 elements on 4 lanes: 3 groups. Decode [0,1). Test issues at 1, 3, 5 (II 2), each
    # done 5 later: 6, 8, 10. Barrier: drain to 10 + 1 sync -> 11. Partition of a coherent
    # group (all active: 1 run): mask check, 1 pointer update, move = 3 comparator ops on 2
    # comparators -> II 2; chain 1 + 1 + 2 = latency 4. Issues 11, 13, 15; done 15, 17, 19;
    # sync -> KernelDone at 20.
    sim, sink, _control, _ = run_requests(params, microcode, [(0, KernelRequest(7, "k", 12, 12))])
    assert sink.log == [(20, KernelDone(7, 12))]
    stats = sim.stats.to_dict()
    assert stats["kernel_control.busy_cycles"] == 1 + 3 * 2
    assert stats["kernel_control.partition_cycles"] == 3 * 2
    assert stats["kernel_control.kernel_dependency_cycles"] == (10 - 7) + 1 + (19 - 17) + 1
    assert stats["kernel_control.microcode_reads"] == 12
    intervals = sim.intervals_frame()
    kc = intervals[intervals.block == "kernel_control"][["start", "end", "state"]]
    assert kc.values.tolist() == [
        [0, 7, "busy"],
        [7, 11, "kernel_dependency"],
        [11, 17, "partition"],
        [17, 20, "kernel_dependency"],
    ]
    lane = intervals[intervals.block == "filter_engine.lane0"][["start", "end", "state"]]
    assert lane.values.tolist() == [
        [0, 1, "idle"],
        [1, 7, "busy"],
        [7, 11, "kernel_dependency"],
        [11, 17, "partition"],
        [17, 19, "kernel_dependency"],
        [19, 20, "idle"],
    ]
    assert_fast_path(
        params, microcode, [(0, KernelRequest(7, "k", 12, 12))], [(20, KernelDone(7, 12))],
        {"busy": 7, "partition": 6, "kernel_dependency": 7}, microcode_reads=12, groups_issued=6,
    )  # fmt: skip


def test_useful_lane_cycles_count_only_lanes_holding_a_ray_worked_by_hand():
    # setup: one add (II 1) on one group of all 4 lanes; test: II 2 per group of the rays in;
    # shade: one multiply (II 1) per group of the active rays; the partition is not useful.
    params = ComputeParams(simd_width=4, units=UNITS)
    setup = [DagNode(20, "add_sub", (), "setup")]
    microcode = store({"k": {"only": setup + TEST_II2_L5 + SHADE_MUL}})

    def plan(n, active):
        phases = plan_request(KernelRequest(0, "k", n, active), microcode["k"], params)
        return phases, [(p.phase, [(g.elements, g.initiation_interval) for g in p.groups])
                        for p in phases]  # fmt: skip

    phases, shape = plan(3, 2)
    assert shape == [("setup", [(4, 1)]), ("test", [(3, 2)]), ("partition", [(3, 2)]),
                     ("shade", [(2, 1)])]  # fmt: skip
    # setup's group issues on 4 lanes but 3 hold a ray: 3·1 + 3·2 + 2·1
    assert useful_lane_cycles(phases, 3) == 3 + 6 + 2
    phases, _ = plan(6, 6)  # 6 rays fill setup's 4 lanes; test groups of 4 and 2
    assert useful_lane_cycles(phases, 6) == 4 + (4 + 2) * 2 + (4 + 2) * 1


def test_fused_partition_worked_by_hand():
    control = KernelControlConfig(partition_schedule="fused")
    params = ComputeParams(simd_width=4, units=UNITS, control=control)
    microcode = store({"k": {"only": TEST_II2_L5}})
    # Fused, the partition's ops join the test's graph: mask check after the mul (the last
    # sink, ready at 5) @5, pointer update @6, move @7 (2 cycles): latency 9. Comparators
    # (2 units) take check + 1 update + move = 3 ops: ceil(3/2) = 2, not above the adder's
    # II 2, so a coherent group costs no extra issue slot. Issues 1, 3, 5; done 10, 12, 14;
    # barrier -> KernelDone at 15 (20 with the partition as its own phase).
    request = KernelRequest(7, "k", 12, 12)
    sim, sink, _, _ = run_requests(params, microcode, [(0, request)])
    assert sink.log == [(15, KernelDone(7, 12))]
    assert sim.stats.to_dict()["kernel_control.partition_cycles"] == 0
    # Alternating verdicts (4 runs per group): 1 + 4 + 1 = 6 comparator ops -> II 3, one
    # partition slot per group; latency 5 + 1 + 4 + 2 = 12. Issues 1, 4, 7 (each group's third
    # slot is partition work); done 13, 16, 19; -> 20.
    alternating = MaskedKernelRequest(8, "k", 12, 6, (True, False) * 6)
    sim, sink, _, _ = run_requests(params, microcode, [(0, alternating)])
    assert sink.log == [(20, KernelDone(8, 6))]
    stats = sim.stats.to_dict()
    assert stats["kernel_control.partition_cycles"] == 3
    assert stats["filter_engine.lane0.partition_cycles"] == 3
    assert stats["filter_engine.lane0.busy_cycles"] == 6
    intervals = sim.intervals_frame().query("block == 'kernel_control'")
    assert intervals[["start", "end", "state"]].values.tolist()[:4] == [
        [0, 3, "busy"],
        [3, 4, "partition"],
        [4, 6, "busy"],
        [6, 7, "partition"],
    ]
    assert_fast_path(params, microcode, [(0, request)], [(15, KernelDone(7, 12))],
                     {"busy": 7, "kernel_dependency": 8})  # fmt: skip
    assert_fast_path(params, microcode, [(0, alternating)], [(20, KernelDone(8, 6))],
                     {"busy": 7, "partition": 3, "kernel_dependency": 10})  # fmt: skip


def test_detailed_kernel_control_takes_its_barrier_cycles_from_step_end(monkeypatch):
    """The hand-worked case above with a barrier rule (`step_end`, which is `phase_barrier`
    without step overlap) that waits 10 more cycles: each of its two barriers ends 10 cycles
    later (KernelDone at 20 + 2 * 10); a rule that ends a barrier before its phase's groups
    complete is refused."""
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5}})
    requests = [(0, KernelRequest(7, "k", 12, 12))]
    rule = kernel_control._step_end

    def later(
        phase_end: int, issued_until: int, spill: int, sync: int, overlap: bool
    ) -> tuple[int, int]:
        issue, wait = rule(phase_end, issued_until, spill, sync, overlap)
        return issue + 10, wait + 10

    monkeypatch.setattr(kernel_control, "_step_end", later)
    _sim, sink, _control, _ = run_requests(params, microcode, requests)
    assert sink.log == [(40, KernelDone(7, 12))]

    def too_early(
        phase_end: int, issued_until: int, spill: int, sync: int, overlap: bool
    ) -> tuple[int, int]:
        return phase_end - 1, 0

    monkeypatch.setattr(kernel_control, "_step_end", too_early)
    with pytest.raises(ModelError, match="barrier"):
        run_requests(params, microcode, requests)


def test_barrier_holds_the_shade_phase_until_the_partition_drains():
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5 + SHADE_MUL}})
    mask = (True, True, False, False) * 2
    # Test: 2 groups issue 1, 3; done 6, 8; barrier -> 9. Partition: each group's mask
    # T T F F has 2 runs: check, 2 chained updates, move = 4 comparator ops on 2 -> II 2;
    # latency 1 + 1 + 1 + 2 = 5. Issues 9, 11; done 14, 16; barrier -> 17. Shade: the 4 active
    # elements are one group (mul: II 1, latency 3): issue 17 (not before the barrier), done 20;
    # sync -> 21.
    request = MaskedKernelRequest(1, "k", 8, 4, mask)
    sim, sink, _, _ = run_requests(params, microcode, [(0, request)])
    assert sink.log == [(21, KernelDone(1, 4))]
    kc = sim.intervals_frame().query("block == 'kernel_control'")
    assert kc[["start", "end", "state"]].values.tolist() == [
        [0, 5, "busy"],
        [5, 9, "kernel_dependency"],
        [9, 13, "partition"],
        [13, 17, "kernel_dependency"],
        [17, 18, "busy"],
        [18, 21, "kernel_dependency"],
    ]
    assert_fast_path(params, microcode, [(0, request)], [(21, KernelDone(1, 4))],
                     {"busy": 6, "partition": 4, "kernel_dependency": 11})  # fmt: skip


def test_incoherent_mask_costs_more_partition_cycles_than_a_coherent_one():
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5}})
    coherent = MaskedKernelRequest(0, "k", 8, 4, (True,) * 4 + (False,) * 4)
    alternating = MaskedKernelRequest(0, "k", 8, 4, (True, False) * 4)
    # Coherent: 1 run per group -> II 2, latency 4: partition issues 11 (after test barrier at
    # 1 + 2 + 5 + 1 = 9... see below). Alternating: 4 runs -> 6 comparator ops -> II 3,
    # latency 1 + 4 + 2 = 7.
    # Test: issues 1, 3; done 6, 8; barrier -> 9.
    # coherent partition: issues 9, 11; done 13, 15; -> 16.
    # alternating partition: issues 9, 12; done 16, 19; -> 20.
    for request, done in ((coherent, 16), (alternating, 20)):
        _, sink, _, _ = run_requests(params, microcode, [(0, request)])
        assert sink.log == [(done, KernelDone(0, 4))]
        sent, _ = run_fast(params, microcode, [(0, request)])
        assert sent == [(done, KernelDone(0, 4))]


def operand_messages(step, arrivals, simd_width):
    """Per-lane Source lists: element e (group e // N, lane e % N) arrives at arrivals[e]."""
    per_lane: list[list[tuple[int, LaneOperand]]] = [[] for _ in range(simd_width)]
    for e, cycle in enumerate(arrivals):
        g, lane = divmod(e, simd_width)
        per_lane[lane].append((cycle, LaneOperand(step, g, lane, ray_id=100 + e)))
    return [sorted(m, key=lambda x: x[0]) for m in per_lane]


def test_group_waits_for_its_last_operand():
    params = ComputeParams(simd_width=2, units=UNITS)
    microcode = store({"k": {"only": TEST_GATHER}})
    # 4 elements on 2 lanes: 2 groups. Group 0's operands reach lane 0 at 4 and lane 1 at 10;
    # group 1's are there at 0. Decode [0,1); group 0 may issue at 1 but waits to 10 (9 stall
    # cycles); II 1 -> group 1 issues at 11. Latency 6 (address 1 + gather 3 + add 2): done
    # 16, 17; barrier -> 18. Partition (1 run, II 2, latency 4): 18, 20; done 22, 24 -> 25.
    operands = operand_messages(0, [4, 10, 0, 0], 2)
    sim, sink, _control, _engine = run_requests(
        params, microcode, [(0, KernelRequest(0, "k", 4, 4))], operands=operands
    )
    assert sink.log == [(25, KernelDone(0, 4))]
    stats = sim.stats.to_dict()
    assert stats["kernel_control.hop_latency_cycles"] == 9
    assert stats["kernel_control.operand_stall_cycles"] == 9
    assert stats["filter_engine.lane0.hop_latency_cycles"] == 9
    assert stats["filter_engine.lane1.hop_latency_cycles"] == 9
    assert_fast_path(
        params, microcode, [(0, KernelRequest(0, "k", 4, 4))], [(25, KernelDone(0, 4))],
        {"busy": 3, "hop_latency": 9, "kernel_dependency": 9, "partition": 4},
        operands=operands_at(0, [4, 10, 0, 0], 2), operand_stall_cycles=9,
    )  # fmt: skip


@message
class CausedOperand(LaneOperand):
    """An operand that says why it was late (as the memory side may send)."""

    cause: str = "bank_conflict"


def test_stall_takes_the_cause_the_operand_carries():
    params = ComputeParams(simd_width=1, units=UNITS)
    microcode = store({"k": {"only": TEST_GATHER}})
    operands = [[(7, CausedOperand(0, 0, 0, ray_id=5))]]
    # One element: issue possible at 1, operand at 7 -> 6 bank-conflict cycles.
    sim, sink, _, _ = run_requests(
        params, microcode, [(0, KernelRequest(0, "k", 1, 0))], operands=operands
    )
    stats = sim.stats.to_dict()
    assert stats["kernel_control.bank_conflict_cycles"] == 6
    assert stats["filter_engine.lane0.bank_conflict_cycles"] == 6
    assert stats["kernel_control.hop_latency_cycles"] == 0
    # 7 + 6 latency -> 13; barrier 14; partition (1 run) 14, done 18; -> 19.
    assert sink.log == [(19, KernelDone(0, 0))]
    caused = [(7, TimedLaneOperand(0, 0, 0, 5, cause="bank_conflict"))]
    assert_fast_path(
        params, microcode, [(0, KernelRequest(0, "k", 1, 0))], [(19, KernelDone(0, 0))],
        {"busy": 2, "bank_conflict": 6, "kernel_dependency": 9, "partition": 2},
        operands=caused, operand_stall_cycles=6,
    )  # fmt: skip


def test_memory_side_timed_operands_name_the_stall():
    params = ComputeParams(simd_width=2, units=UNITS)
    microcode = store({"k": {"only": TEST_GATHER}})
    # Group 0: lane 0's operand (no wait met, cause "") at 3, lane 1's (DRAM) at 9: the group
    # waits 1 -> 9 under the latest operand's cause. Group 1: both at 2 (already there).
    late = TimedLaneOperand(0, 0, 1, 1, cause="dram_wait")
    operands = [
        [(2, TimedLaneOperand(0, 1, 0, ray_id=2, cause="")), (3, TimedLaneOperand(0, 0, 0, 0))],
        [(2, TimedLaneOperand(0, 1, 1, ray_id=3)), (9, late)],
    ]
    sim, _, _, _ = run_requests(
        params, microcode, [(0, KernelRequest(0, "k", 4, 4))], operands=operands
    )
    stats = sim.stats.to_dict()
    assert stats["kernel_control.dram_wait_cycles"] == 8
    assert stats["filter_engine.lane0.dram_wait_cycles"] == 8
    assert stats["kernel_control.hop_latency_cycles"] == 0
    timed = [(cycle, m) for lane in operands for cycle, m in lane]
    _, compute = run_fast(
        params, microcode, [(0, KernelRequest(0, "k", 4, 4))], operands=timed,
    )  # fmt: skip
    assert compute.by_cause["dram_wait"] == 8 and compute.counts["operand_stall_cycles"] == 8
    assert "hop_latency" not in compute.by_cause


def test_filter_engine_placement_sends_addresses_one_group_ahead():
    params = ComputeParams(simd_width=2, units=UNITS, integer_units="filter_engine")
    microcode = store({"k": {"only": TEST_GATHER}}, integer_units="filter_engine")
    code = microcode["k"].phase("test")
    # Address: integer mul @0 (3) -> add @3 (2) -> send on the memory port @5; the gather
    # waits for the send (1): @6, then the data add could go @9 but in the modulo table at
    # II 2 (memory port: send + gather; adder: address add + data add) slot 9 % 2 = 1 is the
    # address add's (@3), so it goes @10: latency 12.
    assert code.address_offsets == (5,)
    assert (code.initiation_interval, code.latency_cycles) == (2, 12)
    assert (code.prologue_ii, code.prologue_latency, code.prologue_offsets) == (1, 6, (5,))
    request = KernelRequest(0, "k", 3, 3)  # groups of 2 and 1 elements
    plan = plan_request(request, microcode["k"], params)[0].groups
    assert [(g.group, g.address_group, g.address_elements) for g in plan] == [
        (-1, 0, 2),
        (0, 1, 1),
        (1, -1, 0),
    ]
    sim = Simulation()
    source = Source(sim, "stream_control", [(0, request)])
    control, engine = build_compute_side(sim, params, microcode)
    sink = Sink(sim, "sink", count=1)
    address_sinks = [Sink(sim, f"afu{i}", count=2 - i) for i in range(2)]
    sim.connect(source.out, control.request, latency_cycles=0)
    sim.connect(control.done, sink.inp, latency_cycles=0)
    for lane, afu in zip(engine.lanes, address_sinks, strict=True):
        sim.connect(lane.address, afu.inp, latency_cycles=1)
    sim.run(max_cycles=1000)
    # Prologue starts at 1 (after decode): group 0's addresses leave at 1 + 5 = 6, arrive 7.
    # Group 0 starts at 1 + 1 = 2: group 1's address (lane 0 only) leaves at 7, arrives 8.
    assert address_sinks[0].log == [
        (7, AddressToAfu(0, "test", 0, 0, 0)),
        (8, AddressToAfu(0, "test", 1, 0, 0)),
    ]
    assert address_sinks[1].log == [(7, AddressToAfu(0, "test", 0, 1, 0))]
    stats = sim.stats.to_dict()
    assert stats["filter_engine.lane0.addresses_sent"] == 2
    # Address ops are counted once per addressed element: lane 0 addresses 2, lane 1 one.
    assert stats["filter_engine.lane0.ops_address_mul"] == 2
    assert stats["filter_engine.lane1.ops_address_add"] == 1
    # The groups issue at 2 and 4 (II 2), done 14 and 16 (latency 12); the prologue is done
    # at 1 + 6 = 7. Barrier -> 17. Partition (1 run, II 2, latency 4): 17, 19; done 21, 23;
    # -> KernelDone at 24. Busy: decode 1 + prologue 1 + 2 x 2.
    assert sink.log == [(24, KernelDone(0, 3))]
    assert_fast_path(params, microcode, [(0, request)], [(24, KernelDone(0, 3))],
                     {"busy": 6, "kernel_dependency": 14, "partition": 4})  # fmt: skip


def test_compute_params_from_the_architecture_config():
    from streamray_des.machine.config import load_config

    arch = load_config(overrides=["simd_width=16", "integer_units=filter_engine"])
    params = ComputeParams.from_arch(arch)
    assert params.simd_width == 16 and params.integer_units == "filter_engine"
    assert params.buffer_access_cycles == arch.ray_buffer.buffer_access_cycles
    assert params.units == arch.execution_units
    # Without a store, kernel control builds one from the catalogue for these parameters.
    control = KernelControl(Simulation(), "kernel_control", params)
    assert {"box_test", "triangle_test", "shadow", "coupled"} <= set(control.microcode.kernels)
    assert control.microcode.integer_units == "filter_engine"


def test_address_kinds_tell_the_operand_gather_from_the_rest():
    nodes = [
        DagNode(0, "scatter_gather", (), "test", access=0),  # the element's operand
        DagNode(1, "scatter_gather", (), "test", access=1),  # another field block
        DagNode(2, "add_sub", (0, 1), "test"),
        DagNode(3, "scatter_gather", (2,), "test", access=2),  # a result write
        DagNode(4, "scatter_gather", (), "shade", access=3),
        DagNode(5, "mul", (4,), "shade"),
    ]
    microcode = store({"k": {"only": nodes}}, integer_units="filter_engine")
    assert microcode["k"].phase("test").address_kinds == ("operand", "gather", "scatter")
    assert microcode["k"].phase("shade").address_kinds == ("gather",)
    params = ComputeParams(simd_width=1, units=UNITS, integer_units="filter_engine")
    sim = Simulation()
    source = Source(sim, "stream_control", [(0, KernelRequest(0, "k", 1, 1))])
    control, engine = build_compute_side(sim, params, microcode)
    done = Sink(sim, "sink", count=1)
    afu = Sink(sim, "afu", count=4)
    sim.connect(source.out, control.request, latency_cycles=0)
    sim.connect(control.done, done.inp, latency_cycles=0)
    sim.connect(engine.lanes[0].address, afu.inp, latency_cycles=0, capacity=8)
    sim.run(max_cycles=1000)
    sent = sorted((m.phase, m.access, m.kind, m.group) for _, m in afu.log)
    # The prologue addresses group 0 of the test phase; the shade group addresses itself.
    assert sent == [
        ("shade", 0, "gather", 0),
        ("test", 0, "operand", 0),
        ("test", 1, "gather", 0),
        ("test", 2, "scatter", 0),
    ]


def test_empty_step_is_answered_after_decode():
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5}})
    _, sink, _, _ = run_requests(params, microcode, [(3, KernelRequest(9, "k", 0, 0))])
    assert sink.log == [(4, KernelDone(9, 0))]


def test_max_cycle_guard_stops_a_long_run():
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5}})
    with pytest.raises(CycleLimitError):
        run_requests(params, microcode, [(0, KernelRequest(0, "k", 400, 0))], max_cycles=50)


def test_configuration_and_request_errors():
    with pytest.raises(ConfigError):
        KernelControlConfig(request_decode_cycles=-1)
    with pytest.raises(ConfigError):
        KernelControlConfig(barrier_sync_cycles=1.5)  # type: ignore[arg-type]
    with pytest.raises(BadInputError):
        ComputeParams(simd_width=0)
    with pytest.raises(BadInputError):
        ComputeParams(integer_units="gpu")
    with pytest.raises(BadInputError):
        store({"k": {"only": [DagNode(0, "mul", (), "warmup")]}})
    params = ComputeParams(simd_width=4, units=UNITS)
    microcode = store({"k": {"only": TEST_II2_L5}})
    with pytest.raises(KernelRequestError, match="unknown kernel"):
        run_requests(params, microcode, [(0, KernelRequest(0, "nope", 4, 4))])
    with pytest.raises(KernelRequestError, match="n_active"):
        run_requests(params, microcode, [(0, KernelRequest(0, "k", 4, 5))])
    for bad in (MaskedKernelRequest(0, "k", 3, 1, (True, False)),
                MaskedKernelRequest(0, "k", 2, 1, (True, True))):  # fmt: skip
        with pytest.raises(KernelRequestError, match="active_mask"):
            run_requests(params, microcode, [(0, bad)])
        with pytest.raises(KernelRequestError, match="active_mask"):
            run_fast(params, microcode, [(0, bad)])
    with pytest.raises(BadInputError, match="other units"):
        build_compute_side(Simulation(), ComputeParams(simd_width=4), microcode)


KERNELS = {
    "flat": {"only": TEST_II2_L5},
    "shaded": {"a": TEST_II2_L5 + SHADE_MUL, "b": TEST_II2_L5},
    "gather": {"only": TEST_GATHER + SHADE_MUL},
}


@st.composite
def request_lists(draw):
    count = draw(st.integers(1, 5))
    requests = []
    for step in range(count):
        kernel = draw(st.sampled_from(sorted(KERNELS)))
        n = draw(st.integers(0, 30))
        mask = tuple(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
        requests.append(MaskedKernelRequest(step, kernel, n, sum(mask), mask))
    order = draw(st.permutations(range(count)))
    # distinct arrivals: stream control has one request out at a time, and two arriving in
    # one cycle are taken in step order by the fast path, in arrival order by the SimPy one
    arrivals = sorted(
        draw(st.lists(st.integers(0, 200), min_size=count, max_size=count, unique=True))
    )
    return [(arrivals[i], requests[order[i]]) for i in range(count)]


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    timed=request_lists(),
    simd_width=st.integers(1, 6),
    partition_schedule=st.sampled_from(["phase", "fused"]),
)
def test_plans_from_the_phase_cache_are_the_plans_made_afresh(
    timed, simd_width, partition_schedule
):
    """`plan_request` with a phase cache (the fast path's, one dict per kernel) gives every
    request the plan it would get without one, but for the step ids its issues carry."""
    params = ComputeParams(
        simd_width=simd_width,
        units=UNITS,
        control=KernelControlConfig(partition_schedule=partition_schedule),
    )
    microcode = store(KERNELS)
    caches: dict[str, dict] = {}

    def unstamped(plans):
        return [
            (p.phase, [replace(g, step=0) for g in p.groups], p.spill and replace(p.spill, step=0))
            for p in plans
        ]

    for _, request in timed + timed:  # each request again, from a cache that holds its phases
        kernel = microcode[request.kernel]
        cached = plan_request(request, kernel, params, caches.setdefault(request.kernel, {}))
        assert unstamped(cached) == unstamped(plan_request(request, kernel, params))


@settings(max_examples=80, deadline=None, derandomize=True)
@given(
    timed=request_lists(),
    simd_width=st.integers(1, 6),
    rf_kb=st.integers(1, 2),
    integer_units=st.sampled_from(["ray_engine", "filter_engine"]),
    partition_schedule=st.sampled_from(["phase", "fused"]),
)
def test_every_request_answered_once_and_fast_path_agrees(
    timed, simd_width, rf_kb, integer_units, partition_schedule
):
    # Tiny register files (1-2 KB of 256-byte records: 4-8 per file) so that steps spill.
    accelerator = FilterAcceleratorConfig(register_file_kb=rf_kb, record_bytes=256)
    params = ComputeParams(
        simd_width=simd_width,
        units=UNITS,
        integer_units=integer_units,
        accelerator=accelerator,
        control=KernelControlConfig(partition_schedule=partition_schedule),
    )
    microcode = store(KERNELS, integer_units=integer_units)
    sim, sink, _control, _ = run_requests(params, microcode, timed, max_cycles=100_000, trace=False)
    answered = [msg.step for _, msg in sink.log]
    assert sorted(answered) == sorted(msg.step for _, msg in timed)
    assert len(set(answered)) == len(answered)
    assert_fast_path_agrees(params, microcode, timed, sim, sink)


#: Per-lane counters the fast path's `FastCompute.lane_totals` and the SimPy lanes both keep
#: (operands received, results and addresses sent left out: the detailed rig's lanes get no
#: operand messages, and their result and address ports lead nowhere).
LANE_COUNTERS = ("ops_add_sub", "ops_mul", "ops_compare", "ops_scatter_gather", "ops_partition",
                 "ops_address_mul", "ops_address_add", "rf_reads", "rf_writes", "moves_active",
                 "moves_inactive", "spill_records", "spill_bank_accesses")  # fmt: skip


def assert_fast_path_agrees(params, microcode, timed, sim, sink, operands=None):
    """The fast path production runs (`FastCompute`'s compiled loop) sends the
    detailed run's `KernelDone`s at the same cycles, with the same kernel-control cycles by
    cause and the same per-lane op, register-file and move counts."""
    stats = sim.stats.to_dict()
    sent, compute = run_fast(params, microcode, timed, operands=operands)
    assert sent == sink.log
    for cause in set(compute.by_cause) | {"busy", "partition", "kernel_dependency"}:
        assert compute.by_cause.get(cause, 0) == stats[f"kernel_control.{cause}_cycles"], cause
    assert compute.counts["operand_stall_cycles"] == stats.get(
        "kernel_control.operand_stall_cycles", 0
    )
    totals = compute.lane_totals()
    for name in LANE_COUNTERS:
        for lane in range(params.simd_width):
            detailed = stats.get(f"filter_engine.lane{lane}.{name}", 0)
            assert totals[name][lane] == detailed, (name, lane)


@settings(
    max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    simd_width=st.integers(1, 5),
    n=st.integers(1, 25),
    seed=st.integers(0, 10_000),
)
def test_operand_stalls_agree_between_fast_and_detailed(simd_width, n, seed):
    rng = random.Random(seed)
    params = ComputeParams(simd_width=simd_width, units=UNITS)
    microcode = store({"gather": KERNELS["gather"]})
    arrivals = [rng.randrange(0, 120) for _ in range(n)]
    mask = tuple(rng.random() < 0.5 for _ in range(n))
    request = MaskedKernelRequest(0, "gather", n, sum(mask), mask)
    operands = operand_messages(0, arrivals, simd_width)
    sim, sink, _, _ = run_requests(
        params, microcode, [(0, request)], operands=operands, trace=False
    )
    assert sink.log[0][1] == KernelDone(0, sum(mask))
    timed = operands_at(0, arrivals, simd_width)
    assert_fast_path_agrees(params, microcode, [(0, request)], sim, sink, operands=timed)


@pytest.mark.parametrize("integer_units", ["ray_engine", "filter_engine"])
@pytest.mark.parametrize("partition_schedule", ["phase", "fused"])
def test_catalogue_kernels_fast_and_detailed_agree(integer_units, partition_schedule):
    control = KernelControlConfig(partition_schedule=partition_schedule)
    params = ComputeParams(simd_width=12, integer_units=integer_units, control=control)
    microcode = MicroCodeStore.from_catalogue(
        params.units, integer_units, kernels=["box_test", "lambert_indirect"]
    )
    rng = random.Random(4)
    requests = []
    for step, kernel in enumerate(["box_test", "lambert_indirect", "box_test"]):
        n = rng.randrange(20, 80)
        mask = tuple(rng.random() < 0.4 for _ in range(n))
        requests.append((0, MaskedKernelRequest(step, kernel, n, sum(mask), mask)))
    sim, sink, _, _ = run_requests(params, microcode, requests, trace=False)
    assert [m for _c, m in sink.log] == [KernelDone(r.step, r.n_active) for _a, r in requests]
    assert_fast_path_agrees(params, microcode, requests, sim, sink)
    # The micro-code comes from the schedules, e.g. box_test's test phase is the list
    # scheduler's (II, latency) for the union of its paths.
    from components.kernel_catalogue import union_schedule

    union = union_schedule("box_test", None, params.units, integer_units).phase("test")
    code = microcode["box_test"].phase("test")
    assert (code.initiation_interval, code.latency_cycles) == (
        union.initiation_interval,
        union.modulo_latency_cycles,
    )
