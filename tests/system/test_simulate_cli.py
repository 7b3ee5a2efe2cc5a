"""`streamray simulate`: JSON contract, summary, Table 7 comparison, bad input -> exit 2."""

from __future__ import annotations

import json

import pytest

from streamray_des.cli import main
from streamray_des.machine.config import load_config
from streamray_des.machine.system import run_machine
from tests.system.conftest import assert_intervals_hold, idle_from_the_log, tiny_jobs

TINY = ["--width", "8", "--height", "8", "--set", "stream_size=8x8", "--set", "cores=1"]
KEYS = {
    "scene",
    "config",
    "mode",
    "streams_simulated",
    "streams_total",
    "cycles",
    "busy_cycles",
    "stall_cycles",
    "utilization",
    "oracle_utilization",
    "op_mix",
    "buffer_hit_rate",
    "energy_pj",
    "power_mw_per_core",
    "fps",
}


def test_json_contract_and_summary(tmp_path, capsys) -> None:
    out = tmp_path / "run.json"
    assert (
        main(["simulate", "cornell", *TINY, "--json", str(out), "--out", str(tmp_path / "t")]) == 0
    )
    data = json.loads(out.read_text())
    assert set(data) >= KEYS
    assert data["scene"] == "cornell" and data["mode"] == "fast"
    assert data["config"]["core"]["stream_size"] == "8x8" and data["config"]["core"]["cores"] == 1
    assert data["config"]["ray_buffer"]["banks"] == 12  # every parameter, after overrides
    assert (
        set(data["utilization"])
        == set(data["oracle_utilization"])
        == {
            "traversal",
            "intersection",
            "shading",
        }
    )
    assert set(data["op_mix"]) == {"load", "store", "compute", "scatter_gather", "partition"}
    assert sum(data["stall_cycles"].values()) == data["cycles"] - data["busy_cycles"]
    # the same frame run here: the same cycles, and the idle its stream control's log shows
    run = run_machine(
        load_config(overrides=["cores=1", "stream_size=8x8"]), tiny_jobs("cornell", 8)
    )
    assert data["cycles"] == run.cycles
    assert data["stall_cycles"]["idle"] == sum(idle_from_the_log(run).values()) > 0
    assert data["streams_simulated"] == data["streams_total"] == 1
    assert "fps_ci95" not in data  # not a sampled estimate
    printed = capsys.readouterr().out
    assert "cycles" in printed and "SIMD utilisation" in printed
    assert (tmp_path / "t" / "stages.csv").is_file() and (tmp_path / "t" / "energy.csv").is_file()


def test_compare_integer_units_prints_table_7(tmp_path, capsys) -> None:
    out = tmp_path / "run.json"
    assert (
        main(["simulate", "cornell", *TINY, "--compare", "integer_units", "--json", str(out)]) == 0
    )
    compare = json.loads(out.read_text())["compare"]
    assert compare["speedup"] == compare["filter_engine_cycles"] / compare["ray_engine_cycles"]
    assert compare["speedup"] > 1  # address arithmetic on the filter engine costs issue slots
    assert "Table 7" in capsys.readouterr().out


def test_two_phase_sampling_traces_more_streams_than_it_simulates(tmp_path) -> None:
    """3 of 6 traced streams (of 8) simulated: each interval holds the figure of the whole
    frame simulated (measured: cycles +5.7% ±26%, energy +5.5% ±25%, utilisations
    within 1%)."""
    frame = ["simulate", "cornell", "--set", "stream_size=8x8", "--set", "cores=1",
             "--width", "16", "--height", "16", "--spp", "2"]  # fmt: skip
    out, whole = tmp_path / "run.json", tmp_path / "whole.json"
    assert main([*frame, "--streams", "3", "--first-phase", "6", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert (data["streams_simulated"], data["streams_traced"], data["streams_total"]) == (3, 6, 8)
    assert data["sampling"]["estimator"].startswith("two-phase: 6 streams traced, 3 of them")
    assert main([*frame, "--json", str(whole)]) == 0
    truth = json.loads(whole.read_text())
    assert truth["streams_simulated"] == 8 and "ci95" not in truth
    assert_intervals_hold(data, truth)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--set", "simd_width=0"], "simd_width: must be >= 1"),
        (["--set", "afu.banks=16"], "afu.banks: is set by ray_buffer.banks"),
        (["--set", "nonsense=1"], "nonsense: unknown parameter"),
        (["--streams", "0"], "--streams: must be >= 1"),
        (["--streams", "2", "--first-phase", "-1"], "--first-phase: must be >= 0"),
        (["--mode", "exact"], "invalid choice"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, message, capsys) -> None:
    assert_exit_2(["simulate", "cornell", *TINY, *argv], message, capsys)


def assert_exit_2(argv, message, capsys) -> None:
    status: object
    try:
        status = main(argv)
    except SystemExit as exit_:
        status = exit_.code
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_workload_errors_exit_2(tmp_path, capsys) -> None:
    assert_exit_2(
        ["simulate", "cornell", "--workload", str(tmp_path)], "not a workload directory", capsys
    )
    bad = tmp_path / "bad.toml"
    bad.write_text("[ray_buffer]\nbuffer_kilobytes = 3\n")
    assert_exit_2(
        ["simulate", "cornell", "--config", str(bad)], "ray_buffer.buffer_kilobytes", capsys
    )


def test_recorded_workload_replays_and_checks_the_stream_size(tmp_path, capsys) -> None:
    directory = tmp_path / "w"
    assert (
        main(
            [
                "workload",
                "cornell",
                "--simd",
                "8",
                "--stream",
                "8x8",
                "--width",
                "8",
                "--height",
                "8",
                "--spp",
                "2",
                "--tiles",
                "all",
                "--out",
                str(directory),
                "--threads",
                "1",
            ]
        )
        == 0
    )
    out = tmp_path / "run.json"
    argv = [
        "simulate",
        "cornell",
        "--workload",
        str(directory),
        "--set",
        "stream_size=8x8",
        "--set",
        "cores=1",
        "--streams",
        "1",
        "--json",
        str(out),
    ]
    assert main(argv) == 0
    data = json.loads(out.read_text())
    assert data["streams_simulated"] == 1 and data["streams_total"] == 2
    capsys.readouterr()
    # no stream size given: the manifest's (8x8) is taken, not the preset's 64x64
    assert main(["simulate", "cornell", "--workload", str(directory), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["config"]["core"]["stream_size"] == "8x8"
    capsys.readouterr()
    assert_exit_2(
        ["simulate", "cornell", "--workload", str(directory), "--set", "stream_size=16x16"],
        "settings.stream_size",
        capsys,
    )
