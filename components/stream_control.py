"""Stream control: one core's streams, filled, stepped and swapped (Section 3's double buffer).

Per stream (buffer ``index mod 2`` active), stream control

1. announces the active buffer to the AFU (`ActiveBuffer`) and takes the **next stream from
   the work queue**, starting its fill into the idle buffer (sequential AFU fills, one per N
   records, acknowledged by the ray buffer) while
2. the filter steps of the active stream run one after another: stage the scene record in the
   scratchpad for broadcast (`ScratchpadStage`), send the kernel request with the step's
   verdicts (`MaskedKernelRequest`: kernel control prices the partition from them), send the
   step's gathers with the actual ray ids (bank conflicts come from them), wait for
   `KernelDone`;
3. at the boundary it waits for the fill (`BUFFER_SWAP_WAIT`). The first fill is not
   overlapped (`DRAM_WAIT`).

The protocol is written once, in `StreamControlLogic`; two hosts run it. `StreamControl` is
the SimPy block (detailed mode): each gather group goes to the AFU as its own `AfuRequest`,
and it keeps the block's timeline and request trackers. `FastStreamControl` is a
`streamray_des.kernel.fast_engine.FastEngine` logic: a step's gathers go as one
`StepGathers`, or straight to the AFU's pricer with the kernel request when their batches
would run next (`_hand_on`). The jobs (`streamray_des.machine.replay.StreamJob`, `StepJob`)
and the `WorkQueue` the machine builds; stream control only reads them.
"""

from __future__ import annotations

from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from typing import Any

from simpy.events import Event

from components.afu import FILL_STEP, ActiveBuffer, AfuRequest, StepGathers
from components.messages import KernelDone, KernelRequest, MaskedKernelRequest
from components.ray_buffer import GroupAck
from components.scratchpad import ScratchpadStage
from streamray_des.kernel.arbitration import ArbitratedBlock
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.fast_engine import count_probe
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.trace import Cause

#: Stream control's counters: {name: (unit, description)}, for both hosts
#: (`streamray_des.machine.counter_docs`).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "streams": ("streams", "streams completed"),
    "steps": ("steps", "filter steps completed"),
}


# =============================================================================== requests
def fill_requests(
    job: Any, buffer: int, lanes: int, record_bytes: int, tags: Iterator[int]
) -> list[AfuRequest]:
    """The sequential fill `AfuRequest`s of stream `job` into `buffer`, one per N records."""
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


def gather_requests(step: Any, buffer: int, lanes: int, tags: Iterator[int]) -> list[AfuRequest]:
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


def kernel_request(step: Any) -> MaskedKernelRequest:
    """The kernel request of `step`, with its verdicts (partition and spill pricing)."""
    return MaskedKernelRequest(
        step.step, step.kernel, len(step.ray_ids), step.n_active, step.mask, step.feeds_next
    )


@dataclass
class ControlLog:
    """What one core's stream control saw: per step (job, request sent, done received),
    per stream (id, start cycle), the first fill's and swap waits' cycles, the finish."""

    steps: list[tuple[Any, int, int]] = field(default_factory=list)
    streams: list[tuple[int, int]] = field(default_factory=list)
    first_fill_wait: int = 0
    swap_wait: int = 0
    swap_waits: int = 0
    finish: int = 0
    rays: int = 0
    primary_rays: int = 0


def _counter() -> Iterator[int]:
    value = 0
    while True:
        value += 1
        yield value


# =============================================================================== logic
class StreamControlLogic:
    """The protocol above as a state machine over one core's streams (cycles throughout).

    A host calls `_init_logic`, then `begin` at cycle 0, and `handle` with each cycle's
    batch of `GroupAck` and `KernelDone` (keys: `key_of`); it provides `now_cycle()` (a
    `FastEngine` gives it on `add`), `emit(port, cycle, msg)` on ports ``afu``, ``kernel``
    and ``scratchpad``, and `send_step` (how a step's requests travel). `enter` marks the
    block's state on a host's timeline (a no-op here).
    """

    def _init_logic(self, core: int, queue: Any, simd_width: int, record_bytes: int) -> None:
        self.core = core
        self.queue = queue
        self.simd_width = simd_width
        self.record_bytes = record_bytes
        self.log = ControlLog()
        self._tags = _counter()
        self._fill_left = [0, 0]  # fill groups not yet acknowledged, per buffer
        self._fill_buffer: dict[int, int] = {}  # fill group tag -> its buffer
        self.current: Any = None  # the stream running
        self.following: Any = None  # the stream filling the idle buffer
        self.index = 0  # streams started (the active buffer is index mod 2)
        self.step_index = 0
        self.state = "start"
        self.sent_at = 0  # the cycle the running step's request went
        self.wait_from = 0  # the cycle the swap started waiting for its fill
        self.finished = False
        self.counts = {"streams": 0, "steps": 0}

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        raise NotImplementedError  # the host's

    def send_step(self, now: int, step: Any, active: int, request: MaskedKernelRequest) -> None:
        """Send `step`'s scene stage, kernel `request` and gathers from `active` (the host's)."""
        raise NotImplementedError

    def enter(self, cause: Cause) -> None:
        """The block's state from now (a host with a timeline records it)."""

    def key_of(self, msg: Any) -> Any:
        if isinstance(msg, GroupAck):
            return (0, msg.tag)
        return (1,)

    def begin(self, now: int) -> None:
        """At cycle `now` (0): take the first stream and fill buffer 0 (or finish)."""
        self.current = self.queue.take(self.core, now)
        if self.current is None:
            self._done(now)
            return
        self.enter(Cause.DRAM_WAIT)
        self._fill(now, self.current, 0)
        self.state = "first_fill"
        self._proceed(now)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        for _key, msg in batch:
            if isinstance(msg, GroupAck):
                self._fill_left[self._fill_buffer.pop(msg.tag)] -= 1
            elif isinstance(msg, KernelDone):
                self.log.steps.append((self.current.steps[self.step_index], self.sent_at, now))
                self.counts["steps"] += 1
                self.step_index += 1
                self.state = "steps"
                self.enter(Cause.BUSY)
            else:
                raise ModelError(f"stream control of core {self.core}: unexpected message {msg}")
        self._proceed(now)

    def now_cycle(self) -> int:
        raise NotImplementedError  # the host's

    def _fill(self, now: int, job: Any, buffer: int) -> None:
        requests = fill_requests(job, buffer, self.simd_width, self.record_bytes, self._tags)
        self._fill_left[buffer] = len(requests)
        for request in requests:
            self._fill_buffer[request.tag] = buffer
            self.emit("afu", now, request)

    def _done(self, now: int) -> None:
        self.enter(Cause.IDLE)
        self.log.finish = now
        self.finished = True
        self.state = "done"

    def _proceed(self, now: int) -> None:
        log = self.log
        while True:
            if self.state == "first_fill":
                if self._fill_left[0]:
                    return
                log.first_fill_wait = now
                self.state = "stream"
            if self.state == "stream":
                job = self.current
                active = self.index % 2
                log.streams.append((job.stream_id, now))
                log.rays += job.traced_rays
                log.primary_rays += job.primary_rays
                self.enter(Cause.BUSY)
                self.emit("afu", now, ActiveBuffer(active))
                self.following = self.queue.take(self.core, now)
                if self.following is not None:
                    self._fill(now, self.following, 1 - active)
                self.step_index = 0
                self.state = "steps"
            if self.state == "steps":
                job = self.current
                if self.step_index < len(job.steps):
                    step = job.steps[self.step_index]
                    self.sent_at = now
                    self.state = "kernel"
                    self.send_step(now, step, self.index % 2, kernel_request(step))
                    self.enter(Cause.KERNEL_DEPENDENCY)
                    return
                self.state = "swap"
                self.wait_from = now
            if self.state == "swap":
                if self.following is not None:
                    if self._fill_left[1 - self.index % 2]:
                        self.enter(Cause.BUFFER_SWAP_WAIT)
                        return
                    if now > self.wait_from:
                        log.swap_wait += now - self.wait_from
                        log.swap_waits += 1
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


# =============================================================================== hosts
class StreamControl(StreamControlLogic, ArbitratedBlock):
    """Stream control as a SimPy block (detailed mode), fed by a `WorkQueue`.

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
        queue: Any,
        simd_width: int,
        record_bytes: int,
    ) -> None:
        super().__init__(parent, name)
        self._init_logic(core, queue, simd_width, record_bytes)
        self.afu = self.out_port("afu")
        self.kernel = self.out_port("kernel", KernelRequest)
        self.scratchpad = self.out_port("scratchpad", ScratchpadStage)
        self.acks = self.in_port("acks", GroupAck)
        self.kernel_done = self.in_port("kernel_done", KernelDone)
        for key, (unit, text) in COUNT_DOCS.items():
            self.stats.probe(key, unit, text, count_probe(self.counts, key))
        self.kernels = self.tracker("kernel_requests")
        self.fills = self.tracker("fill_groups")
        self.done = Event(self.env)
        self._ports = {"afu": self.afu, "kernel": self.kernel, "scratchpad": self.scratchpad}
        self.arbitrated_ports = [self.acks, self.kernel_done]
        self.start_arbitration()
        self.process(self._begin())

    def _begin(self) -> Generator[Event, Any, None]:
        self.begin(self.now)
        yield from ()

    def now_cycle(self) -> int:
        return self.now

    def emit(self, port: str, cycle: int, msg: Any) -> None:
        if type(msg) is AfuRequest and msg.fill:
            self.fills.register(msg)
        elif port == "kernel":
            self.kernels.register(msg, tag=msg.step)
        self.send_at(self._ports[port], cycle, msg)

    def send_step(self, now: int, step: Any, active: int, request: MaskedKernelRequest) -> None:
        if step.scene_bytes:
            self.emit("scratchpad", now, ScratchpadStage(step.step, step.scene_address,
                                                          step.scene_bytes))  # fmt: skip
        self.emit("kernel", now, request)
        for gather in gather_requests(step, active, self.simd_width, self._tags):
            self.emit("afu", now, gather)

    def enter(self, cause: Cause) -> None:
        self.timeline.enter(cause)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        for _key, msg in batch:
            if isinstance(msg, GroupAck):
                self.fills.answer(msg.tag)
            else:
                self.kernels.answer(msg.step)
        super().handle(batch)

    def _done(self, now: int) -> None:
        super()._done(now)
        self.done.succeed(now)


class FastStreamControl(StreamControlLogic):
    """Stream control as a `FastEngine` logic (same protocol and latencies as
    `StreamControl`). A step's gathers go to the AFU as one `StepGathers`, or straight
    to its pricer with the kernel request to kernel control when their batches would run
    next (`_hand_on`); its stage goes last."""

    at: Any
    emit: Any
    fast_engine: Any
    fast_name: str

    def __init__(self, core: int, queue: Any, simd_width: int, record_bytes: int) -> None:
        self._init_logic(core, queue, simd_width, record_bytes)
        self._direct: tuple[Any, ...] | None = None  # `_direct_routes`, once known

    def start(self) -> None:
        self.fast_engine.push(0, self, "start", (1,))

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        if batch[0][1] == "start":
            self.begin(self.fast_engine.now)
            return
        super().handle(batch)

    def send_step(self, now: int, step: Any, active: int, request: MaskedKernelRequest) -> None:
        if not (step.ray_ids and self._hand_on(now, step, active, request)):
            self.emit("kernel", now, request)
            if step.ray_ids:  # one message for the step's gathers (one per group)
                gathers = StepGathers(
                    step.step, step.slot_array(), active, step.operand_bytes, self.simd_width
                )
                self.emit("afu", now, gathers)
        if step.scene_bytes:  # the batch's last act (the system's route says so)
            stage = ScratchpadStage(step.step, step.scene_address, step.scene_bytes)
            self.emit("scratchpad", now, stage)

    def _hand_on(self, now: int, step: Any, active: int, request: Any) -> bool:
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


__all__ = [
    "COUNT_DOCS",
    "ControlLog",
    "FastStreamControl",
    "StreamControl",
    "StreamControlLogic",
    "fill_requests",
    "gather_requests",
    "kernel_request",
]
