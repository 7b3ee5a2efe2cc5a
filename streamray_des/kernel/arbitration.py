"""Same-cycle arbitration in SimPy: every message arriving in a cycle is seen before a choice.

`end_of_cycle` is an event processed after every normal event of its cycle; `ArbitratedBlock`
collects a cycle's arrivals and handles them as one batch in key order; `ReservationTimeline`
books a resource's busy intervals ahead of time and records them once they are past.
"""

from __future__ import annotations

import bisect
import heapq
from collections import deque
from collections.abc import Callable, Generator
from typing import Any

import simpy
from simpy.events import Event

from streamray_des.kernel.block import Block
from streamray_des.kernel.link import InPort, OutPort
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.trace import Cause

#: SimPy priority of end-of-cycle arbitration: after every normal event of the same cycle.
END_OF_CYCLE_PRIORITY = 2


def end_of_cycle(env: simpy.Environment) -> Event:
    """An event processed after every normal event of the current cycle (for arbitration).

    Blocks that arbitrate among same-cycle requests wait on it, so that every message arriving
    in this cycle (on any link, even of latency 0) is seen before the choice is made.
    """
    event = Event(env)
    event._ok = True
    event._value = None
    env.schedule(event, priority=END_OF_CYCLE_PRIORITY)  # type: ignore[arg-type]
    return event


def _interval_start(item: list[Any]) -> int:
    return int(item[0])


def _interval_end(item: list[Any]) -> int:
    return int(item[1])


class ReservationTimeline:
    """Busy intervals of one resource reserved ahead of time, recorded once they are past.

    `reserve` books [start, end) as busy; `waited` relabels the booked cycles a request spent
    waiting as `cause` (a conflict: the resource was busy with someone else). Intervals reach
    the block's `Timeline` (counters and, when tracing, intervals) when the cycle passes, with
    idle gaps between them recorded as `Cause.IDLE`.
    """

    __slots__ = ("_env", "_pending", "_recorded_until", "timeline")

    def __init__(self, block: Block) -> None:
        self.timeline = block.timeline
        self._env = block.env
        self._pending: list[list[Any]] = []  # [start, end, cause], sorted, disjoint
        self._recorded_until = 0

    def reserve(self, start: int, end: int) -> None:
        """Book [start, end) as busy; record it when `end` has passed."""
        pending = self._pending
        if pending and pending[-1][1] == start and pending[-1][2] is Cause.BUSY:
            pending[-1][1] = end  # continues the last booking
        elif not pending or pending[-1][0] <= start:
            pending.append([start, end, Cause.BUSY])
        else:
            bisect.insort(pending, [start, end, Cause.BUSY], key=_interval_start)
        self._env.timeout(end - int(self._env.now)).callbacks.append(self._flush)

    def waited(self, ready: int, start: int, cause: Cause) -> None:
        """A request ready at `ready` got the resource only at `start`: label [ready, start)."""
        if start <= ready:
            return
        pending = self._pending
        first = bisect.bisect_right(pending, ready, key=_interval_end)
        last = first
        replaced: list[list[Any]] = []

        def put(begin: int, end: int, state: Cause) -> None:
            if replaced and replaced[-1][1] == begin and replaced[-1][2] is state:
                replaced[-1][1] = end  # merge: the relabelled run stays one interval
            else:
                replaced.append([begin, end, state])

        while last < len(pending) and pending[last][0] < start:
            begin, end, state = pending[last]
            if state is cause:
                put(begin, end, state)
            else:
                if begin < ready:
                    put(begin, ready, state)
                put(max(begin, ready), min(end, start), cause)
                if end > start:
                    put(start, end, state)
            last += 1
        pending[first:last] = replaced

    def _flush(self, _event: Event | None = None) -> None:
        now = int(self._env.now)
        pending = self._pending
        count = 0
        for begin, end, state in pending:
            if end > now:
                break
            if begin > self._recorded_until:
                self.timeline.record(self._recorded_until, begin, Cause.IDLE)
            self.timeline.record(begin, end, state)
            self._recorded_until = end
            count += 1
        if count:
            del pending[:count]


class ArbitratedBlock(Block):
    """A block that collects every message arriving in a cycle and handles them in key order.

    Subclasses list their in-ports in `arbitrated_ports` and implement `handle(batch)`, where
    `batch` holds (key, message) pairs sorted by key; `key_of` gives a message's key. They may
    schedule internal work for a later cycle with `at(cycle, key, item)` (it joins that cycle's
    batch) and timed sends with `send_at(port, cycle, message)` (sent in order, waiting when the
    link is full). Every handled action lies at least one cycle ahead, so no same-cycle order
    between blocks matters.
    """

    arbitrated_ports: list[InPort]

    def start_arbitration(self) -> None:
        """Start the arbitration process (call in the processes phase)."""
        self._internal: list[tuple[int, Any, int, Any]] = []
        self._internal_seq = 0
        self._outboxes: dict[str, tuple[OutPort, deque[Any], list[Event | None]]] = {}
        self.process(self._arbitrate(), "arbitrate")

    key_of: Callable[[Any], Any]  # a message's arbitration key (subclass)
    handle: Callable[[list[tuple[Any, Any]]], None]  # one cycle's sorted batch (subclass)

    def at(self, cycle: int, key: Any, item: Any) -> None:
        """Add `item` (with sort `key`) to the batch of cycle `cycle` (> now)."""
        if cycle <= self.now:
            raise ModelError(f"{self.full_name}: internal work scheduled at {cycle} <= now")
        self._internal_seq += 1
        heapq.heappush(self._internal, (cycle, key, self._internal_seq, item))
        if self._wake is not None and not self._wake.triggered:
            self._wake.succeed()

    def send_at(self, port: OutPort, cycle: int, msg: Any) -> None:
        """Send `msg` on `port` at `cycle` (>= now), after the port's earlier messages."""
        delay = cycle - self.now
        if delay < 0:
            raise ModelError(f"{self.full_name}: send scheduled in the past ({cycle})")
        self.env.timeout(delay, msg).callbacks.append(lambda event: self._enqueue(port, event))

    def _enqueue(self, port: OutPort, event: Event) -> None:
        box = self._outboxes.get(port.name)
        if box is None:
            box = (port, deque(), [None])
            self._outboxes[port.name] = box
            self.process(self._sender(box), f"send_{port.name}")
        box[1].append(event._value)
        kick = box[2][0]
        if kick is not None and not kick.triggered:
            kick.succeed()

    def _sender(
        self, box: tuple[OutPort, deque[Any], list[Event | None]]
    ) -> Generator[Event, Any, None]:
        port, queue, kick = box
        while True:
            while not queue:
                event = Event(self.env)
                kick[0] = event
                yield event
            yield port.send(queue.popleft())

    def _arbitrate(self) -> Generator[Event, Any, None]:
        ports = [port for port in self.arbitrated_ports if port.connected]
        self._wake: Event | None = None
        env = self.env
        while True:
            waits: list[Event] = [port.arrival() for port in ports]
            if self._internal:
                waits.append(env.timeout(self._internal[0][0] - self.now))
            else:
                self._wake = Event(env)
                waits.append(self._wake)
            yield env.any_of(waits)
            self._wake = None
            yield end_of_cycle(env)
            now = self.now
            batch: list[tuple[Any, Any]] = []
            for port in ports:
                while port.pending:
                    msg = port.try_recv()
                    batch.append((self.key_of(msg), msg))
            internal = self._internal
            while internal and internal[0][0] <= now:
                _cycle, key, _seq, item = heapq.heappop(internal)
                batch.append((key, item))
            if batch:
                batch.sort(key=lambda pair: pair[0])
                self.handle(batch)
