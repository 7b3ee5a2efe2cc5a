"""Sweeps: the file format and its validation, grid expansion, hashing, the atomic result
store, failures, resuming, and the Dask runner (all on the DRAM-trace job, which is fast)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import shutil
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

import streamray_des
from streamray_des.analysis import provenance
from streamray_des.cli import main
from streamray_des.cli import sweep_engine as sweep_module
from streamray_des.cli.sweep_engine import (
    JOBS,
    STALE_TEMP_S,
    PointTask,
    ResultStore,
    Runner,
    execute_point,
    load_sweep,
    point_hash,
    resolve_points,
    run_sweep,
    write_atomic,
)
from streamray_des.kernel.errors import BadInputError

TRACE = Path(__file__).parents[1] / "components" / "data" / "dram_small.trace"


class InProcessRunner(Runner):
    """Runs each task here, in order (the store/index machinery without process start-up)."""

    def __init__(self) -> None:
        self.ran: list[str] = []

    def run(self, tasks: Sequence[PointTask]) -> Iterator[dict[str, Any]]:
        for task in tasks:
            self.ran.append(task.hash)
            yield execute_point(task)


def write_sweep(directory: Path, body: str, trace: bool = True) -> Path:
    if trace:
        shutil.copy(TRACE, directory / "small.trace")
    path = directory / "sweep.toml"
    path.write_text(body)
    return path


DRAM_GRID = """
job = "dram"
trace = "small.trace"
[axes]
dram.CL = [9, 11, 13]
"dram.channels" = [1, 2]
"""


def read_index(out: Path) -> list[dict[str, str]]:
    with open(out / "index.csv", newline="") as handle:
        return list(csv.DictReader(handle))


# ------------------------------------------------------------------------- file format
def test_axes_expand_to_the_cartesian_product_in_order(tmp_path: Path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    assert sweep.axes == ("dram.CL", "dram.channels")
    assert [p.values for p in sweep.points] == [
        {"dram.CL": cl, "dram.channels": ch} for cl in (9, 11, 13) for ch in (1, 2)
    ]
    assert [p.index for p in sweep.points] == list(range(6))
    task = resolve_points(sweep)[0].task
    assert task.options["trace"] == str(tmp_path / "small.trace")  # relative to the file


def test_explicit_points_and_fixed_overrides(tmp_path: Path) -> None:
    body = """
job = "dram"
trace = "small.trace"
set = ["dram.tRP=12"]
[[point]]
"dram.CL" = 10
[[point]]
"dram.CL" = 12
"dram.channels" = 2
"""
    sweep = load_sweep(write_sweep(tmp_path, body))
    assert sweep.axes == ("dram.CL", "dram.channels")
    planned = resolve_points(sweep)
    configs = [item.task.config for item in planned]
    assert [(c.CL, c.channels, c.tRP) for c in configs] == [(10, 1, 12), (12, 2, 12)]


@pytest.mark.parametrize(
    ("body", "field", "reason"),
    [
        ('job = "dram"\ntrace = "small.trace"\nbogus = 1\n', "bogus", "unknown key"),
        (
            'job = "dram"\ntrace = "small.trace"\n[axes]\n"dram.CL" = []\n',
            "axes.dram.CL",
            "is empty",
        ),
        (
            'job = "dram"\ntrace = "small.trace"\n[axes]\n"dram.tXYZ" = [1]\n',
            "axes.dram.tXYZ",
            "unknown parameter",
        ),
        (
            'job = "dram"\ntrace = "small.trace"\n[axes]\n"dram.channels" = [1, 3]\n',
            "axes.dram.channels",
            "point 1 (dram.channels=3)",
        ),
        ('job = "dram"\ntrace = "small.trace"\nset = ["CL=-1"]\n', "set", "CL"),
        ('job = "dram"\n', "trace", "required"),
        ('job = "dram"\ntrace = "missing.trace"\n', "trace", "no such trace file"),
        ('job = "dram"\ntrace = "small.trace"\nconfig = "DDR9"\n', "config", "unknown DRAM"),
        ('job = "render"\n', "job", "unknown job"),
        (
            'job = "dram"\ntrace = "small.trace"\n[axes]\n"dram.CL" = [9]\n[[point]]\nx = 1\n',
            "point",
            "not both",
        ),
        (
            'job = "dram"\ntrace = "small.trace"\n[axes]\n"dram.CL" = 9\n',
            "axes.dram.CL",
            "must be a list",
        ),
        (
            'scene = "cornell"\n[axes]\nsimd_width = [8, 0]\n',
            "axes.simd_width",
            "point 1 (simd_width=0)",
        ),
        (
            'scene = "cornell"\n[axes]\ncore.nonsense = [1]\n',
            "axes.core.nonsense",
            "unknown parameter",
        ),
        ('scene = "nowhere"\n', "scene", "neither a built-in scene"),
        ('job = "dram"\ntrace = 5\n', "trace", "must be a string"),
        ('job = "dram"\n[axes]\ntrace = ["small.trace", 3]\n', "axes.trace", "point 1"),
        ("job = 3\n", "job", "unknown job"),
        ('scene = "cornell"\npreset = "fastest"\n', "preset", "unknown preset"),
        ('scene = "cornell"\nmode = "exact"\n', "mode", "'fast' or 'detailed'"),
        ("[axes]\nsimd_width = [8]\n", "scene", "required"),
    ],
)
def test_bad_sweep_files_name_the_file_and_key(
    tmp_path: Path, body: str, field: str, reason: str
) -> None:
    path = write_sweep(tmp_path, body)
    with pytest.raises(BadInputError) as caught:
        resolve_points(load_sweep(path))
    assert caught.value.source == str(path.resolve())
    assert caught.value.field == field
    assert reason in caught.value.reason
    assert not (tmp_path / "out").exists()


def test_a_bad_point_stops_the_sweep_before_anything_runs(tmp_path: Path) -> None:
    body = DRAM_GRID.replace("[1, 2]", "[1, 2, 5]")
    runner = InProcessRunner()
    with pytest.raises(BadInputError):
        run_sweep(load_sweep(write_sweep(tmp_path, body)), tmp_path / "out", runner)
    assert runner.ran == [] and not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------ hashing
def test_hash_covers_config_workload_and_code(tmp_path: Path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    first = [item.hash for item in resolve_points(sweep)]
    assert first == [item.hash for item in resolve_points(sweep)]  # stable
    assert len(set(first)) == 6  # distinct configs, distinct keys
    record = resolve_points(sweep)[0].task.record
    identity = record["identity"]
    assert first[0] == point_hash("dram", identity["config"], identity["workload"],
                                  identity["code"])  # fmt: skip
    changed_code = {**identity["code"], "source_sha256": "0" * 64}
    assert point_hash("dram", identity["config"], identity["workload"], changed_code) != first[0]
    # the trace's bytes are the workload's identity
    with open(tmp_path / "small.trace", "a") as handle:
        handle.write("0xA0100 READ 300\n")
    assert [item.hash for item in resolve_points(load_sweep(tmp_path / "sweep.toml"))] != first


def test_equal_configs_share_one_result(tmp_path: Path) -> None:
    body = 'job = "dram"\ntrace = "small.trace"\n[[point]]\n"dram.CL" = 11\n[[point]]\nCL = 11\n'
    sweep = load_sweep(write_sweep(tmp_path, body))
    planned = resolve_points(sweep)
    assert planned[0].hash == planned[1].hash
    runner = InProcessRunner()
    report = run_sweep(sweep, tmp_path / "out", runner)
    assert (report.points, report.configs, report.computed) == (2, 1, 1)
    assert [row["status"] for row in read_index(tmp_path / "out")] == ["ok", "ok"]


def test_code_version_hashes_the_package_sources() -> None:
    version = provenance.code_version()
    assert version["version"] == streamray_des.__version__
    assert len(version["source_sha256"]) == 64


# ------------------------------------------------------------------------------ results
def test_results_equal_streamray_dram_json(tmp_path: Path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    out = tmp_path / "out"
    report = run_sweep(sweep, out, InProcessRunner())
    assert (report.configs, report.computed, report.reused, report.failed) == (6, 6, 0, 0)
    rows = read_index(out)
    assert [(r["dram.CL"], r["dram.channels"]) for r in rows] == [
        (str(cl), str(ch)) for cl in (9, 11, 13) for ch in (1, 2)
    ]
    for row in rows:
        expected_json = tmp_path / f"dram_{row['hash']}.json"
        status = main(["dram", str(tmp_path / "small.trace"), "--set", f"CL={row['dram.CL']}",
                       "--set", f"channels={row['dram.channels']}", "--json",
                       str(expected_json)])  # fmt: skip
        assert status == 0
        expected = json.loads(expected_json.read_text())
        record = json.loads((out / f"{row['hash']}.json").read_text())
        assert record["status"] == "ok" and record["hash"] == row["hash"]
        expected["config_name"] = record["result"]["config_name"]
        expected["trace"] = record["result"]["trace"]
        assert record["result"] == expected
        assert record["point"] == {"dram.CL": int(row["dram.CL"]),
                                   "dram.channels": int(row["dram.channels"])}  # fmt: skip
        assert float(row["average_read_latency_cycles"]) == expected["average_read_latency_cycles"]
        assert int(row["cycles"]) == expected["cycles"]
    manifest = json.loads((out / "sweep.json").read_text())
    assert manifest["points"] == 6 and manifest["job"] == "dram"


def test_rerun_reuses_every_stored_point(tmp_path: Path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    out = tmp_path / "out"
    run_sweep(sweep, out, InProcessRunner())
    before = {p.name: p.read_bytes() for p in out.glob("*.json")}
    again = InProcessRunner()
    report = run_sweep(sweep, out, again)
    assert again.ran == [] and (report.reused, report.computed) == (6, 0)
    assert {p.name: p.read_bytes() for p in out.glob("*.json") if p.name != "sweep.json"} == {
        k: v for k, v in before.items() if k != "sweep.json"
    }
    # growing an axis computes only the new points
    bigger = load_sweep(write_sweep(tmp_path, DRAM_GRID.replace("[9, 11, 13]", "[9, 11, 13, 15]")))
    third = InProcessRunner()
    report = run_sweep(bigger, out, third)
    assert (report.reused, report.computed, len(third.ran)) == (6, 2, 2)
    assert len(read_index(out)) == 8


def failing_dram(task: PointTask) -> dict[str, Any]:
    """The DRAM job, failing for CL = 11 (a point that raises)."""
    if task.config.CL == 11:
        raise RuntimeError("model fault at CL=11")
    return sweep_module.run_dram(task)


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(JOBS, "dram", dataclasses.replace(JOBS["dram"], run=failing_dram))
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    out = tmp_path / "out"
    report = run_sweep(sweep, out, InProcessRunner())
    assert (report.computed, report.failed) == (4, 2)
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed", "ok", "ok"]
    assert all("RuntimeError: model fault at CL=11" in r["error"] for r in rows[2:4])
    assert all(r["error"] == "" for r in rows if r["status"] == "ok")
    failed = json.loads((out / f"{rows[2]['hash']}.failed.json").read_text())
    assert "Traceback" in failed["traceback"]
    # the next run retries only the failed points (fixed now) and clears the failure files
    monkeypatch.setitem(JOBS, "dram", dataclasses.replace(JOBS["dram"], run=sweep_module.run_dram))
    fixed = load_sweep(tmp_path / "sweep.toml")
    runner = InProcessRunner()
    report = run_sweep(fixed, out, runner)
    assert sorted(runner.ran) == sorted([rows[2]["hash"], rows[3]["hash"]])
    assert (report.reused, report.computed, report.failed) == (4, 2, 0)
    assert [r["status"] for r in read_index(out)] == ["ok"] * 6
    assert not list(out.glob("*.failed.json"))


class InterruptingRunner(InProcessRunner):
    """Stops (as Ctrl-C would) after `limit` points."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit

    def run(self, tasks: Sequence[PointTask]) -> Iterator[dict[str, Any]]:
        for record in super().run(tasks):
            yield record
            if len(self.ran) == self.limit:
                raise KeyboardInterrupt


def test_an_interrupted_sweep_leaves_a_consistent_index_and_resumes(tmp_path: Path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    out = tmp_path / "out"
    first = InterruptingRunner(limit=2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, first)
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok", "ok", "pending", "pending", "pending", "pending"]
    second = InProcessRunner()
    run_sweep(sweep, out, second)
    assert sorted(first.ran + second.ran) == sorted(r["hash"] for r in rows)  # each once
    assert [r["status"] for r in read_index(out)] == ["ok"] * 6


def test_write_atomic_keeps_the_old_file_when_writing_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "a.json"
    write_atomic(target, "old\n")
    assert target.read_text() == "old\n"

    def broken_fsync(fd: int) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", broken_fsync)
    with pytest.raises(OSError):
        write_atomic(target, "new\n")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]  # no temporary file left


def test_store_ignores_damaged_files_and_stale_temporaries(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    (tmp_path / "0123456789abcdef.json").write_text('{"hash": "0123')  # torn by hand
    stale = tmp_path / ".tmp-0123456789abcdef.json.x"
    stale.write_text("partial")
    old = time.time() - STALE_TEMP_S - 1
    os.utime(stale, (old, old))  # a killed run's leftover
    (tmp_path / ".tmp-fedcba9876543210.json.y").write_text("being written")  # another sweep's
    store.prepare()
    assert store.load("0123456789abcdef") is None
    assert [p.name for p in tmp_path.glob(".tmp-*")] == [".tmp-fedcba9876543210.json.y"]


def test_store_refuses_a_directory_where_a_result_belongs(tmp_path: Path) -> None:
    (tmp_path / "0123456789abcdef.json").mkdir()
    with pytest.raises(BadInputError, match="is a directory where a stored result belongs"):
        ResultStore(tmp_path).load("0123456789abcdef")


def test_store_writes_strict_json(tmp_path: Path) -> None:
    store = ResultStore(tmp_path)
    store.save({"hash": "0123456789abcdef", "status": "ok", "result": {"x": math.nan}})
    text = (tmp_path / "0123456789abcdef.json").read_text()
    assert "NaN" not in text and json.loads(text)["result"]["x"] is None


# --------------------------------------------------------------------------------- dask
def test_dask_runner_on_an_in_process_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    local = tmp_path / "local"
    run_sweep(sweep, local, InProcessRunner())
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        runner = sweep_module.DaskRunner(cluster.scheduler_address)
        report = run_sweep(sweep, tmp_path / "dask", runner)
    assert (report.computed, report.failed) == (6, 0)
    for ours, theirs in zip(read_index(local), read_index(tmp_path / "dask"), strict=True):
        ours.pop("seconds"), theirs.pop("seconds")
        assert ours == theirs


def test_dask_runner_reports_an_unreachable_scheduler_as_bad_input() -> None:
    pytest.importorskip("distributed")
    with pytest.raises(BadInputError) as caught:
        sweep_module.DaskRunner("tcp://127.0.0.1:1", connect_timeout_s=0.5)
    assert caught.value.source == "--scheduler" and "cannot connect" in caught.value.reason


@pytest.mark.slow
def test_simulate_job_equals_streamray_simulate_json(tmp_path: Path) -> None:
    body = """
scene = "cornell"
width = 16
height = 16
spp = 1
set = ["stream_size=16x16"]
[axes]
simd_width = [8, 16]
"""
    sweep = load_sweep(write_sweep(tmp_path, body, trace=False))
    out = tmp_path / "out"
    report = run_sweep(sweep, out, InProcessRunner())
    assert (report.computed, report.failed) == (2, 0)
    row = read_index(out)[0]
    expected_path = tmp_path / "simulate.json"
    status = main(["simulate", "cornell", "--width", "16", "--height", "16", "--spp", "1",
                   "--set", "stream_size=16x16", "--set", "simd_width=8",
                   "--json", str(expected_path)])  # fmt: skip
    assert status == 0
    expected = json.loads(expected_path.read_text())
    record = json.loads((out / f"{row['hash']}.json").read_text())
    assert record["result"] == expected
    assert int(row["cycles"]) == expected["cycles"] and float(row["fps"]) == expected["fps"]


def test_progress_reports_configs_done_out_of_total(tmp_path: Path) -> None:
    sweep = load_sweep(write_sweep(tmp_path, DRAM_GRID))
    out = tmp_path / "out"
    first = InterruptingRunner(limit=4)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(sweep, out, first)
    starts: list[tuple[int, int]] = []
    done: list[str] = []
    run_sweep(sweep, out, InProcessRunner(), started=lambda total, reused: starts.append(
        (total, reused)), progress=lambda record: done.append(record["hash"]))  # fmt: skip
    assert starts == [(6, 4)]
    assert sorted(done + first.ran) == sorted(item.hash for item in resolve_points(sweep))


def test_workload_directory_identity_and_stream_size_check(tmp_path: Path) -> None:
    (tmp_path / "wl").mkdir()
    manifest = tmp_path / "wl" / "manifest.json"
    manifest.write_text(json.dumps({"settings": {"stream_size": "16x16"}}))
    path = write_sweep(tmp_path, 'workload = "wl"\n[axes]\nsimd_width = [8]\n', trace=False)
    with pytest.raises(BadInputError) as caught:
        resolve_points(load_sweep(path))
    assert "recorded with 16x16 streams" in caught.value.reason
    path.write_text('workload = "wl"\nset = ["stream_size=16x16"]\n[axes]\nsimd_width = [8]\n')
    first = resolve_points(load_sweep(path))[0]
    assert first.task.options["workload"] == str(tmp_path / "wl")
    manifest.write_text(json.dumps({"settings": {"stream_size": "16x16"}, "seed": 1}))
    assert resolve_points(load_sweep(path))[0].hash != first.hash


@pytest.mark.slow
def test_dask_runner_on_worker_processes_survives_a_dying_worker(tmp_path: Path) -> None:
    """Simulate points on a cluster of worker processes (every task and result pickled
    across processes); one worker is killed (SIGKILL) while the sweep runs: its nanny starts
    another, the scheduler runs the lost work again, and every point's result is the one an
    in-process run gives."""
    import signal
    import threading

    distributed = pytest.importorskip("distributed")
    body = """
scene = "cornell"
width = 8
height = 8
spp = 1
set = ["stream_size=8x8", "cores=1"]
[axes]
simd_width = [8, 12, 16]
"""
    sweep = load_sweep(write_sweep(tmp_path, body, trace=False))
    local = tmp_path / "local"
    assert run_sweep(sweep, local, InProcessRunner()).failed == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:  # fmt: skip
        runner = sweep_module.DaskRunner(cluster.scheduler_address)
        pids = runner._client.run(os.getpid)
        doomed = sorted(pids.values())[0]
        killed: list[int] = []

        def kill() -> None:
            os.kill(doomed, signal.SIGKILL)
            killed.append(doomed)

        killer = threading.Timer(1.0, kill)
        killer.start()
        try:
            report = run_sweep(sweep, tmp_path / "dask", runner)
        finally:
            killer.cancel()
        killer.join()
    assert killed == [doomed]  # the worker died while the sweep ran
    assert (report.computed, report.failed) == (3, 0)
    workers = set()
    for ours, theirs in zip(read_index(local), read_index(tmp_path / "dask"), strict=True):
        record = json.loads((tmp_path / "dask" / f"{theirs['hash']}.json").read_text())
        workers.add(record["worker"].rpartition(":")[2])
        ours.pop("seconds"), theirs.pop("seconds")
        assert ours == theirs
    assert str(doomed) not in workers or len(workers) > 1
    assert str(os.getpid()) not in workers  # computed in the worker processes
