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
- `FastStreamControl`, plus `FastCompute` (kernel control and filter engine at one event per
  SIMD group, `kernel_control.phase_barrier` and `filter_accelerator.group_span`) and
  `components.fast_dram.FastDram` (the DRAM block's clocking over the same `DramEngine`):
  logics on a `streamray_des.kernel.fast_engine.FastEngine`, together with the memory side's
  own fast logics.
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
from components.fast_pricing import W_AFU_TO_BUFFER
from components.filter_accelerator import (
    ADDRESS_KINDS,
    LANE_OP_KINDS,
    SpillPorts,
    group_span,
    spill_accesses_per_pass,
    spill_accesses_per_record,
)
from components.interconnect import CAUSE_NAMES
from components.kernel_control import (
    SPILL_GROUP,
    ComputeParams,
    MicroCodeStore,
    feeds_next_step,
    plan_request,
    step_end,
    step_overlaps,
)
from components.messages import (
    AddressToAfu,
    KernelDone,
    KernelRequest,
    LaneResult,
    MaskedKernelRequest,
    TimedLaneOperand,
)
from components.ray_buffer import GroupAck
from components.scratchpad import ScratchpadStage
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_FRAME
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.trace import Cause
from streamray_des.machine.kernel_loop import (
    ADDRESSES,
    CAUSE_STALL,
    DONE,
    E_ELEMENTS,
    E_GROUP,
    E_MASK,
    K_BANKS,
    K_CAUSES,
    K_DELAY,
    K_EAGER,
    K_ENTRY,
    K_FIRSTS,
    K_LANES,
    K_OVERLAP,
    K_PHASE,
    K_PHASE_END,
    K_RESIDENT,
    K_RESULT_END,
    K_SPILL_CYCLES,
    K_SYNC,
    K_WAIT_ELEMENTS,
    K_WAIT_GROUP,
    N_CAUSES,
    N_STATE,
    RESULTS,
    SPILL,
    WAITING,
    plan_arrays,
    run_groups,
)
from workloads.ray_layout import KERNEL_RAY_ACCESS, AddressMap, field_bytes
from workloads.recorder import KERNEL_NAMES as KERNELS

#: Plans kernel control keeps (by kernel and verdicts) before it starts afresh: a conf 64x64
#: stream has ~5,000 distinct masks, so at 4,096 the cache cleared inside a stream and rebuilt
#: its common plans.
PLAN_CACHE_SIZE = 16384

#: Steps whose gathers' slots and operand records kernel control holds before it forgets
#: those before the last (a run reads only its current step's).
STEPS_HELD = 16

#: Bytes a lane's result carries to the ray buffer (`LaneResult.size_bytes`).
LANE_RESULT_BYTES = 16

_group_span = python_of(group_span)
_step_end = python_of(step_end)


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
BUSY = Cause.BUSY.value
#: An operand record's cause code, by the cause's name (`CAUSE_NAMES`).
CAUSE_CODES = {name: code for code, name in enumerate(CAUSE_NAMES)}
#: A record row of no operands.
NO_RECORD = (0, -1, 0, 0)
PARTITION_WORK = Cause.PARTITION.value
BANK_CONFLICT = Cause.BANK_CONFLICT.value
KERNEL_DEPENDENCY = Cause.KERNEL_DEPENDENCY.value


class _CompiledIssue:
    """One `GroupIssue` as `FastCompute` runs it: the tuple (group, elements, needs operands,
    initiation interval, cycles to its end, address group (-1: none), address elements,
    address offsets, the issue), and the counts one run of it adds, whatever the timing.
    Memoised by the issue's identity (phase plans share their issues)."""

    __slots__ = ("entry", "issue", "targets", "values")

    def __init__(self, issue: Any, cache: _PlanCache) -> None:
        self.issue = issue  # kept: issues are memoised by identity
        ii = issue.initiation_interval
        # what one run adds, as (target, value): a target is a counter (`_PlanCache.targets`)
        adds: list[tuple[tuple[Any, ...], int]] = [
            (("counts", "groups_issued"), 1),
            (("counts", "microcode_reads"), ii),
        ]
        if issue.group == SPILL_GROUP:
            if ii:
                adds.append((("by_cause", issue.work), ii))
            for lane, records in enumerate(issue.spill):
                if records:
                    adds.append((("lane_counts", "spill_records", lane), records))
                    accesses = records * cache.spill_accesses
                    adds.append((("lane_counts", "spill_bank_accesses", lane), accesses))
            self.entry = None
            self.targets, self.values = cache.targets(adds)
            return
        slots = issue.partition_slots
        for cause, length in ((issue.work, ii - slots), (PARTITION_WORK, slots)):
            if length:
                adds.append((("by_cause", cause), length))
        lane_ops, address_ops = cache.split_ops(issue.ops)
        adds += [(("ops_by_size", kind, issue.elements), count) for kind, count in lane_ops]
        reads, writes = issue.rf_reads, issue.rf_writes
        if issue.mask:
            reads += cache.record_words
            writes += cache.record_words
            for lane, verdict in enumerate(issue.mask):
                moved = "moves_active" if verdict else "moves_inactive"
                adds.append((("lane_counts", moved, lane), 1))
        if reads or writes:
            adds.append((("rf_by_size", "rf_reads", issue.elements), reads))
            adds.append((("rf_by_size", "rf_writes", issue.elements), writes))
        address_group = -1
        if issue.address_group >= 0 and issue.address_elements:
            address_group = issue.address_group
            adds += [(("ops_by_size", kind, issue.address_elements), n) for kind, n in address_ops]
        self.targets, self.values = cache.targets(adds)
        self.entry = (
            issue.group,
            issue.elements,
            issue.needs_operands,
            ii,
            _group_span(issue.latency_cycles, ii),
            address_group,
            issue.address_elements,
            issue.address_offsets,
            issue,
        )


class _CompiledPlan:
    """A request's phases as the pairs (group entries, spill pass) `FastCompute` runs, and
    the compiled issues whose counts a run adds. A phase's spill pass is None or (records
    per lane as an int64 array, its issue slots: `filter_accelerator.spill_cycles`)."""

    __slots__ = ("entries", "issues", "loop", "phases", "spills")

    def __init__(self, phases: list[Any], cache: _PlanCache) -> None:
        self.issues: list[_CompiledIssue] = []
        self.phases: list[tuple[list[Any], tuple[Any, int] | None]] = []
        for phase in phases:
            entries = []
            for issue in phase.groups:
                part = cache.issue(issue)
                self.issues.append(part)
                entries.append(part.entry)
            spill = None
            if phase.spill is not None:
                self.issues.append(cache.issue(phase.spill))
                records = np.asarray(phase.spill.spill, dtype=np.int64)
                spill = (records, phase.spill.initiation_interval)
            self.phases.append((entries, spill))
        #: the group entries in the loop's order (its `entries` rows) and each phase's spill
        #: pass, for the parts the loop leaves to `FastCompute`
        self.entries = [entry for groups, _spill in self.phases for entry in groups]
        self.spills = [spill for _groups, spill in self.phases]
        #: `streamray_des.machine.kernel_loop`'s arrays, with the groups its records cover and the
        #: results its groups send (elements, groups)
        entries_array, phase_array = plan_arrays(self.phases)
        masked = entries_array[entries_array[:, E_MASK] > 0]
        groups = int(entries_array[:, E_GROUP].max()) + 1 if len(entries_array) else 1
        result_elements = int(masked[:, E_ELEMENTS].sum())
        self.loop = (entries_array, phase_array, groups, result_elements, len(masked))


class _PlanCache:
    """Kernel control's compiled plans for one compute configuration and micro-code store,
    shared by every `FastCompute` of the process (runs, cores and streams alike): a plan is a
    function of its request's kernel and verdicts, and of nothing a run changes. Each
    `FastCompute` counts the runs of the plans it takes itself."""

    def __init__(self, params: ComputeParams, microcode: MicroCodeStore) -> None:
        self.params = params
        self.microcode = microcode  # kept: caches are found by the store's identity
        self.lanes = params.simd_width
        self.record_words = params.accelerator.record_words
        self.spill_accesses = spill_accesses_per_record(params.accelerator)
        self.spill_accesses_per_pass = spill_accesses_per_pass(params.accelerator)
        self.plans: dict[Any, _CompiledPlan] = {}
        #: per kernel, `plan_request`'s phase cache; per group issue (by identity), compiled
        self.phase_plans: dict[str, dict[Any, Any]] = {}
        self.issues: dict[int, _CompiledIssue] = {}
        self.ops: dict[int, tuple[Any, list[tuple[str, int]], list[tuple[str, int]]]] = {}
        #: the counters compiled issues add to, each once, by its index (`targets`)
        self.counters: list[tuple[Any, ...]] = []
        self._counter_index: dict[tuple[Any, ...], int] = {}

    def targets(self, adds: list[tuple[tuple[Any, ...], int]]) -> tuple[Any, Any]:
        """(counter indices, values) arrays of a compiled issue's (counter, value) adds: a
        counter is ("counts", name), ("by_cause", cause), ("ops_by_size", kind, group size),
        ("rf_by_size", name, group size) or ("lane_counts", name, lane), in `FastCompute`'s
        tallies."""
        index = self._counter_index
        for counter, _value in adds:
            if counter not in index:
                index[counter] = len(self.counters)
                self.counters.append(counter)
        return (
            np.array([index[counter] for counter, _ in adds], dtype=np.int64),
            np.array([value for _, value in adds], dtype=np.int64),
        )

    def plan(self, request: MaskedKernelRequest) -> _CompiledPlan:
        """`plan_request`'s phases for `request`, compiled, memoised by (kernel, verdicts): a
        plan does not depend on the step but for the step id it stamps, and kernel control
        takes the step from the request."""
        key = (
            request.kernel,
            request.n_elements,
            request.n_active,
            getattr(request, "active_mask", ()),
        )
        plan = self.plans.get(key)
        if plan is None:
            if len(self.plans) >= PLAN_CACHE_SIZE:
                self.plans.clear()
                self.phase_plans.clear()
                self.issues.clear()
            phases = self.phase_plans.setdefault(request.kernel, {})
            micro = self.microcode[request.kernel]
            plan = self.plans[key] = _CompiledPlan(
                plan_request(request, micro, self.params, phases), self
            )
        return plan

    def issue(self, issue: Any) -> _CompiledIssue:
        """`issue` compiled (memoised by identity until the cache is cleared)."""
        part = self.issues.get(id(issue))
        if part is None:
            part = self.issues[id(issue)] = _CompiledIssue(issue, self)
        return part

    def split_ops(self, ops: Any) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
        """A group's (kind, count) ops as lane ops and address ops (memoised per ops tuple,
        found by identity: the micro-code's tuples are shared)."""
        entry = self.ops.get(id(ops))
        if entry is None or entry[0] is not ops:
            lane = [(k, c) for k, c in ops if k not in ADDRESS_KINDS]
            address = [(k, c) for k, c in ops if k in ADDRESS_KINDS]
            entry = self.ops[id(ops)] = (ops, lane, address)
        return entry[1], entry[2]


#: The process's plan caches, by (compute configuration, micro-code store identity).
_PLAN_CACHES: dict[tuple[ComputeParams, int], _PlanCache] = {}
#: Plan caches kept (the oldest is dropped beyond this many configurations): a whole conf
#: 64x64 stream at N = 16 leaves ~5,000 plans holding ~60 MB, so a full cache may hold ~200 MB.
PLAN_CACHES_KEPT = 2


def plan_cache_for(params: ComputeParams, microcode: MicroCodeStore) -> _PlanCache:
    """The shared `_PlanCache` of `params` and `microcode`."""
    key = (params, id(microcode))
    cache = _PLAN_CACHES.get(key)
    if cache is None or cache.microcode is not microcode:
        while len(_PLAN_CACHES) >= PLAN_CACHES_KEPT:
            del _PLAN_CACHES[next(iter(_PLAN_CACHES))]
        cache = _PLAN_CACHES[key] = _PlanCache(params, microcode)
    return cache


class FastCompute:
    """Kernel control and the filter engine at one event per SIMD group (a `FastEngine`
    logic). Timing rules are `kernel_control.step_end` (`phase_barrier`, or the step
    overlap) and `group_span`, with the operands' arrival taken from the memory side as it
    runs; results and (filter_engine placement) addresses are sent to the interconnect at the
    cycles the lanes send them."""

    def __init__(self, params: ComputeParams, microcode: MicroCodeStore) -> None:
        self.params = params
        self.microcode = microcode
        lanes = self.lanes = params.simd_width
        self.queue: deque[MaskedKernelRequest] = deque()
        self.request: MaskedKernelRequest | None = None
        self.t = 0  # the cycle the request's first group may issue (decoded)
        #: step -> per group [operands arrived, latest arrival, lowest lane arriving then, its
        #: cause code (`CAUSE_NAMES`)], recorded when the memory side books the routes (ahead
        #: of the arrivals); a row of 0 operands is no record
        self.records: dict[int, Any] = {}
        self.waiting: tuple[int, int, int] | None = None  # (step, group, elements) incomplete
        self.spill_pending = False  # the phase's groups are issued: its spill pass is next
        #: step -> its slots in stream order and bytes per operand (told by the AFU)
        self.step_slots: dict[int, Any] = {}
        self.operand_bytes: dict[int, int] = {}
        self.pricer: Any = None  # the memory side's `GroupPricer` (set when it is built)
        self.plan_cache = plan_cache_for(params, microcode)
        #: id(plan) -> [plan, runs since the counts were last settled]
        self._runs: dict[int, list[Any]] = {}
        self.plans: Any = None
        self.overlap = False  # the request's last phase may overlap the next step
        self.sync_cycles = params.control.barrier_sync_cycles
        self.operand_wait_cause = params.accelerator.operand_wait_cause
        self.step = -1  # the request's step (a memoised plan's issues carry another's)
        self.by_cause: dict[str, int] = {}
        self.tick_at = NEVER
        #: per kind: {elements in group: op count} (per-lane counts derived at export)
        self.ops_by_size: dict[str, list[int]] = {k: [0] * (lanes + 1) for k in LANE_OP_KINDS}
        self.rf_by_size = {"rf_reads": [0] * (lanes + 1), "rf_writes": [0] * (lanes + 1)}
        self.lane_counts = {
            name: [0] * lanes
            for name in (
                "moves_active",
                "moves_inactive",
                "spill_records",
                "spill_bank_accesses",
                "addresses_sent",
                "results_sent",
                "operands_received",
            )
        }
        self.counts = {
            "requests": 0,
            "groups_issued": 0,
            "microcode_reads": 0,
            "operand_stall_cycles": 0,
        }
        #: the compiled loop's (`streamray_des.machine.kernel_loop`): where its request stands and
        #: the cycles it added per cause code (folded into `by_cause` by `settle`)
        self.loop_state = np.zeros(N_STATE, dtype=np.int64)
        self.loop_state[K_SYNC] = self.sync_cycles
        self.loop_state[K_LANES] = lanes
        self.loop_cause_names = [self.operand_wait_cause, *CAUSE_NAMES[1:], KERNEL_DEPENDENCY, ""]
        self._loop_scratch = np.zeros(lanes, dtype=np.int64)  # ray ids, then per group
        self._loop_misses = np.zeros((0, 3), dtype=np.int64)
        self._no_slots = np.zeros(0, dtype=np.int64)
        self._no_records = np.zeros((0, 4), dtype=np.int64)
        self._loop_start = -1  # the step of a request the loop has not started yet
        #: the lanes' own bank ports the spill pass books (`use_pricer` gives the ray
        #: buffer's); without a memory side, ports of its own (no other traffic)
        self.spill_ports = SpillPorts.private(
            lanes, params.buffer_access_cycles, params.port_recovery_cycles
        )

    at: Any
    emit: Any
    fast_engine: Any

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, KernelRequest):
            return (0, msg.step)
        return (2,)

    def operand(self, cycle: int, operand: TimedLaneOperand) -> None:
        """Lane `operand.lane`'s operand arrives at `cycle` (a message-path element, e.g. a
        capacity miss; told when the interconnect books its route). Wakes kernel control at
        the last arrival of the group it waits for."""
        self.lane_counts["operands_received"][operand.lane] += 1
        arrival = [1, cycle, operand.lane, CAUSE_CODES[operand.cause]]
        self._merge_record(operand.step, operand.group, arrival)

    def _record_rows(self, step: int, group: int) -> Any:
        """`step`'s record rows, with one for `group` (rows of no record added as needed)."""
        rows = self.records.get(step)
        if rows is None or group >= len(rows):
            grown = np.zeros(
                (max(group + 1, 2 * len(rows) if rows is not None else 0), 4), np.int64
            )
            grown[:, 1] = -1
            if rows is not None:
                grown[: len(rows)] = rows
            rows = self.records[step] = grown
        return rows

    def eager_operands(self, step: int, records: Any) -> None:
        """Group g of `step` has ``records[g]`` = [arrived, latest arrival, lowest lane then,
        cause code] from the pricer (elements left to the message path come later)."""
        rows = self.records.get(step)
        if rows is None:
            self.records[step] = records.copy()
        else:  # a record of the message path's came first: the priced ones replace it
            rows = self._record_rows(step, len(records) - 1)
            priced = records[:, 0] > 0
            rows[: len(records)][priced] = records[priced]
        waiting = self.waiting
        if waiting is not None and waiting[0] == step:
            self._check_waiting(step, waiting[1], self.records[step])

    def _merge_record(self, step: int, group: int, new: list[int]) -> None:
        """Fold a record [arrived, latest arrival, its lowest lane, cause code] (priced
        addresses, or one message-path operand) into the group's."""
        if not new[0]:
            return
        rows = self._record_rows(step, group)
        count, latest, lowest, _code = rows[group].tolist()
        rows[group, 0] = count + new[0]
        if new[1] > latest or (new[1] == latest and new[2] < lowest):
            rows[group, 1], rows[group, 2], rows[group, 3] = new[1], new[2], new[3]
        self._check_waiting(step, group, rows)

    def _check_waiting(self, step: int, group: int, rows: Any) -> None:
        waiting = self.waiting
        if (
            waiting is not None
            and waiting[0] == step
            and waiting[1] == group
            and group < len(rows)
            and rows[group, 0] > 0
            and rows[group, 0] >= waiting[2]
        ):
            self.waiting = None
            self._tick(int(rows[group, 1]))

    def use_pricer(self, pricer: Any) -> None:
        """Take the memory side's `GroupPricer` (the compiled loop books results on it)."""
        self.pricer = pricer
        afu = pricer.afu
        self.spill_ports = SpillPorts(pricer.ray_buffer.schedule, lambda: afu.active_buffer)
        state = self.loop_state
        state[K_BANKS], state[K_DELAY], state[K_RESIDENT] = (
            pricer.banks,
            pricer.delay,
            pricer.resident,
        )
        state[K_EAGER] = int(pricer.eager)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.fast_engine.now
        for _key, msg in batch:
            if isinstance(msg, KernelRequest):
                self.queue.append(msg)  # type: ignore[arg-type]
            elif msg == "tick" and now == self.tick_at:
                self.tick_at = NEVER
        self._advance(now)

    def _tick(self, cycle: int) -> None:
        if cycle < self.tick_at:
            self.tick_at = cycle
            self.fast_engine.push(cycle, self, "tick", (2,))

    def _start_request(self, now: int) -> None:
        request = self.queue.popleft()
        self.request = request
        # forget the steps before the last (only the current step's entries are read), a
        # few steps' at a time
        if len(self.step_slots) > STEPS_HELD:
            for old in [step for step in self.step_slots if step < request.step - 1]:
                del self.step_slots[old]
                self.operand_bytes.pop(old, None)
        if len(self.records) > STEPS_HELD:
            for old in [step for step in self.records if step < request.step - 1]:
                del self.records[old]
        self.step = request.step
        self.plans = self._plan(request)
        self.overlap = step_overlaps(self.params.control, getattr(request, "feeds_next", True))
        self.loop_state[K_OVERLAP] = self.overlap
        decode = self.params.control.request_decode_cycles
        if decode:
            self.by_cause[BUSY] = self.by_cause.get(BUSY, 0) + decode
        self.t = now + decode
        self._loop_start = request.step
        groups = self.plans.loop[2]
        if len(self._loop_scratch) < self.lanes + groups:
            self._loop_scratch = np.zeros(self.lanes + 2 * groups, dtype=np.int64)

    def _plan(self, request: MaskedKernelRequest) -> _CompiledPlan:
        """The shared cache's plan for `request`, its run counted."""
        plan = self.plan_cache.plan(request)
        held = self._runs.get(id(plan))
        if held is None:
            if len(self._runs) >= PLAN_CACHE_SIZE:
                self.settle()
            self._runs[id(plan)] = [plan, 1]
        else:
            held[1] += 1
        return plan

    def settle(self) -> None:
        """Add the counts of every request run so far (kept per plan: how often it ran) to
        `counts`, `by_cause` and the per-lane tallies, each compiled issue once with its runs
        summed over the plans that hold it."""
        runs: dict[int, list[Any]] = {}
        for plan, uses in self._runs.values():
            for part in plan.issues:
                held = runs.get(id(part))
                if held is None:
                    runs[id(part)] = [part, uses]
                else:
                    held[1] += uses
        self._runs.clear()
        self._add_counters(list(runs.values()))
        causes = self.loop_state[K_CAUSES : K_CAUSES + N_CAUSES]
        for code, cycles in enumerate(causes.tolist()):
            if code == CAUSE_STALL:
                self.counts["operand_stall_cycles"] += cycles
            elif cycles:
                name = self.loop_cause_names[code]
                self.by_cause[name] = self.by_cause.get(name, 0) + cycles
        causes[:] = 0

    def _add_counters(self, runs: list[list[Any]]) -> None:
        """Add each compiled issue's counts times its runs ([issue, runs] pairs), all at once:
        the counters in the order the issues first name them (a cause new to `by_cause`
        joins it as it would issue by issue)."""
        if not runs:
            return
        targets = np.concatenate([part.targets for part, _ in runs])
        lengths = [len(part.targets) for part, _ in runs]
        values = np.concatenate([part.values for part, _ in runs])
        values *= np.repeat(np.array([uses for _, uses in runs], dtype=np.int64), lengths)
        counters = self.plan_cache.counters
        totals = np.zeros(len(counters), dtype=np.int64)
        np.add.at(totals, targets, values)
        named, first = np.unique(targets, return_index=True)
        for index in named[np.argsort(first, kind="stable")].tolist():
            kind, *key = counters[index]
            total = int(totals[index])
            if kind == "by_cause":
                self.by_cause[key[0]] = self.by_cause.get(key[0], 0) + total
            elif kind == "counts":
                self.counts[key[0]] += total
            else:  # ops_by_size, rf_by_size (by group size) or lane_counts (by lane)
                getattr(self, kind)[key[0]][key[1]] += total

    def _advance(self, now: int) -> None:
        while True:
            if self.request is None:
                if not self.queue:
                    return
                self._start_request(now)
            reached = self._run_loop(now)
            if reached is None:
                return
            now = reached
            self._finish(now)

    def _spill_pass(self, spill: tuple[Any, int], start: int) -> int:
        """Book the spill pass `spill` (records per lane, issue slots) of the phase ending at
        `start` on the lanes' bank ports (`SpillPorts.book`, the rule detailed mode's filter
        engine books with), after the results whose writes reach their banks before `start`
        (at the earliest: an AGU free when they reach the AFU); returns its cycles, those
        beyond its issue slots (waits for busy ports) counted as ``bank_conflict``."""
        records, slots = spill
        pricer = self.pricer
        if pricer is not None:
            wire = int(pricer.wires[W_AFU_TO_BUFFER])
            pricer.take_results(start - 1 - wire - pricer.agu_cycles)
        per_pass = self.plan_cache.spill_accesses_per_pass
        cycles = self.spill_ports.book(records, per_pass, start) - start
        if cycles > slots:
            self.by_cause[BANK_CONFLICT] = self.by_cause.get(BANK_CONFLICT, 0) + cycles - slots
        return cycles

    def _run_loop(self, now: int) -> int | None:
        """Run the current request in the compiled loop from `now`, doing the parts it
        leaves to its host (`kernel_loop`: lane-sent addresses, results on the message path,
        spill passes), until it ends (returns the cycle reached) or waits (None): for a
        group's operands (`waiting` set) or for the ports to hold every access booked before
        its spill pass (a tick at the pass's first cycle but one)."""
        plan, pricer, step, state = self.plans, self.pricer, self.step, self.loop_state
        entries, phases, _groups, result_elements, result_groups = plan.loop
        start, self._loop_start = self._loop_start, -1
        if start >= 0:
            now = self.t  # decoded (the loop starts there)
        if len(self._loop_misses) < result_groups:
            self._loop_misses = np.zeros((2 * result_groups, 3), dtype=np.int64)
        routes, lengths = pricer.result_routes
        while True:
            if self.spill_pending:
                phase_end = int(state[K_PHASE_END])
                if self.fast_engine.now < phase_end - 1:
                    # book the pass when every other access booked before its first cycle
                    # is on the ports (the detailed ray buffer's batches up to phase_end - 1)
                    self._tick(phase_end - 1)
                    return None
                self.spill_pending = False
                spill = plan.spills[int(state[K_PHASE])]
                state[K_SPILL_CYCLES] = self._spill_pass(spill, phase_end)
            pricer.room_for_results(result_elements)
            slots = self.step_slots.get(step)
            status, now, pricer.pending_count, missed, first_seen = run_groups(
                entries, phases, state, start, now,
                self.records.get(step, self._no_records), self._loop_scratch,
                self._no_slots if slots is None else slots, slots is not None, pricer.booked,
                pricer.counts, pricer.lane_results, routes, lengths, pricer.wires,
                pricer.pending, pricer.pending_count, self._loop_misses,
            )  # fmt: skip
            start = -1
            if first_seen:
                by_cause, names = self.by_cause, self.loop_cause_names
                for code in state[K_FIRSTS : K_FIRSTS + first_seen].tolist():
                    by_cause.setdefault(names[code], 0)  # its first cycles came now (`settle`)
            if missed:
                for group, first, stop in self._loop_misses[:missed].tolist():
                    pricer.write_misses_at(step, group, first, stop)
            if status == DONE:
                return int(now)
            if status == WAITING:
                self.waiting = (step, int(state[K_WAIT_GROUP]), int(state[K_WAIT_ELEMENTS]))
                return None
            if status == SPILL:
                self.spill_pending = True
                continue
            entry = plan.entries[int(state[K_ENTRY])]
            group, elements, issue = entry[0], entry[1], entry[8]
            if status == ADDRESSES:
                address_group, address_n, offsets = entry[5], entry[6], entry[7]
                self._address_issue = issue
                record = pricer.addresses(step, address_group, address_n, offsets, int(now))
                self._merge_record(step, address_group, record)
            else:
                assert status == RESULTS
                self._result_issue = issue
                ids = self._loop_scratch[:elements].copy()
                pricer.results(step, group, ids, int(state[K_RESULT_END]))

    def send_addresses(
        self, step: int, group: int, elements: int, offsets: tuple[int, ...], begin: int
    ) -> None:
        """The message path: one `AddressToAfu` per lane and access, at ``begin + offset``."""
        issue = self._address_issue
        sent = self.lane_counts["addresses_sent"]
        for lane in range(elements):
            for access, offset in enumerate(offsets):
                sent[lane] += 1
                self.emit(
                    "lane_out",
                    begin + offset,
                    AddressToAfu(
                        step, issue.phase, group, lane, access, issue.address_kinds[access]
                    ),
                )

    def send_results(self, step: int, group: int, ray_ids: Any, sent: int) -> None:
        """The message path: one `LaneResult` per lane, at `sent`."""
        results = self.lane_counts["results_sent"]
        mask = self._result_issue.mask
        for lane, ray_id in enumerate(ray_ids.tolist()):
            results[lane] += 1
            self.emit("lane_out", sent, LaneResult(step, group, lane, ray_id, mask[lane]))

    def _finish(self, now: int) -> None:
        request = self.request
        assert request is not None
        self.counts["requests"] += 1
        self.emit("done", now, KernelDone(request.step, request.n_active))
        self.request = None

    def lane_totals(self) -> dict[str, list[int]]:
        """Per-lane counters: {counter: [lane0, lane1, ...]} (names as the SimPy lanes')."""
        self.settle()
        out: dict[str, list[int]] = {}
        lanes = self.lanes
        for name, by_size in [
            *((f"ops_{k}", v) for k, v in self.ops_by_size.items()),
            *self.rf_by_size.items(),
        ]:
            suffix = np.cumsum(np.asarray(by_size[::-1]))[::-1]  # suffix[e] = sum sizes >= e
            out[name] = [int(suffix[lane + 1]) for lane in range(lanes)]
        out.update(self.lane_counts)
        pricer = self.pricer
        for name, extra in (
            ("operands_received", pricer.lane_operands if pricer is not None else None),
            ("results_sent", pricer.lane_results if pricer is not None else None),
            ("addresses_sent", pricer.lane_addresses if pricer is not None else None),
        ):
            if extra is not None:
                out[name] = [int(a + b) for a, b in zip(out[name], extra.tolist(), strict=True)]
        return out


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
