"""Auxiliary figures: a stream's costs known from its workload, without simulating it."""

from __future__ import annotations

import numpy as np
import pytest

from components.kernel_control import ComputeParams, plan_request, useful_lane_cycles
from components.stream_control import kernel_request
from streamray_des.analysis.auxiliary import (
    STAGES,
    StepProfile,
    auxiliary,
    cost_model,
    step_costs,
    step_profile,
)
from streamray_des.analysis.frame_estimate import (
    kernel_issue_costs,
    measure_stream,
    secondary_useful,
)
from streamray_des.kernel.trace import Cause
from streamray_des.machine.config import load_config
from streamray_des.machine.replay import StepJob, stream_job, traced_workload
from streamray_des.machine.system import microcode_for
from workloads.recorder import KERNEL_NAMES
from workloads.workload_format import FIRST_SECONDARY_GENERATION


def _planned(arch: object, kernel: str, mask: tuple[bool, ...]) -> tuple[int, int]:
    """(useful lane-cycles, issue cycles) of one step from kernel control's own plan."""
    params = ComputeParams.from_arch(arch)
    step = StepJob(0, kernel, 0, 1, tuple(range(len(mask))), mask, 16)
    useful = issue = 0
    for phase in plan_request(kernel_request(step), microcode_for(params)[kernel], params):
        for g in phase.groups:
            issue += g.initiation_interval
            if g.work == Cause.BUSY.value:
                rays = min(g.elements, len(mask)) if phase.phase == "setup" else g.elements
                useful += rays * (g.initiation_interval - g.partition_slots)
    return useful, issue


def _one_row(kernel: int, n_in: int, n_active: int) -> StepProfile:
    one = np.array([1])
    return StepProfile(
        0, one * kernel, one * 0, one.astype(bool), one * n_in, one * n_active, one, 0, 0
    )


@pytest.mark.parametrize(
    "preset,width",
    [("paper", 8), ("paper", 12), ("paper_750mhz", 16), ("traditional", 16)],
)
def test_useful_lane_cycles_are_exact_for_any_mask(preset: str, width: int) -> None:
    """Useful lane-cycles: exact, with either AGU placement (with the filter engine's, the
    lanes' address prologue is sized by the first group, which the model follows). Issue
    cycles: the model leaves out what the mask's pattern adds to the partition and the
    spill, so it is never above kernel control's plan, and below it by at most 25% a step
    and 5% in all (measured: 0.77-1.0 a step, 0.955-0.975 in all)."""
    arch = load_config(preset_name=preset, overrides=[f"simd_width={width}"])
    model = cost_model(arch)
    rng = np.random.default_rng(width)
    planned = modelled = 0
    for k, kernel in enumerate(KERNEL_NAMES):
        for _ in range(6):
            n_in = int(rng.integers(1, 5 * width))
            mask = tuple(bool(v) for v in rng.random(n_in) < rng.random())
            useful, issue = _planned(arch, kernel, mask)
            model_useful, model_issue, _ = step_costs(_one_row(k, n_in, sum(mask)), model)
            assert model_useful[0] == useful, (kernel, n_in, sum(mask))
            assert 0.75 * issue <= model_issue[0] <= issue, (kernel, n_in, sum(mask))
            planned += issue
            modelled += int(model_issue[0])
    assert 0.95 * planned <= modelled <= planned


def test_issue_model_is_exact_for_all_active_steps_and_matches_the_window_costs() -> None:
    arch = load_config(overrides=["simd_width=12"])
    model = cost_model(arch)
    costs = kernel_issue_costs(12)
    for k, kernel in enumerate(KERNEL_NAMES):
        for groups in (1, 2, 5):
            mask = (True,) * (12 * groups)
            _, issue = _planned(arch, kernel, mask)
            assert step_costs(_one_row(k, 12 * groups, 12 * groups), model)[1][0] == issue
            fixed, per_group = costs[kernel]
            assert fixed + per_group * groups == issue


def test_profile_keeps_every_step_once() -> None:
    source = traced_workload("cornell", (16, 16), width=16, height=16, spp=1, seed=0)
    steps = next(iter(source.streams))
    profile = step_profile(steps)
    assert profile.steps == steps.step_count
    rows = set(
        zip(profile.kernel.tolist(), profile.stage.tolist(), profile.secondary.tolist(),
            profile.n_in.tolist(), profile.n_active.tolist(), strict=True)
    )  # fmt: skip
    assert len(rows) == len(profile.count)  # distinct rows
    assert int(profile.count @ profile.n_in) == int(steps.n_in.sum())
    assert int(profile.count @ profile.n_active) == int(steps.n_active.sum())


@pytest.mark.parametrize(("assembly", "work_bound"), [("in_place", 0.05), ("aligned", 0.10)])
def test_auxiliary_useful_equals_the_simulated_streams_useful(
    assembly: str, work_bound: float
) -> None:
    overrides = ["cores=1", "stream_size=16x16", "simd_width=8", f"afu.stream_assembly={assembly}"]
    arch = load_config(overrides=overrides)
    source = traced_workload("cornell", (16, 16), width=16, height=16, spp=1, seed=0)
    steps = next(iter(source.streams))
    job = stream_job(steps, source.address_map, 0)
    measured = measure_stream(job, arch)
    aux = auxiliary(step_profile(steps), cost_model(arch))
    for stage in STAGES:
        assert aux[f"useful.{stage}"] == measured.useful[stage]
    assert aux["rays"] == measured.rays and aux["primary_rays"] == measured.primary_rays
    # The work model (issue cycles + a round 40 a step) leaves out operand delivery: it is
    # within 5% of the steady cycles in place (measured: -1.7%) and 10% aligned (-8.5%: 8,298
    # of the stream's 14,551 elements are copied through their lane's bank). The offered
    # model (N x the same a step; shading: its span) leaves out stalls and puts the same
    # overhead on every step, so it moves lane-cycles between traversal (measured in place
    # +23%) and intersection (-34%): their sum is within 5% (+3.2%), shading within 20%
    # (+16.5%).
    assert aux["work"] == pytest.approx(measured.steady_cycles, rel=work_bound)
    offered = {stage: (aux[f"offered.{stage}"], measured.offered[stage]) for stage in STAGES}
    assert offered["shading"][0] == pytest.approx(offered["shading"][1], rel=0.20)
    model_ti = offered["traversal"][0] + offered["intersection"][0]
    assert model_ti == pytest.approx(offered["traversal"][1] + offered["intersection"][1], rel=0.05)
    assert offered["traversal"][0] > offered["traversal"][1]  # the known bias, each way
    assert offered["intersection"][0] < offered["intersection"][1]


@pytest.mark.parametrize("schedule", ["phase", "fused"])
def test_secondary_useful_is_the_sum_of_fresh_plans(schedule: str) -> None:
    """Its memo (by kernel, rays in and active, and the mask when fused) changes nothing."""
    arch = load_config(overrides=["simd_width=8", f"kernel_control.partition_schedule={schedule}"])
    rng = np.random.default_rng(3)
    steps = []
    for i in range(200):
        n_in = int(rng.integers(0, 30))
        mask = tuple(bool(v) for v in rng.random(n_in) < 0.5)
        kernel = KERNEL_NAMES[int(rng.integers(len(KERNEL_NAMES)))]
        steps.append(StepJob(i, kernel, int(rng.integers(3)), int(rng.integers(3)),
                             tuple(range(n_in)), mask, 16))  # fmt: skip
    params = ComputeParams.from_arch(arch)
    expected = dict.fromkeys(STAGES, 0.0)
    for step in steps:
        if step.generation >= FIRST_SECONDARY_GENERATION:
            phases = plan_request(kernel_request(step), microcode_for(params)[step.kernel], params)
            expected[STAGES[step.stage]] += useful_lane_cycles(phases, len(step.ray_ids))
    assert secondary_useful(steps, arch) == expected
    assert all(v > 0 for v in expected.values())
