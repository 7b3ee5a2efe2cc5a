"""`streamray sweep`: exit codes, a killed sweep resumes computing each config exactly once,
SIGTERM, and `--scheduler` on an in-process Dask cluster."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from streamray_des.cli import main

TRACE = Path(__file__).parent / "components" / "data" / "dram_small.trace"

GRID = """
job = "dram"
trace = "small.trace"
[axes]
dram.CL = [9, 10, 11, 12]
dram.channels = [1, 2]
"""

#: The DRAM job wrapped to count its invocations (a marker file per call) and, with
#: SWEEP_KILL_AFTER=N, to SIGKILL the sweep process when asked for an (N+1)th point.
COUNTING_JOB = """
import os, signal, time, uuid
from pathlib import Path

from streamray_des.cli import sweep_engine as sweep


def run(task):
    markers = Path(os.environ["SWEEP_MARKERS"])
    limit = int(os.environ.get("SWEEP_KILL_AFTER", "0"))
    if limit and len(list(markers.iterdir())) >= limit:
        os.kill(int(os.environ["SWEEP_PARENT"]), signal.SIGKILL)
        os._exit(1)
    time.sleep(float(os.environ.get("SWEEP_SLEEP", "0")))
    result = sweep.run_dram(task)
    (markers / f"{task.hash}.{uuid.uuid4().hex}").touch()
    return result
"""

#: Runs the CLI with the counting job, the code version pinned (so that edits elsewhere in a
#: working tree cannot change the hashes between the two runs of a test).
DRIVER = """
import dataclasses, os, sys

import counting_job
from streamray_des.analysis import provenance
from streamray_des.cli import sweep_engine as sweep
from streamray_des.cli import main

if __name__ == "__main__":
    os.environ["SWEEP_PARENT"] = str(os.getpid())
    provenance._source_digest = lambda: "pinned-for-the-test"
    sweep.JOBS["dram"] = dataclasses.replace(sweep.JOBS["dram"], run=counting_job.run)
    sys.exit(main(sys.argv[1:]))
"""


def setup_sweep(directory: Path, body: str = GRID) -> Path:
    shutil.copy(TRACE, directory / "small.trace")
    (directory / "sweep.toml").write_text(body)
    return directory / "sweep.toml"


def read_index(out: Path) -> list[dict[str, str]]:
    with open(out / "index.csv", newline="") as handle:
        return list(csv.DictReader(handle))


def stored(out: Path) -> dict[str, bytes]:
    return {p.stem: p.read_bytes() for p in out.glob("*.json") if len(p.stem) == 16}


def markers_per_hash(markers: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for marker in markers.iterdir():
        counts[marker.name.split(".")[0]] = counts.get(marker.name.split(".")[0], 0) + 1
    return counts


def driver(tmp_path: Path, **env: str) -> tuple[list[str], dict[str, str]]:
    (tmp_path / "counting_job.py").write_text(COUNTING_JOB)
    (tmp_path / "driver.py").write_text(DRIVER)
    (tmp_path / "markers").mkdir(exist_ok=True)
    environment = {**os.environ, "PYTHONPATH": str(tmp_path),
                   "SWEEP_MARKERS": str(tmp_path / "markers"), **env}  # fmt: skip
    return [sys.executable, str(tmp_path / "driver.py")], environment


def test_bad_sweep_file_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = setup_sweep(tmp_path, GRID.replace("dram.CL", "dram.tCL"))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sweep.toml: axes.dram.tCL: point 0" in err[0]
    assert "unknown parameter" in err[0]
    assert not (tmp_path / "out").exists()
    assert main(["sweep", str(tmp_path / "none.toml"), "--out", str(tmp_path / "out")]) == 2


def test_failing_point_exits_1_and_the_rest_finish(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    setup_sweep(tmp_path)
    (tmp_path / "broken.trace").write_text("0xA0000 READ 0\nnot a request\n")
    path = tmp_path / "sweep.toml"
    path.write_text('job = "dram"\n[axes]\ntrace = ["small.trace", "broken.trace"]\n'
                    "dram.CL = [9, 11]\n")  # fmt: skip
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2"]) == 1
    captured = capsys.readouterr()
    assert "4 points, 4 configs" in captured.out and "2 failed" in captured.out
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok", "ok", "failed", "failed"]
    assert all("broken.trace" in r["error"] for r in rows[2:])
    assert len(stored(out)) == 2 and len(list(out.glob("*.failed.json"))) == 2


def test_dry_run_lists_points_and_runs_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = setup_sweep(tmp_path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 8 and all("to run" in line for line in lines)
    assert "dram.CL=9, dram.channels=1" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_killed_sweep_resumes_computing_each_config_exactly_once(tmp_path: Path) -> None:
    path = setup_sweep(tmp_path)
    out = tmp_path / "out"
    command, env = driver(tmp_path, SWEEP_KILL_AFTER="3")
    argv = [*command, "sweep", str(path), "--out", str(out), "--workers", "1"]
    killed = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL
    first = stored(out)
    assert len(first) == 3
    assert len(read_index(out)) == 8  # written when the run started: every point listed
    env.pop("SWEEP_KILL_AFTER")
    resumed = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert "5 computed, 3 already stored, 0 failed" in resumed.stdout
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok"] * 8
    assert markers_per_hash(tmp_path / "markers") == {r["hash"]: 1 for r in rows}
    final = stored(out)
    assert all(final[digest] == content for digest, content in first.items())
    assert not list(out.glob(".tmp-*"))


@pytest.mark.slow
def test_sigterm_stops_the_sweep_and_a_rerun_keeps_what_was_finished(tmp_path: Path) -> None:
    path = setup_sweep(tmp_path)
    out = tmp_path / "out"
    command, env = driver(tmp_path, SWEEP_SLEEP="0.4")
    argv = [*command, "sweep", str(path), "--out", str(out), "--workers", "2"]
    process = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while len(stored(out)) < 2 and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130, err
    first = stored(out)
    assert 2 <= len(first) < 8
    rows = read_index(out)  # written on the way out: finished points ok, the others pending
    assert {r["hash"] for r in rows if r["status"] == "ok"} == set(first)
    assert all(r["status"] == "pending" for r in rows if r["hash"] not in first)
    env["SWEEP_SLEEP"] = "0"
    resumed = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok"] * 8
    counts = markers_per_hash(tmp_path / "markers")
    assert all(counts[digest] == 1 for digest in first)  # finished configs were not redone
    assert all(counts.get(r["hash"], 0) >= 1 for r in rows)
    final = stored(out)
    assert all(final[digest] == content for digest, content in first.items())


def test_scheduler_runs_on_an_in_process_dask_cluster(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    distributed = pytest.importorskip("distributed")
    path = setup_sweep(tmp_path)
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        status = main(["sweep", str(path), "--out", str(out),
                       "--scheduler", cluster.scheduler_address])  # fmt: skip
    assert status == 0
    assert "8 computed, 0 already stored, 0 failed" in capsys.readouterr().out
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok"] * 8
    for row in rows:
        record = json.loads((out / f"{row['hash']}.json").read_text())
        assert record["result"]["config"]["CL"] == int(row["dram.CL"])
        assert record["result"]["config"]["channels"] == int(row["dram.channels"])
    # the store is the same whichever runner filled it: local processes find nothing to do
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1"]) == 0
    assert "0 computed, 8 already stored" in capsys.readouterr().out


def test_stream_sizes_and_words_as_axis_values(tmp_path: Path) -> None:
    """Axis values that are strings (`stream_size`, `interconnect`) validate through the
    architecture config, without running the (slow) simulation."""
    body = textwrap.dedent("""
        scene = "cornell"
        width = 16
        height = 16
        [axes]
        stream_size = ["16x16", "32x32"]
        interconnect = ["neighbours", "full", "simple"]
    """)
    (tmp_path / "sim.toml").write_text(body)
    assert main(["sweep", str(tmp_path / "sim.toml"), "--out", str(tmp_path / "o"),
                 "--dry-run"]) == 0  # fmt: skip
    (tmp_path / "sim.toml").write_text(body.replace('"simple"', '"ring"'))
    assert main(["sweep", str(tmp_path / "sim.toml"), "--out", str(tmp_path / "o")]) == 2
