"""Kernel-control list scheduler: hand-worked schedules, invariants and the Table 7 variant."""

from __future__ import annotations

import math
import random
from collections import Counter

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.kernel_schedule import (
    UNIT_OF_OP,
    DagNode,
    ExecutionUnitsConfig,
    add_address_arithmetic,
    list_schedule,
    schedule_kernel,
)
from streamray_des.kernel.errors import BadInputError

# One unit of everything; the latencies the hand-worked examples use.
ONE_EACH = ExecutionUnitsConfig(
    add_sub_units=1,
    mul_units=1,
    bitmask_units=1,
    comparator_units=1,
    add_sub_latency_cycles=2,
    mul_latency_cycles=3,
    bitmask_latency_cycles=1,
)


def test_chain_latencies_1_3_1_gives_latency_5():
    nodes = [DagNode(0, "bitmask"), DagNode(1, "mul", (0,)), DagNode(2, "bitmask", (1,))]
    s = list_schedule(nodes, ONE_EACH)
    assert dict(s.issue_cycle) == {0: 0, 1: 1, 2: 4}
    assert s.latency_cycles == 5
    # Two bitmask ops on one unit bound the II at 2; the modulo schedule must move op 2 off
    # cycle 4 (slot 0, taken by op 0) to cycle 5.
    assert s.initiation_interval == 2
    assert s.bottleneck_unit == "bitmask"
    assert dict(s.modulo_issue_cycle) == {0: 0, 1: 1, 2: 5}
    assert s.modulo_latency_cycles == 6
    # One group runs the list schedule (5); four pipeline at the II (3 * 2 + 6 < 4 * 5).
    assert s.cycles(1) == 5 and s.cycles(4) == 3 * 2 + 6 and s.cycles(0) == 0


def test_four_independent_muls_on_two_multipliers():
    units = ExecutionUnitsConfig(mul_units=2, mul_latency_cycles=3)  # two multipliers
    s = list_schedule([DagNode(i, "mul") for i in range(4)], units)
    assert dict(s.issue_cycle) == {0: 0, 1: 0, 2: 1, 3: 1}
    assert s.latency_cycles == 4
    assert s.initiation_interval == 2
    assert s.modulo_latency_cycles == 4


def test_diamond():
    # a(add) -> b(mul), c(add) -> d(add); one adder (2 cycles), one multiplier (3 cycles).
    nodes = [
        DagNode(0, "add_sub"),
        DagNode(1, "mul", (0,)),
        DagNode(2, "add_sub", (0,)),
        DagNode(3, "add_sub", (1, 2)),
    ]
    s = list_schedule(nodes, ONE_EACH)
    assert dict(s.issue_cycle) == {0: 0, 1: 2, 2: 2, 3: 5}
    assert s.latency_cycles == 7
    assert s.initiation_interval == 3  # three adds on one adder
    # Modulo at II 3: d's earliest cycle 5 hits slot 2 (c), 6 hits slot 0 (a), 7 is free.
    assert s.modulo_issue_cycle[3] == 7
    assert s.modulo_latency_cycles == 9


def test_priority_is_longest_path_then_lower_id():
    # Ops 0 and 1 compete for one adder at cycle 0; op 1 heads a longer path so goes first.
    nodes = [DagNode(0, "add_sub"), DagNode(1, "add_sub"), DagNode(2, "mul", (1,))]
    s = list_schedule(nodes, ONE_EACH)
    assert s.issue_cycle[1] == 0 and s.issue_cycle[0] == 1
    # Equal heights: the lower id wins.
    s2 = list_schedule([DagNode(5, "add_sub"), DagNode(3, "add_sub")], ONE_EACH)
    assert s2.issue_cycle[3] == 0 and s2.issue_cycle[5] == 1


def test_empty_phase_and_external_preds():
    assert list_schedule([], ONE_EACH).latency_cycles == 0
    # A predecessor outside the phase is satisfied by the barrier.
    s = list_schedule([DagNode(7, "mul", (3,), phase="p")], ONE_EACH)
    assert s.issue_cycle[7] == 0 and s.latency_cycles == 3 and s.phase == "p"


def test_phases_are_scheduled_apart_and_summed():
    nodes = [
        DagNode(0, "add_sub", phase="test"),
        DagNode(1, "mul", (0,), phase="test"),
        DagNode(2, "partition", (1,), phase="partition"),
    ]
    k = schedule_kernel(nodes, ONE_EACH)
    assert [p.phase for p in k.phases] == ["test", "partition"]
    assert k.phase("test").latency_cycles == 5
    assert k.phase("partition").latency_cycles == ONE_EACH.partition_latency_cycles
    assert k.latency_cycles == 5 + ONE_EACH.partition_latency_cycles
    assert k.initiation_interval == 1 + 1
    assert k.cycles({"test": 3, "partition": 3}) == (2 * 1 + 5) + (2 * 1 + 2)


def _gather_kernel() -> list[DagNode]:
    """Load a ray id, gather one field by it, add to it."""
    return [
        DagNode(0, "load"),
        DagNode(1, "scatter_gather", access=0, address_preds=(0,)),
        DagNode(2, "add_sub", (1,)),
    ]


def test_address_arithmetic_on_agu_versus_filter_engine_hand_worked():
    units = ONE_EACH
    ray = schedule_kernel(_gather_kernel(), units, "ray_engine")
    # load 0..3, AGU address 3..4, gather 4..7, add 7..9.
    assert ray.latency_cycles == 3 + 1 + 3 + 2
    filt = schedule_kernel(_gather_kernel(), units, "filter_engine")
    # load 0..3, int mul 3..6, int add 6..8, address send 8..9, gather 9..12, add 12..14.
    assert filt.latency_cycles == 3 + 3 + 2 + 1 + 3 + 2
    # The port now carries the address too: three transfers on one port.
    assert ray.initiation_interval == 2
    assert filt.initiation_interval == 3
    assert filt.phases[0].ops_per_unit["add_sub"] == 2
    nodes = add_address_arithmetic(_gather_kernel(), "filter_engine")
    assert Counter(n.kind for n in nodes)["address_mul"] == 1


def test_one_address_per_access_not_per_word():
    words = [DagNode(0, "load")] + [
        DagNode(1 + k, "scatter_gather", access=0, address_preds=(0,)) for k in range(3)
    ]
    nodes = add_address_arithmetic(words, "filter_engine")
    kinds = Counter(n.kind for n in nodes)
    assert kinds["address_mul"] == 1 and kinds["address_add"] == 1
    assert kinds["address_send"] == 1
    with pytest.raises(BadInputError):
        add_address_arithmetic(words, "gpu")


def test_config_validation_and_reasons():
    with pytest.raises(BadInputError):
        ExecutionUnitsConfig(mul_units=0)
    with pytest.raises(BadInputError):
        ExecutionUnitsConfig(sqrt_latency_cycles=0)
    from dataclasses import fields

    for f in fields(ExecutionUnitsConfig):
        assert f.metadata["unit"] and f.metadata["why"]


def test_cycle_is_rejected():
    with pytest.raises(ValueError, match="cycle"):
        list_schedule([DagNode(0, "mul", (1,)), DagNode(1, "mul", (0,))], ONE_EACH)


KINDS = ["add_sub", "mul", "reciprocal", "sqrt", "compare", "bitmask", "load", "partition"]


@st.composite
def random_dags(draw):
    n = draw(st.integers(1, 40))
    seed = draw(st.integers(0, 2**31))
    rng = random.Random(seed)
    nodes = []
    for i in range(n):
        preds = tuple(sorted(rng.sample(range(i), k=min(i, rng.randint(0, 3)))))
        nodes.append(DagNode(i, rng.choice(KINDS), preds))
    units = ExecutionUnitsConfig(
        add_sub_units=draw(st.integers(1, 3)),
        mul_units=draw(st.integers(1, 3)),
        comparator_units=draw(st.integers(1, 2)),
        mul_latency_cycles=draw(st.integers(1, 5)),
        sqrt_latency_cycles=draw(st.integers(1, 9)),
    )
    return nodes, units


@settings(derandomize=True, max_examples=150, deadline=None)
@given(random_dags())
def test_schedule_respects_dependences_and_unit_counts(case):
    nodes, units = case
    s = list_schedule(nodes, units)
    lat = {n.id: units.latency(n.kind) for n in nodes}
    for issue in (s.issue_cycle, s.modulo_issue_cycle):
        for n in nodes:
            for p in n.preds:
                assert issue[n.id] >= issue[p] + lat[p]
    per_cycle = Counter((s.issue_cycle[n.id], UNIT_OF_OP[n.kind]) for n in nodes)
    for (_, unit), count in per_cycle.items():
        assert count <= units.units(unit)
    per_slot = Counter(
        (s.modulo_issue_cycle[n.id] % s.initiation_interval, UNIT_OF_OP[n.kind]) for n in nodes
    )
    for (_, unit), count in per_slot.items():
        assert count <= units.units(unit)
    per_unit = Counter(UNIT_OF_OP[n.kind] for n in nodes)
    assert s.initiation_interval == max(math.ceil(c / units.units(u)) for u, c in per_unit.items())
    # Latency is at least the critical path and at most the fully serial sum.
    height: dict[int, int] = {}
    for n in reversed(nodes):
        succ = [m for m in nodes if n.id in m.preds]
        height[n.id] = lat[n.id] + max((height[m.id] for m in succ), default=0)
    assert max(height.values()) <= s.latency_cycles <= sum(lat.values())
    assert s.modulo_latency_cycles >= max(height.values())
    # Deterministic, whatever order the nodes are given in.
    shuffled = list(nodes)
    random.Random(1).shuffle(shuffled)
    s2 = list_schedule(shuffled, units)
    assert dict(s2.issue_cycle) == dict(s.issue_cycle)
    assert dict(s2.modulo_issue_cycle) == dict(s.modulo_issue_cycle)


# -- the catalogue's kernels -----------------------------------------------------------------


def _kernel_cases():
    from components import kernel_catalogue as kc

    return [(name, outcome) for name in kc.KERNELS for outcome in kc.outcomes(name)]


@pytest.mark.parametrize(("name", "outcome"), _kernel_cases())
def test_filter_engine_address_placement_is_slower_for_every_gathering_kernel(name, outcome):
    from components import kernel_catalogue as kc

    ray = kc.kernel_schedule(name, outcome, integer_units="ray_engine")
    filt = kc.kernel_schedule(name, outcome, integer_units="filter_engine")
    gathers = sum(1 for n in kc.kernel_dag(name, outcome) if n.kind == "scatter_gather")
    assert gathers > 0
    assert filt.latency_cycles > ray.latency_cycles
    # II can tie when another unit (the triangle test's bitmask units) is the bottleneck, but
    # a full stream step (64x64 rays in 12-lane groups) takes longer.
    assert filt.initiation_interval >= ray.initiation_interval
    groups = {p.phase: 342 for p in ray.phases}
    assert filt.cycles(groups) > ray.cycles(groups)


@pytest.mark.parametrize(("name", "outcome"), _kernel_cases())
def test_catalogue_schedules_respect_dependences_and_units(name, outcome):
    from components import kernel_catalogue as kc

    units = ExecutionUnitsConfig()
    nodes = add_address_arithmetic(kc.kernel_dag(name, outcome), "filter_engine")
    schedule = schedule_kernel(kc.kernel_dag(name, outcome), units, "filter_engine")
    for phase in schedule.phases:
        members = [n for n in nodes if n.phase == phase.phase]
        ids = {n.id for n in members}
        for n in members:
            for p in n.preds:
                if p in ids:
                    kind = next(m.kind for m in members if m.id == p)
                    assert phase.issue_cycle[n.id] >= phase.issue_cycle[p] + units.latency(kind)
        busy = Counter((phase.issue_cycle[n.id], UNIT_OF_OP[n.kind]) for n in members)
        assert all(count <= units.units(unit) for (_, unit), count in busy.items())
