"""Filter accelerators: mask-driven partition cost, register-file spill, op counting, results."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.filter_accelerator import (
    FilterAcceleratorConfig,
    book_spill_pass,
    lane_counts,
    mask_runs,
    partition_dag,
    partition_timing,
    scheduled_rf_accesses,
    spill_accesses_per_record,
    spill_cycles,
    spill_records_per_lane,
)
from components.kernel_control import (
    ComputeParams,
    MicroCodeStore,
    build_compute_side,
)
from components.kernel_schedule import DagNode, ExecutionUnitsConfig
from components.messages import KernelDone, LaneOperand, LaneResult, MaskedKernelRequest
from components.ray_buffer import PORT_CALENDAR_CYCLES, book_bank_port
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink, Source
from tests.components.fast_compute_rig import run_fast

ONE_COMPARATOR = ExecutionUnitsConfig(comparator_units=1)
TWO_COMPARATORS = ExecutionUnitsConfig(comparator_units=2)


@pytest.mark.parametrize(
    ("mask", "runs"),
    [
        ((), 0),
        ((True,), 1),
        ((True, True, True, True), 1),
        ((False, False, False, False), 1),
        ((True, True, False, False), 2),
        ((True, False, True, False), 4),
        ((True, True, False, True), 3),
    ],
)
def test_mask_runs(mask, runs):
    assert mask_runs(mask) == runs


def test_partition_timing_follows_the_runs_by_hand():
    # One comparator: mask check, R chained pointer updates, move = 2 + R comparator ops, so
    # II = 2 + R; the chain is 1 (check) + R x 1 (updates) + 2 (move) = 3 + R cycles.
    for runs in (1, 2, 4):
        t = partition_timing(runs, ONE_COMPARATOR)
        assert (t.initiation_interval, t.latency_cycles) == (2 + runs, 3 + runs)
        assert dict(t.ops) == {"compare": 1 + runs, "partition": 1}
    # Two comparators halve the issue slots (ceil((2 + R) / 2)); the chain stays.
    assert partition_timing(1, TWO_COMPARATORS).initiation_interval == 2
    assert partition_timing(4, TWO_COMPARATORS).initiation_interval == 3
    assert partition_timing(4, TWO_COMPARATORS).latency_cycles == 7


def test_partition_graph_wraps_the_kernels_own_move_and_store():
    # The catalogue's partition phase: the move (partition op, from the mask and the ray id)
    # then a store of the id into the partitioned list. The comparators' check and updates go
    # in front of the move: check @0, update @1, move @2 (2 cycles), store @4 (3): latency 7.
    base = (
        DagNode(10, "partition", (3, 4), "partition"),
        DagNode(11, "store", (10, 4), "partition"),
    )
    nodes = partition_dag(1, base)
    assert [(n.kind, n.preds) for n in nodes] == [
        ("compare", (3,)),
        ("compare", (12,)),
        ("partition", (3, 4, 13)),
        ("store", (10, 4)),
    ]
    t = partition_timing(1, TWO_COMPARATORS, base)
    assert (t.initiation_interval, t.latency_cycles) == (2, 7)
    # RF words: the chain check -> update -> move -> store issues back to back, so values pass
    # through the pipeline registers; only the operands from the test phase are read: the
    # mask by the check, the mask and the id by the move, the id by the store (4). Nothing is
    # left to write.
    assert (t.rf_reads, t.rf_writes) == (4, 0)
    with pytest.raises(ValueError):
        partition_dag(0)


def test_register_file_traffic_follows_the_schedule():
    units = ExecutionUnitsConfig(add_sub_units=1, mul_units=1)
    # a @0 (ready 2); b @1 (ready 3); c = a * b issues @3: a waited 1 cycle (forwarded with a
    # slack of 1), b 0. d = a + c issues @6: a waited 4 (register file). c feeds d the cycle it
    # is ready (forwarded). e (shade phase) reads d across the barrier.
    nodes = [
        DagNode(0, "add_sub", (), "test"),
        DagNode(1, "add_sub", (), "test"),
        DagNode(2, "mul", (0, 1), "test"),
        DagNode(3, "add_sub", (0, 2), "test"),
        DagNode(4, "mul", (3,), "shade"),
    ]
    issue = {0: 0, 1: 1, 2: 3, 3: 6}
    test = nodes[:4]
    # slack 1: reads: d reads a (1); writes: a (d waits too long), d (read in shade) -> (1, 2)
    assert scheduled_rf_accesses(test, nodes, issue, units, 1) == (1, 2)
    # slack 0: c reads a too (2 reads); a still written; d written -> (2, 2)
    assert scheduled_rf_accesses(test, nodes, issue, units, 0) == (2, 2)
    # The shade op reads d from the register file and writes its own result.
    assert scheduled_rf_accesses(nodes[4:], nodes, {4: 0}, units, 1) == (1, 1)


def test_spill_rule_by_hand():
    config = FilterAcceleratorConfig(register_file_kb=1, record_bytes=32, bank_port_bytes=32)
    assert config.records_per_register_file == 32
    # 100 elements on 2 lanes, the first 80 active: each lane holds 40 active (8 over its
    # 32-record active file) and 10 inactive (fits).
    mask = (True,) * 80 + (False,) * 20
    assert lane_counts(mask, 2) == ([40, 40], [10, 10])
    assert spill_records_per_lane(mask, 2, config) == [8, 8]
    # Each spilled record: out and back, one 32-byte access each, 2 cycles per access.
    assert spill_accesses_per_record(config) == 2
    assert spill_cycles([8, 8], config, buffer_access_cycles=2) == 32
    # A 64-byte record needs two accesses per pass.
    wide = FilterAcceleratorConfig(register_file_kb=1, record_bytes=64, bank_port_bytes=32)
    assert spill_accesses_per_record(wide) == 4
    assert spill_records_per_lane((True,) * 40, 1, wide) == [40 - 16]


TEST = [DagNode(0, "add_sub", (), "test"), DagNode(1, "mul", (0,), "test")]


def run_one(params, microcode, request, *, results=False, operands=None, booked=()):
    sim = Simulation(trace=True)
    source = Source(sim, "stream_control", [(0, request)])
    control, engine = build_compute_side(sim, params, microcode)
    for buffer, bank, ready, data_bytes in booked:  # other traffic on the lanes' bank ports
        engine.spill_ports.schedule.reserve(buffer, bank, ready, data_bytes)
    sink = Sink(sim, "sink", count=1)
    sim.connect(source.out, control.request, latency_cycles=0)
    sim.connect(control.done, sink.inp, latency_cycles=0)
    result_sinks = []
    if results:
        for lane in engine.lanes:
            count = sum(1 for e in range(request.n_elements) if e % params.simd_width == lane.index)
            result_sink = Sink(sim, f"scatter{lane.index}", count=count)
            sim.connect(lane.result, result_sink.inp, latency_cycles=1, capacity=64)
            result_sinks.append(result_sink)
    if operands is not None:
        for lane, messages in zip(engine.lanes, operands, strict=True):
            feeder = Source(sim, f"operands{lane.index}", messages)
            sim.connect(feeder.out, lane.operand, latency_cycles=0, capacity=64)
    sim.run(max_cycles=100_000)
    return sim, sink, result_sinks


def test_register_file_spill_adds_the_bank_passes():
    config = FilterAcceleratorConfig(register_file_kb=1, record_bytes=32, bank_port_bytes=32)
    units = ExecutionUnitsConfig(comparator_units=2)
    params = ComputeParams(simd_width=2, units=units, accelerator=config)
    microcode = MicroCodeStore.from_dags({"k": {"only": TEST}}, units)
    mask = (True,) * 80 + (False,) * 20
    request = MaskedKernelRequest(0, "k", 100, 80, mask)
    sim, sink, _ = run_one(params, microcode, request)
    # Test: 50 groups, add (2) -> mul (3): II 1, latency 5: issues 1..50, last done 55;
    # barrier -> 56. Partition: groups 0-39 all active (1 run: II 2, latency 4), 40-49
    # inactive (1 run): issues 56, 58, ..., 154; last done 158. Spill (no other traffic on
    # the lanes' ports): 8 records per lane x 2 accesses x 2 cycles = 32 -> 190; barrier
    # sync -> 191.
    assert sink.log == [(191, KernelDone(0, 80))]
    stats = sim.stats.to_dict()
    assert stats["filter_engine.lane0.spill_records"] == 8
    assert stats["filter_engine.lane1.spill_bank_accesses"] == 16
    assert stats["kernel_control.partition_cycles"] == 50 * 2 + 32
    assert stats["kernel_control.bank_conflict_cycles"] == 0
    assert stats["kernel_control.kernel_dependency_cycles"] == 8
    # Without the spill (8 KB files), the same step ends at 158 + 1.
    roomy = ComputeParams(simd_width=2, units=units)
    assert run_one(roomy, microcode, request)[1].log == [(159, KernelDone(0, 80))]
    assert run_fast(roomy, microcode, [(0, request)])[0] == [(159, KernelDone(0, 80))]


def _spill_step() -> tuple[ComputeParams, MicroCodeStore, MaskedKernelRequest]:
    """The step of `test_register_file_spill_adds_the_bank_passes` (spill from cycle 158)."""
    config = FilterAcceleratorConfig(register_file_kb=1, record_bytes=32, bank_port_bytes=32)
    units = ExecutionUnitsConfig(comparator_units=2)
    params = ComputeParams(simd_width=2, units=units, accelerator=config)
    microcode = MicroCodeStore.from_dags({"k": {"only": TEST}}, units)
    mask = (True,) * 80 + (False,) * 20
    return params, microcode, MaskedKernelRequest(0, "k", 100, 80, mask)


#: Writes on both lanes' banks in [157, 159), just before the spill pass (from 158); a
#: 16-byte write holds a port 2 cycles.
EARLY_WRITES = ((0, 0, 157, 16), (0, 1, 157, 16))
#: A write on lane 1's bank in the middle of its spill pass.
LATE_WRITE = (0, 1, 170, 16)


@pytest.mark.parametrize(
    ("booked", "done", "conflict"),
    [
        ((), 191, 0),  # no other traffic: 158 + 32, sync -> 191
        # Both lanes' ports busy until 159: each pass runs 159..191 (16 accesses of 2
        # cycles); done 191 + 1.
        (EARLY_WRITES, 192, 1),
        # Lane 1's accesses at 159, 161, ..., 167 (the 5th ends 169); the 6th wants
        # [169, 171) but 170-171 are booked, so it starts at 172, and its last ten end at
        # 172 + 11 * 2 = 194; the lock-step pass ends with lane 1: done 194 + 1.
        ((*EARLY_WRITES, LATE_WRITE), 195, 4),
    ],
)
def test_the_spill_pass_books_the_lanes_bank_ports_in_both_fidelities(booked, done, conflict):
    """The spill pass books each lane's own bank port (`book_spill_pass`): writes booked on
    those ports before it delay it, in detailed mode and in fast mode. Its issue slots stay
    partition work; the cycles beyond them wait for the ports (``bank_conflict``)."""
    params, microcode, request = _spill_step()
    sim, sink, _ = run_one(params, microcode, request, booked=booked)
    assert sink.log == [(done, KernelDone(0, 80))]
    stats = sim.stats.to_dict()
    assert stats["kernel_control.partition_cycles"] == 50 * 2 + 32
    assert stats["kernel_control.bank_conflict_cycles"] == conflict
    got, compute = run_fast(params, microcode, [(0, request)], booked=booked)
    assert got == [(done, KernelDone(0, 80))]
    assert compute.by_cause["partition"] == 50 * 2 + 32
    assert compute.by_cause.get("bank_conflict", 0) == conflict
    totals = compute.lane_totals()
    assert totals["spill_records"] == [8, 8] and totals["spill_bank_accesses"] == [16, 16]


def test_the_fast_spill_pass_waits_for_the_scatters_booked_before_it():
    """On the memory side's own ports the step's result writes are the other traffic: group
    46's results (sent at its end, 60 + 2 * 46 = 152; mux 153, AFU 155, AGU ready 156, at the
    bank 157) write slots 92 and 93 (banks 0 and 1) in [157, 159), so both passes start at
    159, as with `EARLY_WRITES` (done 192); group 47's (at the banks at 159, after the pass
    is booked at 158) wait for it. With `LATE_WRITE` too: 195."""
    params, microcode, request = _spill_step()
    for booked, done in (((), 192), ((LATE_WRITE,), 195)):
        got, compute = run_fast(
            params, microcode, [(0, request)], booked=booked, spill_on_memory_side=True
        )
        assert got == [(done, KernelDone(0, 80))]
        compute.pricer.take_results(10**9)  # the AFU takes the rest
        ports = compute.pricer.ports
        # group 47's write to slot 94 (bank 0, ready at 159) goes after the pass (ends 191)
        assert ports[0, 0, 191] == 192 and ports[0, 0, 192] == 193


def test_book_spill_pass_by_hand():
    """Lane i books bank i of the buffer named, write pass then read pass, each access when
    the lane's last ends; the pass ends with its slowest lane."""
    lanes = 2
    records = np.array([3, 1], dtype=np.int64)

    def ports() -> np.ndarray:
        return np.zeros((2, lanes, PORT_CALENDAR_CYCLES), dtype=np.int64)

    # Lane 0: 3 records out and back, one access each: 6 accesses of 2 cycles from 10 -> 22;
    # lane 1: 2 accesses -> 14.
    calendar = ports()
    assert book_spill_pass(calendar, 1, records, 1, 10, 2, 0) == (22, False)
    assert not calendar[0].any()  # buffer 1's ports only
    # A write booked on bank 0 at [12, 14) first: lane 0's second access waits: 10, 14, 16,
    # ..., 22 -> 24.
    calendar = ports()
    book_bank_port(calendar, 0, 0, 12, 2, 0)
    assert book_bank_port(calendar, 0, 1, 12, 2, 0) == (12, False)
    assert book_spill_pass(calendar, 0, records, 1, 10, 2, 0) == (24, False)
    # ... and one booked after the pass, ready at 12 too, waits for the whole pass.
    assert book_bank_port(calendar, 0, 0, 12, 2, 0) == (24, False)
    # Two accesses per pass (a 64-byte record on a 32-byte port): lane 0 makes 12 -> 34.
    assert book_spill_pass(ports(), 0, records, 2, 10, 2, 0)[0] == 34
    # A port that recovers 1 cycle after each access: lane 0's accesses start 10, 13, ..., 25
    # -> 27.
    assert book_spill_pass(ports(), 0, records, 1, 10, 2, 1)[0] == 27
    # The no-contention case, from 0: the spill issue's slots.
    config = FilterAcceleratorConfig(register_file_kb=1, record_bytes=32, bank_port_bytes=32)
    assert spill_cycles([3, 1], config, 2) == 12
    assert spill_cycles([3, 1], config, 2, port_recovery_cycles=1) == 17
    assert spill_cycles([0, 0], config, 2) == 0


def test_op_and_register_file_counts():
    units = ExecutionUnitsConfig(comparator_units=2)
    params = ComputeParams(simd_width=4, units=units)
    microcode = MicroCodeStore.from_dags({"k": {"only": TEST}}, units)
    mask = (True, False, True, True, False, False)  # 6 elements: groups of 4 and 2
    sim, _, _ = run_one(params, microcode, MaskedKernelRequest(0, "k", 6, 3, mask))
    stats = sim.stats.to_dict()
    record_words = params.accelerator.record_words  # 32-byte records: 8 words
    # Lanes 0 and 1 hold elements 0, 4 and 1, 5; lanes 2 and 3 hold only 2 and 3.
    for lane, elements, actives in ((0, 2, 1), (1, 2, 0), (2, 1, 1), (3, 1, 1)):
        prefix = f"filter_engine.lane{lane}."
        assert stats[prefix + "ops_add_sub"] == elements
        assert stats[prefix + "ops_mul"] == elements
        # Partition: check + one update per run. Group 0 (T F T T) has 3 runs, group 1 (F F) 1.
        runs = 3 if elements == 1 else 3 + 1
        assert stats[prefix + "ops_compare"] == elements + runs
        assert stats[prefix + "ops_partition"] == elements
        assert stats[prefix + "moves_active"] == actives
        assert stats[prefix + "moves_inactive"] == elements - actives
        # Test: the mul issues the cycle the add is ready (forwarded, no read); only the mul's
        # result, used by no later op of the phase, is written (1). Partition: check ->
        # updates -> move is a chain issued back to back (all forwarded); the move's result is
        # written (1) and the move reads and writes the element's record (8 words each).
        reads = elements * record_words
        writes = elements * (1 + 1 + record_words)
        assert stats[prefix + "rf_reads"] == reads
        assert stats[prefix + "rf_writes"] == writes
    # Partial last group: lanes 2 and 3 idle through its issue slots (II 1 test, II 2 partition).
    assert stats["filter_engine.lane2.busy_cycles"] == 1
    assert stats["filter_engine.lane0.busy_cycles"] == 2
    assert stats["filter_engine.groups"] == 4


def test_results_carry_the_verdict_and_the_operand_ray_id():
    units = ExecutionUnitsConfig(comparator_units=2)
    gather = [
        DagNode(0, "scatter_gather", (), "test", access=0),
        DagNode(1, "add_sub", (0,), "test"),
    ]
    params = ComputeParams(simd_width=2, units=units)
    microcode = MicroCodeStore.from_dags({"k": {"only": gather}}, units)
    mask = (True, False, False)
    operands = [
        [(0, LaneOperand(0, 0, 0, ray_id=70)), (0, LaneOperand(0, 1, 0, ray_id=72))],
        [(0, LaneOperand(0, 0, 1, ray_id=71))],
    ]
    _, sink, results = run_one(
        params, microcode, MaskedKernelRequest(0, "k", 3, 1, mask), results=True, operands=operands
    )
    verdicts = sorted((m.ray_id, m.active, m.group, m.lane) for s in results for _, m in s.log)
    assert verdicts == [(70, True, 0, 0), (71, False, 0, 1), (72, False, 1, 0)]
    # Results leave when the group's partition completes: test 1, 2 (latency 1 + 3 + 2 = 6)
    # done 7, 8 -> 9; partition group 0 (T F: 2 runs, latency 5) 9 -> 14, group 1 issues 11
    # (II 2), 1 run (latency 4) -> 15; one cycle on the link. KernelDone: 15 + 1 sync.
    assert [t for t, _ in results[0].log] == [15, 16]
    assert [t for t, _ in results[1].log] == [15]
    assert sink.log == [(16, KernelDone(0, 1))]
    assert isinstance(results[0].log[0][1], LaneResult)


def test_accelerator_config_errors():
    with pytest.raises(ConfigError):
        FilterAcceleratorConfig(register_file_kb=0)
    with pytest.raises(ConfigError):
        FilterAcceleratorConfig(record_bytes=2)
    with pytest.raises(ConfigError):
        FilterAcceleratorConfig(operand_wait_cause="idle")  # type: ignore[arg-type]


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    mask=st.lists(st.booleans(), min_size=1, max_size=40),
    simd_width=st.integers(1, 8),
)
def test_partition_loses_and_duplicates_no_element(mask, simd_width):
    units = ExecutionUnitsConfig(comparator_units=2)
    params = ComputeParams(simd_width=simd_width, units=units)
    microcode = MicroCodeStore.from_dags({"k": {"only": TEST}}, units)
    request = MaskedKernelRequest(0, "k", len(mask), sum(mask), tuple(mask))
    sim, sink, results = run_one(params, microcode, request, results=True)
    got = sorted((m.group * simd_width + m.lane, m.active) for s in results for _, m in s.log)
    assert got == list(enumerate(mask))
    stats = sim.stats.to_dict()
    moved_active = sum(stats[f"filter_engine.lane{i}.moves_active"] for i in range(simd_width))
    assert moved_active == sum(mask)
    done, compute = run_fast(params, microcode, [(0, request)])
    assert done == sink.log
    assert sum(compute.lane_totals()["moves_active"]) == sum(mask)


def test_result_back_pressure_delays_messages_not_the_lanes():
    units = ExecutionUnitsConfig(comparator_units=2)
    params = ComputeParams(simd_width=1, units=units)
    microcode = MicroCodeStore.from_dags({"k": {"only": TEST}}, units)
    request = MaskedKernelRequest(0, "k", 3, 3, (True, True, True))
    sim = Simulation()
    source = Source(sim, "stream_control", [(0, request)])
    control, engine = build_compute_side(sim, params, microcode)
    sink = Sink(sim, "sink", count=1)
    scatter = Sink(sim, "scatter", count=3, gap_cycles=10)  # slow consumer
    sim.connect(source.out, control.request, latency_cycles=0)
    sim.connect(control.done, sink.inp, latency_cycles=0)
    sim.connect(engine.lanes[0].result, scatter.inp, latency_cycles=1, capacity=1)
    sim.run(max_cycles=1000)
    # Timing as without a result link: test 1, 2, 3 (latency 5) done 8 -> 9; partition issues
    # 9, 11, 13 (II 2, latency 4): done 13, 15, 17 -> KernelDone at 18.
    assert sink.log[0][0] == 18
    assert run_fast(params, microcode, [(0, request)])[0] == [(18, KernelDone(0, 3))]
    # Results leave at 13, 15, 17. The scatter takes the first at 14, then rests 10 cycles:
    # the second waits on the link (taken at 24); the third finds the link full and blocks in
    # the lane's output queue until 24, then is taken at 34.
    assert [t for t, _ in scatter.log] == [14, 24, 34]
    assert sim.stats.to_dict()["link.filter_engine.lane0.result->scatter.inp.blocked_sends"] == 1
