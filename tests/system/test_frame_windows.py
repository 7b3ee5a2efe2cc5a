"""Second-stage sampling: equal-work windows inside a stream, measured as marginal costs."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from streamray_des.analysis.frame_estimate import (
    STAGES,
    StreamWindows,
    WindowPlan,
    cut_windows,
    measure_stream,
    measure_windows,
    stream_windows,
    window_bounds,
    window_edges,
)
from streamray_des.kernel.errors import BadInputError
from streamray_des.machine.config import load_config
from tests.system.conftest import assert_agrees_with_truth, tiny_jobs

SHADING = STAGES.index("shading")


def test_window_edges_cut_after_each_work_target() -> None:
    # running totals 1 2 7 8 9 10; targets 2, then 2 + 2 = 4, 7 + 2 = 9, 9 + 2 = 11
    assert window_edges([1, 1, 5, 1, 1, 1], 2) == [0, 2, 3, 5, 6]
    assert window_edges([], 5) == [0]
    assert window_edges([10, 10], 3) == [0, 1, 2]  # a big step is a window alone


def _stages(pattern: str) -> list[int]:
    return [SHADING if c == "s" else 0 for c in pattern]


def test_shading_and_other_windows_are_sampled_apart() -> None:
    stages = _stages("ttttttttsssttttttttttttsstttt")
    work = [1] * len(stages)
    plan = WindowPlan(work=2, per_stream=3, shading_per_stream=2)
    bounds = window_bounds(work, stages, plan, stream_id=7)
    # shading runs 8..10 and 23..24 -> windows (8,10) (10,11) (23,25): 2 groups, PPS weights
    shading = [(a, b, w) for a, b, w in bounds if stages[a] == SHADING]
    assert len(shading) == 2 and all(b <= 11 or a >= 23 for a, b, _ in shading)
    assert sum(w * (b - a) for a, b, w in shading) in (3 + 2, 1.5 * 2 + 2, 3 + 2 * 1)
    sampled = [(a, b, w) for a, b, w in bounds if stages[a] != SHADING]
    # 24 traversal steps in windows of 2 -> 12 equal windows in 3 groups of 4: weight 4
    assert [w for *_, w in sampled] == [4.0, 4.0, 4.0]
    for (a, b, _), (c, _, _) in itertools.pairwise(bounds):
        assert a < b <= c  # ordered and disjoint
    assert all(SHADING not in stages[a:b] for a, b, _ in sampled)
    assert window_bounds(work, stages, plan, stream_id=7) == bounds  # seeded


def test_window_estimate_is_unbiased_over_seeds() -> None:
    rng = np.random.default_rng(3)
    stages = _stages("t" * 120 + "s" + "t" * 80)
    work = rng.integers(1, 6, 201).tolist()
    cost = rng.gamma(2.0, 10.0, 201)
    truth = cost.sum()
    estimates = []
    for seed in range(3000):
        bounds = window_bounds(work, stages, WindowPlan(work=12, per_stream=4, seed=seed), 0)
        estimates.append(sum(w * cost[a:b].sum() for a, b, w in bounds))
    mean = float(np.mean(estimates))
    standard_error = float(np.std(estimates)) / np.sqrt(len(estimates))
    assert abs(mean - truth) <= 4 * standard_error


def test_bad_plans_name_the_field() -> None:
    with pytest.raises(BadInputError, match=r"windows\.work"):
        WindowPlan(work=0)
    with pytest.raises(BadInputError, match=r"windows\.warmup"):
        WindowPlan(warmup=-1)


@pytest.mark.slow  # 42 s on 2 cores
def test_every_window_measured_adds_up_to_the_whole_stream() -> None:
    """With one window per group (every window drawn, weight 1) the marginals telescope: op
    counts and buffer accesses exactly, cycles and energy to within the warm-up's error."""
    job = max(tiny_jobs("cornell", 16), key=lambda j: len(j.steps))
    arch = load_config(overrides=["cores=1", "stream_size=16x16", "simd_width=8"])
    plan = WindowPlan(work=60, per_stream=10_000, shading_per_stream=10_000, warmup=16)
    work, stages = plan.step_work(job), [step.stage for step in job.steps]
    bounds = window_bounds(work, stages, plan, job.stream_id)
    assert [b for a, b, _ in bounds[:-1]] == [a for a, _, _ in bounds[1:]]  # every step
    assert bounds[0][0] == 0 and bounds[-1][1] == len(job.steps)
    assert all(weight == 1 for *_, weight in bounds)
    assert stream_windows(job, plan) is job  # every window drawn: cheaper to run it whole
    pieces = cut_windows(job, bounds, plan.warmup)
    assert len(pieces.windows) > 5
    whole = measure_stream(job, arch)
    parts = measure_windows(pieces, arch)
    assert parts.windowed and not whole.windowed
    assert parts.op_counts == pytest.approx(whole.op_counts, abs=1e-6)
    assert parts.buffer_accesses == pytest.approx(whole.buffer_accesses)
    assert parts.fill_cycles == whole.fill_cycles
    assert parts.rays == whole.rays
    assert parts.steady_cycles == pytest.approx(whole.steady_cycles, rel=0.01)
    assert parts.steady_energy_pj == pytest.approx(whole.steady_energy_pj, rel=0.01)


def test_a_long_stream_is_cut_and_a_short_one_is_not() -> None:
    job = max(tiny_jobs("cornell", 16), key=lambda j: len(j.steps))
    assert stream_windows(job, WindowPlan(per_stream=10**6, shading_per_stream=10**6)) is job
    pieces = stream_windows(job, WindowPlan(work=20, per_stream=2))
    assert isinstance(pieces, StreamWindows)
    assert pieces.fill.rays == job.rays and pieces.fill.steps == ()
    assert all(warm.rays == 0 and both.rays == 0 for _, warm, both in pieces.windows)


# ----------------------------------------------------------------- against a full frame
@pytest.mark.slow
def test_windowed_estimate_agrees_with_a_full_simulation_of_a_small_frame() -> None:
    """cornell 64x64 at 4 spp, 32x32 streams (16 streams), one core: every stream simulated
    whole against every stream measured on a few sampled windows (the second stage alone;
    the first, over streams, is validated in test_frame_estimate.py)."""
    from streamray_des.analysis.frame_estimate import (
        estimate_frame,
        traced_population,
        windowed_population,
    )
    from streamray_des.kernel.params import apply_overrides

    arch = apply_overrides(load_config(None), ["core.stream_size=32x32", "core.cores=1"])
    frame = {"width": 64, "height": 64, "spp": 4}
    population = traced_population("cornell", (32, 32), simd_width=16, seed=0, **frame)
    whole = estimate_frame(population, arch, streams=16, seed=0)  # every stream: exact
    assert whole.streams_simulated == 16 and whole.frame_cycles.low == whole.frame_cycles.high
    plan = WindowPlan(work=1500, per_stream=32, shading_per_stream=16)
    windowed = windowed_population(population, plan)
    pieces = [windowed.job_of(u) for u in range(4)]
    assert all(isinstance(p, StreamWindows) for p in pieces)  # the windows really sample
    result = estimate_frame(windowed, arch, streams=16, seed=0, measure=measure_windows)
    assert result.streams_simulated == 16
    assert result.frame_cycles.low < result.frame_cycles.high  # no census: windows sampled
    pairs = [(result.frame_cycles, whole.frame_cycles.value)]
    pairs += [(result.utilization[s], whole.utilization[s].value) for s in STAGES]
    pairs += [(result.energy_pj, whole.energy_pj.value)]
    assert_agrees_with_truth(pairs)
