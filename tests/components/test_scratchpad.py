"""Scratchpad: two accesses per cycle, scene staging and broadcast to every lane."""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.dram import DramRequest, DramResponse
from components.interconnect import Interconnect, InterconnectConfig
from components.messages import SceneBroadcast
from components.scratchpad import (
    Scratchpad,
    ScratchpadAccess,
    ScratchpadConfig,
    ScratchpadData,
    ScratchpadStage,
    scratchpad_cycles,
)
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.model_errors import CycleLimitError
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink, Source


class FixedDram(Block):
    """Test DRAM: answers each request `latency` cycles after it arrives."""

    def __init__(self, parent: Simulation, name: str, latency: int) -> None:
        super().__init__(parent, name)
        self.latency = latency
        self.requests = self.in_port("requests", DramRequest)
        self.responses = self.out_port("responses", DramResponse)
        self.process(self.serve())

    def serve(self) -> Generator[Any, Any, None]:
        while True:
            request = yield self.requests.recv()
            self.env.process(self.answer(request))

    def answer(self, request: DramRequest) -> Generator[Any, Any, None]:
        yield self.env.timeout(self.latency)
        yield self.responses.send(DramResponse(request.tag, request.address, False, self.now, 0))


def texture(messages: list[tuple[int, Any]]) -> tuple[Simulation, Scratchpad, Sink]:
    sim = Simulation(trace=True)
    source = Source(sim, "source", messages)
    pad = Scratchpad(sim, "sp", ScratchpadConfig())
    sink = Sink(sim, "sink", count=len(messages))
    sim.connect(source.out, pad.requests, latency_cycles=1, capacity=64)
    sim.connect(pad.out["responses"], sink.inp, latency_cycles=1, capacity=64)
    return sim, pad, sink


def test_two_accesses_per_cycle_and_the_third_waits() -> None:
    # All three arrive at 1: ports 0 and 1 serve [1,3); the third takes port 0 at [3,5).
    # Responses leave at 3, 3, 5 and arrive at 4, 4, 6.
    sim, pad, sink = texture([(0, ScratchpadAccess(t, 64 * t)) for t in range(3)])
    sim.run(max_cycles=100)
    assert [(c, m.tag) for c, m in sink.log] == [(4, 0), (4, 1), (6, 2)]
    assert all(isinstance(m, ScratchpadData) for _c, m in sink.log)
    assert pad.counts["scratchpad_accesses"] == 3
    stats = sim.stats.to_dict()
    assert stats["sp.port0.busy_cycles"] == 2 and stats["sp.port0.bank_conflict_cycles"] == 2
    assert scratchpad_cycles([4, 4, 4], ScratchpadConfig(), ready=1) == [3, 3, 5]


def test_scene_record_is_staged_then_broadcast_to_every_lane() -> None:
    # Stage at 0 -> scratchpad at 1; DRAM read reaches the DRAM at 2, answered at 12, back at
    # 13; written on port 0 [13,15), read back on port 1 [15,17); the broadcast leaves at 17,
    # reaches the interconnect at 18, takes one slot of each lane's mux at 18 and arrives at
    # every lane at 20.
    lanes = 4
    sim = Simulation()
    control = Source(sim, "control", [(0, ScratchpadStage(3, 0x1040, 32))])
    pad = Scratchpad(sim, "sp", ScratchpadConfig())
    dram = FixedDram(sim, "dram", 10)
    ic = Interconnect(sim, "ic", InterconnectConfig(simd_width=lanes, banks=lanes))
    sinks = [Sink(sim, f"lane{q}", count=1) for q in range(lanes)]
    sim.connect(control.out, pad.requests, latency_cycles=1)
    sim.connect(pad.out["dram_req"], dram.requests, latency_cycles=1)
    sim.connect(dram.responses, pad.dram_resp, latency_cycles=1)
    sim.connect(pad.out["broadcast"], ic.scratchpad, latency_cycles=1)
    for q in range(lanes):
        sim.connect(ic.scene_out[q], sinks[q].inp, latency_cycles=1)
    sim.run(max_cycles=100)
    assert [sink.log for sink in sinks] == [[(20, SceneBroadcast(3, 0x1040, 32))]] * lanes
    assert pad.counts["stages"] == 1 and pad.counts["scratchpad_accesses"] == 2
    assert ic.counted("mux_transfers") == lanes


def test_wide_access_takes_several_port_cycles() -> None:
    # 96 bytes through a 32-byte port: 3 accesses x 2 cycles = [1,7); response at 8.
    sim, _pad, sink = texture([(0, ScratchpadAccess(0, 0, 96))])
    sim.run(max_cycles=100)
    assert [c for c, _m in sink.log] == [8]


def test_guard_and_config_errors() -> None:
    sim, *_ = texture([(0, ScratchpadAccess(0, 0))])
    with pytest.raises(CycleLimitError):
        sim.run(max_cycles=2)
    with pytest.raises(ConfigError, match="scratchpad_ports"):
        ScratchpadConfig(scratchpad_ports=0)
    with pytest.raises(ConfigError, match="scratchpad_access_cycles"):
        ScratchpadConfig(scratchpad_access_cycles=0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.sampled_from([4, 32, 64, 96]), min_size=1, max_size=10))
def test_every_access_answered_once_and_fast_agrees(sizes: list[int]) -> None:
    sim, _pad, sink = texture([(0, ScratchpadAccess(t, 0, size)) for t, size in enumerate(sizes)])
    sim.run(max_cycles=10_000)
    assert sorted(m.tag for _c, m in sink.log) == list(range(len(sizes)))
    ends = scratchpad_cycles(sizes, ScratchpadConfig(), ready=1)
    assert sorted((c, m.tag) for c, m in sink.log) == sorted((e + 1, t) for t, e in enumerate(ends))
