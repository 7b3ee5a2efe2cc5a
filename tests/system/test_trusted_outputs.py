"""Outputs a user can trust: intervals inside their figure's domain, the same tables in every
mode, the frame named, CSV units, energy units, progress that counts streams simulated."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from streamray_des.analysis.frame_estimate import (
    STAGES,
    FramePopulation,
    StreamMeasure,
    estimate_frame,
)
from streamray_des.analysis.results import CAUSE_BLOCK, summarize
from streamray_des.analysis.summary_text import energy_unit, format_summary
from streamray_des.cli import main
from streamray_des.kernel.params import apply_overrides
from streamray_des.machine.config import ArchConfig, load_config
from streamray_des.machine.system import run_machine
from tests.system.conftest import tiny_jobs, tiny_tally

TINY = ["--width", "16", "--height", "16", "--spp", "2", "--set", "stream_size=8x8"]
FULL_TABLES = {"summary", "stages", "stalls", "request_waits", "op_mix", "energy", "counters"}


# ----------------------------------------------------------------- intervals and their domain
def _skewed(values: list[float], shares: list[float]) -> tuple[FramePopulation, Any]:
    """Stream u costs values[u] cycles and energy; useful lane-cycles are shares[u] of the
    offered ones: far apart, so two streams give an interval that crosses every domain."""

    def measure(job: Any, arch: Any, mode: str) -> StreamMeasure:
        cycles, share = float(values[int(job)]), float(shares[int(job)])
        return StreamMeasure(
            stream_id=int(job),
            steady_cycles=cycles,
            fill_cycles=10.0,
            steady_energy_pj=5.0 * cycles,
            fill_energy_pj=1.0,
            busy_cycles=cycles,
            stall_cycles={},
            useful=dict.fromkeys(STAGES, share * cycles),
            offered=dict.fromkeys(STAGES, cycles),
            op_counts={},
            buffer_hits=1.0,
            buffer_accesses=1.0,
            rays=1.0,
            primary_rays=1.0,
        )

    population = FramePopulation("skewed", len(values), 1, lambda unit: unit, len(values))
    return population, measure


def _one_core() -> ArchConfig:
    return apply_overrides(load_config(None), ["core.cores=1"])


def test_two_streams_give_intervals_inside_their_domains() -> None:
    values = [10.0, 100_000.0] * 32
    shares = [0.02, 0.98] * 32
    population, measure = _skewed(values, shares)
    result = estimate_frame(population, _one_core(), streams=2, seed=0, measure=measure)
    seen = [m for group in result.measures for m in group]
    assert len(seen) == 2 and {m.steady_cycles for m in seen} == {10.0, 100_000.0}
    cycles, energy, fps = result.frame_cycles, result.energy_pj, result.fps
    # the t interval at one degree of freedom crosses zero; the estimator's ends are moved
    assert cycles.bounded and energy.bounded and fps.bounded
    assert cycles.low >= 10.0 + sum(m.steady_cycles for m in seen)  # fill + what was seen
    assert 0 < energy.low <= energy.value <= energy.high
    assert 0 < fps.low <= fps.value <= fps.high < np.inf
    for stage in STAGES:
        u = result.utilization[stage]
        assert 0.0 <= u.low <= u.value <= u.high <= 1.0
    payload = result.to_dict()
    json.dumps(payload, allow_nan=False)  # no NaN anywhere
    text = format_summary(payload)
    assert "nan" not in text.lower() and "*" in text and "domain" in text


def test_one_stream_gives_no_interval_and_says_so() -> None:
    population, measure = _skewed([100.0, 200.0] * 8, [0.5, 0.5] * 8)
    result = estimate_frame(population, _one_core(), streams=1, seed=0, measure=measure)
    payload = result.to_dict()
    assert payload["ci95"]["cycles"] == [None, None] and payload["fps_ci95"] == [None, None]
    json.dumps(payload, allow_nan=False)
    text = format_summary(payload)
    assert "nan" not in text.lower() and "no interval" in text and "--streams 4" in text


# ----------------------------------------------------------------- same tables in every mode
def test_sampled_runs_print_and_write_the_full_runs_tables(tmp_path: Path, capsys) -> None:
    full, sampled = tmp_path / "full", tmp_path / "sampled"
    assert main(["simulate", "cornell", *TINY, "--out", str(full)]) == 0
    full_text = capsys.readouterr().out
    argv = ["simulate", "cornell", *TINY, "--streams", "4", "--out", str(sampled)]
    assert main(argv) == 0
    sampled_text = capsys.readouterr().out
    full_tables = {p.stem for p in full.glob("*.csv")}
    sampled_tables = {p.stem for p in sampled.glob("*.csv")}
    assert full_tables == FULL_TABLES | {"cores"}
    assert sampled_tables == FULL_TABLES | {"streams"}  # streams stand where cores do
    for heading in ("stalls (core-cycles", "oracle", "op mix", "energy", "mW per core", "fps"):
        assert heading in full_text and heading in sampled_text, heading
    data = json.loads((sampled / "result.json").read_text())
    assert set(data["oracle_utilization"]) == set(STAGES)
    with (sampled / "energy.csv").open() as handle:
        energy = sum(float(row["energy_pj"]) for row in csv.DictReader(handle))
    assert energy == pytest.approx(data["energy_pj"], rel=1e-9)  # shared out, not lost


# ----------------------------------------------------------------- naming, CSV units, energy
def _tiny_run(cores: int = 2) -> Any:
    config = load_config(overrides=[f"cores={cores}", "stream_size=8x8"])
    jobs = tiny_jobs("cornell", 8)[:1]
    return summarize(
        run_machine(config, jobs, "fast"),
        scene="cornell",
        streams_total=1,
        oracle=tiny_tally("cornell", 8),
        simulated="1 of 1 streams (8x8 px each) of the 8x8 px frame at 1 spp",
    )


def test_the_summary_names_the_frame_what_was_simulated_and_the_cores_with_work() -> None:
    result = _tiny_run(cores=2)
    assert isinstance(result.config, ArchConfig)
    d = result.to_dict()
    assert d["frame"]["label"] == "1024x1024 px at 64 spp" and d["cores_with_work"] == 1
    text = format_summary(d)
    assert "fps" in text and "for frame.* = 1024x1024 px at 64 spp" in text
    assert "1 of 1 streams (8x8 px each) of the 8x8 px frame at 1 spp" in text
    assert "1 of 2 core(s) had work" in text and "1 core(s) had no stream" in text
    assert " pJ" not in text and ("µJ" in text or "mJ" in text)


def test_csv_tables_keep_core_stalls_and_request_waits_apart_with_units() -> None:
    result = _tiny_run(cores=1)
    stalls = result.frames["stalls"]
    assert list(stalls.columns) == ["core", "block", "cause", "core_cycles"]
    assert stalls["core_cycles"].sum() == result.cycles - result.busy_cycles  # one core
    assert all(CAUSE_BLOCK[c] == b for c, b in zip(stalls.cause, stalls.block, strict=True))
    assert set(stalls.block) - {"kernel_control", "stream_control"}  # not all on one block
    waits = result.frames["request_waits"]
    assert list(waits.columns) == ["core", "block", "cause", "request_cycles"]
    counters = result.frames["counters"]
    assert (counters["unit"].str.len() > 0).all()
    assert not counters["description"].eq("fast path count").any()
    assert counters["description"].nunique() > 20


def test_fast_counters_carry_the_detailed_machines_units() -> None:
    config = load_config(overrides=["cores=1", "stream_size=8x8"])
    jobs = tiny_jobs("cornell", 8)[:1]
    fast = run_machine(config, jobs, "fast").counters
    detailed = run_machine(config, jobs, "detailed").counters
    units = dict(zip(detailed["name"], detailed["unit"], strict=True))
    shared = [n for n in fast["name"] if n in units]
    assert len(shared) > 20
    for name, unit in zip(fast["name"], fast["unit"], strict=True):
        if name in units:
            assert unit == units[name], name


@pytest.mark.parametrize(
    ("pj", "unit"), [(5.0, "pJ"), (5e3, "nJ"), (5e6, "µJ"), (5e9, "mJ"), (5e12, "J")]
)
def test_energy_is_shown_in_a_unit_that_keeps_it_short(pj: float, unit: str) -> None:
    factor, name = energy_unit(pj)
    assert name == unit and 1 <= pj / factor < 1000


# ----------------------------------------------------------------- progress
def test_progress_counts_streams_as_the_machine_finishes_them() -> None:
    config = load_config(overrides=["cores=1", "stream_size=8x8"])
    jobs = tiny_jobs("cornell", 8, spp=3)
    done: list[int] = []
    run = run_machine(config, jobs, "fast", progress=done.append)
    assert done == [1] * len(jobs) == [1] * len(run.cores[0].log.streams)


# ----------------------------------------------------------------- side by side
def test_compare_config_prints_both_runs_side_by_side(tmp_path: Path, capsys) -> None:
    a, b = tmp_path / "narrow.toml", tmp_path / "wide.toml"
    a.write_text("[core]\nsimd_width = 8\n")
    b.write_text("[core]\nsimd_width = 16\n")
    out = tmp_path / "run.json"
    argv = ["simulate", "cornell", *TINY, "--compare-config", str(a), str(b)]
    assert main([*argv, "--json", str(out), "--out", str(tmp_path / "t")]) == 0
    text = capsys.readouterr().out
    header = next(line for line in text.splitlines() if line.strip().startswith("figure"))
    assert header.split()[1:] == ["narrow", "wide", "wide", "/", "narrow"]
    runs = json.loads(out.read_text())["runs"]
    assert [runs[n]["config"]["core"]["simd_width"] for n in ("narrow", "wide")] == [8, 16]
    cycles = next(line for line in text.splitlines() if line.strip().startswith("cycles"))
    ratio = runs["wide"]["cycles"] / runs["narrow"]["cycles"]
    assert cycles.split()[-1] == f"{ratio:.3f}"
    assert (tmp_path / "t" / "narrow" / "stalls.csv").is_file()
    assert (tmp_path / "t" / "wide" / "stalls.csv").is_file()


def test_compare_integer_units_prints_both_tables(capsys) -> None:
    assert main(["simulate", "cornell", *TINY, "--compare", "integer_units"]) == 0
    text = capsys.readouterr().out
    assert "ray_engine" in text and "filter_engine / ray_engine" in text and "Table 7" in text
    assert sum(line.strip().startswith("utilisation") for line in text.splitlines()) == 3


# ----------------------------------------------------------------- the sweep's index
def test_the_sweeps_index_names_the_frame_what_was_simulated_and_the_cores() -> None:
    from streamray_des.cli.sweep_engine import JOBS, _headline_value

    headline = JOBS["simulate"].headline
    assert {"frame.label", "simulated", "cores_with_work"} <= set(headline)
    d = _tiny_run(cores=2).to_dict()
    assert _headline_value(d, "frame.label") == "1024x1024 px at 64 spp"
    assert _headline_value(d, "cores_with_work") == 1
    assert "8x8 px frame at 1 spp" in _headline_value(d, "simulated")


# ----------------------------------------------------------------- first run: compiling
def test_a_first_run_is_told_that_kernels_compile(tmp_path: Path, capsys) -> None:
    from streamray_des.cli.kernel_cache import ENTRY_MODULES, uncached

    for module in ENTRY_MODULES["simulate"]:
        (tmp_path / module).parent.mkdir(parents=True, exist_ok=True)
    assert uncached("simulate", tmp_path) == list(ENTRY_MODULES["simulate"])
    for module in ENTRY_MODULES["simulate"]:
        cache = (tmp_path / module).parent / "__pycache__"
        cache.mkdir(exist_ok=True)
        (cache / f"{Path(module).name}.kernel-12.py312.nbi").write_text("")
    assert uncached("simulate", tmp_path) == []
    assert uncached("scenes", tmp_path) == []  # nothing to compile


def test_the_compiling_message_names_the_first_run(monkeypatch) -> None:
    import io

    from streamray_des.cli import kernel_cache

    stream = io.StringIO()
    monkeypatch.setattr(kernel_cache, "uncached", lambda command: ["workloads/tracer"])
    assert kernel_cache.announce_compiling("render", stream)
    assert stream.getvalue().startswith("compiling kernels (first run only")
    monkeypatch.setattr(kernel_cache, "uncached", lambda command: [])
    assert not kernel_cache.announce_compiling("render", io.StringIO())


def test_the_compiling_message_waits_so_a_quick_answer_keeps_one_line(monkeypatch) -> None:
    """Said only once a run with uncached kernels has lasted `after_s`: a command refused at
    once (bad input) prints its one line and nothing else."""
    import io
    import time

    from streamray_des.cli import kernel_cache

    monkeypatch.setattr(kernel_cache, "uncached", lambda command: ["workloads/tracer"])
    quick = io.StringIO()
    with kernel_cache.compiling_notice("render", quick, after_s=0.5):
        pass
    time.sleep(0.7)
    assert quick.getvalue() == ""
    slow = io.StringIO()
    with kernel_cache.compiling_notice("render", slow, after_s=0.05):
        time.sleep(0.5)
    assert slow.getvalue().startswith("compiling kernels (first run only")
