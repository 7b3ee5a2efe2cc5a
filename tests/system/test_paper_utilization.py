"""Table 4's utilisation in the paper's terms (`streamray_des.analysis.results`): useful
lane-cycles / N x (issue cycles + operand stalls), drains and barriers left out; hand-worked
plans, the per-stage operand stalls against the detailed timeline's, and both fidelities."""

from __future__ import annotations

import collections
from typing import Any

import pytest

from components.filter_accelerator import GroupIssue
from components.kernel_control import ComputeParams, PhasePlan
from streamray_des.analysis.results import (
    STAGE_SUMS,
    StepPlanCycles,
    no_stall_utilizations,
    plan_cycles,
    stage_cycles,
    stage_lane_cycles,
    summarize,
    utilization_of,
)
from streamray_des.machine.config import load_config
from streamray_des.machine.replay import StepJob
from streamray_des.machine.system import run_machine
from tests.system.conftest import tiny_jobs, tiny_tally
from workloads.recorder import STAGE_NAMES

OPERAND_WAITS = ("bank_conflict", "interconnect_conflict", "dram_wait", "hop_latency")


def _issue(phase: str, group: int, elements: int, ii: int, latency: int, **kw: Any) -> GroupIssue:
    return GroupIssue(0, phase, group, elements, ii, latency, **kw)


def _hand_plan() -> list[PhasePlan]:
    """N = 8, 12 rays: setup (one group of 8 lanes, II 2, latency 5), test (two groups of 8
    and 4 rays needing operands, II 3, latency 6), partition (two groups, II 2, latency 2)."""
    return [
        PhasePlan("setup", (_issue("setup", 0, 8, 2, 5),)),
        PhasePlan(
            "test",
            (
                _issue("test", 0, 8, 3, 6, needs_operands=True),
                _issue("test", 1, 4, 3, 6, needs_operands=True),
            ),
        ),
        PhasePlan(
            "partition",
            (
                _issue("partition", 0, 8, 2, 2, work="partition"),
                _issue("partition", 1, 4, 2, 2, work="partition"),
            ),
        ),
    ]


def test_a_plans_cycles_by_hand() -> None:
    params = ComputeParams(simd_width=8)  # request decode 1 cycle, barrier sync 1 cycle
    got = plan_cycles(_hand_plan(), 12, params)
    # useful: setup 8 of 8 lanes x 2 + test (8 + 4) x 3 = 52 (partition is not useful work)
    # issue: 2 + 3 + 3 + 2 + 2 = 12, of which partition 4
    # schedule: decode 1; setup done at 5, +1 sync = 6; test: groups at 0 and 3, done at 9,
    # +1 = 10; partition: at 0 and 2, done at 4, +1 = 5: 1 + 6 + 10 + 5 = 22
    assert got == StepPlanCycles(
        groups=5,
        useful_lane_cycles=52,
        issue_cycles=12,
        partition_cycles=4,
        schedule_cycles=22,
        hidden_cycles=0,
    )


def test_an_earlier_group_outlasting_the_last_can_hide_a_wait() -> None:
    params = ComputeParams(simd_width=8)
    plan = [
        PhasePlan(
            "test",
            (
                _issue("test", 0, 8, 1, 10, needs_operands=True),  # done at 10
                _issue("test", 1, 8, 1, 2, needs_operands=True),  # done at 3 if on time
            ),
        )
    ]
    got = plan_cycles(plan, 16, params)
    assert got.schedule_cycles == 1 + 10 + 1 and got.issue_cycles == 2
    assert got.hidden_cycles == 10 - 3  # group 1 may wait up to 7 cycles unseen


def _step(stage: str, generation: int = 1, n_in: int = 12) -> StepJob:
    mask = (True,) * n_in
    return StepJob(0, "k", STAGE_NAMES.index(stage), generation, tuple(range(n_in)), mask, 16)


def _log(arch: Any, step: StepJob, held: int, start: int = 0) -> tuple[StepJob, int, int]:
    """A log entry of `step` that kernel control held for `held` cycles."""
    links = arch.links
    sent = start
    return step, sent, sent + links.control_to_kernel + held + links.kernel_to_control


def test_the_paper_figure_by_hand() -> None:
    arch = load_config(overrides=["simd_width=8"])
    plan = plan_cycles(_hand_plan(), 12, ComputeParams(simd_width=8))
    step = _step("intersection")
    # held 25 = its schedule 22 + 3 cycles waiting for operands; kernel control's causes:
    # busy 1 decode + 8 issue, partition 4, operand 3, drains and barriers 4 + 4 + 1 = 9
    causes = {"busy": 9, "partition": 4, "interconnect_conflict": 3, "kernel_dependency": 9}
    rows = stage_cycles([_log(arch, step, 25)], causes, arch, plans=lambda _: plan)
    assert set(rows) == {("intersection", "all"), ("intersection", "secondary")}
    row = rows[("intersection", "secondary")]
    assert row == {
        "steps": 1,
        "groups": 5,
        "useful_lane_cycles": 52,
        "offered_lane_cycles": 8 * 25,
        "issue_cycles": 12,
        "partition_cycles": 4,
        "operand_stall_cycles": 3,
        "paper_offered_lane_cycles": 8 * (12 + 3),
        "issue_offered_lane_cycles": 8 * 12,
        "kernel_offered_lane_cycles": 8 * (12 - 4),
    }
    adjusted, paper = utilization_of(row)
    assert paper == pytest.approx(52 / 120)  # 43.3%
    assert adjusted == pytest.approx(52 / 200)  # 26%, drains in
    # with no stall: 52 / 8 x 8 = 81.25% (the test's 4 lanes of 8 idle in its second
    # group: 52 of 64); with the partition slots but no operand wait 52 / 96 = 54.2%
    assert no_stall_utilizations(row) == pytest.approx((52 / 64, 52 / 96))
    primary = stage_cycles([_log(arch, _step("intersection", 0), 25)], causes, arch,
                           plans=lambda _: plan)  # fmt: skip
    assert set(primary) == {("intersection", "all")}  # a camera ray is not secondary


def test_a_wait_hidden_under_a_drain_is_shared_by_the_cycles_it_could_hide() -> None:
    arch = load_config(overrides=["simd_width=8"])
    hiding = StepPlanCycles(2, 16, 2, 0, 12, 7)  # schedule 12, up to 7 hidden
    plain = StepPlanCycles(2, 16, 2, 0, 12, 0)
    plans = {"traversal": hiding, "intersection": hiding, "shading": plain}
    log = [
        _log(arch, _step("traversal"), 12),  # no excess
        _log(arch, _step("intersection"), 13, 100),  # 1 cycle of excess
        _log(arch, _step("shading"), 15, 200),  # 3 of excess, all seen
    ]
    # kernel control counted 1 + 3 seen and 6 more: hidden under the two hiding steps' drains
    causes = {"busy": 6, "bank_conflict": 4, "dram_wait": 6, "kernel_dependency": 24}
    rows = stage_cycles(log, causes, arch, plans=lambda s: plans[STAGE_NAMES[s.stage]])
    stalls = {k[0]: v["operand_stall_cycles"] for k, v in rows.items() if k[1] == "secondary"}
    assert stalls == {"traversal": 3.0, "intersection": 1.0 + 3.0, "shading": 3.0}
    assert sum(stalls.values()) == 4 + 6  # the core's own count


def _runs(*overrides: str) -> tuple[Any, dict[str, Any]]:
    arch = load_config(overrides=["core.cores=1", "simd_width=8", "stream_size=8x8", *overrides])
    jobs = list(tiny_jobs("cornell", 8))
    return arch, {mode: run_machine(arch, jobs, mode) for mode in ("detailed", "fast")}


def _timeline_operand_waits(run: Any) -> dict[str, int]:
    """Per stage (every ray), the cycles the detailed timeline shows kernel control waiting
    for operands inside each step it held."""
    intervals = run.intervals[run.intervals.block == "kernel_control"]
    links = run.arch.links
    waits: dict[str, int] = collections.Counter()
    for step, sent, received in run.cores[0].log.steps:
        begin, end = sent + links.control_to_kernel, received - links.kernel_to_control
        inside = intervals[(intervals.start < end) & (intervals["end"] > begin)]
        for start, stop, state in zip(inside.start, inside["end"], inside.state, strict=True):
            if state in OPERAND_WAITS:
                waits[STAGE_NAMES[step.stage]] += min(stop, end) - max(start, begin)
    return dict(waits)


@pytest.mark.parametrize(
    "overrides",
    [(), ("interconnect=simple",), ("integer_units=filter_engine",)],
    ids=["neighbours", "simple", "filter_engine"],
)
def test_operand_stalls_per_stage_are_the_timelines(overrides: tuple[str, ...]) -> None:
    _arch, runs = _runs(*overrides)
    detailed = runs["detailed"]
    table = stage_lane_cycles(detailed).set_index(["stage", "rays"])
    truth = _timeline_operand_waits(detailed)
    assert sum(truth.values()) > 0
    for stage in STAGE_NAMES:
        assert table.loc[(stage, "all"), "operand_stall_cycles"] == truth.get(stage, 0), stage


@pytest.mark.parametrize("schedule", ["phase", "fused"])
def test_both_fidelities_by_one_rule(schedule: str) -> None:
    arch, runs = _runs(f"kernel_control.partition_schedule={schedule}")
    tables = {
        mode: stage_lane_cycles(run).set_index(["stage", "rays"]) for mode, run in runs.items()
    }
    for mode, run in runs.items():
        table = tables[mode]
        causes = run.cores[0].kernel_causes
        waits = sum(v for k, v in causes.items() if k in OPERAND_WAITS)
        everything = table.xs("all", level="rays")
        # the stages' operand stalls are kernel control's own count, shared out
        assert everything["operand_stall_cycles"].sum() == pytest.approx(waits, abs=1e-6)
        # issue cycles are kernel control's busy (less decode) and partition cycles
        steps = int(everything["steps"].sum())
        decode = arch.kernel_control.request_decode_cycles
        issued = causes["busy"] - decode * steps + causes.get("partition", 0)
        assert everything["issue_cycles"].sum() == issued
        assert everything["partition_cycles"].sum() == causes.get("partition", 0)
        for _key, row in table.iterrows():
            assert 0 <= row["utilization"] <= row["utilization_paper"] <= 1
    fast, detailed = tables["fast"], tables["detailed"]
    # the plans' terms are the same in both; the timing-dependent ones within the fidelity
    # tests' tolerance (tests/system/test_fidelity.py: stalls within 1% of the run's cycles)
    for name in ("steps", "groups", "useful_lane_cycles", "issue_cycles", "partition_cycles"):
        assert (fast[name] == detailed[name]).all(), name
    cycles = runs["detailed"].cycles
    for name in ("operand_stall_cycles",):
        assert ((fast[name] - detailed[name]).abs() <= 0.01 * cycles).all(), name
    assert (fast["utilization_paper"] - detailed["utilization_paper"]).abs().max() < 0.02


def test_the_json_keeps_utilization_and_adds_the_papers() -> None:
    arch, runs = _runs()
    lanes = arch.core.simd_width
    tally = tiny_tally("cornell", 8)
    assert lanes in (8, 12, 16)
    result = summarize(runs["fast"], scene="cornell", streams_total=1, oracle=tally)
    data = result.to_dict()
    assert set(data["utilization_paper"]) == set(data["utilization"]) == set(STAGE_NAMES)
    stages = result.frames["stages"].set_index(["stage", "rays"])
    for stage in STAGE_NAMES:
        adjusted, paper = data["utilization"][stage], data["utilization_paper"][stage]
        assert 0 < adjusted < paper <= 1, stage
        free, partition_in = (
            data["utilization_no_stall"][stage],
            data["utilization_no_operand_stall"][stage],
        )
        assert paper <= partition_in <= free <= 1, stage
        assert paper == stages.loc[(stage, "secondary"), "utilization_paper"]
        row = stages.loc[(stage, "secondary")]
        assert paper == pytest.approx(
            row["useful_lane_cycles"] / row["paper_offered_lane_cycles"], rel=1e-12
        )
    assert set(STAGE_SUMS) <= set(stages.columns)
