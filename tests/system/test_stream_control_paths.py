"""Stream control's two hosts, `StreamControl` (detailed) and `FastStreamControl` (fast, with
the `GroupPricer` memory side production runs), on hand-worked double buffering;
and a production run whose boundaries wait for the next fill."""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

import pytest

from components.afu import AfuConfig, FastAfu
from components.dram import DramRequest, DramResponse
from components.fast_pricing import GroupPricer
from components.interconnect import FastInterconnect, InterconnectConfig
from components.messages import KernelDone, KernelRequest, LaneOperand, SceneBroadcast
from components.ray_buffer import FastRayBuffer, RayBufferConfig
from components.scratchpad import Scratchpad, ScratchpadConfig
from components.stream_control import FastStreamControl, StreamControl
from streamray_des.analysis.results import summarize
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.kernel.model_errors import CycleLimitError, UnansweredRequestError
from streamray_des.kernel.testing import Sink
from streamray_des.machine.config import load_config
from streamray_des.machine.replay import (
    LANE_RESULT_BYTES,
    StepJob,
    StreamJob,
    WorkQueue,
)
from streamray_des.machine.system import run_machine
from streamray_des.machine.topology import LinkConfig
from tests.components.memory_side_rig import build_memory_side

LANES = 2
DRAM_CYCLES = 10  # the test DRAM answers 10 cycles after a request arrives

# A fill of 2 records sent at t: AFU t+1, AGU [t+1,t+2), buffer t+3, the DRAM reads reach
# the DRAM at t+4 and return at t+15 (10 cycles, then the 1-cycle link); banks 0 and 1
# write 96 B (3 accesses x 2 cycles) in [t+15,t+21); the group's ack reaches stream control
# at t+22: F = 22. A step: its request reaches kernel control at t+1, which answers K
# cycles later; the answer arrives at t+K+2: C = K + 2.
FILL = 22
#: The default links' latencies (as `system._fast_core` and `_build_core` lay them).
LINKS = LinkConfig()


def double_buffered(first_fill: int, compute: list[int], fill: list[int]) -> tuple[int, list[int]]:
    """The rule worked by hand: stream s computes for compute[s] while the fill of s+1 takes
    fill[s+1]; each boundary waits max(0, fill - compute). Returns (end, waits)."""
    now, waits = first_fill, []
    for index, cycles in enumerate(compute):
        end = now + cycles
        if index + 1 < len(compute):
            waits.append(max(0, now + fill[index + 1] - end))
            end += waits[-1]
        now = end
    return now, waits


def jobs_of(count: int, rays: int = 2, steps: int = 1) -> list[StreamJob]:
    """`count` streams of `rays` records, each of `steps` steps without operands."""
    return [
        StreamJob(s, rays, rays, rays, tuple(
            StepJob(s * steps + k, "box_test", 0, 0, (), (), 32) for k in range(steps)
        ))
        for s in range(count)
    ]  # fmt: skip


# =============================================================================== detailed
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


def detailed(
    jobs: list[StreamJob], kernel_cycles: int | None, lane_counts: list[int] | None = None
) -> tuple[Simulation, StreamControl, list[Sink]]:
    """`StreamControl` + the SimPy memory side + the test DRAM and kernel control,
    with the default link latencies (`LINKS`)."""
    sim = Simulation(trace=True)
    afu, rb, ic = build_memory_side(
        sim,
        AfuConfig(simd_width=LANES, banks=LANES),
        RayBufferConfig(simd_width=LANES, banks=LANES),
        InterconnectConfig(simd_width=LANES, banks=LANES),
    )
    control = StreamControl(
        sim, "control", core=0, queue=WorkQueue(jobs), simd_width=LANES, record_bytes=96
    )
    dram = FixedDram(sim, "dram", DRAM_CYCLES)
    pad_dram = FixedDram(sim, "pad_dram", DRAM_CYCLES)
    kernel = KernelStub(sim, "kernel", kernel_cycles)
    pad = Scratchpad(sim, "scratchpad", ScratchpadConfig())
    counts = lane_counts or [0] * LANES
    sinks = [Sink(sim, f"lane{q}", count=counts[q]) for q in range(LANES)]

    def link(src: Any, dst: Any, latency: int) -> None:
        sim.connect(src, dst, latency_cycles=latency, capacity=64)

    link(control.afu, afu.requests, LINKS.control_to_afu)
    link(rb.acks, control.acks, LINKS.acks_to_control)
    link(rb.dram_req, dram.requests, LINKS.to_dram)
    link(dram.responses, rb.dram_resp, LINKS.from_dram)
    link(control.kernel, kernel.requests, LINKS.control_to_kernel)
    link(kernel.done, control.kernel_done, LINKS.kernel_to_control)
    link(control.scratchpad, pad.requests, LINKS.control_to_scratchpad)
    link(pad.out["dram_req"], pad_dram.requests, LINKS.to_dram)
    link(pad_dram.responses, pad.dram_resp, LINKS.from_dram)
    link(pad.out["broadcast"], ic.scratchpad, LINKS.scratchpad_to_interconnect)
    for q in range(LANES):
        link(ic.lane_out[q], sinks[q].inp, LINKS.interconnect_to_lane)
        link(ic.scene_out[q], sinks[q].inp, LINKS.interconnect_to_lane)
    return sim, control, sinks


# =============================================================================== fast
class FixedFastDram:
    """Test DRAM for the fast path (`FastDram`'s `submit`): answers `latency` cycles after a
    request arrives, the answer reaching `reply` over the system's `from_dram` link."""

    fast_engine: Any

    def __init__(self, latency: int) -> None:
        self.latency = latency

    def submit(self, cycle: int, request: DramRequest, reply: Any) -> None:
        done = cycle + self.latency
        response = DramResponse(request.tag, request.address, request.is_write, done, 0)
        self.fast_engine.push(done + LINKS.from_dram, reply, response)


class FastKernelStub:
    """Test kernel control as a `FastEngine` logic: answers each request `cycles` later."""

    at: Any
    emit: Any
    fast_engine: Any

    def __init__(self, cycles: int) -> None:
        self.cycles = cycles
        self.log: list[tuple[int, KernelRequest]] = []
        self.step_slots: dict[int, Any] = {}  # what the pricer tells kernel control
        self.operand_bytes: dict[int, int] = {}

    def use_pricer(self, pricer: Any) -> None:
        self.pricer = pricer

    def key_of(self, msg: Any) -> Any:
        return (0, msg.step)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.fast_engine.now
        for _key, request in batch:
            self.log.append((now, request))
            self.emit("done", now + self.cycles, KernelDone(request.step, request.n_active))


def fast(jobs: list[StreamJob], kernel_cycles: int) -> FastStreamControl:
    """`FastStreamControl` + the fast memory side with the `GroupPricer` (as
    `streamray_des.machine.system._fast_core` wires them) + the test DRAM and kernel control;
    run."""
    engine = FastEngine()
    dram = FixedFastDram(DRAM_CYCLES)
    dram.fast_engine = engine
    afu = FastAfu(AfuConfig(simd_width=LANES, banks=LANES))
    ray_buffer = FastRayBuffer(RayBufferConfig(simd_width=LANES, banks=LANES))
    interconnect = FastInterconnect(InterconnectConfig(simd_width=LANES, banks=LANES))
    control = FastStreamControl(0, WorkQueue(jobs), LANES, 96)
    kernel = FastKernelStub(kernel_cycles)
    for logic, name in ((afu, "afu"), (ray_buffer, "rb"), (interconnect, "ic"),
                        (control, "control"), (kernel, "kernel")):  # fmt: skip
        engine.add(logic, name)
        logic.fast_engine = engine  # type: ignore[attr-defined]
    pricer = GroupPricer(
        afu, ray_buffer, interconnect, kernel, LANE_RESULT_BYTES,
        links=LINKS,
    )  # fmt: skip
    pricer.dram, pricer.fast_engine = dram, engine
    engine.add(pricer.completions, "fills")
    pricer.completions.fast_engine = engine
    pricer.completions.control = control
    engine.route("control", "afu", afu, LINKS.control_to_afu)
    engine.route("control", "kernel", kernel, LINKS.control_to_kernel)
    engine.route("kernel", "done", control, LINKS.kernel_to_control)
    engine.route("rb", "acks", control, LINKS.acks_to_control)
    engine.route("afu", "to_buffer", ray_buffer, 1)
    control.start()
    engine.run(10_000)
    return control


# =============================================================================== worked cases
def test_compute_slower_than_fill_overlaps_completely() -> None:
    # K = 30, C = 32: stream 0 runs [22, 54) while stream 1's fill ends at 44; stream 1 runs
    # [54, 86). Total 86 = F + max(C, F) + C, not the sum F + C + F + C = 108.
    sim, control, _ = detailed(jobs_of(2), kernel_cycles=30)
    assert sim.run(max_cycles=1000, done=control.done) == 86
    fast_control = fast(jobs_of(2), kernel_cycles=30)
    for log in (control.log, fast_control.log):
        assert (log.finish, log.first_fill_wait) == (86, FILL)
        assert log.streams == [(0, 22), (1, 54)]
        assert (log.swap_wait, log.swap_waits) == (0, 0)
        assert [(sent, done) for _step, sent, done in log.steps] == [(22, 54), (54, 86)]
    assert double_buffered(FILL, [32, 32], [0, FILL]) == (86, [0])
    assert sim.stats.to_dict()["control.buffer_swap_wait_cycles"] == 0


def test_compute_faster_than_fill_waits_at_the_swap() -> None:
    # K = 5, C = 7: stream 0 runs [22, 29); the fill of stream 1, sent at 22, ends at 44:
    # a 15-cycle swap wait; stream 1 runs [44, 51).
    sim, control, _ = detailed(jobs_of(2), kernel_cycles=5)
    assert sim.run(max_cycles=1000, done=control.done) == 51
    fast_control = fast(jobs_of(2), kernel_cycles=5)
    for log in (control.log, fast_control.log):
        assert (log.finish, log.first_fill_wait) == (51, FILL)
        assert log.streams == [(0, 22), (1, 44)]
        assert (log.swap_wait, log.swap_waits) == (15, 1)
    assert double_buffered(FILL, [7, 7], [0, FILL]) == (51, [15])
    stats = sim.stats.to_dict()
    assert stats["control.buffer_swap_wait_cycles"] == 15
    assert stats["control.dram_wait_cycles"] == 22  # the first fill is not overlapped
    states = sim.intervals_frame()
    own = states[states.block == "control"].values.tolist()
    assert ["control", 29, 44, "buffer_swap_wait"] in own


@pytest.mark.parametrize(("count", "kernel"), [(1, 0), (3, 5), (3, 20), (4, 40), (5, 13)])
def test_steady_state_costs_the_max_of_fill_and_compute(count: int, kernel: int) -> None:
    compute = kernel + 2
    end, waits = double_buffered(FILL, [compute] * count, [FILL] * count)
    assert end == FILL + (count - 1) * max(compute, FILL) + compute
    sim, control, _ = detailed(jobs_of(count), kernel_cycles=kernel)
    assert sim.run(max_cycles=10_000, done=control.done) == end
    fast_control = fast(jobs_of(count), kernel_cycles=kernel)
    for log in (control.log, fast_control.log):
        assert log.finish == end and log.swap_wait == sum(waits)
        assert log.swap_waits == sum(1 for w in waits if w)


def test_a_bigger_fill_queues_on_its_banks_and_a_longer_stream_takes_its_steps() -> None:
    # 5 records, 3 fill groups (slots 0-1, 2-3, 4) sent at t, one a cycle: group g's reads
    # return at t + 15 + g. Bank 0 (slots 0, 2, 4) writes 6 cycles a record, one after
    # another: [15, 21), [21, 27), [27, 33); the last group's ack arrives at t + 34: F = 34.
    # Stream 0 (3 steps of C = 7) runs [34, 55); stream 1's fill, sent at 34, ends at 68:
    # a 13-cycle wait; stream 1 runs [68, 89).
    jobs = jobs_of(2, rays=5, steps=3)
    sim, control, _ = detailed(jobs, kernel_cycles=5)
    sim.run(max_cycles=1000, done=control.done)
    fast_control = fast(jobs, kernel_cycles=5)
    for log in (control.log, fast_control.log):
        assert log.first_fill_wait == 34
        assert log.streams == [(0, 34), (1, 68)]
        assert [sent for _step, sent, _done in log.steps] == [34, 41, 48, 68, 75, 82]
        assert (log.swap_wait, log.swap_waits, log.finish) == (13, 1, 89)
    assert double_buffered(34, [21, 21], [0, 34]) == (89, [13])


def test_steps_stage_scene_data_and_gather_operands() -> None:
    # One stream of 4 rays; one step over rays 3, 0, 1 with a 32-byte node. Each lane gets
    # the node broadcast and its operands (lane 0: rays 3 and 1; lane 1: ray 0).
    step = StepJob(0, "box_test", 0, 0, (3, 0, 1), (True, False, True), 32, 0x2000, 32)
    sim, control, sinks = detailed([StreamJob(0, 4, 4, 4, (step,))], 50, lane_counts=[3, 2])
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
    (request,) = [r for _c, r in sim.block("kernel").log]
    assert (request.n_elements, request.n_active) == (3, 2)
    assert request.active_mask == (True, False, True)
    assert control.counts["steps"] == 1


def test_guards_stop_a_long_run_and_name_an_unanswered_request() -> None:
    sim, control, _ = detailed(jobs_of(2), kernel_cycles=30)
    with pytest.raises(CycleLimitError):
        sim.run(max_cycles=40, done=control.done)
    sim, control, _ = detailed(jobs_of(1), kernel_cycles=None)
    with pytest.raises(UnansweredRequestError, match="kernel_requests"):
        sim.run(max_cycles=1000)


# =============================================================================== production
def test_a_production_run_waits_at_the_swap_in_both_modes() -> None:
    """Streams of 500 records and one step each: the next fill (500 DRAM reads) outlasts
    a step, so every boundary waits. Each mode's swap wait is the gap, in its own log, from
    the stream's last `KernelDone` to the next stream's start; `summarize` reports it as
    ``buffer_swap_wait``, and detailed mode's stream control records it as such."""
    jobs = [
        StreamJob(s, 500, 12, 12, (StepJob(s, "box_test", 0, 1, tuple(range(12)),
                                            (True,) * 12, 32),))
        for s in range(3)
    ]  # fmt: skip
    arch = load_config(overrides=["cores=1", "stream_size=8x8"])
    for mode in ("fast", "detailed"):
        run = run_machine(arch, jobs, mode, trace=["stream_control"])
        (core,) = run.cores
        log = core.log
        assert log.swap_waits == 2 and log.swap_wait > 0
        starts = [start for _stream, start in log.streams]
        last_done = [done for _step, _sent, done in log.steps]
        assert log.swap_wait == sum(starts[s + 1] - last_done[s] for s in range(2))
        result = summarize(run, scene="test", streams_total=len(jobs))
        assert result.stall_cycles["buffer_swap_wait"] == log.swap_wait
        if mode == "detailed":
            assert run.intervals is not None
            rows = run.intervals[
                (run.intervals.block == "stream_control")
                & (run.intervals.state == "buffer_swap_wait")
            ]
            assert int((rows["end"] - rows.start).sum()) == log.swap_wait
