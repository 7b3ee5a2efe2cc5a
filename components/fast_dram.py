"""The fast path's DRAM block: the DRAM's clocking rules over its timing engine, as a
`FastEngine` logic (what `components.dram.Dram` does with SimPy, without it).

A request reaching the DRAM at core cycle t is split into the 64-byte bursts it covers; the
bursts wait in an admission backlog (in order) until the controller of their channel accepts
them, at the first DRAM edge at or after t (a burst whose channel is full holds back those
behind it, whatever their channel, as in `DramEngine.admit`). The request is answered,
``answer_latency`` cycles after the core edge that follows its last burst's completion, with
one `DramResponse`. Between requests the engine is driven at its own next activity: at once
while no other batch can run before it, else by a ``drive`` event.

One implementation, for every DRAM: the backlog, the bursts' bookkeeping, the clock crossing
and the drive loop are numba-compiled functions (`front_handle`, one call per batch) working
on the engine's own arrays (`DramEngine.memory`: each channel controller's memory block,
`components.dram_engine`; or the fixed-latency model's one array). They call the engine's
compiled rules (`_add`, `_advance`, `next_activity`; `fixed_latency_add`) and re-express none.
With ``NUMBA_DISABLE_JIT=1`` the same functions run as Python.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from components.dram import (
    DramClocks,
    DramConfig,
    DramRequest,
    DramResponse,
    bursts_covering,
    make_engine,
)
from components.dram_engine import (
    L_STATE,
    P_TOKEN,
    S_CYCLE,
    S_DONE,
    S_FREE,
    _add,
    _advance,
    _next_activity,
    _views,
    fixed_latency_add,
    fixed_latency_advance,
)
from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.model_errors import ModelError

# `front`: the compiled front end's scalars, then the address decoding (offset bits, and a
# position and mask per field: channel, rank, bank, row, column).
(
    F_NUM,  # DRAM cycles per core cycle = F_NUM / F_DEN
    F_DEN,
    F_NOW,  # the core cycle of the batch being handled (or of the inline drive)
    F_DRIVE_AT,  # the core cycle of the drive event pending (NEVER: none)
    F_EARLIEST,  # the earliest cycle an answer not yet handed to Python can make a request
    # reach the DRAM: its delivery + its requester's lookahead (NEVER: none)
    F_HEAD,  # backlog ring: its first entry and its length
    F_COUNT,
    F_ANSWERS,  # answers in `answers` not yet handed to Python
    F_BURST_BYTES,
    F_ANSWER_LATENCY,  # core cycles from an answer's done cycle to its delivery
    F_FIXED,  # 1: the fixed-latency model (`mems` is its one array), 0: channel controllers
    F_BANKS_PER_RANK,
    F_OFFSET_BITS,
    F_CHANNEL_AT, F_CHANNEL_MASK, F_RANK_AT, F_RANK_MASK, F_BANK_AT, F_BANK_MASK, F_ROW_AT,
    F_ROW_MASK, F_COLUMN_AT, F_COLUMN_MASK,
) = range(23)  # fmt: skip
N_FRONT = 23


# ============================================================================ compiled rules
# The engine's memory is `mems`, a tuple of arrays (per channel its controller's memory
# block; for the fixed-latency model its one array), with `layouts[i]` the layout of
# `mems[i]`. Inlined into `front_handle` (see components.dram_engine's note), but for
# `_admit`, which holds the controller's admission (`_add`) once.
@njit(cache=True, inline="always")
def _dram_cycle_at(f: Any, core_cycle: int) -> int:
    """`DramClocks.dram_cycle_at`."""
    return -((-core_cycle * f[F_NUM]) // f[F_DEN])


@njit(cache=True, inline="always")
def _core_cycle_at(f: Any, dram_cycle: int) -> int:
    """`DramClocks.core_cycle_at`."""
    return -((-dram_cycle * f[F_DEN]) // f[F_NUM])


@njit(cache=True, inline="always")
def _core_cycle_after(f: Any, dram_cycle: int) -> int:
    """`DramClocks.core_cycle_after`."""
    return (dram_cycle * f[F_DEN]) // f[F_NUM] + 1


@njit(cache=True, inline="always")
def _burst_done(f: Any, requests: Any, answers: Any, request: int, done_dram: int) -> None:
    """One burst of `request` (row of `requests`: bursts left, latest completion in DRAM
    cycles, the requester's lookahead) completes at `done_dram`; the last one answers it (a
    row of `answers`)."""
    if done_dram > requests[request, 1]:
        requests[request, 1] = done_dram
    requests[request, 0] -= 1
    if requests[request, 0]:
        return
    done = max(_core_cycle_at(f, requests[request, 1]), f[F_NOW])
    n = f[F_ANSWERS]
    answers[n, 0] = request
    answers[n, 1] = done
    f[F_ANSWERS] = n + 1
    horizon = done + f[F_ANSWER_LATENCY] + requests[request, 2]
    if horizon < f[F_EARLIEST]:
        f[F_EARLIEST] = horizon


@njit(cache=True, inline="always")
def _report(c: Any, f: Any, requests: Any, answers: Any) -> None:
    """A controller's completions, burst by burst, in the order it noted them."""
    for i in range(c.state[S_DONE]):
        _burst_done(f, requests, answers, c.pool[c.done[i, 0], P_TOKEN], c.done[i, 1])
    c.state[S_DONE] = 0


@njit(cache=True)
def _admit(mems: Any, layouts: Any, f: Any, backlog: Any, requests: Any, answers: Any) -> None:
    """`DramEngine.admit` (`FixedLatencyDram.admit`): bursts from the front of the backlog,
    each to its channel's controller, while they take them."""
    size = backlog.shape[0]
    if f[F_FIXED]:
        mem = mems[0]
        while f[F_COUNT]:
            head = f[F_HEAD]
            done = fixed_latency_add(mem, backlog[head, 1] != 0)
            f[F_HEAD] = (head + 1) % size
            f[F_COUNT] -= 1
            _burst_done(f, requests, answers, backlog[head, 2], done)
        return
    current = 0
    c = _views(mems[0], layouts[0])
    while f[F_COUNT]:
        head = f[F_HEAD]
        address = backlog[head, 0]
        # AddressMapping.decode
        block = address >> f[F_OFFSET_BITS]
        channel = (block >> f[F_CHANNEL_AT]) & f[F_CHANNEL_MASK]
        rank = (block >> f[F_RANK_AT]) & f[F_RANK_MASK]
        bank = (block >> f[F_BANK_AT]) & f[F_BANK_MASK]
        row = (block >> f[F_ROW_AT]) & f[F_ROW_MASK]
        column = (block >> f[F_COLUMN_AT]) & f[F_COLUMN_MASK]
        bank_index = rank * f[F_BANKS_PER_RANK] + bank
        is_write = backlog[head, 1] != 0
        if channel != current:
            current = channel
            c = _views(mems[channel], layouts[channel])
        if _add(c, address, is_write, rank, bank_index, row, column, backlog[head, 2]) < 0:
            return  # its queue is full (_add changed nothing)
        f[F_HEAD] = (head + 1) % size
        f[F_COUNT] -= 1
        _report(c, f, requests, answers)


@njit(cache=True, inline="always")
def _catch_up(
    mems: Any, layouts: Any, f: Any, backlog: Any, requests: Any, answers: Any, now: int
) -> None:
    """Simulate the DRAM up to core cycle `now`'s edge (`DramEngine.advance`: channel by
    channel, each one's completions reported after it), then admit what it takes."""
    target = _dram_cycle_at(f, now)
    if f[F_FIXED]:
        fixed_latency_advance(mems[0], target)
    else:
        for channel in range(len(mems)):
            c = _views(mems[channel], layouts[channel])
            if target > c.state[S_CYCLE]:
                _advance(c, target)  # no command log: never stops early
                _report(c, f, requests, answers)
    if f[F_COUNT]:
        _admit(mems, layouts, f, backlog, requests, answers)


@njit(cache=True, inline="always")
def _next_activity_of(mems: Any, layouts: Any, f: Any) -> int:
    """`DramEngine.next_activity`: the earliest over the channels (NEVER: none; the
    fixed-latency model never has any)."""
    wake = NEVER
    if not f[F_FIXED]:
        for channel in range(len(mems)):
            wake = min(wake, _next_activity(mems[channel], layouts[channel]))
    return wake


@njit(cache=True, inline="always")
def _submit(
    mems: Any,
    layouts: Any,
    f: Any,
    backlog: Any,
    requests: Any,
    answers: Any,
    now: int,
    row: int,
    address: int,
    bursts: int,
    is_write: bool,
) -> None:
    """A request (row `row` of `requests`) of `bursts` bursts from the one holding byte
    `address` reaches the DRAM at core cycle `now`: its bursts join the backlog."""
    size = f[F_BURST_BYTES]
    first = address - address % size
    requests[row, 0] = bursts
    requests[row, 1] = 0
    _catch_up(mems, layouts, f, backlog, requests, answers, now)
    ring = backlog.shape[0]
    for index in range(bursts):
        at = (f[F_HEAD] + f[F_COUNT]) % ring
        backlog[at, 0] = first + index * size
        backlog[at, 1] = is_write
        backlog[at, 2] = row
        f[F_COUNT] += 1
    _admit(mems, layouts, f, backlog, requests, answers)


#: `front_handle`'s answer when the backlog or the free transaction slots are too few.
NO_ROOM = -1


@njit(cache=True)
def front_handle(
    mems: Any,
    layouts: Any,
    f: Any,
    backlog: Any,
    requests: Any,
    answers: Any,
    now: int,
    drive: bool,
    row: int,
    address: int,
    bursts: int,
    is_write: bool,
    lookahead: int,
    limit: int,
) -> tuple[int, int]:
    """`FastDram.handle` of a batch at core cycle `now` of one request at most: a drive
    event if `drive` (stale unless it is the one pending), then a request if `row` >= 0
    (`_submit`; its requester's `lookahead`), then the drive loop: drive the engine at its
    next activity at once while that comes before `limit` (the engine's `horizon`) and
    before the horizon of every answer (an event too), else by a drive event.

    Returns (the cycle of the new drive event, NEVER: none; the answers in `answers`), the
    answers then handed over (the caller takes them all), or (NO_ROOM, 0), having changed
    nothing, if the backlog or the free transaction slots could not take every burst it may
    admit. A batch of several requests is `front_handle_arrivals`."""
    if not _begin(mems, layouts, f, backlog, requests, answers, now, drive, bursts):
        return NO_ROOM, 0
    if row >= 0:
        requests[row, 2] = lookahead
        _submit(mems, layouts, f, backlog, requests, answers, now, row, address, bursts, is_write)
    return _drive_loop(mems, layouts, f, backlog, requests, answers, now, limit)


@njit(cache=True)
def front_handle_arrivals(
    mems: Any,
    layouts: Any,
    f: Any,
    backlog: Any,
    requests: Any,
    answers: Any,
    now: int,
    drive: bool,
    arrivals: Any,
    count: int,
    bursts: int,
    limit: int,
) -> tuple[int, int]:
    """`front_handle` of a batch of `count` requests (a fill group's reads), one call:
    ``arrivals[i]`` = (row, byte address, bursts, is a write, the requester's lookahead) in
    batch order, `bursts` in all; the drive loop after the last. Returns as `front_handle`
    (NO_ROOM: room for them all)."""
    if not _begin(mems, layouts, f, backlog, requests, answers, now, drive, bursts):
        return NO_ROOM, 0
    for i in range(count):
        row = arrivals[i, 0]
        requests[row, 2] = arrivals[i, 4]
        _submit(
            mems, layouts, f, backlog, requests, answers, now, row, arrivals[i, 1],
            arrivals[i, 2], arrivals[i, 3] != 0,
        )  # fmt: skip
    return _drive_loop(mems, layouts, f, backlog, requests, answers, now, limit)


@njit(cache=True, inline="always")
def _begin(
    mems: Any,
    layouts: Any,
    f: Any,
    backlog: Any,
    requests: Any,
    answers: Any,
    now: int,
    drive: bool,
    bursts: int,
) -> bool:
    """A batch at core cycle `now` whose requests hold `bursts`: False, changing nothing, if
    the backlog or any channel's free transaction slots could not take them all; else the
    cycle set and, if `drive`, the drive event run (stale unless it is the one pending)."""
    needed = f[F_COUNT] + bursts
    if needed > backlog.shape[0]:
        return False
    if not f[F_FIXED]:
        for channel in range(len(mems)):
            if needed > mems[channel][layouts[channel, L_STATE] + S_FREE]:
                return False
    f[F_NOW] = now
    if drive and now == f[F_DRIVE_AT]:
        f[F_DRIVE_AT] = NEVER
        _catch_up(mems, layouts, f, backlog, requests, answers, now)
    return True


@njit(cache=True, inline="always")
def _drive_loop(
    mems: Any,
    layouts: Any,
    f: Any,
    backlog: Any,
    requests: Any,
    answers: Any,
    now: int,
    limit: int,
) -> tuple[int, int]:
    """`front_handle`'s drive loop, then the answers handed over: (the cycle of the new drive
    event, NEVER: none; the answers in `answers`)."""
    at = NEVER
    while True:
        wake = _next_activity_of(mems, layouts, f)
        if wake >= NEVER:
            break
        # DramClocks.drive_cycle: the first core edge after `wake`, and after `now`
        at = max(_core_cycle_after(f, wake), now + 1)
        if at >= f[F_DRIVE_AT]:
            at = NEVER
            break
        if at < limit and at < f[F_EARLIEST]:
            now = at
            f[F_NOW] = at
            f[F_DRIVE_AT] = NEVER
            _catch_up(mems, layouts, f, backlog, requests, answers, at)
            at = NEVER
            continue
        f[F_DRIVE_AT] = at
        break
    answered = f[F_ANSWERS]
    f[F_ANSWERS] = 0
    f[F_EARLIEST] = NEVER
    return at, answered


# ================================================================================ the logic
class FastDram:
    """The DRAM block as a `FastEngine` logic (module docstring): one compiled call
    (`front_handle`) per batch, on the engine's arrays and these.

    `submit(cycle, request, reply)` is a request reaching the DRAM at core cycle `cycle`; the
    answer is delivered to logic `reply` `answer_latency` cycles after it is done.

    The engine is driven ahead of the other logics up to the `FastEngine.horizon`: the
    earliest cycle a pending batch could make a request arrive, given each logic's
    ``lookahead`` (set by the system builder). Nothing can then arrive at a cycle the engine
    has passed, so the answers are those of driving it at every activity by an event; a
    request that would arrive there (a lookahead too long) is a `ModelError`.

    A request is a row of `requests` (bursts left, latest burst completion, the requester's
    lookahead); Python keeps each row's request, reply and arrival cycle in `waiting`. The
    answers a call produces wait in `answers` and are handed to `answer` after it, in order
    (each is delivered at or after the batch's cycle, so nothing can run before it is sent;
    `front_handle` does not drive past the earliest one's horizon).
    """

    def __init__(self, config: DramConfig, core_mhz: float, answer_latency: int) -> None:
        self.config = config
        self.clocks = DramClocks(core_mhz, config.tck_ns)
        self.answer_latency = answer_latency
        self.burst_bytes = config.request_bytes
        self.counts = {"reads": 0, "writes": 0, "bursts": 0, "read_latency_cycles": 0}
        # the compiled front reads the completions from the engine's arrays itself
        self.engine = make_engine(config, _completed_elsewhere)
        self.mems, self.layouts = self.engine.memory()
        self._sent = 0  # requests submitted (their arrival order within a batch)
        f = self.f = np.zeros(N_FRONT, np.int64)
        f[F_NUM], f[F_DEN] = self.clocks._num, self.clocks._den
        f[F_DRIVE_AT] = f[F_EARLIEST] = NEVER
        f[F_BURST_BYTES] = self.burst_bytes
        f[F_ANSWER_LATENCY] = answer_latency
        f[F_FIXED] = config.mode == "fixed_latency"
        f[F_BANKS_PER_RANK] = config.banks
        mapping = config.mapping()
        f[F_OFFSET_BITS] = mapping.offset_bits
        for at, name in (
            (F_CHANNEL_AT, "ch"), (F_RANK_AT, "ra"), (F_BANK_AT, "ba"), (F_ROW_AT, "ro"),
            (F_COLUMN_AT, "co"),
        ):  # fmt: skip
            f[at] = mapping.positions[name]
            f[at + 1] = (1 << mapping.widths[name]) - 1
        self.backlog = np.zeros((256, 3), np.int64)
        self.requests = np.zeros((256, 3), np.int64)
        self.answers = np.zeros((256, 2), np.int64)
        #: per row: (request, reply, arrival cycle, bursts)
        self.waiting: list[tuple[DramRequest, Any, int, int] | None] = [None] * 256
        self.free = list(range(255, -1, -1))
        self.arrivals = np.zeros((16, 5), np.int64)  # `front_handle_arrivals`' table

    # FastEngine hooks (set by FastEngine.add)
    at: Any
    emit: Any
    fast_engine: Any

    def key_of(self, msg: Any) -> Any:
        return (0,)

    def submit(self, cycle: int, request: DramRequest, reply: Any) -> None:
        self._check_arrival(cycle)
        self._push_request(cycle, request, reply)

    def take_request(self, cycle: int, request: DramRequest, reply: Any) -> None:
        """`submit`, as the sending batch's last act: handled at once, as the DRAM's batch of
        `cycle`, when that batch would run next (`FastEngine.claim_next`)."""
        self._check_arrival(cycle)
        engine = self.fast_engine
        if engine.claim_next(cycle, self):
            self._call(cycle, False, request, reply, engine.horizon())
        else:
            self._push_request(cycle, request, reply)

    def _push_request(self, cycle: int, request: DramRequest, reply: Any) -> None:
        """`request` waits for the DRAM's batch of `cycle`."""
        # same-cycle arrivals in the order they were sent: by the sending batch's (cycle,
        # rank), then in sending order (an eager route's batch is as of its delivery)
        engine = self.fast_engine
        self._sent += 1
        key = (1, cycle, engine.now, engine.rank, self._sent)
        engine.push(cycle, self, ("request", request, reply), key)

    def _check_arrival(self, cycle: int) -> None:
        """Raise if a request arriving at `cycle` comes too late: the cycle the engine was
        driven to is a batch's (a later request there is handled in the DRAM's next batch of
        that cycle) or an inline drive's (past its horizon)."""
        driven = int(self.f[F_NOW])
        if cycle < driven or cycle == driven > self.fast_engine.now:
            raise ModelError(
                f"a DRAM request for cycle {cycle} reached a DRAM already driven to cycle "
                f"{driven}: a fast-path logic's lookahead is longer than its paths to the DRAM"
            )

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        """One batch, in key order: drive events, then requests."""
        now = self.fast_engine.now
        limit = self.fast_engine.horizon()
        if len(batch) == 1:  # one request or one drive event (most batches)
            item = batch[0][1]
            arrivals = [item] if item[0] == "request" else []
        else:
            arrivals = [item for _, item in batch if item[0] == "request"]
        drive = len(arrivals) < len(batch)  # drive events sort first
        if len(arrivals) > 1:
            self._call_arrivals(now, drive, arrivals, limit)
        elif arrivals:
            self._call(now, drive, arrivals[0][1], arrivals[0][2], limit)
        else:
            self._call(now, drive, None, None, limit)

    def _call_arrivals(
        self, now: int, drive: bool, arrivals: list[tuple[str, DramRequest, Any]], limit: int
    ) -> None:
        """`front_handle_arrivals` of a batch's requests (with room made for them all), then
        the answers handed over."""
        if len(self.arrivals) < len(arrivals):
            self.arrivals = np.zeros((2 * len(arrivals), 5), np.int64)
        table = self.arrivals
        total = 0
        for i, (_kind, request, reply) in enumerate(arrivals):
            address = request.address
            bursts = bursts_covering(address, request.length_bytes, self.burst_bytes)
            row = self._row(request, reply, now, bursts)
            table[i] = (row, address, bursts, request.is_write, getattr(reply, "lookahead", 0))
            total += bursts
        f = self.f
        while True:
            at, answered = front_handle_arrivals(
                self.mems, self.layouts, f, self.backlog, self.requests, self.answers,
                now, drive, table, len(arrivals), total, limit,
            )  # fmt: skip
            if at != NO_ROOM:
                break
            self._room(int(f[F_COUNT]) + total)
        self._hand_over(at, answered)

    def _call(
        self,
        now: int,
        drive: bool,
        request: DramRequest | None,
        reply: Any,
        limit: int,
    ) -> None:
        """`front_handle` (with room made for it), then the answers handed over."""
        if request is None:
            row = -1
            address = bursts = lookahead = 0
            is_write = False
        else:
            address, is_write = request.address, request.is_write
            bursts = bursts_covering(address, request.length_bytes, self.burst_bytes)
            row = self._row(request, reply, now, bursts)
            lookahead = getattr(reply, "lookahead", 0)
        f = self.f
        while True:
            at, answered = front_handle(
                self.mems, self.layouts, f, self.backlog, self.requests, self.answers,
                now, drive, row, address, bursts, is_write, lookahead, limit,
            )  # fmt: skip
            if at != NO_ROOM:
                break
            self._room(int(f[F_COUNT]) + bursts)
        self._hand_over(at, answered)

    def _hand_over(self, at: int, answered: int) -> None:
        """The drive event at `at` (NEVER: none), then the `answered` answers a call left in
        `answers`, to `answer`: the batch's last acts (the drive event goes to the DRAM and
        the answers to their requesters, so their order changes no batch)."""
        if at < NEVER:
            self.fast_engine.push(at, self, ("drive",), (0, at))
        if answered:
            waiting, free, answer = self.waiting, self.free, self.answer
            for index, (row, done) in enumerate(self.answers[:answered].tolist(), 1):
                request, reply, arrived, covered = waiting[row]
                waiting[row] = None
                free.append(row)
                answer(request, reply, arrived, done, covered, index == answered)

    def answer(
        self,
        request: DramRequest,
        reply: Any,
        arrived: int,
        done: int,
        bursts: int,
        last: bool = False,
    ) -> None:
        """Answer `request` of `bursts` bursts (it reached the DRAM at core cycle `arrived`),
        done at core cycle `done`: count it, and deliver its response to the requester
        ``answer_latency`` later, straight (not by an event of the DRAM's own at `done`: the
        requesters sort responses by their unique tags, so when the push happens does not
        change their batches). As the batch's `last` act, a requester with ``take_answer``
        may take it at once (`FastEngine.claim_next`)."""
        latency = done - arrived
        counts = self.counts
        counts["bursts"] += bursts
        if request.is_write:
            counts["writes"] += 1
        else:
            counts["reads"] += 1
            counts["read_latency_cycles"] += latency
        at = done + self.answer_latency
        if last and hasattr(reply, "take_answer") and reply.take_answer(request.tag, at):
            return
        response = DramResponse(
            request.tag, request.address, request.is_write, done, latency, request.length_bytes
        )
        self.fast_engine.push(at, reply, response)

    def _row(self, request: DramRequest, reply: Any, now: int, bursts: int) -> int:
        """A `requests` row for a request of `bursts` bursts arriving at `now` (the tables
        doubled if full)."""
        if not self.free:
            old = len(self.waiting)
            self.requests = np.concatenate([self.requests, np.zeros_like(self.requests)])
            self.answers = np.concatenate([self.answers, np.zeros_like(self.answers)])
            self.waiting += [None] * old
            self.free = list(range(2 * old - 1, old - 1, -1))
        row = self.free.pop()
        self.waiting[row] = (request, reply, now, bursts)
        return row

    def _room(self, entries: int) -> None:
        """Room for `entries` in the backlog, and as many free transaction slots in every
        channel (a call may admit each of them to any)."""
        backlog = self.backlog
        if entries > len(backlog):
            size = len(backlog)
            while size < entries:
                size *= 2
            f = self.f
            order = (int(f[F_HEAD]) + np.arange(int(f[F_COUNT]))) % len(backlog)
            grown = np.zeros((size, 3), np.int64)
            grown[: len(order)] = backlog[order]
            self.backlog = grown
            f[F_HEAD] = 0
        self.engine.reserve(entries)
        self.mems, self.layouts = self.engine.memory()

    def result(self, core_cycle: int) -> Any:
        target = self.clocks.dram_cycle_at(core_cycle)
        return self.engine.result(target if target > self.engine.cycle else None)


def _completed_elsewhere(token: Any, cycle: int) -> None:
    """The engine's completion callback, which the compiled front never has called: it reads
    the completions from the engine's arrays itself."""


class DramDoor:
    """A requester's route to the fast DRAM (a `FastEngine.route` function): a request sent
    on it is `FastDram.submit`'s, with `reply` to answer; sent as the batch's last act
    (``emit_last``), `FastDram.take_request`'s."""

    __slots__ = ("dram", "reply")

    def __init__(self, dram: FastDram, reply: Any) -> None:
        self.dram = dram
        self.reply = reply

    def __call__(self, cycle: int, request: DramRequest) -> None:
        self.dram.submit(cycle, request, self.reply)

    def take(self, cycle: int, request: DramRequest) -> None:
        self.dram.take_request(cycle, request, self.reply)
