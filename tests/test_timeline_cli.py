"""`streamray timeline`: every output written from a tiny detailed run; bad input exits 2."""

from __future__ import annotations

import json
from typing import Any

import pytest

from streamray_des.cli import build_parser, main

#: One 8x8 cornell stream on one core with 8 lanes: a detailed run of a few seconds.
TINY = [
    "cornell",
    "--width",
    "8",
    "--height",
    "8",
    "--set",
    "stream_size=8x8",
    "--set",
    "cores=1",
    "--set",
    "simd_width=8",
    "--set",
    "banks=8",
]


@pytest.mark.parametrize("window", ["20:10", "a:b", "5", "-3:9"])
def test_bad_window_exits_2_with_one_line(window, tmp_path, capsys):
    status = main(["timeline", *TINY, "--out", str(tmp_path / "g.png"), f"--window={window}"])
    assert status == 2
    err = capsys.readouterr().err.strip()
    assert "--window" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "g.png").exists()


def test_bad_streams_exits_2(tmp_path, capsys):
    status = main(["timeline", *TINY, "--out", str(tmp_path / "g.png"), "--streams", "0"])
    assert status == 2
    assert "--streams" in capsys.readouterr().err


def test_help_says_how_to_open_each_output(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["timeline", "--help"])
    text = capsys.readouterr().out
    assert "gtkwave t.vcd" in text and "ui.perfetto.dev" in text and "--window" in text


@pytest.mark.slow
def test_timeline_writes_every_output(tmp_path, capsys):
    out = tmp_path / "plots" / "g.png"
    stalls, vcd, trace = tmp_path / "s.png", tmp_path / "t.vcd", tmp_path / "t.json"
    status = main(
        [
            "timeline",
            *TINY,
            "--out",
            str(out),
            "--stalls",
            str(stalls),
            "--vcd",
            str(vcd),
            "--perfetto",
            str(trace),
            "--window",
            "1000:3000",
            "--blocks",
            "filter_engine.*",
            "--blocks",
            "kernel_control",
        ]
    )
    assert status == 0
    for png in (out, stalls):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = vcd.read_text()
    assert "$timescale 1 ns $end" in text and "#2000" in text
    events = json.loads(trace.read_text())["traceEvents"]
    slices = [e for e in events if e["ph"] == "X"]
    assert slices and all(1000 <= e["args"]["start_cycle"] < 3000 for e in slices)
    assert all(e["args"]["end_cycle"] <= 3000 for e in slices)
    assert any(e["ph"] == "C" for e in events)  # the busy-lane counter tracks
    threads = {e["args"]["name"] for e in events if e["name"] == "thread_name"}
    assert threads == {"kernel_control", *(f"filter_engine.lane{q}" for q in range(8))}
    captured = capsys.readouterr().out
    assert "cornell: stopped at cycle 3,000, the window's end" in captured
    assert "cycles [1,000, 3,000)" in captured and str(vcd) in captured
    # a window past the end of the run is bad input
    status = main(["timeline", *TINY, "--out", str(tmp_path / "x.png"), "--window", "10000000:"])
    assert status == 2
    assert not (tmp_path / "x.png").exists()


def test_a_vcd_alone_needs_no_png_and_the_run_stops_after_the_window(tmp_path, capsys):
    vcd = tmp_path / "t.vcd"
    assert main(["timeline", *TINY, "--vcd", str(vcd), "--window", "200:700"]) == 0
    text = capsys.readouterr().out
    assert "stopped at cycle 700, the window's end" in text and str(vcd) in text
    assert "#1400" in vcd.read_text()  # cycle 700 at 2 ticks per cycle: the window's end
    assert list(tmp_path.iterdir()) == [vcd]


@pytest.mark.parametrize(
    ("extra", "message"),
    [([], "give at least one of --out"), (["--out", "g.jpg"], "--out: must end in .png")],
)
def test_outputs_are_checked_before_simulating(extra, message, tmp_path, capsys, monkeypatch):
    import streamray_des.machine.system as system

    def no_run(*args, **kwargs):
        raise AssertionError("simulated before checking the outputs")

    monkeypatch.setattr(system, "run_detailed", no_run)
    monkeypatch.chdir(tmp_path)
    assert main(["timeline", *TINY, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


# =============================================================================== read back
def vcd_changes(path: Any) -> tuple[str, dict[str, list[tuple[int, Any]]]]:
    """(timescale, {dotted variable name: [(time, value), ...]}) read back with pyvcd."""
    from vcd.reader import TokenKind, tokenize

    scopes: list[str] = []
    names: dict[str, str] = {}
    changes: dict[str, list[tuple[int, Any]]] = {}
    timescale, now = "", 0
    with open(path, "rb") as handle:
        for token in tokenize(handle):
            if token.kind is TokenKind.TIMESCALE:
                magnitude, unit = token.timescale.magnitude, token.timescale.unit
                timescale = f"{getattr(magnitude, 'value', magnitude)} {unit.value}"
            elif token.kind is TokenKind.SCOPE:
                scopes.append(token.scope.ident)
            elif token.kind is TokenKind.UPSCOPE:
                scopes.pop()
            elif token.kind is TokenKind.VAR:
                names[token.var.id_code] = ".".join([*scopes, token.var.reference])
            elif token.kind is TokenKind.CHANGE_TIME:
                now = token.time_change
            elif token.kind in (TokenKind.CHANGE_VECTOR, TokenKind.CHANGE_SCALAR):
                change = token.data
                changes.setdefault(names[change.id_code], []).append((now, change.value))
    return timescale, changes


def state_changes(rows: Any, codes: dict[str, int]) -> list[tuple[int, Any]]:
    """A block's intervals as the changes of its state signal (x in gaps, merged repeats)."""
    changes: list[tuple[int, Any]] = []
    last_end = None
    for start, end, state in zip(rows.start, rows["end"], rows.state, strict=True):
        if last_end is not None and last_end < start:
            changes.append((int(last_end), "x"))
        changes.append((int(start), codes[state]))
        last_end = end
    merged = [c for i, c in enumerate(changes) if i == 0 or c[1] != changes[i - 1][1]]
    return merged


@pytest.mark.slow
def test_a_multicore_timeline_reads_back(tmp_path):
    """Two cores, two streams: the VCD read back with pyvcd gives every traced block's states
    as the run's intervals; every Perfetto event follows the trace-event format."""
    from streamray_des.analysis.timeline import STATE_CODES
    from streamray_des.machine.config import load_config
    from streamray_des.machine.replay import stream_job, traced_workload
    from streamray_des.machine.system import run_detailed

    vcd, trace = tmp_path / "t.vcd", tmp_path / "t.json"
    two = [*TINY, "--spp", "2", "--streams", "2", "--set", "cores=2"]
    assert main(["timeline", *two, "--out", str(tmp_path / "g.png"), "--vcd", str(vcd),
                 "--perfetto", str(trace), "--blocks", "core*.kernel_control",
                 "--blocks", "core*.stream_control"]) == 0  # fmt: skip
    # the same run here: the intervals the outputs must show
    arch = load_config(overrides=["stream_size=8x8", "cores=2", "simd_width=8", "banks=8"])
    source = traced_workload("cornell", (8, 8), width=8, height=8, spp=2, simd_width=8)
    jobs, base = [], 0
    for steps in source.streams:
        jobs.append(stream_job(steps, source.address_map, base))
        base += len(jobs[-1].steps)
    intervals = run_detailed(arch, jobs, trace=True).intervals
    assert intervals is not None
    blocks = [f"core{c}.{b}" for c in (0, 1) for b in ("kernel_control", "stream_control")]

    timescale, changes = vcd_changes(vcd)
    assert timescale == "1 ns"  # 500 MHz: 2 ns a cycle, 2 ticks
    states = {name for name in changes if name.endswith(".state")}
    assert states == {f"streamray.{block}.state" for block in blocks}
    # the links' queue depths: integers, never negative
    depths = [name for name in changes if name.startswith("streamray.link.")]
    assert depths and all(
        isinstance(v, int) and v >= 0 for name in depths for _t, v in changes[name]
    )
    for block in blocks:
        got = [(tick // 2, value) for tick, value in changes[f"streamray.{block}.state"]]
        got = [c for i, c in enumerate(got) if i == 0 or c[1] != got[i - 1][1]]
        rows = intervals[intervals.block == block].sort_values("start")
        expected = state_changes(rows, STATE_CODES)
        assert got[0] == (0, "x") or got[0] == expected[0]
        assert [c for c in got if c != (0, "x")][: len(expected)] == expected, block

    document = json.loads(trace.read_text())
    events = document["traceEvents"]
    assert document["displayTimeUnit"] == "ns" and document["otherData"]["clock_mhz"] == 500.0
    metadata = [e for e in events if e["ph"] == "M"]
    slices = [e for e in events if e["ph"] == "X"]
    assert {e["ph"] for e in events} <= {"M", "X", "C"} and slices
    for event in metadata:
        assert set(event) == {"ph", "name", "pid", "tid", "args"}
        assert event["name"] in {"process_name", "process_sort_index", "thread_name",
                                 "thread_sort_index"}  # fmt: skip
        key = "name" if event["name"].endswith("_name") else "sort_index"
        assert set(event["args"]) == {key}
    processes = {e["pid"]: e["args"]["name"] for e in metadata if e["name"] == "process_name"}
    threads = {(e["pid"], e["tid"]): e["args"]["name"] for e in metadata
               if e["name"] == "thread_name"}  # fmt: skip
    assert processes == {1: "cornell", 2: "core0", 3: "core1"}  # pid 1: shared blocks
    assert sorted(threads.values()) == ["kernel_control"] * 2 + ["stream_control"] * 2
    for event in slices:
        assert {"name", "cat", "ph", "ts", "dur", "pid", "tid", "args"} <= set(event)
        assert isinstance(event["pid"], int) and isinstance(event["tid"], int)
        assert (event["pid"], event["tid"]) in threads
        assert event["cat"] in {"busy", "stall", "idle"} and event["name"] in STATE_CODES
        first, last = event["args"]["start_cycle"], event["args"]["end_cycle"]
        assert event["ts"] == pytest.approx(first / 500) and event["dur"] >= 0
        assert event["dur"] == pytest.approx((last - first) / 500)
    # every traced interval but idle ones is a slice, in its core's process
    shown = intervals[intervals.block.isin(blocks) & (intervals.state != "idle")]
    assert len(slices) == len(shown)
    for event in slices:
        core = processes[event["pid"]]
        assert threads[(event["pid"], event["tid"])] in {"kernel_control", "stream_control"}
        assert core in {"core0", "core1"}
    for event in (e for e in events if e["ph"] == "C"):
        assert isinstance(event["ts"], float | int) and event["pid"] in processes
        assert all(isinstance(v, float | int) for v in event["args"].values())
