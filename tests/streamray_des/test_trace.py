"""Intervals with causes: always counted, recorded only when tracing is on for the block."""

from __future__ import annotations

import pytest

from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.trace import Cause


class Worker(Block):
    """Busy 3 cycles, waits 2 on DRAM, busy 1, then idles 4 (state-machine style)."""

    def __init__(self, parent, name, *, tracing=None):
        super().__init__(parent, name, tracing=tracing)
        self.process(self.run())

    def run(self):
        for cause, length in [
            (Cause.BUSY, 3),
            (Cause.DRAM_WAIT, 2),
            (Cause.BUSY, 1),
            (Cause.IDLE, 4),
        ]:
            self.timeline.enter(cause)
            yield self.env.timeout(length)


def test_intervals_recorded_with_causes_when_traced():
    sim = Simulation(trace=["lane*"])
    worker = Worker(sim, "lane0")
    sim.run(max_cycles=100)
    frame = sim.intervals_frame()
    assert list(frame.columns) == ["block", "start", "end", "state"]
    assert frame.values.tolist() == [
        ["lane0", 0, 3, "busy"],
        ["lane0", 3, 5, "dram_wait"],
        ["lane0", 5, 6, "busy"],
        ["lane0", 6, 10, "idle"],
    ]
    assert worker.timeline.cycles(Cause.BUSY) == 4
    values = sim.counters_frame().set_index("name")["value"]
    assert values["lane0.dram_wait_cycles"] == 2
    assert values["lane0.idle_cycles"] == 4
    assert values["lane0.bank_conflict_cycles"] == 0


def test_tracing_off_keeps_counters_but_no_intervals():
    sim = Simulation(trace=["other*"])
    worker = Worker(sim, "lane0")
    sim.run(max_cycles=100)
    assert worker.tracing is False
    assert sim.intervals_frame().empty
    assert worker.timeline.cycles(Cause.BUSY) == 4
    assert worker.timeline.cycles(Cause.DRAM_WAIT) == 2


def test_per_block_flag_overrides_simulation_setting():
    sim = Simulation(trace=True)
    quiet = Worker(sim, "quiet", tracing=False)
    loud = Worker(sim, "loud")
    sim.run(max_cycles=100)
    assert quiet.timeline.intervals == [] and len(loud.timeline.intervals) == 4
    assert set(sim.intervals_frame()["block"]) == {"loud"}


def test_record_explicit_intervals_and_reject_backwards():
    sim = Simulation(trace=True)
    bank = Block(sim, "bank3")
    bank.timeline.record(10, 12, Cause.BANK_CONFLICT)
    bank.timeline.record(12, 12, Cause.BUSY)  # empty: ignored
    assert bank.timeline.intervals == [(10, 12, Cause.BANK_CONFLICT)]
    assert bank.timeline.cycles(Cause.BANK_CONFLICT) == 2
    with pytest.raises(ValueError, match="bank3: interval ends before it starts"):
        bank.timeline.record(5, 4, Cause.BUSY)


def test_switch_tracing_at_run_time():
    sim = Simulation()
    bank = Block(sim, "bank")
    bank.timeline.record(0, 1, Cause.BUSY)
    bank.tracing = True
    bank.timeline.record(1, 3, Cause.PARTITION)
    assert bank.timeline.intervals == [(1, 3, Cause.PARTITION)]


def test_cause_names_are_the_fixed_set():
    assert [c.value for c in Cause] == [
        "busy",
        "bank_conflict",
        "interconnect_conflict",
        "dram_wait",
        "kernel_dependency",
        "partition",
        "buffer_swap_wait",
        "hop_latency",
        "idle",
    ]


def test_adjacent_intervals_in_the_same_state_merge():
    sim = Simulation(trace=True)
    bank = Block(sim, "bank")
    bank.timeline.record(0, 2, Cause.BUSY)
    bank.timeline.record(2, 4, Cause.BUSY)
    bank.timeline.record(5, 6, Cause.BUSY)
    assert bank.timeline.intervals == [(0, 4, Cause.BUSY), (5, 6, Cause.BUSY)]
    assert bank.timeline.cycles(Cause.BUSY) == 5
