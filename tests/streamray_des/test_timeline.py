"""Timeline exporters: Gantt rows and clipping, VCD text, Perfetto events, stall bars.

Most tests use a hand-made intervals frame whose content is known exactly; the last ones
run a real traced simulation (DRAM driven by a source, and a tiny whole machine).
"""

from __future__ import annotations

import io
import json
import re
from fractions import Fraction

import pandas as pd
import pytest

from streamray_des.analysis import timeline as tl
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.clock import Clock
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.testing import Source

#: (block, start, end, state), cycles; lane1 has a gap [7, 11); lane10 is idle throughout.
ROWS = [
    ("filter_engine.lane10", 0, 20, "idle"),
    ("filter_engine.lane1", 3, 7, "busy"),
    ("filter_engine.lane1", 11, 15, "partition"),
    ("dram", 6, 18, "busy"),
    ("stream_control", 0, 10, "busy"),
    ("stream_control", 10, 20, "buffer_swap_wait"),
    ("filter_engine.lane0", 2, 5, "busy"),
    ("filter_engine.lane0", 5, 9, "interconnect_conflict"),
    ("filter_engine.lane0", 9, 20, "idle"),
    ("kernel_control", 0, 4, "idle"),
    ("kernel_control", 4, 12, "busy"),
    ("kernel_control", 12, 20, "kernel_dependency"),
    ("ray_buffer.buf0_bank0", 1, 3, "busy"),
    ("ray_buffer.buf0_bank0", 3, 6, "bank_conflict"),
]
ORDER = [
    "stream_control",
    "kernel_control",
    "ray_buffer.buf0_bank0",
    "filter_engine.lane0",
    "filter_engine.lane1",
    "filter_engine.lane10",
    "dram",
]
CLOCK = Clock(500)  # 2 ns per cycle


@pytest.fixture
def intervals() -> pd.DataFrame:
    return pd.DataFrame(ROWS, columns=["block", "start", "end", "state"])


@pytest.fixture
def levels() -> pd.DataFrame:
    return pd.DataFrame(
        [("dram.queue_depth", 0, 0), ("dram.queue_depth", 5, 2), ("dram.queue_depth", 9, 1)],
        columns=["signal", "cycle", "value"],
    )


# ------------------------------------------------------------------ ordering and windows
def test_blocks_are_ordered_by_core_group_and_number():
    assert tl.ordered_blocks(r[0] for r in ROWS) == ORDER
    names = [
        "dram",
        "core1.stream_control",
        "core0.filter_engine.lane2",
        "core0.afu.agu0",
        "core0.scratchpad.port0",
        "core0.interconnect.mux0",
        "core0.ray_buffer.buf1_bank0",
        "core0.ray_buffer.buf0_bank10",
        "core0.ray_buffer.buf0_bank9",
        "core0.kernel_control",
        "core10.stream_control",
        "core0.stream_control",
    ]
    assert tl.ordered_blocks(names) == [
        "core0.stream_control",
        "core0.kernel_control",
        "core0.afu.agu0",
        "core0.ray_buffer.buf0_bank9",
        "core0.ray_buffer.buf0_bank10",
        "core0.ray_buffer.buf1_bank0",
        "core0.interconnect.mux0",
        "core0.filter_engine.lane2",
        "core0.scratchpad.port0",
        "core1.stream_control",
        "core10.stream_control",
        "dram",
    ]


@pytest.mark.parametrize(
    ("text", "window"),
    [
        ("10:20", tl.Window(10, 20)),
        (":5", tl.Window(0, 5)),
        ("5:", tl.Window(5, None)),
        (None, tl.Window()),
        (":", tl.Window()),
    ],
)
def test_parse_window(text, window):
    assert tl.parse_window(text) == window


@pytest.mark.parametrize("text", ["20:10", "5:5", "a:b", "1:2:3", "-1:5", "12"])
def test_bad_window_is_bad_input(text):
    with pytest.raises(BadInputError, match="--window"):
        tl.parse_window(text)


def test_clipping_cuts_intervals_to_the_window_exactly(intervals):
    clipped = tl.clip_intervals(intervals, tl.Window(4, 12))
    assert sorted(map(tuple, clipped.values.tolist())) == sorted(
        [
            ("filter_engine.lane10", 4, 12, "idle"),
            ("filter_engine.lane1", 4, 7, "busy"),
            ("filter_engine.lane1", 11, 12, "partition"),
            ("dram", 6, 12, "busy"),
            ("stream_control", 4, 10, "busy"),
            ("stream_control", 10, 12, "buffer_swap_wait"),
            ("filter_engine.lane0", 4, 5, "busy"),
            ("filter_engine.lane0", 5, 9, "interconnect_conflict"),
            ("filter_engine.lane0", 9, 12, "idle"),
            ("kernel_control", 4, 12, "busy"),
            ("ray_buffer.buf0_bank0", 4, 6, "bank_conflict"),
        ]
    )
    # an interval ending at the window start or starting at its end is outside [start, end)
    assert tl.clip_intervals(intervals, tl.Window(18, 20))["block"].tolist().count("dram") == 0
    assert tl.Window().resolve(intervals) == (0, 20)
    assert tl.Window(5).resolve(intervals) == (5, 20)


# ------------------------------------------------------------------ Gantt chart
def _bar_cycles(figure) -> dict[tuple[int, str], float]:
    """Total bar length per (row, state) drawn in the Gantt chart, from its polygons."""
    from matplotlib.colors import to_rgba

    state_of = {to_rgba(colour): state for state, colour in tl.STATE_COLOURS.items()}
    totals: dict[tuple[int, str], float] = {}
    for collection in figure.axes[0].collections:
        state = state_of[tuple(collection.get_facecolor()[0])]
        for path in collection.get_paths():
            xs, ys = path.vertices[:, 0], path.vertices[:, 1]
            key = (round(float(ys.mean())), state)
            totals[key] = totals.get(key, 0.0) + float(xs.max() - xs.min())
    return totals


def test_gantt_has_one_row_per_block_in_display_order(intervals, tmp_path):
    figure = tl.plot_gantt(intervals, title="cornell")
    labels = [t.get_text() for t in figure.axes[0].get_yticklabels()]
    assert labels == ORDER
    assert figure.axes[0].get_xlim() == (0, 20)
    title = figure.axes[0].get_title()
    assert "cornell" in title and "cycles [0, 20)" in title
    legend = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert legend[: len(tl.STATES)] == [s.replace("_", " ") for s in tl.STATES]
    path = tl.save_figure(figure, tmp_path / "sub" / "gantt.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_gantt_draws_exactly_the_clipped_intervals(intervals):
    figure = tl.plot_gantt(intervals, window=tl.Window(4, 12))
    assert figure.axes[0].get_xlim() == (4, 12)
    expected: dict[tuple[int, str], float] = {}
    clipped = tl.clip_intervals(intervals, tl.Window(4, 12))
    for block, start, end, state in tl.with_idle_gaps(clipped, 4, 12).values:  # gaps: idle
        key = (ORDER.index(block), state)
        expected[key] = expected.get(key, 0.0) + (end - start)
    assert _bar_cycles(figure) == expected


def test_gantt_can_hide_blocks_idle_throughout(intervals):
    figure = tl.plot_gantt(intervals, hide_idle_blocks=True)
    labels = [t.get_text() for t in figure.axes[0].get_yticklabels()]
    assert labels == [b for b in ORDER if b != "filter_engine.lane10"]
    assert "1 block(s) idle throughout not shown" in figure.axes[0].get_title()
    # in [12, 20) the bank and lane1 (partition ends at 15) ... the bank has nothing at all
    later = tl.plot_gantt(intervals, window=tl.Window(16, 20), hide_idle_blocks=True)
    assert [t.get_text() for t in later.axes[0].get_yticklabels()] == [
        "stream_control",
        "kernel_control",
        "dram",
    ]


# ------------------------------------------------------------------ stall breakdown
def _counters_for(intervals: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for block, group in intervals.groupby("block"):
        for state in tl.STATES:
            cycles = int((group["end"] - group["start"])[group["state"] == state].sum())
            rows.append((f"{block}.{state}_cycles", cycles, "cycles", "test"))
    rows.append(("dram.reads", 5, "accesses", "not a cause counter"))
    return pd.DataFrame(rows, columns=["name", "value", "unit", "description"])


def test_stall_bars_sum_to_the_per_cause_counters(intervals):
    counters = _counters_for(intervals)
    breakdown = tl.stall_breakdown(counters)
    assert list(breakdown.index) == ORDER
    assert list(breakdown.columns) == list(tl.STATES)
    assert breakdown.loc["kernel_control"].to_dict() == {
        **dict.fromkeys(tl.STATES, 0.0),
        "idle": 4.0,
        "busy": 8.0,
        "kernel_dependency": 8.0,
    }
    pd.testing.assert_frame_equal(breakdown, tl.interval_breakdown(intervals))
    figure = tl.plot_stalls(breakdown, title="cornell")
    ax = figure.axes[0]
    labels = [t.get_text() for t in ax.get_yticklabels()]
    assert labels == [b for b in ORDER if b != "filter_engine.lane10"]  # idle only: no bar
    drawn: dict[tuple[str, str], float] = {}
    for container in ax.containers:
        state = container.get_label().replace(" ", "_")
        for row, patch in enumerate(container.patches):
            drawn[(labels[row], state)] = patch.get_width()
    for block in labels:
        for state in tl.STATES:
            expected = 0.0 if state == "idle" else breakdown.loc[block, state]
            assert drawn.get((block, state), 0.0) == expected
    assert "idle not shown" in ax.get_title()


def test_interval_breakdown_over_a_window(intervals):
    table = tl.interval_breakdown(intervals, tl.Window(4, 12))
    assert table.loc["filter_engine.lane0", "interconnect_conflict"] == 4
    assert table.loc["filter_engine.lane0", "idle"] == 3
    assert table.loc["filter_engine.lane1"].sum() == 4  # 3 busy + 1 partition; the gap is not


# ------------------------------------------------------------------ VCD
def _parse_vcd(text: str) -> tuple[dict[str, str], dict[str, tuple[str, int]]]:
    """(header keywords, id -> (full dotted name, size)) from a VCD's declarations."""
    header: dict[str, str] = {}
    for keyword in ("timescale", "comment"):
        match = re.search(rf"\${keyword}\s+(.*?)\s*\$end", text, re.S)
        header[keyword] = match.group(1) if match else ""
    scopes: list[str] = []
    names: dict[str, tuple[str, int]] = {}
    for line in text.split("$enddefinitions $end", 1)[0].splitlines():
        parts = line.split()
        if parts[:1] == ["$scope"]:
            scopes.append(parts[2])
        elif parts[:1] == ["$upscope"]:
            scopes.pop()
        elif parts[:1] == ["$var"]:
            names[parts[3]] = (".".join([*scopes, parts[4]]), int(parts[2]))
    return header, names


def _parse_vcd_pairs(text: str) -> list[tuple[int, str, str]]:
    """Value changes as (time, signal, value), reading 'bVALUE ID' pairs."""
    _header, names = _parse_vcd(text)
    body = text.split("$enddefinitions $end", 1)[1].split()
    out = []
    time = 0
    index = 0
    while index < len(body):
        token = body[index]
        if token.startswith("#"):
            time = int(token[1:])
        elif token[0] in "br":
            out.append((time, names[body[index + 1]][0], token[1:]))
            index += 1
        index += 1
    return out


def test_vcd_declares_a_state_per_block_and_changes_at_the_right_times(intervals, levels):
    buffer = io.StringIO()
    tl.write_vcd(buffer, intervals, CLOCK, levels=levels)
    text = buffer.getvalue()
    header, names = _parse_vcd(text)
    assert header["timescale"] == "1 ns"
    assert "0 idle, 1 busy, 2 bank_conflict" in header["comment"]
    assert "one core cycle = 2 ns" in header["comment"]
    declared = {name: size for name, size in names.values()}
    assert declared == {
        **{f"streamray.{block}.state": 4 for block in ORDER},
        "streamray.dram.queue_depth": 32,
    }
    changes = _parse_vcd_pairs(text)
    lane1 = [(t, v) for t, name, v in changes if name == "streamray.filter_engine.lane1.state"]
    # initial x at 0, busy (1) at cycle 3 = 6 ns, x in the gap at 14 ns, partition (6) at
    # 22 ns, x after the last interval at 30 ns
    assert lane1 == [(0, "x"), (6, "1"), (14, "x"), (22, "110"), (30, "x")]
    kernel = [(t, v) for t, name, v in changes if name == "streamray.kernel_control.state"]
    assert kernel == [(0, "0"), (8, "1"), (24, "101")]
    depth = [(t, v) for t, name, v in changes if name == "streamray.dram.queue_depth"]
    assert depth == [(0, "0"), (10, "10"), (18, "1")]
    assert text.rstrip().endswith("#40")  # the window's end, 20 cycles
    # pyvcd's own reader (an independent parser) reads the same changes back
    from vcd.reader import TokenKind, tokenize

    ids = {}
    read_back = []
    time = None
    for token in tokenize(io.BytesIO(text.encode())):
        if token.kind is TokenKind.VAR:
            ids[token.var.id_code] = token.var.reference
        elif token.kind is TokenKind.CHANGE_TIME:
            time = token.time_change
        elif token.kind is TokenKind.CHANGE_VECTOR:
            read_back.append((time, token.vector_change.id_code, token.vector_change.value))
    assert len(read_back) == len(changes)
    assert {ids[code] for _t, code, _v in read_back} == {"state", "queue_depth"}


def test_vcd_reconstructs_every_interval(intervals):
    buffer = io.StringIO()
    tl.write_vcd(buffer, intervals, CLOCK)
    codes = {format(code, "b"): state for state, code in tl.STATE_CODES.items()}
    spans = []
    current: dict[str, tuple[int, str]] = {}
    for time, name, value in [*_parse_vcd_pairs(buffer.getvalue()), (40, None, None)]:
        for signal, (since, state) in list(current.items()):
            if name is None or signal == name:
                if state != "x" and time > since:
                    spans.append(
                        (
                            signal.split(".", 1)[1].rsplit(".", 1)[0],
                            since // 2,
                            time // 2,
                            codes[state],
                        )
                    )
                del current[signal]
        if name is not None:
            current[name] = (time, value)
    assert sorted(spans) == sorted(ROWS)


def test_vcd_window_starts_at_the_window(intervals, tmp_path):
    path = tmp_path / "t.vcd"
    tl.write_vcd(path, intervals, CLOCK, window=tl.Window(4, 12))
    changes = _parse_vcd_pairs(path.read_text())
    assert min(t for t, _, _ in changes) == 8
    at_start = {name: v for t, name, v in changes if t == 8}
    assert at_start["streamray.kernel_control.state"] == "1"
    assert at_start["streamray.ray_buffer.buf0_bank0.state"] == "10"  # bank_conflict = 2
    assert max(t for t, _, _ in changes) <= 24


@pytest.mark.parametrize(
    ("mhz", "unit", "ticks"),
    [
        (500, "1 ns", 2),
        (1000, "1 ns", 1),
        (400, "1 ps", 2500),
        (750, "1 fs", Fraction(4_000_000, 3)),
    ],
)
def test_vcd_timescale_is_one_cycle_in_the_finest_exact_unit(mhz, unit, ticks):
    assert tl.vcd_timescale(Clock(mhz)) == (unit, ticks)


# ------------------------------------------------------------------ Perfetto
def test_perfetto_events_have_exact_times_and_consistent_ids(intervals, levels, tmp_path):
    trace = tl.perfetto_trace(intervals, CLOCK, levels=levels, include_idle=True)
    path = tl.write_perfetto(
        tmp_path / "t.json", intervals, CLOCK, levels=levels, include_idle=True
    )
    assert json.loads(path.read_text()) == json.loads(json.dumps(trace))  # streamed = document
    assert trace["otherData"]["window_cycles"] == [0, 20]
    events = trace["traceEvents"]
    threads = {
        (e["pid"], e["tid"]): e["args"]["name"]
        for e in events
        if e["ph"] == "M" and e["name"] == "thread_name"
    }
    assert sorted(threads.values()) == sorted(ORDER)
    assert len({tid for _pid, tid in threads}) == len(ORDER)  # one tid per block
    slices = [e for e in events if e["ph"] == "X"]
    seen = sorted(
        (threads[(e["pid"], e["tid"])], e["args"]["start_cycle"], e["args"]["end_cycle"], e["name"])
        for e in slices
    )
    assert seen == sorted(ROWS)  # every interval exactly once
    for event in slices:
        start, end = event["args"]["start_cycle"], event["args"]["end_cycle"]
        assert event["ts"] == float(Fraction(start, 500))  # µs = cycles / MHz
        assert event["dur"] == float(Fraction(end - start, 500))
        expected = {"busy": "busy", "idle": "idle"}.get(event["name"], "stall")
        assert event["cat"] == expected
    kernel = next(e for e in slices if e["name"] == "kernel_dependency")
    assert (kernel["ts"], kernel["dur"]) == (0.024, 0.016)  # cycles [12, 20) at 500 MHz
    counters = [(e["name"], e["ts"], e["args"]["value"]) for e in events if e["ph"] == "C"]
    assert counters == [
        ("dram.queue_depth", 0.0, 0),
        ("dram.queue_depth", 0.01, 2),
        ("dram.queue_depth", 0.018, 1),
    ]


def test_perfetto_leaves_idle_out_by_default_and_groups_cores():
    frame = pd.DataFrame(
        [
            ("core0.filter_engine.lane0", 0, 4, "busy"),
            ("core0.filter_engine.lane0", 4, 6, "idle"),
            ("core1.filter_engine.lane0", 1, 3, "dram_wait"),
            ("dram", 0, 6, "busy"),
        ],
        columns=["block", "start", "end", "state"],
    )
    events = tl.perfetto_trace(frame, Clock(750), window=tl.Window(2, 6))["traceEvents"]
    processes = {e["pid"]: e["args"]["name"] for e in events if e["name"] == "process_name"}
    assert processes == {1: "streamray", 2: "core0", 3: "core1"}
    slices = [
        (e["pid"], e["name"], e["args"]["start_cycle"], e["args"]["end_cycle"], e["ts"])
        for e in events
        if e["ph"] == "X"
    ]
    assert sorted(slices) == [
        (1, "busy", 2, 6, 2 / 750),
        (2, "busy", 2, 4, 2 / 750),
        (3, "dram_wait", 2, 3, 2 / 750),
    ]


# ------------------------------------------------------------------ derived levels
def test_busy_count_levels_count_busy_blocks_of_a_group(intervals):
    levels = tl.busy_count_levels(intervals)
    assert set(levels["signal"]) == {"filter_engine.busy_blocks"}
    assert list(zip(levels["cycle"], levels["value"], strict=True)) == [
        (0, 0),
        (2, 1),
        (3, 2),
        (5, 1),
        (7, 0),
    ]


# ------------------------------------------------------------------ real simulations
def test_real_dram_run_exports_consistently(tmp_path):
    from components.dram import Dram, DramConfig, DramRequest

    sim = Simulation(trace=True)
    requests = [
        (
            cycle,
            DramRequest(
                address=0x40 * (i * 37 % 11) + (i % 3) * 0x100000, is_write=i % 4 == 0, tag=i
            ),
        )
        for i, cycle in enumerate(range(0, 400, 9))
    ]
    source = Source(sim, "source", requests)
    dram = Dram(sim, "dram", DramConfig())
    from streamray_des.kernel.testing import Sink

    sink = Sink(sim, "sink", count=len(requests))
    sim.connect(source.out, dram.requests, latency_cycles=1)
    sim.connect(dram.responses, sink.inp, latency_cycles=1)
    end = sim.run(max_cycles=100_000)
    intervals, counters = sim.intervals_frame(), sim.counters_frame()
    assert "dram" in set(intervals["block"])
    breakdown = tl.stall_breakdown(counters, blocks=["dram"])
    pd.testing.assert_frame_equal(breakdown, tl.interval_breakdown(intervals).loc[["dram"]])
    assert breakdown.loc["dram"].sum() == end  # every cycle of the run has exactly one state
    trace = tl.perfetto_trace(intervals, sim.clock, include_idle=True)
    slices = [e for e in trace["traceEvents"] if e["ph"] == "X"]
    assert len(slices) == len(intervals)
    assert sum(e["args"]["end_cycle"] - e["args"]["start_cycle"] for e in slices) == sum(
        intervals["end"] - intervals["start"]
    )
    tl.write_vcd(tmp_path / "dram.vcd", intervals, sim.clock)
    assert "$var reg 4" in (tmp_path / "dram.vcd").read_text()


@pytest.fixture(scope="module")
def machine_run():
    """A tiny whole machine (one core, N = 8, one 8x8 cornell stream), every block traced."""
    from streamray_des.machine.config import load_config
    from streamray_des.machine.replay import stream_job, traced_workload
    from streamray_des.machine.system import run_detailed

    arch = load_config(None, overrides=["stream_size=8x8", "cores=1", "simd_width=8", "banks=8"])
    source = traced_workload("cornell", (8, 8), width=8, height=8, spp=1, simd_width=8)
    jobs = []
    base = 0
    for steps in source.streams:
        job = stream_job(steps, source.address_map, base)
        base += len(job.steps)
        jobs.append(job)
    return arch, run_detailed(arch, jobs, trace=True)


@pytest.mark.slow
def test_real_machine_timeline_end_to_end(machine_run, tmp_path):
    arch, run = machine_run
    intervals, counters = run.intervals, run.counters
    blocks = set(intervals["block"])
    for expected in (
        "stream_control",
        "kernel_control",
        "afu.agu0",
        "ray_buffer.buf0_bank0",
        "interconnect.mux0",
        "filter_engine.lane7",
        "scratchpad.port0",
        "dram",
    ):
        assert expected in blocks
    # the counters count every cycle the intervals hold, cause by cause
    from_intervals = tl.interval_breakdown(intervals)
    pd.testing.assert_frame_equal(
        tl.stall_breakdown(counters).loc[from_intervals.index], from_intervals
    )
    window = tl.Window(1000, 3000)
    figure = tl.plot_gantt(intervals, window=window, title="cornell")
    rows = [t.get_text() for t in figure.axes[0].get_yticklabels()]
    assert rows == tl.ordered_blocks(blocks)
    tl.save_figure(figure, tmp_path / "g.png")
    levels = tl.busy_count_levels(intervals)
    assert "filter_engine.busy_blocks" in set(levels["signal"])
    assert levels["value"].max() <= 8
    depths = run.levels
    assert depths is not None and len(depths)
    assert (depths["value"] >= 0).all()
    for _, track in depths.groupby("signal"):  # every queue drains by the end of the run
        assert track["cycle"].is_monotonic_increasing and track["value"].iloc[-1] == 0
    assert any(s.startswith("link.stream_control.") for s in depths["signal"])
    levels = pd.concat([levels, depths], ignore_index=True)
    tl.write_vcd(tmp_path / "t.vcd", intervals, arch.clock(), levels=levels, window=window)
    assert " depth $end" in (tmp_path / "t.vcd").read_text()
    changes = _parse_vcd_pairs((tmp_path / "t.vcd").read_text())
    assert {t for t, _, _ in changes} <= set(range(2000, 6001, 2))
    trace = tl.perfetto_trace(intervals, arch.clock(), levels=levels, window=window)
    clipped = tl.clip_intervals(intervals, window)
    busy_or_stall = clipped[clipped["state"] != "idle"]
    assert sum(1 for e in trace["traceEvents"] if e["ph"] == "X") == len(busy_or_stall)
