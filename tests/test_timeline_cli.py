"""`streamray timeline`: every output written from a tiny detailed run; bad input exits 2."""

from __future__ import annotations

import json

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
