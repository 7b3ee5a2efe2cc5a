"""Replay: stream control reading workload records and driving the StreamRay blocks.

A recorded stream (`workloads.workload_format.StreamSteps`) becomes a `StreamJob`: its ray
working set (records the fill moves into the idle ray buffer) and one `StepJob` per filter
step (kernel, ray ids in stream order, the partition's verdicts, the scene record to stage).
Stream control then, per stream (double-buffered, buffer ``index mod 2`` active):

1. announces the active buffer to the AFU (`ActiveBuffer`) and takes the **next stream from
   the work queue**, starting its fill into the idle buffer (sequential AFU fills, one per N
   records, acknowledged by the ray buffer) while
2. the filter steps of the active stream run one after another: stage the scene record in the
   scratchpad for broadcast (`ScratchpadStage`), send the kernel request with the step's
   verdicts (`MaskedKernelRequest`: kernel control prices the partition from them), send one
   gather `AfuRequest` per SIMD group with the actual ray ids (bank conflicts come from them),
   wait for `KernelDone`. The lanes' results go back through the interconnect to the AFU,
   which scatters them into the buffer;
3. at the boundary it waits for the fill (`BUFFER_SWAP_WAIT`). The first fill is not
   overlapped (`DRAM_WAIT`).

Two implementations of the one protocol, with the same link latencies (the config's `links`):
- `ReplayStreamControl`, a SimPy block (detailed mode, with the SimPy blocks);
- `FastStreamControl`, a logic on a `streamray_des.kernel.fast_engine.FastEngine`, together
  with the blocks' fast logics (`components.fast_compute.FastCompute` for kernel control and
  the filter engine, `components.fast_dram.FastDram`, the memory side's).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Generator, Iterable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
from simpy.events import Event

from components.afu import FILL_STEP, ActiveBuffer, AfuRequest, StepGathers
from components.dram import DramRequest, DramResponse
from components.kernel_control import feeds_next_step
from components.messages import (
    KernelDone,
    KernelRequest,
    MaskedKernelRequest,
)
from components.ray_buffer import GroupAck
from components.scratchpad import ScratchpadStage
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_FRAME
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.trace import Cause
from workloads.ray_layout import KERNEL_RAY_ACCESS, AddressMap, field_bytes
from workloads.recorder import KERNEL_NAMES as KERNELS

#: Bytes a lane's result carries to the ray buffer (`LaneResult.size_bytes`).
LANE_RESULT_BYTES = 16


# =============================================================================== jobs
@dataclass(frozen=True)
class StepJob:
    """One recorded filter step as the hardware runs it.

    step: core-unique, increasing step id; ray_ids: buffer slots in stream order; mask: the
    partition's verdict per id; operand_bytes: the ray-record bytes the kernel reads;
    scene_address/scene_bytes: the record to stage (0 bytes: none); feeds_next: the next
    step of the stream takes this step's output (`kernel_control.feeds_next_step`).
    """

    step: int
    kernel: str
    stage: int
    generation: int
    ray_ids: tuple[int, ...]
    mask: tuple[bool, ...]
    operand_bytes: int
    scene_address: int = 0
    scene_bytes: int = 0
    #: ray_ids as an int64 array (fast path; made from ray_ids when not given)
    slots: Any = field(default=None, compare=False, repr=False)
    feeds_next: bool = True

    @property
    def n_active(self) -> int:
        return self.mask.count(True)

    def slot_array(self) -> Any:
        """`ray_ids` as an int64 numpy array."""
        if self.slots is None:
            object.__setattr__(self, "slots", np.asarray(self.ray_ids, dtype=np.int64))
        return self.slots


@dataclass(frozen=True)
class StreamJob:
    """One stream: its id, its ray working set (records to fill) and its steps."""

    stream_id: int
    rays: int
    primary_rays: int
    traced_rays: int
    steps: tuple[StepJob, ...]


_OBJECT_REGION = {
    "box_test": "nodes",
    "triangle_test": "triangles",
    "lambert_direct": "materials",
    "lambert_indirect": "materials",
    "dielectric": "materials",
    "coupled": "materials",
}


def scene_address_map(
    node_total: int, slot_count: int, materials: int, capacity: int
) -> AddressMap:
    """The workload's address map from its BVH sizes (`AddressMap.build` needs only these)."""
    bvh = SimpleNamespace(node_total=int(node_total), slot_count=int(slot_count))
    return AddressMap.build(bvh, materials, capacity)  # type: ignore[arg-type]


def stream_job(steps: Any, address_map: AddressMap, step_base: int) -> StreamJob:
    """A `StreamJob` from a stream's `StreamSteps` (steps numbered from `step_base`)."""
    count = int(steps.step_count)
    offsets = np.asarray(steps.ray_offsets)
    ids = np.asarray(steps.ray_ids, dtype=np.int64)
    active = np.asarray(steps.active, dtype=bool)
    kernels = np.asarray(steps.kernel)
    object_ids = np.asarray(steps.object_id, dtype=np.int64)
    addresses = np.full(count, -1, dtype=np.int64)
    sizes = np.zeros(count, dtype=np.int64)
    for name, region_name in _OBJECT_REGION.items():
        chosen = np.flatnonzero(kernels == KERNELS.index(name))
        if chosen.size:
            region = address_map.memory.region(region_name)
            found, size = region.addresses(object_ids[chosen])
            addresses[chosen] = found
            sizes[chosen] = size
    read_bytes = {name: max(4, field_bytes(KERNEL_RAY_ACCESS[name][0])) for name in KERNELS}
    names = [KERNELS[k] for k in kernels.tolist()]
    id_list = ids.tolist()
    active_list = active.tolist()
    off = offsets.tolist()
    generations = np.asarray(steps.generation).tolist()
    stages = np.asarray(steps.stage).tolist()
    scene_addresses = np.maximum(addresses, 0).tolist()
    scene_sizes = sizes.tolist()
    feeds = feeds_next_step(kernels, KERNELS, steps.generation, offsets, ids).tolist()
    jobs = [
        StepJob(
            step_base + index,
            names[index],
            stages[index],
            generations[index],
            tuple(id_list[off[index] : off[index + 1]]),
            tuple(active_list[off[index] : off[index + 1]]),
            read_bytes[names[index]],
            scene_addresses[index],
            scene_sizes[index],
            ids[off[index] : off[index + 1]],
            feeds[index],
        )
        for index in range(count)
    ]
    working_set = int(ids.max()) + 1 if ids.size else 0
    primary, traced = stream_ray_counts(steps)
    return StreamJob(int(steps.stream_id), working_set, primary, traced, tuple(jobs))


def stream_jobs(source: Any, streams: int | None = None, tally: Any = None) -> list[StreamJob]:
    """The `StreamJob`s of `source`'s first `streams` streams (all if None), their steps
    numbered across the queue, each stream's steps also added to `tally` (a `LaneTally`) if
    given; a source with no stream is bad input."""
    jobs: list[StreamJob] = []
    base = 0
    for steps in source.streams:
        if streams is not None and len(jobs) >= streams:
            break
        if tally is not None:
            tally.add(steps)
        job = stream_job(steps, source.address_map, base)
        base += len(job.steps)
        jobs.append(job)
    if not jobs:
        raise BadInputError(source.scene, "streams", "the workload holds no streams")
    return jobs


def stream_ray_counts(steps: Any) -> tuple[int, int]:
    """(camera rays, traced rays) of a stream's `StreamSteps`: from its ``meta`` (rays per
    generation), else the first step's rays."""
    meta = dict(getattr(steps, "meta", None) or {})
    per_generation = meta.get("generation_rays") or []
    if per_generation:
        primary = int(per_generation[0])
    else:
        offsets = np.asarray(steps.ray_offsets)
        primary = int(offsets[1] - offsets[0]) if offsets.size > 1 else 0
    traced = int(meta.get("rays", sum(per_generation) if per_generation else primary))
    return primary, traced


class WorkQueue:
    """Streams waiting for a core: each core's stream control takes the next when it can."""

    def __init__(
        self, jobs: Iterable[StreamJob], progress: Callable[[int], None] | None = None
    ) -> None:
        self._jobs: deque[StreamJob] = deque(jobs)
        self.handed: list[tuple[int, int, int]] = []  # (stream id, core, cycle)
        self._progress = progress  # told 1 each time a core finishes a stream

    def stream_done(self) -> None:
        """A core finished a stream (its last step's `KernelDone` came back)."""
        if self._progress is not None:
            self._progress(1)

    def take(self, core: int, cycle: int) -> StreamJob | None:
        """The next stream for `core` at `cycle`, or None when the queue is empty."""
        if not self._jobs:
            return None
        job = self._jobs.popleft()
        self.handed.append((job.stream_id, core, cycle))
        return job


def fill_requests(
    job: StreamJob, buffer: int, lanes: int, record_bytes: int, tags: Any
) -> list[AfuRequest]:
    """The sequential fill `AfuRequest`s of `job` into `buffer`, one per N records."""
    groups = -(-job.rays // lanes)
    return [
        AfuRequest(
            next(tags),
            FILL_STEP,
            group,
            buffer,
            "sequential",
            (),
            group * lanes,
            1,
            min(lanes, job.rays - group * lanes),
            True,
            record_bytes,
        )
        for group in range(groups)
    ]


def gather_requests(step: StepJob, buffer: int, lanes: int, tags: Any) -> list[AfuRequest]:
    """One gather `AfuRequest` per SIMD group of `step` (element k -> lane k mod N)."""
    ids = step.ray_ids
    return [
        AfuRequest(
            next(tags),
            step.step,
            group,
            buffer,
            "gather",
            ids[group * lanes : (group + 1) * lanes],
            data_bytes=step.operand_bytes,
        )
        for group in range(-(-len(ids) // lanes))
    ]


def kernel_request(step: StepJob) -> MaskedKernelRequest:
    """The kernel request of `step`, with its verdicts (partition and spill pricing)."""
    return MaskedKernelRequest(
        step.step, step.kernel, len(step.ray_ids), step.n_active, step.mask, step.feeds_next
    )


@dataclass
class ControlLog:
    """What one core's stream control saw: per step (job, request sent, done received),
    per stream (id, start cycle), the first fill's and swap waits' cycles, the finish."""

    steps: list[tuple[StepJob, int, int]] = field(default_factory=list)
    streams: list[tuple[int, int]] = field(default_factory=list)
    first_fill_wait: int = 0
    swap_wait: int = 0
    swap_waits: int = 0
    finish: int = 0
    rays: int = 0
    primary_rays: int = 0


def _counter() -> Any:
    value = 0
    while True:
        value += 1
        yield value


# =============================================================================== detailed
#: Stream control's counters: {name: (unit, description)}, for the detailed block and the fast
#: path's rows (`streamray_des.machine.counter_docs`).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "streams": ("streams", "streams completed"),
    "steps": ("steps", "filter steps completed"),
}


class ReplayStreamControl(Block):
    """Stream control as a SimPy block, fed by a `WorkQueue`.

    Out: `afu` (AfuRequest / ActiveBuffer), `kernel` (MaskedKernelRequest), `scratchpad`
    (ScratchpadStage). In: `acks` (GroupAck), `kernel_done` (KernelDone). `done` fires when
    the queue is empty and the last stream has finished.
    """

    def __init__(
        self,
        parent: Block | Simulation,
        name: str,
        *,
        core: int,
        queue: WorkQueue,
        simd_width: int,
        record_bytes: int,
    ) -> None:
        super().__init__(parent, name)
        self.core = core
        self.queue = queue
        self.simd_width = simd_width
        self.record_bytes = record_bytes
        self.afu = self.out_port("afu")
        self.kernel = self.out_port("kernel", KernelRequest)
        self.scratchpad = self.out_port("scratchpad", ScratchpadStage)
        self.acks = self.in_port("acks", GroupAck)
        self.kernel_done = self.in_port("kernel_done", KernelDone)
        self.stream_count = self.stats.counter("streams", *COUNT_DOCS["streams"])
        self.step_count = self.stats.counter("steps", *COUNT_DOCS["steps"])
        self.log = ControlLog()
        self.kernels = self.tracker("kernel_requests")
        self.fills = self.tracker("fill_groups")
        self.done = Event(self.env)
        self._tags = _counter()
        self._fill_left = [0, 0]
        self._fill_done: list[Event | None] = [None, None]
        self.process(self.run())
        self.process(self._collect_acks())

    def _fill(self, job: StreamJob, buffer: int) -> Generator[Event, Any, None]:
        requests = fill_requests(job, buffer, self.simd_width, self.record_bytes, self._tags)
        self._fill_left[buffer] = len(requests)
        event = self._fill_done[buffer] = Event(self.env)
        if not requests:
            event.succeed()
        for request in requests:
            self.fills.register(request)
            yield self.afu.send(request)

    def _collect_acks(self) -> Generator[Event, Any, None]:
        while True:
            ack = yield self.acks.recv()
            buffer = self.fills.answer(ack.tag).buffer
            self._fill_left[buffer] -= 1
            event = self._fill_done[buffer]
            if self._fill_left[buffer] == 0 and event is not None:
                event.succeed()

    def run(self) -> Generator[Event, Any, None]:
        log = self.log
        current = self.queue.take(self.core, self.now)
        if current is not None:
            self.timeline.enter(Cause.DRAM_WAIT)
            yield from self._fill(current, 0)
            yield self._fill_done[0]  # type: ignore[misc]
            log.first_fill_wait = self.now
        index = 0
        while current is not None:
            active = index % 2
            log.streams.append((current.stream_id, self.now))
            log.rays += current.traced_rays
            log.primary_rays += current.primary_rays
            self.timeline.enter(Cause.BUSY)
            yield self.afu.send(ActiveBuffer(active))
            following = self.queue.take(self.core, self.now)
            if following is not None:
                yield from self._fill(following, 1 - active)
            for step in current.steps:
                if step.scene_bytes:
                    yield self.scratchpad.send(
                        ScratchpadStage(step.step, step.scene_address, step.scene_bytes)
                    )
                request = kernel_request(step)
                self.kernels.register(request, tag=step.step)
                sent = self.now
                yield self.kernel.send(request)
                for gather in gather_requests(step, active, self.simd_width, self._tags):
                    yield self.afu.send(gather)
                self.timeline.enter(Cause.KERNEL_DEPENDENCY)
                finished = yield self.kernel_done.recv()
                self.kernels.answer(finished.step)
                log.steps.append((step, sent, self.now))
                self.timeline.enter(Cause.BUSY)
                self.step_count.value += 1
            if following is not None:
                fill = self._fill_done[1 - active]
                if fill is not None and not fill.processed:
                    waited_from = self.now
                    self.timeline.enter(Cause.BUFFER_SWAP_WAIT)
                    yield fill
                    if self.now > waited_from:  # a fill done this cycle kept no one waiting
                        log.swap_wait += self.now - waited_from
                        log.swap_waits += 1
            self.stream_count.value += 1
            self.queue.stream_done()
            current = following
            index += 1
        self.timeline.enter(Cause.IDLE)
        log.finish = self.now
        self.done.succeed(self.now)


class DramPort(Block):
    """One requester's door to the shared DRAM: forwards each request at once (`submit`) and
    sends its answer back on `responses` (tags wrapped per core, so cores never collide)."""

    def __init__(self, parent: Block | Simulation, name: str, dram: Any, core: int) -> None:
        super().__init__(parent, name)
        self.dram = dram
        self.core = core
        self.requests = self.in_port("requests", DramRequest)
        self.responses = self.out_port("responses", DramResponse)
        self.process(self._serve())

    def _serve(self) -> Generator[Event, Any, None]:
        while True:
            request: DramRequest = yield self.requests.recv()
            wrapped = DramRequest(
                request.address,
                request.is_write,
                request.length_bytes,
                (self.core, self.name, request.tag),
                request.source,
            )
            event = self.dram.submit_request(wrapped)
            self.env.process(self._answer(event))

    def _answer(self, event: Event) -> Generator[Event, Any, None]:
        response: DramResponse = yield event
        yield self.responses.send(
            DramResponse(
                response.tag[2],
                response.address,
                response.is_write,
                response.done_cycle,
                response.latency_cycles,
                response.length_bytes,
            )
        )


# =============================================================================== fast
class FastStreamControl:
    """Stream control's protocol as a `FastEngine` logic (same order and latencies as
    `ReplayStreamControl`). A step's gathers go to the AFU as one `StepGathers`, or straight
    to its pricer with the kernel request to kernel control when their batches would run
    next (`_hand_on`); its stage goes last."""

    def __init__(self, core: int, queue: WorkQueue, simd_width: int, record_bytes: int) -> None:
        self.core = core
        self.queue = queue
        self.simd_width = simd_width
        self.record_bytes = record_bytes
        self.log = ControlLog()
        self._tags = _counter()
        self._fill_left = [0, 0]
        self._fill_buffer: dict[int, int] = {}
        self.current: StreamJob | None = None
        self.following: StreamJob | None = None
        self.index = 0
        self.step_index = 0
        self.state = "start"
        self.sent_at = 0
        self.wait_from = 0
        self.finished = False
        self.counts = {"streams": 0, "steps": 0}
        self._direct: tuple[Any, ...] | None = None  # `_direct_routes`, once known

    at: Any
    emit: Any
    fast_engine: Any
    fast_name: str

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, GroupAck):
            return (0, msg.tag)
        return (1,)

    def start(self) -> None:
        self.fast_engine.push(0, self, "start", (1,))

    def _fill(self, now: int, job: StreamJob, buffer: int) -> None:
        requests = fill_requests(job, buffer, self.simd_width, self.record_bytes, self._tags)
        self._fill_left[buffer] = len(requests)
        for request in requests:
            self._fill_buffer[request.tag] = buffer
            self.emit("afu", now, request)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.fast_engine.now
        for _key, msg in batch:
            if isinstance(msg, GroupAck):
                self._fill_left[self._fill_buffer.pop(msg.tag)] -= 1
            elif isinstance(msg, KernelDone):
                self.log.steps.append((self.current.steps[self.step_index], self.sent_at, now))  # type: ignore[union-attr]
                self.counts["steps"] += 1
                self.step_index += 1
                self.state = "steps"
            elif msg == "start":
                self.current = self.queue.take(self.core, now)
                if self.current is None:
                    self._done(now)
                    return
                self._fill(now, self.current, 0)
                self.state = "first_fill"
        self._advance(now)

    def _hand_on(self, now: int, step: StepJob, active: int, request: Any) -> bool:
        """The step's gathers and kernel request, sent at `now` as the batch's last acts (but
        for the step's stage, sent after them: it only opens a DRAM read, ordered by its own
        delivery cycle and rank), handed straight to the AFU's pricer and to kernel control
        when their batches would run next (`FastEngine.claim_next`), the AFU's first: no
        `StepGathers`, and no wait in the heap. False (nothing sent) if the AFU's batch would
        not run next or the routes do not allow it; kernel control's request waits if its
        batch would not."""
        direct = self._direct
        if direct is None:
            direct = self._direct = self._direct_routes()
        if not direct:
            return False
        pricer, afu, to_afu, compute, to_kernel = direct
        engine = self.fast_engine
        if not engine.claim_next(now + to_afu, afu):
            return False
        pricer.take_gathers(step.step, step.slot_array(), active, step.operand_bytes, now + to_afu)
        if engine.claim_next(now + to_kernel, compute):
            compute.handle([(None, request)])
        else:
            self.emit("kernel", now, request)
        return True

    def _direct_routes(self) -> tuple[Any, ...]:
        """(the AFU's eager pricer, the AFU, its latency, kernel control, its latency) if the
        gathers and requests can be handed on (`_hand_on`: the AFU's batch comes first), else
        ()."""
        engine = self.fast_engine
        afu, to_afu, afu_function = engine.target(self.fast_name, "afu")
        compute, to_kernel, kernel_function = engine.target(self.fast_name, "kernel")
        pricer = getattr(afu, "pricer", None)
        if afu_function or kernel_function or pricer is None or not pricer.eager:
            return ()
        if (to_afu, afu.fast_rank) >= (to_kernel, compute.fast_rank):
            return ()
        return (pricer, afu, to_afu, compute, to_kernel)

    def _done(self, now: int) -> None:
        self.log.finish = now
        self.finished = True
        self.state = "done"

    def _advance(self, now: int) -> None:
        while True:
            if self.state == "first_fill":
                if self._fill_left[0]:
                    return
                self.log.first_fill_wait = now
                self.state = "stream"
            if self.state == "stream":
                job = self.current
                assert job is not None
                active = self.index % 2
                self.log.streams.append((job.stream_id, now))
                self.log.rays += job.traced_rays
                self.log.primary_rays += job.primary_rays
                self.emit("afu", now, ActiveBuffer(active))
                self.following = self.queue.take(self.core, now)
                if self.following is not None:
                    self._fill(now, self.following, 1 - active)
                self.step_index = 0
                self.state = "steps"
            if self.state == "steps":
                job = self.current
                assert job is not None
                if self.step_index < len(job.steps):
                    step = job.steps[self.step_index]
                    active = self.index % 2
                    self.sent_at = now
                    self.state = "kernel"
                    request = kernel_request(step)
                    if not (step.ray_ids and self._hand_on(now, step, active, request)):
                        self.emit("kernel", now, request)
                        if step.ray_ids:  # one message for the step's gathers (one per group)
                            gathers = StepGathers(
                                step.step,
                                step.slot_array(),
                                active,
                                step.operand_bytes,
                                self.simd_width,
                            )
                            self.emit("afu", now, gathers)
                    if step.scene_bytes:  # the batch's last act (the system's route says so)
                        stage = ScratchpadStage(step.step, step.scene_address, step.scene_bytes)
                        self.emit("scratchpad", now, stage)
                    return
                self.state = "swap"
                self.wait_from = now
            if self.state == "swap":
                if self.following is not None:
                    buffer = 1 - self.index % 2
                    if self._fill_left[buffer]:
                        return
                    if now > self.wait_from:
                        self.log.swap_wait += now - self.wait_from
                        self.log.swap_waits += 1
                self.counts["streams"] += 1
                self.queue.stream_done()
                self.current = self.following
                self.index += 1
                if self.current is None:
                    self._done(now)
                    return
                self.state = "stream"
                continue
            return


def require_finished(controls: Sequence[Any]) -> None:
    """Raise if a core's stream control did not finish (a model bug, never user input)."""
    for control in controls:
        if not (control.finished if hasattr(control, "finished") else control.done.triggered):
            raise ModelError(f"stream control of core {control.core} did not finish")


# =============================================================================== workloads


@dataclass
class WorkloadSource:
    """Recorded streams to replay: the scene's name, its address map, the streams (lazy, in
    id order), how many the workload holds, and the tracer's frame settings."""

    scene: str
    address_map: AddressMap
    streams: Iterable[Any]
    streams_total: int
    settings: dict[str, Any]


def recording_tracer(
    scene_name: str,
    stream_size: tuple[int, int],
    *,
    width: int,
    height: int,
    spp: int,
    max_depth: int | None,
    seed: int,
    simd_width: int,
) -> tuple[Any, Any, AddressMap]:
    """(scene, stream tracer, address map) for tracing `scene_name`'s frame with recording."""
    from scenes import load_scene
    from scenes.model import RenderSettings
    from workloads.tracer import StreamTracer

    scene = load_scene(scene_name)
    settings = RenderSettings(
        width=width,
        height=height,
        spp=spp,
        max_depth=max_depth if max_depth is not None else scene.render.max_depth,
    )
    tracer = StreamTracer(scene, settings, seed, simd_width, stream_size)
    capacity = stream_size[0] * stream_size[1]
    return scene, tracer, AddressMap.build(tracer.bvh, len(scene.materials), capacity)


def traced_workload(
    scene_name: str,
    stream_size: tuple[int, int],
    *,
    width: int = DEFAULT_FRAME[0],
    height: int = DEFAULT_FRAME[1],
    spp: int = DEFAULT_FRAME[2],
    max_depth: int | None = None,
    seed: int = 0,
    simd_width: int = 12,
) -> WorkloadSource:
    """Trace `scene_name`'s frame (every tile, `spp` samples) with recording on, lazily."""
    from workloads.frame_sampling import choose_tiles, trace_passes
    from workloads.workload_format import steps_from_pass, stream_id_of

    scene, tracer, address_map = recording_tracer(
        scene_name, stream_size, width=width, height=height, spp=spp,
        max_depth=max_depth, seed=seed, simd_width=simd_width,
    )  # fmt: skip
    sample = choose_tiles(width, height, stream_size, None, seed)
    tiles = sample.streams(stream_size)

    def streams() -> Iterable[Any]:
        for tile_index, sample_index, result in trace_passes(
            tracer, tiles, spp, record=True, threads=1
        ):
            yield steps_from_pass(stream_id_of(tile_index, sample_index, spp), result, tile_index)

    return WorkloadSource(
        scene.name,
        address_map,
        streams(),
        len(tiles) * spp,
        {
            "width": width,
            "height": height,
            "spp": spp,
            "max_depth": tracer.settings.max_depth,
            "stream_size": f"{stream_size[0]}x{stream_size[1]}",
            "seed": seed,
        },
    )


def recorded_workload(directory: Any) -> WorkloadSource:
    """The streams of a workload directory (`workloads.workload_reader.WorkloadReader`)."""
    from workloads.workload_reader import WorkloadReader

    reader = WorkloadReader(directory)
    manifest = reader.manifest
    settings = dict(manifest.get("settings", {}))
    bvh = settings.get("bvh", {})
    scene = manifest.get("scene", {})
    try:
        width, height = (int(v) for v in str(settings["stream_size"]).split("x"))
        address_map = scene_address_map(
            int(bvh["node_total"]),
            int(bvh["slot_count"]),
            len(scene.get("materials", [1])),
            width * height,
        )
    except (KeyError, ValueError) as error:
        raise BadInputError(directory, "manifest.json", f"settings lack {error}") from None
    return WorkloadSource(
        str(scene.get("name", "?")), address_map, iter(reader), len(reader), settings
    )
