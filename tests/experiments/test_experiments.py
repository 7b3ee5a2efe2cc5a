"""The experiments' runner, report and command line, on tiny cornell frames."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pandas as pd
import pytest

import experiments.runner as runner_module
from experiments.output import ExperimentResult, markdown_table, paper_lookup, paper_table
from experiments.report import EXPERIMENTS, headline_json, parse_tables, reproduce
from experiments.runner import Point, Runner, Settings, point
from experiments.table7_address_separation import core_energy_mj, lane_power_mw
from streamray_des.analysis.frame_estimate import (
    WindowPlan,
    measure_each,
    stream_windows,
    traced_population,
)
from streamray_des.cli import main
from streamray_des.kernel.errors import BadInputError
from streamray_des.machine.config import load_config
from tests.experiments import golden
from tests.system.conftest import assert_agrees_with_truth

TINY = Settings(
    quick=True,
    scenes=("cornell",),
    width=32,
    height=32,
    spp=2,
    streams=2,
    target_ci=None,
    windows=WindowPlan(work=400, per_stream=3),
    workers=1,
)


def _counted_measure_tasks(monkeypatch: Any) -> list[Any]:
    """The runner's measuring tasks, counted: each appends itself (((source, unit, windows),
    its configurations: one per point it measures the stream for)) to the returned list,
    then runs."""
    calls: list[Any] = []
    real = runner_module._measure_task

    def counting(task: Any) -> Any:
        calls.append(task)
        return real(task)

    monkeypatch.setattr(runner_module, "_measure_task", counting)
    return calls


def test_points_of_one_population_share_streams_and_measurements(monkeypatch: Any) -> None:
    calls = _counted_measure_tasks(monkeypatch)
    runner = Runner(TINY, progress=False)
    a, b = point("cornell", 8, "32x32"), point("cornell", 16, "32x32")
    first = runner.run([a, b])
    assert len(calls) == 2 * TINY.streams  # every stream once per point
    ids = [[m.stream_id for m in g] for g in first[a].measures]
    assert ids == [[m.stream_id for m in g] for g in first[b].measures]
    again = runner.run([b])
    assert len(calls) == 2 * TINY.streams  # cached: nothing measured again
    assert again[b].frame_cycles == first[b].frame_cycles
    same = runner.ratio(a, a, runner_module.steady_cycles)
    assert same.value == pytest.approx(1.0) and same.low == pytest.approx(same.high)
    oracle = runner.oracle(a)
    assert set(oracle) == {"traversal", "intersection", "shading"}
    assert all(0 < v <= 1 for v in oracle.values())


def test_a_bvh_leaf_size_is_a_population_of_its_own_on_the_same_streams(monkeypatch: Any) -> None:
    """``frame.bvh_leaf_size`` is the traced workload's: points differing in it trace their
    own populations (their filter steps are their tree's) but draw the same streams in the
    same order, and each is measured on the stream as traced on its own tree."""
    calls = _counted_measure_tasks(monkeypatch)
    runner = Runner(TINY, progress=False)
    four = point("cornell", 8, "32x32")
    one = point("cornell", 8, "32x32", "frame.bvh_leaf_size=1")
    assert runner._key(four) != runner._key(one)
    assert runner._units(four) == runner._units(one)
    shared = runner.run([four, one])
    assert sorted(source.leaf_size for ((source, _, _), _) in calls) == [1] * 2 + [4] * 2
    windows = replace(TINY.windows, seed=TINY.seed)
    for p, leaf in ((four, 4), (one, 1)):
        alone = traced_population(
            "cornell", (32, 32), width=TINY.width, height=TINY.height, spp=TINY.spp,
            seed=TINY.seed, leaf_size=leaf,
        )  # fmt: skip
        expected = [
            measure_each(stream_windows(alone.job_of(unit), windows), [p.arch()])[0]
            for _, unit in runner._units(p)
        ]
        got = sorted((m for g in shared[p].measures for m in g), key=lambda m: m.stream_id)
        assert got == sorted(expected, key=lambda m: m.stream_id)
    assert shared[four].frame_cycles.value != shared[one].frame_cycles.value


def test_the_simulated_streams_are_a_subsample_of_the_traced_ones() -> None:
    settings = replace(TINY, width=64, height=64, first_phase=12, streams=4, windows=None)
    runner = Runner(settings, progress=False)
    here = point("cornell", 8, "16x16")
    estimate = runner.run([here])[here]
    first = runner.first_phase(here)
    assert first.units == estimate.first_phase_streams == 12
    assert estimate.streams_simulated == 4 and estimate.streams_total == 32
    for traced, simulated in zip(first.strata, estimate.measures, strict=True):
        assert len(simulated) == 2 and {m.stream_id for m in simulated} <= set(traced)
        for m in simulated:  # the exact auxiliary is the simulated figure
            for stage in ("traversal", "intersection", "shading"):
                assert traced[m.stream_id][f"useful.{stage}"] == m.useful[stage]
    assert "two-phase: 12 streams traced, 4 of them simulated" in estimate.estimator


def test_the_target_applies_to_the_chosen_figures() -> None:
    from experiments.runner import _too_wide

    runner = Runner(TINY, progress=False)
    here = point("cornell", 8, "32x32")
    estimate = runner.run([here])[here]
    widths = {k: v.relative_halfwidth for k, v in estimate.headline.items()}
    widest = max(widths, key=lambda k: widths[k])
    assert _too_wide(estimate, None, widths[widest] / 2)
    assert not _too_wide(estimate, (), widths[widest] / 2)
    assert not _too_wide(estimate, None, None)
    others = tuple(k for k in widths if widths[k] < widths[widest] / 2)
    assert not _too_wide(estimate, others, widths[widest] / 2)
    if widest.startswith("utilization."):
        assert _too_wide(estimate, ("utilization.*",), widths[widest] / 2)


def test_points_drop_overrides_that_change_nothing() -> None:
    assert point("cornell", 12, "64x64", "buffer_kb=512") == point("cornell")
    assert point("cornell", 12, "64x64", "interconnect=neighbours") == point("cornell")
    assert point("cornell", 12, "64x64", "buffer_kb=256").overrides[-1] == "buffer_kb=256"


def test_ratio_needs_a_shared_population() -> None:
    runner = Runner(TINY, progress=False)
    with pytest.raises(ValueError, match="population"):
        runner.ratio(point("cornell", 8, "32x32"), point("cornell", 8, "64x64"), len)  # type: ignore[arg-type]


def test_each_point_grows_alone_to_its_cap_and_a_ratio_pairs_its_points() -> None:
    settings = replace(TINY, width=64, height=64, target_ci=1e-9, batch=2, max_streams=6)
    runner = Runner(settings, progress=False)
    wide, narrow = point("cornell", 8, "32x32"), point("cornell", 16, "32x32")
    assert runner.run([wide])[wide].streams_simulated == 6  # never narrow: to max_streams
    assert runner.run([narrow], figures=())[narrow].streams_simulated == settings.streams
    ratio = runner.ratio(wide, narrow, runner_module.steady_cycles)  # never narrow: to the cap
    assert runner.paired_streams(wide, narrow) == 6
    both = runner.run([wide, narrow], figures=())
    assert both[narrow].streams_simulated == both[wide].streams_simulated == 6
    assert [[m.stream_id for m in g] for g in both[narrow].measures] == [
        [m.stream_id for m in g] for g in both[wide].measures
    ]

    # the ratio is the stratified one of the paired streams' totals, and narrow (measured
    # ±7.5%: paired streams share their randomness)
    def total(estimate: Any) -> float:
        return sum(
            size / len(group) * sum(m.steady_cycles for m in group)
            for group, size in zip(estimate.measures, estimate.strata_sizes, strict=True)
            if group
        )

    assert ratio.value == pytest.approx(total(both[wide]) / total(both[narrow]), rel=1e-12)
    assert ratio.relative_halfwidth < 0.10


def test_a_narrow_ratio_pairs_on_the_shorter_prefix_and_simulates_nothing_more() -> None:
    settings = replace(TINY, width=64, height=64, target_ci=1e-9, batch=2, max_streams=6)
    wide, narrow = point("cornell", 8, "32x32"), point("cornell", 16, "32x32")
    alone = Runner(replace(settings, target_ci=None), progress=False)  # both on their first 2
    first_two = alone.ratio(wide, narrow, runner_module.steady_cycles)
    runner = Runner(settings, progress=False)
    assert runner.run([wide])[wide].streams_simulated == 6
    # a target the ratio on the first 2 streams meets
    runner.settings = replace(settings, target_ci=1.01 * first_two.relative_halfwidth)
    ratio = runner.ratio(wide, narrow, runner_module.steady_cycles)
    assert runner.paired_streams(wide, narrow) == 2
    assert ratio == first_two
    assert runner.run([narrow], figures=())[narrow].streams_simulated == 2
    assert runner.run([wide], figures=())[wide].streams_simulated == 6  # its own figures: all


def test_settling_ratios_grows_them_together_to_what_each_alone_reaches(monkeypatch: Any) -> None:
    """`settle` grows every ratio's streams as its `ratio` alone would, in one batch of
    simulations per round for all of them: the same intervals on the same streams as one
    ratio after another, in half the batches here, and `ratio` then simulates nothing."""
    settings = replace(TINY, target_ci=1e-9, batch=2, max_streams=4)
    pairs = [
        (point("cornell", 8, "16x16"), point("cornell", 16, "16x16")),
        (point("cornell", 12, "16x16"), point("cornell", 12, "16x16", "interconnect=simple")),
    ]
    batches: list[int] = []
    real_map = Runner._map

    def counting_map(self: Runner, task: Any, payload: list[Any], *args: Any) -> list[Any]:
        if task is runner_module._measure_task:
            batches.append(len(payload))
        return real_map(self, task, payload, *args)

    monkeypatch.setattr(Runner, "_map", counting_map)
    one_by_one = Runner(settings, progress=False)
    alone = [one_by_one.ratio(top, bottom, runner_module.steady_cycles) for top, bottom in pairs]
    sequential, batches[:] = list(batches), []
    runner = Runner(settings, progress=False)
    runner.settle((top, bottom, runner_module.steady_cycles) for top, bottom in pairs)
    settled, batches[:] = list(batches), []
    together = [runner.ratio(top, bottom, runner_module.steady_cycles) for top, bottom in pairs]
    assert together == alone
    assert [runner.paired_streams(*pair) for pair in pairs] == [4, 4]
    assert batches == []  # settled: the ratios simulate nothing more
    # one ratio after another: 2 + 2 streams per point, each pair in its own batches
    assert sequential == [4, 4, 4, 4]
    assert settled == [8, 8]  # both pairs' four points in each round
    untargeted = Runner(replace(settings, target_ci=None), progress=False)
    untargeted.settle((top, bottom, runner_module.steady_cycles) for top, bottom in pairs)
    assert untargeted.simulations == 0  # without a target nothing grows
    with pytest.raises(ValueError, match="population"):
        runner.settle([(point("cornell", 8, "16x16"), point("cornell", 8, "64x64"), len)])  # type: ignore[list-item]


def test_a_point_read_only_in_paired_ratios_starts_on_fewer_streams() -> None:
    """With a target, a point `plan` is told is read only through paired ratios starts on
    `Settings.ratio_streams`; its ratio grows it only while the ratio is too wide. Without a
    target (nothing grows) every point keeps `Settings.streams`."""
    settings = replace(
        TINY, width=128, height=128, streams=8, ratio_streams=4, target_ci=0.5, max_streams=16,
        windows=None,
    )  # fmt: skip
    base = point("cornell", 8, "32x32")
    variant = point("cornell", 8, "32x32", "interconnect=simple")
    loose = Runner(settings, progress=False)
    loose.plan([base, variant], paired=[variant])
    assert loose.paired_only == {variant.identity()}
    assert (len(loose._units(base)), len(loose._units(variant))) == (8, 4)
    ratio = loose.ratio(base, variant, runner_module.steady_cycles)
    assert loose.paired_streams(base, variant) == 4 and ratio.relative_halfwidth <= 0.5
    strict = Runner(replace(settings, target_ci=1e-12), progress=False)
    strict.plan([base, variant], paired=[variant])
    strict.ratio(base, variant, runner_module.steady_cycles)
    assert strict.paired_streams(base, variant) == 16  # grown, batch by batch, to the cap
    untargeted = Runner(replace(settings, target_ci=None), progress=False)
    untargeted.plan([base, variant], paired=[variant])
    assert not untargeted.paired_only and len(untargeted._units(variant)) == 8


def test_only_points_no_experiment_reads_alone_are_paired_only() -> None:
    """The open section reads its T1 variants only in ratios, but Table 1 reads its own (the
    same configurations at the preset's options) for more: those keep `Settings.streams`."""
    from experiments.report import experiment_points, paired_only

    scenes = ("cornell",)
    alone = {p.identity() for p in paired_only(["open"], scenes, False)}
    shared = {p.identity() for p in paired_only(["1", "open"], scenes, False)}
    table1 = {p.identity() for p in experiment_points("1", scenes)}
    assert table1 & alone and not table1 & shared and shared == alone - table1


def test_points_configured_alike_share_their_simulations(monkeypatch: Any) -> None:
    """A point is its scene and full configuration: spelled with its overrides in another
    order, or with one that changes nothing, it is simulated once."""
    calls = _counted_measure_tasks(monkeypatch)
    runner = Runner(TINY, progress=False)
    canonical = point("cornell", 8, "32x32")
    respelled = Point("cornell", ("stream_size=32x32", "simd_width=8", "buffer_kb=512"))
    assert canonical != respelled and canonical.identity() == respelled.identity()
    assert runner.plan([canonical, respelled]) == 1
    assert len(calls) == runner.simulations == TINY.streams
    both = runner.run([canonical, respelled])
    assert len(calls) == TINY.streams  # nothing simulated again
    assert both[canonical].frame_cycles == both[respelled].frame_cycles


def test_points_that_simulate_alike_share_one_run_priced_at_each(monkeypatch: Any) -> None:
    """Points that differ only in their cores and energy figures (which no block reads) are
    simulated once per stream and priced at each: the same measures as simulating each
    alone, the energy priced at each point's figures."""
    calls = _counted_measure_tasks(monkeypatch)
    runner = Runner(TINY, progress=False)
    base = point("cornell", 8, "32x32")
    leaky = point("cornell", 8, "32x32", "energy.leakage_mw_per_mm2=30")
    cores = point("cornell", 8, "32x32", "core.cores=4")
    assert len({base.identity(), leaky.identity(), cores.identity()}) == 3
    assert runner.plan([base, leaky, cores]) == 3
    assert len(calls) == runner.simulations == TINY.streams  # one run per stream
    assert all(len(configs) == 3 for _stream, configs in calls)
    shared = runner.run([base, leaky, cores])
    alone = {p: Runner(TINY, progress=False).run([p])[p] for p in (base, leaky, cores)}
    for p in (base, leaky, cores):
        flat = [m for group in shared[p].measures for m in group]
        assert flat == [m for group in alone[p].measures for m in group]
    m_base, m_leaky = shared[base].measures[0][0], shared[leaky].measures[0][0]
    assert m_leaky.steady_cycles == m_base.steady_cycles
    assert m_leaky.counters == m_base.counters
    # leakage is area x rate x time: three times the rate, three times the leakage
    assert m_leaky.steady_leakage_pj == pytest.approx(3 * m_base.steady_leakage_pj)
    assert m_leaky.steady_energy_pj > m_base.steady_energy_pj
    # a quarter of the preset's 16 cores: fill + steady / 4 against fill + steady / 16
    slower = shared[cores].frame_cycles.value / shared[base].frame_cycles.value
    assert 1 < slower < 4


def test_a_streams_configurations_are_measured_in_a_row_on_one_trace(monkeypatch: Any) -> None:
    """The runner hands out each stream's configurations one after another, so a worker's
    cache of its last two traced streams (`runner._job`) traces each stream once for three
    configurations (point by point it would trace all three streams three times): the same
    measures as tracing it afresh for each configuration."""
    calls = _counted_measure_tasks(monkeypatch)
    settings = replace(TINY, width=64, height=64, streams=3, windows=None)
    runner = Runner(settings, progress=False)
    points = [point("cornell", n, "32x32") for n in (8, 12, 16)]
    runner_module._job.cache_clear()
    runner.plan(points)
    units = [unit for (_source, unit, _windows), _configs in calls]
    assert len(units) == 3 * settings.streams
    assert units == sorted(units)  # each stream's three configurations in a row
    assert runner_module._job.cache_info().misses == settings.streams  # one trace per stream
    shared = runner.run(points)
    for p in points:
        runner_module._job.cache_clear()
        alone = Runner(settings, progress=False).run([p])[p]
        assert [m for g in shared[p].measures for m in g] == [m for g in alone.measures for m in g]


def test_a_streams_configurations_sharing_plans_are_measured_in_a_row(monkeypatch: Any) -> None:
    """Among a stream's configurations, those whose kernel-control plans coincide
    (`plan_config`: here the two interconnects at each width) go out one after another,
    however the points were listed, so that a worker compiles a stream's plans once for them;
    the measures are those of each point measured alone."""
    from streamray_des.analysis.frame_estimate import plan_config

    calls = _counted_measure_tasks(monkeypatch)
    settings = replace(TINY, width=64, height=64, streams=2, windows=None)
    points = [
        point("cornell", n, "32x32", *extra)
        for extra in ((), ("interconnect=simple",))
        for n in (8, 12)
    ]  # listed width by width within each interconnect: the plans alternate
    runner = Runner(settings, progress=False)
    shared = runner.run(points)
    assert len(calls) == len(points) * settings.streams
    for unit in {u for (_source, u, _windows), _configs in calls}:
        plans = [
            plan_config(load_config(preset_name=preset, overrides=list(overrides)))
            for (_source, u, _windows), configs in calls
            if u == unit
            for preset, overrides in configs
        ]
        assert len(plans) == len(points)
        runs = [plans[0]] + [b for a, b in itertools.pairwise(plans) if a != b]
        assert len(runs) == 2  # each width's two interconnects in a row
    for p in points:
        alone = Runner(settings, progress=False).run([p])[p]
        assert [m for g in shared[p].measures for m in g] == [m for g in alone.measures for m in g]


def test_the_measuring_workers_collect_garbage_less_often() -> None:
    """The runner's worker processes start with `WORKER_GC_THRESHOLDS`, and the calling
    process keeps its own."""
    import gc

    own = gc.get_threshold()
    runner = Runner(replace(TINY, workers=2), progress=False)
    try:
        thresholds = runner._executor().submit(gc.get_threshold).result()
    finally:
        runner.close()
    assert thresholds == runner_module.WORKER_GC_THRESHOLDS != own
    assert gc.get_threshold() == own


def test_the_plan_caches_drop_the_least_recently_used() -> None:
    """`plan_cache_for` keeps `PLAN_CACHES_KEPT` configurations' plans and drops the one
    used longest ago: a cache used again is kept."""
    from components import fast_compute
    from components.kernel_control import ComputeParams
    from streamray_des.machine.system import microcode_for

    params = [ComputeParams.from_arch(point("cornell", n).arch()) for n in (8, 12, 16)]
    stores = [microcode_for(p) for p in params]
    fast_compute._PLAN_CACHES.clear()
    first = fast_compute.plan_cache_for(params[0], stores[0])
    fast_compute.plan_cache_for(params[1], stores[1])
    assert fast_compute.plan_cache_for(params[0], stores[0]) is first  # used again
    fast_compute.plan_cache_for(params[2], stores[2])  # drops the second, not the first
    assert fast_compute.PLAN_CACHES_KEPT == 2
    assert fast_compute.plan_cache_for(params[0], stores[0]) is first
    kept = {key[0] for key in fast_compute._PLAN_CACHES}
    assert kept == {params[0], params[2]}


def test_an_estimate_is_kept_per_prefix_of_streams_and_renewed_when_a_point_grows() -> None:
    """`Runner._estimate` is computed once per (point, streams): a point that simulates more
    streams gets an estimate on all of them, and its estimate on the first ones is kept."""
    settings = replace(TINY, width=64, height=64, first_phase=12, streams=2, windows=None)
    runner = Runner(settings, progress=False)
    here = point("cornell", 8, "16x16")
    before = runner.run([here])[here]
    assert runner.run([here])[here] is before  # nothing new: the same estimate
    runner.settings = replace(settings, target_ci=1e-9, batch=1, max_streams=3)
    after = runner.run([here])[here]
    assert (before.streams_simulated, after.streams_simulated) == (2, 3)
    assert after.frame_cycles != before.frame_cycles
    fresh = Runner(runner.settings, progress=False).run([here])[here]
    assert after.frame_cycles == fresh.frame_cycles
    first = runner.first_phase(here)
    (array, *_) = first.arrays(("work",))
    with pytest.raises(ValueError):
        array[0, 0] = 0.0  # the first phase's arrays are shared by every estimate: read-only


def test_measure_each_refuses_configurations_that_simulate_differently() -> None:
    from streamray_des.analysis.frame_estimate import measure_each

    archs = [point("cornell", 8).arch(), point("cornell", 16).arch()]
    with pytest.raises(ValueError, match="do not simulate alike"):
        measure_each(None, archs)  # type: ignore[arg-type]


def _reproduction(directory: Path) -> dict[str, bytes]:
    """The bytes of every CSV and of headline.json a reproduction wrote (report.md holds
    its timings)."""
    paths = [*sorted(directory.glob("*.csv")), directory / "headline.json"]
    return {path.name: path.read_bytes() for path in paths}


@pytest.mark.slow
def test_sharing_simulates_each_point_once_and_changes_no_figure(
    tmp_path: Path, monkeypatch: Any
) -> None:
    """Two experiments that ask for a common point, on one planned `Runner` against each on
    its own `Runner` (as run alone): byte-identical CSVs and headline.json, and each distinct
    point's streams simulated once instead of once per experiment asking for it. (The pair
    asking for the fewest points, so that the check stays cheap.)"""

    from experiments.report import experiment_points

    calls = _counted_measure_tasks(monkeypatch)
    scenes = TINY.scenes
    every = {key: experiment_points(key, scenes) for key in EXPERIMENTS}
    identities = {key: {p.identity() for p in points} for key, points in every.items()}
    pair = min(
        (
            pair
            for pair in itertools.combinations(EXPERIMENTS, 2)
            if set.intersection(*(identities[key] for key in pair))
        ),
        key=lambda pair: sum(len(every[key]) for key in pair),
    )
    per_experiment = {key: every[key] for key in pair}
    asked = [p.identity() for points in per_experiment.values() for p in points]
    distinct = set(asked)
    alone = sum(len({p.identity() for p in ps}) for ps in per_experiment.values())
    assert len(distinct) < alone  # the experiments do ask for shared points

    reproduce(TINY, tmp_path / "separate", list(pair), progress=False, share=False)
    separate = len(calls)
    calls.clear()
    reproduce(TINY, tmp_path / "shared", list(pair), progress=False)
    shared = len(calls)
    # TINY's frame has at least `streams` streams in each population and no target: each
    # point simulates exactly its first `streams`
    assert separate == alone * TINY.streams
    assert shared == len(distinct) * TINY.streams
    assert _reproduction(tmp_path / "shared") == _reproduction(tmp_path / "separate")
    assert len(_reproduction(tmp_path / "shared")) == len(pair) + 1
    report = (tmp_path / "shared" / "report.md").read_text()
    assert f"ask for {len(asked)} points, {len(distinct)} of them distinct" in report
    assert f"configuration), {len(distinct)} as the simulation reads them" in report


def test_parse_tables() -> None:
    assert parse_tables(None) == parse_tables("all") == list(EXPERIMENTS)  # open included
    assert parse_tables("buffer,1") == ["1", "buffer"]  # report order
    with pytest.raises(BadInputError, match="--tables"):
        parse_tables("1,9")


def test_markdown_table_formats_cells() -> None:
    table = pd.DataFrame({"a": ["x", "y"], "b": [0.12345, 1234.5], "c": [None, float("nan")]})
    assert markdown_table(table).splitlines() == [
        "| a | b | c |",
        "|---|---|---|",
        "| x | 0.123 | – |",
        "| y | 1,234.5 | – |",
    ]


def test_paper_tables_are_the_papers() -> None:
    table4 = paper_lookup(paper_table("table4_utilization_secondary"), "scene", "simd", "stream")
    assert table4[("rtrt", 8, "64x64")]["traversal_pct"] == 77
    assert len(paper_table("table5_fps_500mhz")) == 18


def test_reproduce_writes_the_report(tmp_path: Path) -> None:
    results = reproduce(TINY, tmp_path, ["6", "7"], progress=False)
    assert [r.name for r in results] == ["table6_op_mix", "table7_address_separation"]
    report = (tmp_path / "report.md").read_text()
    assert "## Headline" in report and "Quick run" in report
    assert "## Table 6: operation mix" in report and "## Table 7" in report
    mix = pd.read_csv(tmp_path / "table6_op_mix.csv")
    shares = [c for c in mix.columns if c.endswith("model %")]
    assert mix[shares].sum(axis=1).iloc[0] == pytest.approx(100.0)
    seven = pd.read_csv(tmp_path / "table7_address_separation.csv")
    assert list(seven["N"]) == [12, 16] and (seven["speedup model"] > 1).all()
    lane, baseline = seven["mW/lane model"], seven["mW/lane baseline model"]
    assert (lane > 0).all() and (seven["mJ/frame model"] > 0).all()
    assert list(seven["lane power saving model %"]) == pytest.approx(
        list(100 * (1 - lane / baseline))
    )
    config = json.loads((tmp_path / "config.json").read_text())
    assert config["core"]["simd_width"] == 12
    # every table the report shows is its CSV, cell by cell (to the digits shown)
    tables = report_tables(report)
    shown = {
        "Table 6: operation mix": "table6_op_mix",
        "Table 7: address/data separation": "table7_address_separation",
    }
    for title, stem in shown.items():
        assert_shows(tables[title], pd.read_csv(tmp_path / f"{stem}.csv"))
    # the figures pinned in data/golden_reproduce.json (regenerate: tests/experiments/golden.py)
    pinned = json.loads(golden.GOLDEN.read_text())["tables"]
    assert golden.changes(pinned, golden.figures(tmp_path)) == []
    # the headline's figures are the tables' (Table 7: the mean over N of speedup and saving)
    headline = tables["Headline"].set_index("figure")
    speedup = headline.loc["address/data separation speedup, mean (Table 7)", "model"]
    assert float(speedup) == pytest.approx(seven["speedup model"].mean(), abs=5e-4)
    saving = headline.loc["address/data separation power saving, mean (Table 7)", "model"]
    assert float(saving.rstrip("%")) == pytest.approx(
        seven["power saving model %"].mean(), abs=0.05
    )
    # headline.json: the tables this run covered (7; 6 has no headline entry), from the CSV
    figures = json.loads((tmp_path / "headline.json").read_text())
    assert figures == {
        "quick": True,
        "table7": [
            {
                "scene": row["scene"],
                "simd": int(row["N"]),
                "speedup": row["speedup model"],
                "power_saving": row["power saving model %"] / 100,
            }
            for row in seven.to_dict("records")
        ],
    }


def test_headline_json_is_the_tables_in_designs_shape() -> None:
    """`headline_json` reads every covered table's cells (percentages as fractions)."""
    four = pd.DataFrame(
        [
            {"scene": "rtrt", "N": 8, "stream": "64x64"}
            | {f"{x} model %": 50.0 + i for i, x in enumerate("TIS")}
            | {f"{x} stall-adjusted %": 20.0 + i for i, x in enumerate("TIS")}
            | {f"{x} oracle %": 90.0 + i for i, x in enumerate("TIS")}
            | {f"{x} no-stall %": 70.0 + i for i, x in enumerate("TIS")}
        ]
    )
    one = pd.DataFrame({"interconnect": ["full", "simple"], "mean perf model": [1.05, 0.9]})
    five = pd.DataFrame({"scene": ["conf"], "N": [16], "stream": ["32x32"], "fps model": [2.5]})
    eight = pd.DataFrame({"speedup model": [1.2, 1.3]})
    buffer = pd.DataFrame({"scene": ["kala"], "buffer KB": [256], "hit rate": [0.625]})
    results = []
    for name, table in [("table1_interconnect", one), ("table4_utilization", four),
                        ("table5_fps", five), ("table8_frequency", eight),
                        ("buffer_size", buffer)]:  # fmt: skip
        result = ExperimentResult(name, name)
        result.tables[name] = table
        results.append(result)
    assert headline_json(results, replace(TINY, quick=False)) == {
        "quick": False,
        "table1": {"full": 1.05, "simple": 0.9},
        "table4": [
            {
                "scene": "rtrt",
                "simd": 8,
                "stream": "64x64",
                "traversal": 0.50,
                "intersection": 0.51,
                "shading": 0.52,
                "stall_adjusted_traversal": 0.20,
                "stall_adjusted_intersection": 0.21,
                "stall_adjusted_shading": 0.22,
                "oracle_traversal": 0.90,
                "oracle_intersection": 0.91,
                "oracle_shading": 0.92,
                "no_stall_traversal": 0.70,
                "no_stall_intersection": 0.71,
                "no_stall_shading": 0.72,
            }
        ],
        "table5": [{"scene": "conf", "simd": 16, "stream": "32x32", "fps": 2.5}],
        "table8": {"speedup_mean": pytest.approx(1.25)},
        "buffer": [{"scene": "kala", "buffer_kb": 256, "hit_rate": 0.625}],
    }


#: Table 4's figures in ``headline.json``, by key prefix ("": the paper's metric)
HEADLINE_TABLE4_KINDS = ("", "stall_adjusted_", "oracle_", "no_stall_")


def assert_headline_shape(figures: dict[str, Any], out: Path) -> None:
    """DESIGN.md's ``headline.json``: every table's key, one entry per CSV row, DESIGN's key
    names, fractions in [0, 1], and Table 4's paper metric at least its stall-adjusted one."""
    assert set(figures) == {"quick", "table1", "table4", "table5", "table7", "table8", "buffer"}
    assert figures["quick"] is True
    one = pd.read_csv(out / "table1_interconnect.csv")
    assert set(figures["table1"]) == set(one["interconnect"]) == {"full", "neighbours", "simple"}
    assert figures["table1"]["neighbours"] == pytest.approx(1.0)
    stages = ("traversal", "intersection", "shading")
    four = pd.read_csv(out / "table4_utilization.csv")
    assert len(figures["table4"]) == len(four)
    for row in figures["table4"]:
        assert set(row) == {"scene", "simd", "stream"} | {
            f"{kind}{s}" for kind in HEADLINE_TABLE4_KINDS for s in stages
        }
        for stage in stages:
            for kind in HEADLINE_TABLE4_KINDS:
                assert 0 <= row[f"{kind}{stage}"] <= 1, (row, kind, stage)
            assert row[f"no_stall_{stage}"] >= row[stage] >= row[f"stall_adjusted_{stage}"]
    assert {(r["scene"], r["simd"], r["stream"]) for r in figures["table4"]} == set(
        zip(four["scene"], four["N"], four["stream"], strict=True)
    )
    five = pd.read_csv(out / "table5_fps.csv")
    assert [set(r) for r in figures["table5"]] == [{"scene", "simd", "stream", "fps"}] * len(five)
    assert all(r["fps"] > 0 for r in figures["table5"])
    seven = pd.read_csv(out / "table7_address_separation.csv")
    assert [set(r) for r in figures["table7"]] == [
        {"scene", "simd", "speedup", "power_saving"}
    ] * len(seven)
    assert set(figures["table8"]) == {"speedup_mean"}
    buffer = pd.read_csv(out / "buffer_size.csv")
    assert len(figures["buffer"]) == len(buffer)
    for row in figures["buffer"]:
        assert set(row) == {"scene", "buffer_kb", "hit_rate"} and 0 <= row["hit_rate"] <= 1


def test_table7_power_per_lane_and_core_energy_by_hand() -> None:
    """Two cores of 2 lanes for 10 ms: the lane blocks' 4 mJ over 4 lanes is 100 mW a lane
    (the AFU's energy is not a lane's); 300 mW a core x 2 cores x 10 ms is 6 mJ."""
    estimate = SimpleNamespace(
        block_energy_pj={
            "filter_engine.lane0": 2e9,
            "filter_engine.lane1": 2e9,
            "afu": 5e9,
            "kernel_control": 1e9,
        },
        seconds=0.01,
        cores=2,
        power_mw_per_core=300.0,
    )
    assert lane_power_mw(estimate, 2) == pytest.approx(100.0)
    assert core_energy_mj(estimate) == pytest.approx(6.0)


def report_tables(report: str) -> dict[str, pd.DataFrame]:
    """The first pipe table under each ``## `` heading of a report, as text cells."""
    tables: dict[str, pd.DataFrame] = {}
    title, rows = "", []
    for line in [*report.splitlines(), "## end"]:
        if line.startswith("|"):
            rows.append([cell.strip() for cell in line.strip("|").split("|")])
            continue
        if rows and title not in tables:
            tables[title] = pd.DataFrame(rows[2:], columns=rows[0])
        rows = []
        if line.startswith("## "):
            title = line[3:]
    return tables


def assert_shows(shown: pd.DataFrame, csv: pd.DataFrame) -> None:
    """`shown` (a report's text cells) is `csv`: the same columns and rows, numbers equal to
    the digits shown (3 decimals below 100, 1 above; "–" for a missing value)."""
    assert list(shown.columns) == list(csv.columns) and len(shown) == len(csv)
    for column in csv.columns:
        for text, value in zip(shown[column], csv[column], strict=True):
            if isinstance(value, float) and math.isnan(value):
                assert text == "–", (column, text)
            elif isinstance(value, int | float) and not isinstance(value, bool):
                digits = 3 if abs(value) < 100 else 1
                assert float(text.replace(",", "")) == pytest.approx(
                    value, abs=0.51 * 10**-digits
                ), (column, text, value)
            else:
                assert text == str(value), (column, text, value)


def test_reproduce_cli_rejects_bad_input(tmp_path: Path, capsys: Any) -> None:
    assert main(["reproduce", "--tables", "2", "--out", str(tmp_path)]) == 2
    assert "--tables" in capsys.readouterr().err
    target = tmp_path / "file"
    target.write_text("")
    assert main(["reproduce", "--tables", "6", "--out", str(target)]) == 2
    assert "--out" in capsys.readouterr().err


def _one_error_line(capsys: Any) -> str:
    err = [line for line in capsys.readouterr().err.splitlines() if "%|" not in line]
    assert len(err) == 1, err
    return err[0]


def test_reproduce_refuses_a_scheduler_it_cannot_reach_before_any_work(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import experiments.report

    def forbidden(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("work started before the bad input was refused")

    monkeypatch.setattr(experiments.report, "reproduce", forbidden)
    out = tmp_path / "report"
    argv = ["reproduce", "--tables", "6", "--out", str(out), "--scheduler", "tcp://127.0.0.1:9"]
    assert main(argv) == 2
    line = _one_error_line(capsys)
    assert line.startswith("streamray reproduce: --scheduler: tcp://127.0.0.1:9: cannot connect")
    assert not out.exists() or not any(out.iterdir())
    assert main([*argv[:-2], "--scheduler", "tcp://127.0.0.1:9", "--workers", "2"]) == 2
    assert "--workers" in _one_error_line(capsys)


def test_reproduce_on_a_dask_cluster_gives_the_local_figures(
    tmp_path: Path, capsys: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`--scheduler`: the same tiny reproduction (Table 6) on an in-process Dask cluster and
    in this process gives the same figures, and its simulations ran on the cluster."""
    import threading

    distributed = pytest.importorskip("distributed")

    def tiny(quick: bool, workers: int, seed: int) -> Settings:
        return replace(TINY, workers=1, seed=seed)

    where: list[str] = []
    real = runner_module._measure_task

    def measuring(task: Any) -> Any:  # Dask may ship a copy: it logs through the module
        import experiments.runner

        experiments.runner._threads_seen.append(threading.current_thread().name)  # type: ignore[attr-defined]
        return real(task)

    monkeypatch.setattr(runner_module, "_threads_seen", where, raising=False)
    monkeypatch.setattr(runner_module, "settings_for", tiny)
    monkeypatch.setattr(runner_module, "_measure_task", measuring)
    local, remote = tmp_path / "local", tmp_path / "dask"
    assert main(["reproduce", "--tables", "6", "--out", str(local), "--workers", "1"]) == 0
    assert where and all(name == threading.current_thread().name for name in where)
    where.clear()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        argv = ["reproduce", "--tables", "6", "--out", str(remote)]
        assert main([*argv, "--scheduler", cluster.scheduler_address]) == 0
    assert where and all(name != threading.current_thread().name for name in where)
    capsys.readouterr()
    mix = pd.read_csv(remote / "table6_op_mix.csv")
    pd.testing.assert_frame_equal(mix, pd.read_csv(local / "table6_op_mix.csv"))
    assert mix.filter(like="model %").sum(axis=1).iloc[0] == pytest.approx(100.0)
    assert json.loads((remote / "headline.json").read_text()) == {"quick": True}
    assert (remote / "report.md").read_text().count("## Table 6") == 1


@pytest.mark.slow
def test_every_experiment_runs_on_a_tiny_frame(tmp_path: Path) -> None:
    results = reproduce(replace(TINY, workers=2), tmp_path, progress=False)
    assert [r.name for r in results] == list(EXPERIMENTS.values())
    for result in results:
        assert isinstance(result, ExperimentResult) and result.tables
        for path in result.figures:
            assert path.exists() and path.stat().st_size > 0
    # model figures against what the machine must show (not against the paper): the full
    # crossbar is faster than neighbours, the simple interconnect slower (measured 1.154,
    # 0.983: with aligned assembly neighbours copies what lies beyond a neighbour, as simple
    # copies every other bank's); at 750 MHz with the delay doubled a stream takes more
    # cycles (the DRAM's ns do not scale), so the speedup lies between 1 and the clock ratio
    # 1.5 (measured 1.48-1.49); address separation speeds the machine up (measured 1.46-1.50)
    one = pd.read_csv(tmp_path / "table1_interconnect.csv").set_index("interconnect")
    assert one.loc["full", "mean perf model"] > 1.02
    assert one.loc["simple", "mean perf model"] < 1.0
    report = (tmp_path / "report.md").read_text()
    # the notes that say why, from the run's own core-cycles (experiments/cycle_account.py)
    assert "A core's cycles with neighbours (mean over the scenes): busy " in report
    assert "cornell 64x64: fps(12) / fps(8) " in report
    assert report.count("with the drains taken out of both") == 4  # simple, full; two rows
    assert "Cycles at the faster clock over the slower, by group" in report  # cornell: no paper
    assert "## What the paper leaves open" in report and "--quick covers assembly" in report
    eight = pd.read_csv(tmp_path / "table8_frequency.csv")
    assert (eight["cycles 750 / 500"] > 1.0).all()
    assert ((eight["speedup model"] > 1.2) & (eight["speedup model"] < 1.5)).all()
    seven = pd.read_csv(tmp_path / "table7_address_separation.csv")
    assert (seven["speedup model"] > 1.2).all()
    # utilisation: stall-adjusted below the oracle's (stalls, partition and barriers only
    # lower it), and both it and the paper's metric falling with N at each stream size
    # (measured: stall-adjusted T 12.0, 9.6, 8.0%; paper's T 17.3, 15.1, 13.3% at N = 8,
    # 12, 16)
    four = pd.read_csv(tmp_path / "table4_utilization.csv")
    for letter in "TIS":
        adjusted = four[f"{letter} stall-adjusted %"]
        assert ((adjusted > 0) & (adjusted <= four[f"{letter} oracle %"])).all()
        for _stream, rows in four.sort_values("N").groupby("stream"):
            for kind in ("stall-adjusted", "model"):
                assert rows[f"{letter} {kind} %"].is_monotonic_decreasing, (letter, kind, rows)
    for letter in "TIS":  # the paper's metric leaves drains out: at least the stall-adjusted
        assert (four[f"{letter} model %"] >= four[f"{letter} stall-adjusted %"]).all()
        assert (four[f"{letter} model %"] <= 100).all()
    assert_headline_shape(json.loads((tmp_path / "headline.json").read_text()), tmp_path)
    sweep = pd.read_csv(tmp_path / "simd_sweep.csv")
    assert sorted(sweep["N"]) == [4, 8, 12, 16, 24, 32]
    assert (sweep["streams"] >= 1).all() and (sweep["I ±"] >= 0).all()
    assert "fps 95% CI" in sweep.columns


@pytest.mark.slow
def test_two_phase_estimate_agrees_with_a_full_simulation_of_a_small_frame() -> None:
    """cornell 128x128 at 4 spp, 32x32 streams (64): every stream simulated whole (census:
    exact) against 8 simulated of the 64 traced (two-phase, whole streams)."""
    frame = replace(TINY, width=128, height=128, spp=4, windows=None, strata=2)
    here = point("cornell", 12, "32x32")
    full = Runner(replace(frame, streams=64, first_phase=64), progress=False).run([here])[here]
    assert full.streams_simulated == full.streams_total == 64
    assert full.frame_cycles.low == full.frame_cycles.high
    sampled = Runner(replace(frame, streams=8, first_phase=64), progress=False).run([here])[here]
    assert sampled.streams_simulated == 8 and sampled.first_phase_streams == 64
    assert "two-phase" in sampled.to_dict()["sampling"]["estimator"]
    pairs = [(sampled.frame_cycles, full.frame_cycles.value)]
    pairs += [(sampled.utilization[s], full.utilization[s].value) for s in full.utilization]
    pairs += [(sampled.energy_pj, full.energy_pj.value)]
    assert_agrees_with_truth(pairs)
