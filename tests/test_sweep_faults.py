"""Sweeps that never compute twice (issue 23, class 8): workers end when their submitter is
killed, and two sweeps into one results directory compute each config once."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest

from streamray_des.cli.worker_guard import is_alive, process_identity
from tests.test_sweep_cli import driver, markers_per_hash, read_index, setup_sweep, stored

#: The counting job, also recording each worker's pid (so the test can see it end).
PID_FILE_JOB = """
import os
from pathlib import Path

import counting_job as base


def run(task):
    (Path(os.environ["SWEEP_PIDS"]) / str(os.getpid())).touch()
    return base.run(task)
"""


def test_a_dead_or_zombie_process_is_not_alive() -> None:
    child = subprocess.Popen(["sleep", "30"])
    identity = process_identity(child.pid)
    assert is_alive(identity)
    child.kill()
    time.sleep(0.2)  # not yet reaped: a zombie
    assert not is_alive(identity)
    child.wait()
    assert not is_alive(identity)


@pytest.mark.slow
def test_workers_end_when_the_submitter_is_killed(tmp_path: Path) -> None:
    path = setup_sweep(tmp_path)
    out = tmp_path / "out"
    (tmp_path / "pids").mkdir()
    command, env = driver(tmp_path, SWEEP_SLEEP="3", SWEEP_PIDS=str(tmp_path / "pids"))
    (tmp_path / "pid_job.py").write_text(PID_FILE_JOB)
    script = (tmp_path / "driver.py").read_text().replace("counting_job.run", "pid_job.run")
    (tmp_path / "driver.py").write_text("import pid_job\n" + script)
    argv = [*command, "sweep", str(path), "--out", str(out), "--workers", "2"]
    submitter = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while len(list((tmp_path / "pids").iterdir())) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    workers = [int(p.name) for p in (tmp_path / "pids").iterdir()]
    assert len(workers) == 2
    submitter.send_signal(signal.SIGKILL)
    submitter.communicate(timeout=30)
    deadline = time.monotonic() + 5  # the watcher looks once a second
    while any(is_alive(process_identity(pid)) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(is_alive(process_identity(pid)) for pid in workers)
    assert not stored(out)  # killed mid-point (3 s each): nothing finished, nothing stored


@pytest.mark.slow
def test_two_sweeps_into_one_directory_compute_each_config_once(tmp_path: Path) -> None:
    path = setup_sweep(tmp_path)
    out = tmp_path / "out"
    command, env = driver(tmp_path, SWEEP_SLEEP="0.3")
    argv = [*command, "sweep", str(path), "--out", str(out), "--workers", "1"]
    first = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    second = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    for process in (first, second):
        _, err = process.communicate(timeout=180)
        assert process.returncode == 0, err
    rows = read_index(out)
    assert [r["status"] for r in rows] == ["ok"] * 8
    assert markers_per_hash(tmp_path / "markers") == {r["hash"]: 1 for r in rows}
