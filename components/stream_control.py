"""Stream control: runs the streams through the memory side, double-buffered, step by step.

For each stream (buffer ``s mod 2`` is active):
1. it tells the AFU which buffer is active (`ActiveBuffer`);
2. it has the AFU **fill the idle buffer** with the next stream's ray records (sequential
   `AfuRequest` fills, one per N records, acknowledged by the ray buffer), in parallel with
3. the **filter steps** of the active stream, one after another: for each step it stages the
   scene record (node or triangle) in the scratchpad for broadcast (`ScratchpadStage`), asks
   kernel control to run the kernel (`KernelRequest`), issues the operand gathers of the
   step's ray ids (one `AfuRequest` per SIMD group, element k -> lane k mod N) and waits for
   `KernelDone`;
4. at the stream boundary it **waits for the fill** of the next stream to complete before the
   swap (`Cause.BUFFER_SWAP_WAIT`).

So in steady state a stream costs max(fill, compute), not their sum. The first stream's fill
is not overlapped (nothing to compute yet): its cycles are ``DRAM_WAIT``.

Also here: `MemoryLinks` / `wire_memory_side` (how a builder joins AFU, ray buffer and
interconnect) and `FastMemorySide`, the transaction-level path that runs the same block logics
without SimPy (`streamray_des.kernel.fast_engine.FastEngine`), and `double_buffer_cycles`, the
stream-level fast rule.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from dataclasses import dataclass
from typing import Any

from simpy.events import Event

from components.afu import ActiveBuffer, AddressFetchUnit, AfuConfig, AfuRequest, FastAfu
from components.dram import DramRequest, DramResponse
from components.interconnect import FastInterconnect, Interconnect, InterconnectConfig
from components.messages import KernelDone, KernelRequest
from components.ray_buffer import FastRayBuffer, GroupAck, RayBuffer, RayBufferConfig
from components.scratchpad import ScratchpadStage
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.kernel.params import Config, param
from streamray_des.kernel.trace import Cause


# =============================================================================== wiring
@dataclass(frozen=True)
class MemoryLinks:
    """Latencies (cycles) of the links between the memory-side blocks (wire delay only)."""

    afu_to_buffer: int = 1
    buffer_to_interconnect: int = 1
    interconnect_to_afu: int = 1


def wire_memory_side(
    sim: Simulation,
    afu: AddressFetchUnit,
    ray_buffer: RayBuffer,
    interconnect: Interconnect,
    links: MemoryLinks | None = None,
) -> None:
    """Join AFU -> ray buffer -> interconnect -> AFU with `links` latencies.

    Capacities let N messages a cycle stream without blocking (the blocks drain every cycle).
    """
    links = links or MemoryLinks()
    lanes = afu.config.simd_width
    burst = 2 * lanes * (max(links.afu_to_buffer, links.interconnect_to_afu) + 1)
    sim.connect(
        afu.to_buffer, ray_buffer.requests, latency_cycles=links.afu_to_buffer, capacity=burst
    )
    for port in ray_buffer.bank_out:
        sim.connect(
            port, interconnect.bank_in, latency_cycles=links.buffer_to_interconnect, capacity=4
        )
    sim.connect(
        interconnect.to_afu,
        afu.from_interconnect,
        latency_cycles=links.interconnect_to_afu,
        capacity=burst,
    )


def build_memory_side(
    sim: Simulation,
    afu: AfuConfig,
    ray_buffer: RayBufferConfig,
    interconnect: InterconnectConfig,
    links: MemoryLinks | None = None,
) -> tuple[AddressFetchUnit, RayBuffer, Interconnect]:
    """Make the AFU (``afu``), ray buffer (``ray_buffer``) and interconnect (``interconnect``)
    blocks under `sim` and wire them (`wire_memory_side`); lanes, DRAM and stream control are
    the caller's to connect."""
    blocks = (
        AddressFetchUnit(sim, "afu", afu),
        RayBuffer(sim, "ray_buffer", ray_buffer),
        Interconnect(sim, "interconnect", interconnect),
    )
    wire_memory_side(sim, *blocks, links=links)
    return blocks


class FastMemorySide:
    """Transaction-level path: AFU, ray buffer and interconnect logics on a `FastEngine`.

    Feed it the same messages a detailed run receives (`afu_request`, `lane_message` with the
    cycle they arrive at the block), `run()`, then read `lane_outputs(q)` (cycle each message
    leaves the interconnect for lane q) and `acks()`. DRAM is a fixed round trip
    (`dram_round_trip_cycles`, from the request leaving the buffer to its response arriving).
    """

    def __init__(
        self,
        afu: AfuConfig,
        ray_buffer: RayBufferConfig,
        interconnect: InterconnectConfig,
        links: MemoryLinks | None = None,
        dram_round_trip_cycles: int = 0,
    ) -> None:
        links = links or MemoryLinks()
        engine = self.engine = FastEngine()
        self.afu = engine.add(FastAfu(afu), "afu")
        self.ray_buffer = engine.add(FastRayBuffer(ray_buffer), "rb")
        self.interconnect = engine.add(FastInterconnect(interconnect), "ic")
        engine.route("afu", "to_buffer", self.ray_buffer, links.afu_to_buffer)
        for bank in range(ray_buffer.banks):
            engine.route("rb", f"bank_out{bank}", self.interconnect, links.buffer_to_interconnect)
        engine.route("ic", "to_afu", self.afu, links.interconnect_to_afu)
        engine.route("rb", "dram_req", self._dram, 0)
        self.dram_round_trip = dram_round_trip_cycles

    def _dram(self, cycle: int, request: DramRequest) -> None:
        response = DramResponse(request.tag, request.address, request.is_write, cycle, 0)
        self.engine.push(cycle + self.dram_round_trip, self.ray_buffer, response)

    def afu_request(self, cycle: int, msg: AfuRequest | ActiveBuffer) -> None:
        """`msg` reaches the AFU's request port at `cycle`."""
        self.engine.push(cycle, self.afu, msg)

    def lane_message(self, cycle: int, msg: Any) -> None:
        """A lane's `AddressToAfu` or `LaneResult` reaches the interconnect at `cycle`."""
        self.engine.push(cycle, self.interconnect, msg)

    def run(self, max_cycles: int = 10**9) -> int:
        """Run to completion; returns the last cycle handled."""
        return self.engine.run(max_cycles)

    def lane_outputs(self, lane: int) -> list[tuple[int, Any]]:
        """(cycle sent, message) the interconnect sent to lane `lane`, in send order."""
        return sorted(self.engine.outputs.get(("ic", f"lane{lane}"), []), key=lambda x: x[0])

    def acks(self) -> list[tuple[int, GroupAck]]:
        """(cycle sent, GroupAck) of completed fill/write groups."""
        return self.engine.outputs.get(("rb", "acks"), [])


# =============================================================================== stream control
@dataclass(frozen=True)
class StepWork:
    """One filter step: its kernel, its scene record and the ray ids (slots) that enter it."""

    step: int
    kernel: str
    ray_ids: tuple[int, ...] = ()
    n_active: int = 0
    scene_address: int = 0
    scene_bytes: int = 0  # 0: no scene record to stage


@dataclass(frozen=True)
class StreamWork:
    """One stream: its ray working set (records to fill) and its filter steps."""

    rays: int
    steps: tuple[StepWork, ...] = ()


@dataclass(frozen=True)
class StreamControlConfig(Config):
    """Stream control's parameters (field names follow CoreConfig)."""

    simd_width: int = param(12, "lanes", "CoreConfig.simd_width: N = 12 (Section 4.2)", min=1)
    operand_bytes: int = param(
        32, "bytes per element", "the ray-record fields one kernel reads (LaneOperand size)", min=4
    )
    record_bytes: int = param(
        96, "bytes per ray record", "RayBufferConfig.record_bytes: moved whole by a fill", min=16
    )


class StreamControl(Block):
    """Stream control as a block.

    Out: `afu` (AfuRequest / ActiveBuffer), `kernel` (KernelRequest), `scratchpad`
    (ScratchpadStage). In: `acks` (GroupAck from the ray buffer), `kernel_done` (KernelDone).
    `done` fires when the last stream has finished. Counters: streams, steps, swap waits.
    """

    def __init__(
        self,
        parent: Block | Simulation,
        name: str,
        config: StreamControlConfig,
        streams: Sequence[StreamWork],
    ) -> None:
        super().__init__(parent, name)
        self.config = config
        self.streams = list(streams)
        self.afu = self.out_port("afu")
        self.kernel = self.out_port("kernel", KernelRequest)
        self.scratchpad = self.out_port("scratchpad", ScratchpadStage)
        self.acks = self.in_port("acks", GroupAck)
        self.kernel_done = self.in_port("kernel_done", KernelDone)
        stats = self.stats
        self.stream_count = stats.counter("streams", "streams", "streams completed")
        self.step_count = stats.counter("steps", "steps", "filter steps completed")
        self.fill_groups = stats.counter("fill_groups", "groups", "fill groups issued")
        self.gather_groups = stats.counter("gather_groups", "groups", "operand gathers issued")
        self.swap_waits = stats.counter(
            "swap_waits", "swaps", "stream boundaries that waited for the next fill"
        )
        self.kernels = self.tracker("kernel_requests")
        self.fills = self.tracker("fill_groups")
        self.done = Event(self.env)
        self.stream_start: list[int] = []
        self._tag = 0
        self._fill_left = [0, 0]
        self._fill_done: list[Event | None] = [None, None]
        self.process(self.run())
        self.process(self._collect_acks())

    def _next_tag(self) -> int:
        self._tag += 1
        return self._tag

    def _start_fill(self, stream: StreamWork, buffer: int) -> Generator[Event, Any, None]:
        """Issue the fill groups of `stream` into `buffer` (returns once they are sent)."""
        lanes = self.config.simd_width
        groups = -(-stream.rays // lanes)
        self._fill_left[buffer] = groups
        self._fill_done[buffer] = Event(self.env)
        if groups == 0:
            self._fill_done[buffer].succeed()  # type: ignore[union-attr]
        for group in range(groups):
            count = min(lanes, stream.rays - group * lanes)
            request = AfuRequest(
                self._next_tag(),
                -1,
                group,
                buffer,
                "sequential",
                (),
                group * lanes,
                1,
                count,
                True,
                self.config.record_bytes,
            )
            self.fills.register(request)
            self.fill_groups.value += 1
            yield self.afu.send(request)

    def _collect_acks(self) -> Generator[Event, Any, None]:
        if not self.acks.connected:
            return
        while True:
            ack = yield self.acks.recv()
            request = self.fills.answer(ack.tag)
            buffer = request.buffer
            self._fill_left[buffer] -= 1
            event = self._fill_done[buffer]
            if self._fill_left[buffer] == 0 and event is not None:
                event.succeed()

    def run(self) -> Generator[Event, Any, None]:
        streams = self.streams
        lanes = self.config.simd_width
        if streams:
            self.timeline.enter(Cause.DRAM_WAIT)
            yield from self._start_fill(streams[0], 0)
            yield self._fill_done[0]  # type: ignore[misc]
        for index, stream in enumerate(streams):
            active = index % 2
            self.stream_start.append(self.now)
            self.timeline.enter(Cause.BUSY)
            yield self.afu.send(ActiveBuffer(active))
            if index + 1 < len(streams):
                yield from self._start_fill(streams[index + 1], 1 - active)
            for step in stream.steps:
                if step.scene_bytes:
                    yield self.scratchpad.send(
                        ScratchpadStage(step.step, step.scene_address, step.scene_bytes)
                    )
                request = KernelRequest(step.step, step.kernel, len(step.ray_ids), step.n_active)
                self.kernels.register(request, tag=step.step)
                yield self.kernel.send(request)
                for group in range(-(-len(step.ray_ids) // lanes)):
                    slots = step.ray_ids[group * lanes : (group + 1) * lanes]
                    self.gather_groups.value += 1
                    yield self.afu.send(
                        AfuRequest(
                            self._next_tag(),
                            step.step,
                            group,
                            active,
                            "gather",
                            tuple(slots),
                            data_bytes=self.config.operand_bytes,
                        )
                    )
                self.timeline.enter(Cause.KERNEL_DEPENDENCY)
                finished = yield self.kernel_done.recv()
                self.kernels.answer(finished.step)
                self.timeline.enter(Cause.BUSY)
                self.step_count.value += 1
            if index + 1 < len(streams):
                fill = self._fill_done[1 - active]
                if fill is not None and not fill.processed:
                    self.swap_waits.value += 1
                    self.timeline.enter(Cause.BUFFER_SWAP_WAIT)
                    yield fill
            self.stream_count.value += 1
        self.timeline.enter(Cause.IDLE)
        self.done.succeed(self.now)


def double_buffer_cycles(
    first_fill_cycles: int, compute_cycles: Sequence[int], fill_cycles: Sequence[int]
) -> tuple[int, list[int]]:
    """Stream-level fast rule: total cycles and swap wait per boundary.

    Stream s computes for ``compute_cycles[s]``; the fill of stream s+1 starts with it and takes
    ``fill_cycles[s+1]`` (``fill_cycles[0]`` is unused; the first fill takes
    `first_fill_cycles`, not overlapped). Each boundary waits max(0, fill - compute).
    """
    now = first_fill_cycles
    waits: list[int] = []
    for index, compute in enumerate(compute_cycles):
        end = now + compute
        if index + 1 < len(compute_cycles):
            ready = now + fill_cycles[index + 1]
            waits.append(max(0, ready - end))
            end = max(end, ready)
        now = end
    return now, waits


__all__ = [
    "FastMemorySide",
    "MemoryLinks",
    "StepWork",
    "StreamControl",
    "StreamControlConfig",
    "StreamWork",
    "build_memory_side",
    "double_buffer_cycles",
    "wire_memory_side",
]
