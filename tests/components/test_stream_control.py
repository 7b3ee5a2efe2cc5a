"""Stream control: double buffering (overlap of fill and compute), swap waits, steps."""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.afu import AfuConfig
from components.dram import DramRequest, DramResponse
from components.interconnect import InterconnectConfig
from components.messages import KernelDone, KernelRequest, LaneOperand, SceneBroadcast
from components.ray_buffer import RayBufferConfig
from components.scratchpad import Scratchpad, ScratchpadConfig
from components.stream_control import (
    StepWork,
    StreamControl,
    StreamControlConfig,
    StreamWork,
    build_memory_side,
    double_buffer_cycles,
)
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.model_errors import CycleLimitError, UnansweredRequestError
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink

LANES = 2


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


class KernelStub(Block):
    """Test kernel control: each request takes `cycles` (None: never answered)."""

    def __init__(self, parent: Simulation, name: str, cycles: int | None) -> None:
        super().__init__(parent, name)
        self.cycles = cycles
        self.requests = self.in_port("requests", KernelRequest)
        self.done = self.out_port("done", KernelDone)
        self.log: list[tuple[int, KernelRequest]] = []
        self.process(self.serve())

    def serve(self) -> Generator[Any, Any, None]:
        while True:
            request = yield self.requests.recv()
            self.log.append((self.now, request))
            if self.cycles is None:
                continue
            yield self.env.timeout(self.cycles)
            yield self.done.send(KernelDone(request.step, request.n_active))


def machine(
    streams: list[StreamWork], kernel_cycles: int | None, lane_counts: list[int] | None = None
) -> tuple[Simulation, StreamControl, list[Sink]]:
    """Stream control + memory side + fixed DRAM (10 cycles) + kernel stub; links of 1."""
    sim = Simulation(trace=True)
    afu, rb, ic = build_memory_side(
        sim,
        AfuConfig(simd_width=LANES, banks=LANES),
        RayBufferConfig(simd_width=LANES, banks=LANES),
        InterconnectConfig(simd_width=LANES, banks=LANES),
    )
    control = StreamControl(sim, "control", StreamControlConfig(simd_width=LANES), streams)
    dram = FixedDram(sim, "dram", 10)
    pad_dram = FixedDram(sim, "pad_dram", 10)
    kernel = KernelStub(sim, "kernel", kernel_cycles)
    pad = Scratchpad(sim, "scratchpad", ScratchpadConfig())
    counts = lane_counts or [0] * LANES
    sinks = [Sink(sim, f"lane{q}", count=counts[q]) for q in range(LANES)]
    sim.connect(control.afu, afu.requests, latency_cycles=1, capacity=64)
    sim.connect(rb.acks, control.acks, latency_cycles=1, capacity=64)
    sim.connect(rb.dram_req, dram.requests, latency_cycles=1, capacity=64)
    sim.connect(dram.responses, rb.dram_resp, latency_cycles=1, capacity=64)
    sim.connect(control.kernel, kernel.requests, latency_cycles=1)
    sim.connect(kernel.done, control.kernel_done, latency_cycles=1)
    sim.connect(control.scratchpad, pad.requests, latency_cycles=1, capacity=8)
    sim.connect(pad.out["dram_req"], pad_dram.requests, latency_cycles=1, capacity=8)
    sim.connect(pad_dram.responses, pad.dram_resp, latency_cycles=1, capacity=8)
    sim.connect(pad.out["broadcast"], ic.scratchpad, latency_cycles=1, capacity=8)
    for q in range(LANES):
        sim.connect(ic.lane_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
        sim.connect(ic.scene_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
    return sim, control, sinks


def streams_of(count: int, rays: int = 2) -> list[StreamWork]:
    return [StreamWork(rays, (StepWork(s, "box_test"),)) for s in range(count)]


# A fill of 2 records issued at t: AFU t+1, AGU [t+1,t+2), buffer t+3, DRAM reads reach the
# DRAM at t+4 and return at t+15; banks 0 and 1 write 96 B (3 accesses x 2 cycles) in
# [t+15,t+21); the group ack reaches stream control at t+22: F = 22.
# A step: KernelRequest at t reaches the stub at t+1, KernelDone arrives at t+K+2: C = K + 2.
FILL = 22


def test_compute_slower_than_fill_overlaps_completely() -> None:
    # K = 30, C = 32: stream 0 runs [22, 54) while stream 1's fill finishes at 44; stream 1
    # runs [54, 86). Total 86 = F + max(C, F) + C, not the sum F + C + F + C = 108.
    sim, control, _ = machine(streams_of(2), kernel_cycles=30)
    end = sim.run(max_cycles=1000, done=control.done)
    assert end == 86 == double_buffer_cycles(FILL, [32, 32], [0, FILL])[0]
    assert control.stream_start == [22, 54]
    assert control.swap_waits.value == 0
    assert sim.stats.to_dict()["control.buffer_swap_wait_cycles"] == 0


def test_compute_faster_than_fill_waits_at_the_swap() -> None:
    # K = 5, C = 7: stream 0 runs [22, 29); the fill of stream 1 ends at 44: a 15-cycle swap
    # wait; stream 1 runs [44, 51).
    sim, control, _ = machine(streams_of(2), kernel_cycles=5)
    end = sim.run(max_cycles=1000, done=control.done)
    assert end == 51
    assert double_buffer_cycles(FILL, [7, 7], [0, FILL]) == (51, [15])
    assert control.stream_start == [22, 44]
    stats = sim.stats.to_dict()
    assert stats["control.buffer_swap_wait_cycles"] == 15 and stats["control.swap_waits"] == 1
    assert stats["control.dram_wait_cycles"] == 22  # the first fill is not overlapped
    states = sim.intervals_frame()
    own = states[states.block == "control"].values.tolist()
    assert ["control", 29, 44, "buffer_swap_wait"] in own


@settings(max_examples=25, deadline=None)
@given(st.integers(1, 5), st.integers(0, 40))
def test_steady_state_costs_the_max_of_fill_and_compute(count: int, kernel: int) -> None:
    sim, control, _ = machine(streams_of(count), kernel_cycles=kernel)
    end = sim.run(max_cycles=10_000, done=control.done)
    compute = kernel + 2
    total, waits = double_buffer_cycles(FILL, [compute] * count, [FILL] * count)
    assert end == total == FILL + (count - 1) * max(compute, FILL) + compute
    assert sim.stats.to_dict()["control.buffer_swap_wait_cycles"] == sum(waits)


def test_steps_stage_scene_data_and_gather_operands() -> None:
    # One stream of 4 rays; one step over rays 3, 0, 1 with a 32-byte node. Each lane gets
    # the node broadcast and its operands (lane 0: rays 3 and 1; lane 1: ray 0).
    step = StepWork(0, "box_test", (3, 0, 1), 2, 0x2000, 32)
    sim, control, sinks = machine([StreamWork(4, (step,))], 50, lane_counts=[3, 2])
    sim.run(max_cycles=2000)
    kinds = [sorted(type(m).__name__ for _c, m in sink.log) for sink in sinks]
    assert kinds == [
        ["SceneBroadcast", "TimedLaneOperand", "TimedLaneOperand"],
        ["SceneBroadcast", "TimedLaneOperand"],
    ]
    operands = [(m.lane, m.ray_id) for s in sinks for _c, m in s.log if isinstance(m, LaneOperand)]
    assert sorted(operands) == [(0, 1), (0, 3), (1, 0)]
    assert all(
        m == SceneBroadcast(0, 0x2000, 32)
        for s in sinks
        for _c, m in s.log
        if isinstance(m, SceneBroadcast)
    )
    assert control.gather_groups.value == 2 and control.step_count.value == 1


def test_guard_unanswered_kernel_and_config_errors() -> None:
    sim, control, _ = machine(streams_of(2), kernel_cycles=30)
    with pytest.raises(CycleLimitError):
        sim.run(max_cycles=40, done=control.done)
    sim, control, _ = machine(streams_of(1), kernel_cycles=None)
    with pytest.raises(UnansweredRequestError, match="kernel_requests"):
        sim.run(max_cycles=1000)
    with pytest.raises(ConfigError, match="operand_bytes"):
        StreamControlConfig(operand_bytes=0)
