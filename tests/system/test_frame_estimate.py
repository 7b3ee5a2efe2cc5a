"""Frame estimates by sampling: the estimator on synthetic populations with known totals, the
batch loop, and agreement with a full simulation of a small frame."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from streamray_des.analysis.frame_estimate import (
    STAGES,
    FramePopulation,
    StratifiedSampler,
    StreamMeasure,
    _t_quantile_975,
    estimate_frame,
    ratio_interval,
    total_interval,
    traced_population,
)
from streamray_des.cli import main
from streamray_des.kernel.params import apply_overrides
from streamray_des.machine.config import load_config
from tests.system.conftest import assert_intervals_hold


def _population(seed: int = 1) -> list[np.ndarray]:
    """Four strata of skewed (gamma) values with different means: 4 x 100 units."""
    rng = np.random.default_rng(seed)
    return [rng.gamma(4.0, scale, 100) for scale in (1.0, 2.0, 3.0, 6.0)]


def _draw(strata: list[np.ndarray], n: int, seed: int) -> tuple[list[list[float]], list[int]]:
    units = [[h * 1000 + i for i in range(len(s))] for h, s in enumerate(strata)]
    sampler = StratifiedSampler.for_units(units, seed)
    values: list[list[float]] = [[] for _ in strata]
    for h, unit in sampler.draw(n):
        values[h].append(float(strata[h][unit - h * 1000]))
    return values, sampler.sizes


def test_t_quantile_matches_tables() -> None:
    # Student t 0.975 quantiles (standard tables)
    for df, table in ((1, 12.706), (2, 4.303), (3, 3.182), (5, 2.571), (10, 2.228), (30, 2.042)):
        assert _t_quantile_975(df) == pytest.approx(table, abs=2e-3)
    assert _t_quantile_975(math.inf) == pytest.approx(1.95996, abs=1e-5)


def test_interval_covers_the_known_total_95_percent_of_draws() -> None:
    strata = _population()
    truth = sum(float(s.sum()) for s in strata)
    draws = 1000
    covered = 0
    for seed in range(draws):
        values, sizes = _draw(strata, 40, seed)
        est = total_interval(values, sizes)
        covered += est.low <= truth <= est.high
    assert 0.93 <= covered / draws <= 0.97


def test_ratio_interval_covers_the_known_ratio() -> None:
    rng = np.random.default_rng(7)
    offered = [rng.uniform(50, 150, 100) for _ in range(4)]
    useful = [o * rng.uniform(0.2, 0.6, 100) for o in offered]
    truth = sum(float(u.sum()) for u in useful) / sum(float(o.sum()) for o in offered)
    draws = 1000
    covered = 0
    for seed in range(draws):
        sampler = StratifiedSampler.for_units([list(range(100))] * 4, seed)
        num: list[list[float]] = [[] for _ in range(4)]
        den: list[list[float]] = [[] for _ in range(4)]
        for h, unit in sampler.draw(40):
            num[h].append(float(useful[h][unit]))
            den[h].append(float(offered[h][unit]))
        est = ratio_interval(num, den, sampler.sizes)
        covered += est.low <= truth <= est.high
    assert 0.93 <= covered / draws <= 0.97


def test_whole_population_gives_the_exact_total_with_zero_width() -> None:
    strata = _population()
    values, sizes = _draw(strata, 400, 3)
    est = total_interval(values, sizes)
    truth = sum(float(s.sum()) for s in strata)
    assert est.value == pytest.approx(truth, rel=1e-12)
    assert est.low == est.high == est.value
    assert est.relative_halfwidth == 0.0


def test_sampler_is_stratified_proportional_and_without_replacement() -> None:
    sampler = StratifiedSampler.for_frame(tiles=10, spp=4, strata=5, seed=2)
    assert sampler.sizes == [8] * 5
    first = sampler.draw(10)
    assert sorted(h for h, _ in first) == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    rest = sampler.draw(100)
    units = [u for _, u in first + rest]
    assert sorted(units) == list(range(40))  # every unit once, then the population is done
    for h, unit in first + rest:  # a unit's stratum holds its tile
        assert 2 * h <= unit // 4 < 2 * h + 2
    again = StratifiedSampler.for_frame(tiles=10, spp=4, strata=5, seed=2).draw(10)
    assert again == first


# ----------------------------------------------------------------- the batch loop
def _synthetic(values: np.ndarray, spp: int) -> tuple[FramePopulation, Any]:
    """A population whose stream `u` costs values[u] steady cycles (utilisation 1/2, energy
    10 pJ per cycle, no fill), for the loop and the exact case."""

    def job_of(unit: int) -> Any:
        return unit

    def measure(job: Any, arch: Any, mode: str) -> StreamMeasure:
        cycles = float(values[int(job)])
        return StreamMeasure(
            stream_id=int(job),
            steady_cycles=cycles,
            fill_cycles=0.0,
            steady_energy_pj=10.0 * cycles,
            fill_energy_pj=0.0,
            busy_cycles=cycles,
            stall_cycles={},
            useful=dict.fromkeys(STAGES, cycles),
            offered=dict.fromkeys(STAGES, 2 * cycles),
            op_counts={},
            buffer_hits=1.0,
            buffer_accesses=1.0,
            rays=1.0,
            primary_rays=1.0,
        )

    tiles = len(values) // spp
    population = FramePopulation("synthetic", tiles, spp, job_of, len(values))
    return population, measure


def _one_core() -> Any:
    return apply_overrides(load_config(None), ["core.cores=1"])


def test_target_ci_stops_at_the_first_batch_within_the_target() -> None:
    # 64 tiles x 4 samples; within a stratum (8 tiles) values alternate 100 +- 30
    spp, tiles = 4, 64
    values = np.array([100.0 + (30.0 if u % 2 else -30.0) for u in range(tiles * spp)])
    population, measure = _synthetic(values, spp)
    target = 0.02
    result = estimate_frame(
        population, _one_core(), target_ci=target, batch=16, seed=5, measure=measure
    )
    # independent check: the sample sizes the loop looked at, and the known-variance formula
    n = result.streams_simulated
    assert [h[0] for h in result.history] == list(range(16, n + 1, 16))
    assert result.history[-1][1] <= target < min(w for _, w in result.history[:-1])
    # s^2 within a stratum ~ 30^2 (alternating values); predicted n from the t interval
    total = values.sum()
    big_n = len(values)

    def predicted_halfwidth(k: int) -> float:
        return 1.96 * big_n * math.sqrt((1 - k / big_n) * 900.0 / k) / total

    first_ok = next(k for k in range(16, big_n + 1, 16) if predicted_halfwidth(k) <= target)
    assert abs(n - first_ok) <= 16
    assert result.frame_cycles.low <= total <= result.frame_cycles.high
    assert result.utilization["shading"].value == pytest.approx(0.5)


def test_whole_synthetic_frame_is_exact() -> None:
    values = np.arange(1.0, 33.0)
    population, measure = _synthetic(values, 2)
    result = estimate_frame(population, _one_core(), streams=32, seed=0, measure=measure)
    assert result.streams_simulated == result.streams_total == 32
    assert result.frame_cycles.value == pytest.approx(values.sum())
    assert result.frame_cycles.low == result.frame_cycles.high
    assert result.energy_pj.value == pytest.approx(10 * values.sum())


def test_cores_share_the_frame() -> None:
    values = np.full(32, 1000.0)
    population, measure = _synthetic(values, 2)
    arch = apply_overrides(load_config(None), ["core.cores=4"])
    result = estimate_frame(population, arch, streams=32, measure=measure)
    assert result.frame_cycles.value == pytest.approx(32 * 1000.0 / 4)


def test_simulate_cli_reports_sampled_streams(tmp_path: Any) -> None:
    out = tmp_path / "s.json"
    argv = ["simulate", "cornell", "--width", "16", "--height", "16", "--spp", "2"]
    argv += ["--set", "stream_size=8x8", "--set", "cores=2", "--streams", "6", "--json", str(out)]
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert data["streams_simulated"] == 6 and data["streams_total"] == 8
    assert data["fps_ci95"] == data["ci95"]["fps"]
    assert set(data["ci95"]["utilization"]) == set(STAGES)
    # the intervals hold the figures of all 8 streams simulated (measured: cycles -27%, CI
    # ±71%: two cores and 6 streams make a wide one)
    whole = tmp_path / "whole.json"
    assert main([*argv[: argv.index("--streams")], "--json", str(whole)]) == 0
    truth = json.loads(whole.read_text())
    assert truth["streams_simulated"] == 8
    assert_intervals_hold(data, truth)


def test_simulate_cli_rejects_bad_target(capsys: Any) -> None:
    assert main(["simulate", "cornell", "--target-ci", "0"]) == 2
    assert "--target-ci" in capsys.readouterr().err


# ----------------------------------------------------------------- against a full frame
def _full_cornell_run(stream: tuple[int, int], frame: dict[str, int]) -> tuple[Any, Any]:
    """(the paper machine on one core, its full fast run of every stream of cornell's
    `frame` in `stream`-sized streams, summarised)."""
    from streamray_des.analysis.results import summarize
    from streamray_des.machine.replay import stream_job, traced_workload
    from streamray_des.machine.system import run_machine

    size = f"{stream[0]}x{stream[1]}"
    arch = apply_overrides(load_config(None), [f"core.stream_size={size}", "core.cores=1"])
    source = traced_workload("cornell", stream, simd_width=arch.core.simd_width, **frame)
    jobs, base = [], 0
    for steps in source.streams:
        job = stream_job(steps, source.address_map, base)
        base += len(job.steps)
        jobs.append(job)
    run = run_machine(arch, jobs, "fast")
    return arch, summarize(run, scene="cornell", streams_total=len(jobs))


@pytest.mark.slow
def test_estimate_agrees_with_a_full_simulation_of_a_small_frame() -> None:
    """cornell 64x64 at 4 spp, 32x32 streams: 16 streams (4 tiles x 4 samples), one core."""
    frame = {"width": 64, "height": 64, "spp": 4}
    arch, full = _full_cornell_run((32, 32), frame)
    population = traced_population(
        "cornell", (32, 32), simd_width=arch.core.simd_width, seed=0, **frame
    )
    result = estimate_frame(population, arch, streams=SAMPLED_STREAMS, seed=0)
    assert result.streams_simulated == SAMPLED_STREAMS and result.streams_total == 16
    pairs = [(result.frame_cycles, full.cycles), (result.energy_pj, full.energy_pj)]
    pairs += [(result.utilization[s], full.utilization[s]) for s in STAGES]
    for est, truth in pairs:
        assert est.low <= truth <= est.high
        assert abs(est.value / truth - 1) <= 0.03


#: Streams the validation samples (of 16); see the module's report for the error at each n.
SAMPLED_STREAMS = 12


def test_every_stream_sampled_gives_the_full_runs_no_stall_utilisations() -> None:
    """The no-stall figures are sums of kernel control's plans (issue, partition, useful
    lane-cycles: no timing), so with every stream of a frame sampled the estimate's ratio
    is the full run's: cornell 32x32 px, 16x16 streams (4), one core, N = 12."""
    frame = {"width": 32, "height": 32, "spp": 1}
    arch, full = _full_cornell_run((16, 16), frame)
    population = traced_population(
        "cornell", (16, 16), simd_width=arch.core.simd_width, seed=0, **frame
    )
    result = estimate_frame(population, arch, streams=4, seed=0)
    assert result.streams_simulated == result.streams_total == full.streams_simulated == 4
    for stage in STAGES:
        free = result.utilization_no_stall[stage].value
        partition_in = result.utilization_no_operand_stall[stage].value
        assert free == pytest.approx(full.utilization_no_stall[stage], rel=1e-9), stage
        assert partition_in == pytest.approx(full.utilization_no_operand_stall[stage], rel=1e-9)
        assert result.utilization_paper[stage].value <= partition_in <= free <= 1, stage
