"""The fast event engine: the second host of block logics, without SimPy."""

from __future__ import annotations

import heapq
from collections.abc import Callable
from typing import Any

from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.model_errors import ModelError


def count_probe(counts: dict[str, int], name: str) -> Callable[[], float]:
    """A probe function reading ``counts[name]`` at export time."""
    return lambda: counts[name]


class FastEngine:
    """The fast path's event loop: block logics without SimPy, batched exactly as the blocks.

    Each logic (registered with `add`) gets the hooks ``at``, ``emit``, ``emit_last`` and
    ``now_cycle``.
    Messages a logic emits on a routed port reach the destination logic ``latency`` cycles
    later; every (cycle, logic) batch is handled in key order, as `ArbitratedBlock` does.
    Unrouted emits are collected in `outputs[(logic name, port)]` as (cycle, message).

    Pending work is kept per cycle (a heap of cycles, each holding one arrival-ordered list per
    logic): batches run in (cycle, registration order), ties within a batch in arrival order,
    which is the order a heap of (cycle, rank, sequence) entries would give, at one list append
    per message.

    A route may be *eager* (`route`): its messages are handled by the destination at once, as
    a batch of their own at the delivery cycle (`now` and `rank` read the delivery cycle and
    the destination's rank meanwhile), not in the destination's batch of that cycle. That is
    the same only for a message whose handling commutes with everything else the destination
    handles from the cycle it is sent to its delivery; the route's caller says so.

    A batch's last act may hand a logic its next batch directly (`claim_next`): when a batch
    of that logic at that cycle would be the next to run, the engine moves on to it and the
    caller has the logic handle it at once, without a message or a wait in the heap (the same
    order by construction). A logic's ``emit_last`` is such an act on a function route whose
    target can ``take`` it (a `components.fast_dram.DramDoor`); an eager route may be its
    sender's last act too (`route`'s `last`).
    """

    def __init__(self) -> None:
        self.now = 0
        self.rank = -1  # the rank of the logic whose batch is being handled
        self._cycles: list[int] = []
        self._pending: dict[int, dict[int, list[tuple[Any, Any]]]] = {}
        self._logics: list[Any] = []
        self._lookahead: list[int] = []  # per rank: the logic's ``lookahead`` (cycles)
        self._routes_of: dict[str, dict[str, tuple[Any, int, bool]]] = {}
        self.outputs: dict[tuple[str, str], list[tuple[int, Any]]] = {}
        self.max_cycles = 10**9  # `run`'s guard
        self._eager = False  # an eager route's message is being handled

    def add(self, logic: Any, name: str) -> Any:
        """Register `logic` under `name`; returns it."""
        logic.fast_rank = len(self._logics)
        self._logics.append(logic)
        self._lookahead.append(getattr(logic, "lookahead", 0))
        logic.fast_name = name
        routes = self._routes_of.setdefault(name, {})
        push = self.push
        outputs = self.outputs

        def emit(port: str, cycle: int, msg: Any) -> None:
            target = routes.get(port)
            if target is None:
                outputs.setdefault((name, port), []).append((cycle, msg))
                return
            dst, latency, function = target
            if function:
                dst(cycle + latency, msg)
            else:
                push(cycle + latency, dst, msg)

        def emit_last(port: str, cycle: int, msg: Any) -> None:
            target = routes.get(port)
            if target is not None and target[2] and hasattr(target[0], "take"):
                target[0].take(cycle + target[1], msg)
            else:
                emit(port, cycle, msg)

        logic.at = lambda cycle, key, item: push(cycle, logic, item, key)
        logic.emit = emit
        logic.emit_last = emit_last
        logic.now_cycle = lambda: self.now
        return logic

    def route(
        self,
        src: str,
        port: str,
        dst: Any,
        latency_cycles: int = 1,
        eager: bool = False,
        last: bool = False,
    ) -> None:
        """Messages `src` emits on `port` reach logic `dst` after `latency_cycles` (`eager`:
        handled at once, as of then; `last`: also as the sender's last act, so the engine
        moves on to it; the class docstring says when that is the same)."""
        function = callable(dst) and not hasattr(dst, "handle")
        if eager:
            logic = dst
            dst, function = (lambda cycle, msg: self.handle_now(cycle, logic, msg, last)), True
        self._routes_of.setdefault(src, {})[port] = (dst, latency_cycles, function)

    def target(self, src: str, port: str) -> tuple[Any, int, bool]:
        """The route of `src`'s `port`: (destination, latency in cycles, is a function)."""
        return self._routes_of[src][port]

    def handle_now(self, cycle: int, logic: Any, msg: Any, last: bool = False) -> None:
        """`logic` handles `msg` now, as a batch of its own at `cycle` (an eager route); if
        it is the `last` act of the batch sending it, the engine moves on to it (nothing is
        restored, and its own last act may hand work on: `claim_next`; inside an eager
        route's handling it may not, and that handling restores the cycle and rank)."""
        if last:
            self.now, self.rank = cycle, logic.fast_rank
            logic.handle([(None, msg)])
            return
        now, rank, eager = self.now, self.rank, self._eager
        self.now, self.rank, self._eager = cycle, logic.fast_rank, True
        try:
            logic.handle([(None, msg)])
        finally:
            self.now, self.rank, self._eager = now, rank, eager

    def claim_next(self, cycle: int, logic: Any) -> bool:
        """Called as the last act of the batch being handled: if a batch of `logic` at
        `cycle` would be the next to run (nothing pending at an earlier cycle, nor at `cycle`
        for `logic`'s rank or a lower one), move on to it (`now` and `rank` read it) and
        return True: the caller then has `logic` handle it at once. False (nothing changed)
        otherwise, during an eager route's handling (its sender's batch outlives it) and past
        `run`'s guard (`run` reports it)."""
        if self._eager or cycle > self.max_cycles:
            return False
        cycles, pending = self._cycles, self._pending
        rank = logic.fast_rank
        while cycles:
            first = cycles[0]
            by_logic = pending[first]
            if by_logic:
                if cycle > first or (cycle == first and rank >= min(by_logic)):
                    return False
                break
            heapq.heappop(cycles)  # a handled cycle's empty entry (as `run` drops it)
            del pending[first]
        self.now, self.rank = cycle, rank
        return True

    def push(self, cycle: int, logic: Any, item: Any, key: Any = None) -> None:
        """Deliver `item` to `logic` in the batch of `cycle` (sort key: `key`, else its
        ``key_of(item)``, asked only if the batch holds more than one item: a logic's key of
        an item must not change while the item waits)."""
        by_logic = self._pending.get(cycle)
        if by_logic is None:  # a new cycle (most pushes)
            self._pending[cycle] = {logic.fast_rank: [(key, item)]}
            heapq.heappush(self._cycles, cycle)
            return
        entries = by_logic.get(logic.fast_rank)
        if entries is None:
            by_logic[logic.fast_rank] = [(key, item)]
        else:
            entries.append((key, item))

    def horizon(self) -> int:
        """The earliest cycle anything still pending can make reach the logic asking (`NEVER`
        if none): min over pending batches of their cycle + their logic's ``lookahead``, the
        cycles (at least 0) from handling a batch to the earliest arrival it can cause there.
        With every lookahead 0 it is the earliest cycle with a batch still to run, the current
        cycle included. One pass over the heap's cycles, in its order (the first is the
        earliest, so a later cycle past the answer so far costs one comparison; a few cycles
        are pending at a time, so this beats pruning the heap's subtrees)."""
        pending, lookahead = self._pending, self._lookahead
        best = NEVER
        for cycle in self._cycles:
            if cycle < best:
                for rank in pending[cycle]:  # only the current cycle's dict can be empty
                    if cycle + lookahead[rank] < best:
                        best = cycle + lookahead[rank]
        return best

    def run(self, max_cycles: int = 10**9) -> int:
        """Process every batch in cycle order; returns the last cycle handled."""
        cycles = self._cycles
        pending = self._pending
        logics = self._logics
        self.max_cycles = max_cycles
        while cycles:
            cycle = cycles[0]
            by_logic = pending[cycle]
            if not by_logic:
                heapq.heappop(cycles)
                del pending[cycle]
                continue
            if cycle > max_cycles:
                raise ModelError(f"fast path still busy at the guard of {max_cycles} cycles")
            self.now = cycle
            rank = self.rank = min(by_logic)
            batch = by_logic.pop(rank)
            logic = logics[rank]
            if len(batch) > 1:
                key_of = logic.key_of
                batch = [(key_of(item) if key is None else key, item) for key, item in batch]
                batch.sort(key=_batch_key)
            logic.handle(batch)
        return self.now


def _batch_key(pair: tuple[Any, Any]) -> Any:
    return pair[0]
