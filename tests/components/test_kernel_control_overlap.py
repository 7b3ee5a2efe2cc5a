"""Step overlap in kernel control (``kernel_control.step_overlap``): hand-worked cycles in the
detailed SimPy path and in the fast path (its compiled loop), the rule
itself (`step_end`), and what a step's output is (`feeds_next_step`)."""

from __future__ import annotations

import numpy as np
import pytest

from components.kernel_control import (
    ComputeParams,
    KernelControlConfig,
    feeds_next_step,
    plan_request,
    step_end,
    step_overlaps,
)
from components.kernel_schedule import DagNode
from components.messages import KernelDone, MaskedKernelRequest
from streamray_des.analysis.results import plan_cycles
from streamray_des.kernel.compiled import python_of
from streamray_des.machine.config import load_config
from tests.components.test_kernel_control import (
    TEST_II2_L5,
    UNITS,
    assert_fast_path,
    run_requests,
    store,
)

OVERLAP = KernelControlConfig(step_overlap="independent")
ALL = (True,) * 12


def _params(control: KernelControlConfig | None = None) -> ComputeParams:
    return ComputeParams(simd_width=4, units=UNITS, control=control or KernelControlConfig())


def _two_steps(feeds_next: bool) -> list[tuple[int, MaskedKernelRequest]]:
    """Step 7 then step 8, each 12 elements on 4 lanes of kernel "k" (test II 2, latency 5,
    then the partition), both sent at cycle 0 (step 8 waits for step 7's KernelDone)."""
    return [
        (0, MaskedKernelRequest(7, "k", 12, 12, ALL, feeds_next)),
        (0, MaskedKernelRequest(8, "k", 12, 12, ALL)),
    ]


def _kernel_control_states(sim) -> list[list]:
    kc = sim.intervals_frame().query("block == 'kernel_control'")
    return kc[["start", "end", "state"]].values.tolist()


def test_the_rule_answers_at_the_last_issue_slot_only_when_asked_and_without_a_spill():
    rule = python_of(step_end)
    # a phase whose last group started at 15 (II 2) and completes at 19, sync 1
    assert rule(19, 17, 0, 1, False) == (20, 3)  # phase_barrier: drain 2 + sync 1
    assert rule(19, 17, 0, 1, True) == (17, 0)  # overlap: the drain runs under the next step
    assert rule(19, 17, 4, 1, True) == (24, 3)  # a spill pass keeps the barrier
    assert step_overlaps(OVERLAP, feeds_next=False)
    assert not step_overlaps(OVERLAP, feeds_next=True)
    assert not step_overlaps(KernelControlConfig(), feeds_next=False)  # the default: none


def test_overlap_saves_exactly_the_last_phases_drain_and_sync_worked_by_hand():
    microcode = store({"k": {"only": TEST_II2_L5}})
    # Default (as test_three_groups_ii2_latency5_then_partition_worked_by_hand): step 7:
    # decode [0,1), test issues 1, 3, 5, done 6, 8, 10, barrier 11; partition issues 11, 13,
    # 15 (II 2, latency 4), done 15, 17, 19; drain to 19 + 1 sync: KernelDone at 20. Step 8
    # the same 20 cycles later: 40.
    default = [(20, KernelDone(7, 12)), (40, KernelDone(8, 12))]
    for control in (KernelControlConfig(), KernelControlConfig(step_overlap="none")):
        _sim, sink, _, _ = run_requests(_params(control), microcode, _two_steps(False))
        assert sink.log == default
    assert_fast_path(
        _params(), microcode, _two_steps(False), default,
        {"busy": 14, "partition": 12, "kernel_dependency": 14},
    )  # fmt: skip
    # Overlap, step 8 taking none of step 7's output: step 7's partition issue slots end at
    # 17, so KernelDone leaves at 17, not 20: its drain (17 -> 19) and sync (1) are saved, 3
    # cycles. Step 8: decode [17,18), test 18, 20, 22, done 23, 25, 27, barrier 28 (its own
    # groups only: step 7's last completed at 19); partition 28, 30, 32, done 32, 34, 36, its
    # own drain and sync kept (it is the last step): KernelDone at 37 = 40 - 3.
    overlapped = [(17, KernelDone(7, 12)), (37, KernelDone(8, 12))]
    sim, sink, _, _ = run_requests(_params(OVERLAP), microcode, _two_steps(False))
    assert sink.log == overlapped
    assert _kernel_control_states(sim) == [
        [0, 7, "busy"],
        [7, 11, "kernel_dependency"],
        [11, 17, "partition"],
        [17, 24, "busy"],  # step 8's decode and test, from under step 7's drain
        [24, 28, "kernel_dependency"],
        [28, 34, "partition"],
        [34, 37, "kernel_dependency"],
    ]
    stats = sim.stats.to_dict()
    assert stats["kernel_control.kernel_dependency_cycles"] == 14 - 3
    assert_fast_path(
        _params(OVERLAP), microcode, _two_steps(False), overlapped,
        {"busy": 14, "partition": 12, "kernel_dependency": 11},
    )  # fmt: skip


def test_the_no_stall_plan_of_an_overlapped_step_ends_at_its_last_issue_slot():
    """Table 4's per-step operand stalls are the cycles a step was held beyond this plan: with
    the overlap it ends where kernel control answers (17, not 20, as worked above)."""
    microcode = store({"k": {"only": TEST_II2_L5}})
    plan = plan_request(MaskedKernelRequest(7, "k", 12, 12, ALL), microcode["k"], _params())
    assert plan_cycles(plan, 12, _params()).schedule_cycles == 20
    assert plan_cycles(plan, 12, _params(), overlap=True).schedule_cycles == 17


def test_a_step_that_takes_the_previous_steps_output_never_overlaps():
    microcode = store({"k": {"only": TEST_II2_L5}})
    # step 8 takes step 7's output (feeds_next): the option changes nothing
    default = [(20, KernelDone(7, 12)), (40, KernelDone(8, 12))]
    sim, sink, _, _ = run_requests(_params(OVERLAP), microcode, _two_steps(True))
    assert sink.log == default
    base, _, _, _ = run_requests(_params(), microcode, _two_steps(True))
    assert _kernel_control_states(sim) == _kernel_control_states(base)
    assert_fast_path(
        _params(OVERLAP), microcode, _two_steps(True), default,
        {"busy": 14, "partition": 12, "kernel_dependency": 14},
    )  # fmt: skip


def test_the_next_steps_barrier_waits_only_for_its_own_groups_worked_by_hand():
    # Step 1: kernel "long" (test II 2, latency 5; partition; shade: three chained multiplies
    # on the one multiplier, II 3, latency 11). Steps 2 and 3: kernel "s", a one-add setup
    # (II 1, latency 2), then the partition.
    chain = [
        DagNode(10, "mul", (), "shade"),
        DagNode(11, "mul", (10,), "shade"),
        DagNode(12, "mul", (11,), "shade"),
    ]
    setup = [DagNode(20, "add_sub", (), "setup")]
    microcode = store({"long": {"only": TEST_II2_L5 + chain}, "s": {"only": setup}})
    shade = microcode["long"].phase("shade")
    assert (shade.initiation_interval, shade.latency_cycles) == (3, 11)
    # Step 1, 4 elements, all active: decode [0,1); test issues 1, done 6, barrier 7;
    # partition (1 run: II 2, latency 4) issues 7, done 11, barrier 12; shade issues 12, its
    # slots end at 15, it completes at 23. Default: KernelDone at 24; overlap: at 15.
    # Steps 2 and 3, 4 elements, none active: decode, the setup group issues a cycle later and
    # completes 2 cycles after that, + 1 sync; the partition (1 run) issues, completes 4
    # later, + 1 sync: 1 + 2 + 1 + 4 + 1 = 9 cycles each.
    requests = [
        (0, MaskedKernelRequest(1, "long", 4, 4, (True,) * 4, False)),
        (0, MaskedKernelRequest(2, "s", 4, 0, (False,) * 4)),
        (0, MaskedKernelRequest(3, "s", 4, 0, (False,) * 4)),
    ]
    default = [(24, KernelDone(1, 4)), (33, KernelDone(2, 0)), (42, KernelDone(3, 0))]
    _sim, sink, _, _ = run_requests(_params(), microcode, requests)
    assert sink.log == default
    # Overlapped: step 2 starts at 15; its setup barrier ends at 19, before step 1's shade
    # group completes (23): each barrier waits for its own step's groups only. Step 3's first
    # barrier takes step 1's completion as it passes (none is left owed).
    overlapped = [(15, KernelDone(1, 4)), (24, KernelDone(2, 0)), (33, KernelDone(3, 0))]
    sim, sink, control, _ = run_requests(_params(OVERLAP), microcode, requests)
    assert sink.log == overlapped
    assert not control._owed
    # kernel_dependency: step 1 (6 - 3) + 1 and (11 - 9) + 1, no drain after its shade; steps
    # 2 and 3 (2 - 1) + 1 and (4 - 2) + 1 each: 7 + 10 = 17 (default: 17 + (23 - 15) + 1 = 26)
    assert sim.stats.to_dict()["kernel_control.kernel_dependency_cycles"] == 17
    assert_fast_path(
        _params(OVERLAP), microcode, requests, overlapped,
        {"busy": 10, "partition": 6, "kernel_dependency": 17},
    )  # fmt: skip
    assert_fast_path(
        _params(), microcode, requests, default,
        {"busy": 10, "partition": 6, "kernel_dependency": 26},
    )  # fmt: skip


def _feeds(kernels: list[str], generation, offsets, ids) -> list[bool]:
    names = sorted(set(kernels))
    codes = [names.index(k) for k in kernels]
    return feeds_next_step(codes, names, generation, offsets, ids).tolist()


def _ids(*steps: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    offsets = np.cumsum([0, *map(len, steps)])
    ids = np.concatenate([np.asarray(s, dtype=np.int64) for s in steps])
    return offsets, ids


def test_what_a_step_takes_of_the_previous_steps_output():
    # 0 -> 1: box test over [0..5], then a box test over its sub-stream [1, 2]: takes it
    # 1 -> 2: then a box test over [3, 4, 5]: none of it went through step 1: independent
    # 2 -> 3: a triangle test over [4, 9]: shares ray 4, but a box test writes no field: free
    # 3 -> 4: a box test over [4, 8]: reads t_max, which the triangle test wrote for ray 4
    # 4 -> 5: a shading kernel, next generation, over [8, 7]: shares ray 8 of another
    #         generation (a spawned ray): takes it
    # 5: the stream's last step: feeds (no overlap across the stream boundary)
    offsets, ids = _ids((0, 1, 2, 3, 4, 5), (1, 2), (3, 4, 5), (4, 9), (4, 8), (8, 7))
    kernels = ["box_test", "box_test", "box_test", "triangle_test", "box_test", "lambert_direct"]
    generation = np.array([0, 0, 0, 0, 0, 1])
    assert _feeds(kernels, generation, offsets, ids) == [True, False, False, True, True, True]
    # shading in one generation: "miss" filters the rest "shadow" left inactive (a sub-stream
    # of its output); "light_hit" then filters rays that went through "shadow", not "miss"
    offsets, ids = _ids((0, 1, 2, 3), (2, 3), (0, 1))
    assert _feeds(["shadow", "miss", "light_hit"], np.zeros(3), offsets, ids) == [
        True,
        False,
        True,
    ]
    # empty steps and a one-step stream
    offsets, ids = _ids((), (1,), ())
    assert _feeds(["box_test"] * 3, np.zeros(3), offsets, ids) == [
        False,
        True,  # an empty step's rays (none) all went through the step before
        True,
    ]
    assert _feeds(["box_test"], np.zeros(1), *_ids((1, 2))) == [True]
    # ids beyond 16 bits sort the same
    offsets, ids = _ids((70000, 1), (70000,), (5,))
    assert _feeds(["box_test"] * 3, np.zeros(3), offsets, ids) == [True, False, True]


def test_the_option_is_a_set_key_with_its_default_and_range():
    assert load_config().kernel_control.step_overlap == "none"
    config = load_config(overrides=["kernel_control.step_overlap=independent"])
    assert config.kernel_control.step_overlap == "independent"
    with pytest.raises(Exception, match="step_overlap"):
        load_config(overrides=["kernel_control.step_overlap=always"])
