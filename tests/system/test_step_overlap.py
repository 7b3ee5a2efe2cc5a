"""Step overlap (``kernel_control.step_overlap = "independent"``) on the whole machine: the two
fidelities agree with it on, it acts only on the steps whose successor takes none of their
output, and it moves no work (ops, busy cycles), only kernel control's drains."""

from __future__ import annotations

from dataclasses import replace

import pytest

from streamray_des.analysis.results import summarize
from streamray_des.machine.config import load_config
from streamray_des.machine.replay import StreamJob
from streamray_des.machine.system import run_machine
from tests.system.conftest import tiny_jobs
from tests.system.test_fidelity import SIDE, assert_agree, assert_stalls_agree, both

OVERLAP = "kernel_control.step_overlap=independent"


@pytest.mark.parametrize(
    ("scene", "simd", "placement"),
    [
        ("cornell", 12, "ray_engine"),
        pytest.param("conf", 16, "ray_engine", marks=pytest.mark.slow),
        pytest.param("rtrt", 8, "ray_engine", marks=pytest.mark.slow),
        # lane-sent addresses: the compiled loop hands them to its host
        pytest.param("cornell", 12, "filter_engine", marks=pytest.mark.slow),
    ],
)
def test_fast_and_detailed_agree_with_step_overlap(scene: str, simd: int, placement: str) -> None:
    overrides = (f"simd_width={simd}", f"integer_units={placement}")
    fast, detailed = both(scene, *overrides, OVERLAP)
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)
    base_fast, base_detailed = both(scene, *overrides)
    for overlapped, base in ((fast, base_fast), (detailed, base_detailed)):
        # the same work; the drains the overlapped steps skip are kernel_dependency cycles
        assert overlapped.op_counts == base.op_counts
        assert overlapped.busy_cycles == base.busy_cycles
        assert overlapped.stall_cycles["kernel_dependency"] < base.stall_cycles["kernel_dependency"]
        assert overlapped.cycles < base.cycles
        for stage, value in overlapped.utilization.items():
            assert 0.0 <= value <= overlapped.utilization_paper[stage] <= 1.0, stage


def test_some_tiny_steps_overlap_and_most_do_not() -> None:
    steps = [step for job in tiny_jobs("cornell", SIDE) for step in job.steps]
    free = sum(not step.feeds_next for step in steps)
    assert 0 < free < len(steps) / 4
    for job in tiny_jobs("cornell", SIDE):
        assert job.steps[-1].feeds_next  # never across a stream boundary


def _feeding(jobs: tuple[StreamJob, ...]) -> list[StreamJob]:
    """`jobs` with every step marked as taking its predecessor's output."""
    return [
        replace(job, steps=tuple(replace(step, feeds_next=True) for step in job.steps))
        for job in jobs
    ]


@pytest.mark.parametrize("mode", ["fast", "detailed"])
def test_steps_that_take_their_predecessors_output_never_overlap(mode: str) -> None:
    """With every step feeding the next, the option changes nothing: cycles, counters and
    stall cycles by cause are the default's."""
    jobs = _feeding(tiny_jobs("cornell", SIDE))
    results = []
    for overrides in ([], [OVERLAP]):
        config = load_config(overrides=["cores=1", f"stream_size={SIDE}x{SIDE}", *overrides])
        results.append(
            summarize(run_machine(config, jobs, mode), scene="cornell", streams_total=len(jobs))
        )
    default, overlapped = results
    assert overlapped.cycles == default.cycles
    assert overlapped.stall_cycles == default.stall_cycles
    assert overlapped.op_counts == default.op_counts
    assert overlapped.frames["counters"].equals(default.frames["counters"])
