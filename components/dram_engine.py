"""The DRAM timing engine: one memory controller per channel, stepped in DRAM clock cycles.

This is the state machine behind `components.dram.Dram`, free of SimPy so that it can be
driven directly (trace replay, tests) or from a SimPy process. It follows the rules of
DRAMsim3's JEDEC controller (``controller.cc``, ``command_queue.cc``, ``channel_state.cc``,
``timing.cc``, ``refresh.cc``), re-derived and written here from its documented behaviour:

* per channel, a read queue and a write buffer of transactions (``trans_queue_size`` each);
  one transaction per cycle moves into per-bank command queues (``cmd_queue_size`` each);
  writes are posted (answered one cycle after they are accepted) and drained in bursts when
  the write buffer is full, or holds more than ``write_drain_threshold`` with every command
  queue empty; a read of an address with a pending write is answered from the
  write buffer one cycle later; reads to one address merge.
* one command per cycle on the channel's command bus. Queues are visited round-robin, and in
  each the oldest command whose next DRAM command (ACT, PRE, RD or WR) meets every timing
  constraint is issued: FR-FCFS, since a precharge is issued only for the oldest command and
  only while no queued row hit is pending (or the open row has served 4 column commands).
* open-page row buffers, command-to-command timing tables (same bank, same rank, other rank),
  tFAW, refresh every tREFI / ranks cycles, staggered across ranks, which first precharges the
  rank, and blocks it for tRFC.
* statistics and energy as DRAMsim3 counts them (row hit: a column command to a row that has
  already served one since its activation).

Time here is always an integer count of DRAM cycles (tCK). The per-cycle loop skips cycles in
which nothing can change, so its cost is per command, not per cycle. The controller's state is
one block of integer arrays (a transaction is a row of `pool`; DRAMsim3's pending-read and
pending-write maps are found by scanning the bank's queues, where they can only be), stepped by
numba-compiled functions: `ChannelController` calls them and reports completions and logged
commands back to Python after each call. It replaced a pure-Python controller that gave the
same command sequence, completion cycles and counts on random request streams.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numba import njit

from streamray_des.kernel.clock import NEVER

if TYPE_CHECKING:
    from components.dram import DramConfig

#: Banks per channel (all ranks) at most: the controller keeps per-bank bit masks in int64.
MAX_BANKS = 62

#: DRAMsim3 lets a precharge preempt pending row hits once the open row has served this
#: many column commands (``ArbitratePrecharge``: ``RowHitCount >= 4``), to bound starvation.
ROW_HIT_CAP = 4

# DRAM commands, as issued on the command bus.
ACT, PRE, RD, WR, REF = range(5)

#: Called once per request: (token, completion DRAM cycle). For a read, the cycle its last
#: data beat arrives; for a write, the cycle it is accepted into the write buffer plus one.
CompletionCallback = Callable[[Any, int], None]


class Transaction:
    """One 64-byte request inside the controller (DRAMsim3's Transaction, plus its decoding)."""

    __slots__ = ("added", "address", "bank", "column", "is_write", "rank", "row", "token")

    def __init__(
        self,
        address: int,
        is_write: bool,
        rank: int,
        bank: int,
        row: int,
        column: int,
        added: int,
        token: Any,
    ) -> None:
        self.address = address
        self.is_write = is_write
        self.rank = rank
        self.bank = bank  # index over the whole channel: rank * banks + bank
        self.row = row
        self.column = column
        self.added = added
        self.token = token

    def __repr__(self) -> str:
        kind = "wr" if self.is_write else "rd"
        return f"{kind} 0x{self.address:x} r{self.rank} b{self.bank} row{self.row}@{self.added}"


@dataclass
class ChannelCounts:
    """What one channel did (the quantities DRAMsim3 reports, with their names)."""

    num_reads_done: int = 0
    num_writes_done: int = 0
    total_read_latency_cycles: int = 0
    num_read_cmds: int = 0
    num_write_cmds: int = 0
    num_read_row_hits: int = 0
    num_write_row_hits: int = 0
    num_act_cmds: int = 0
    num_pre_cmds: int = 0
    num_ref_cmds: int = 0
    num_write_buf_hits: int = 0
    num_write_merges: int = 0
    num_read_merges: int = 0


# --------------------------------------------------------------------------- compiled state
# The controller's state lives in integer arrays that compiled (numba) functions update:
# `ChannelController` owns them and turns their reports back into Python (completion
# callbacks, the command log, the statistics).
#
# The helpers are inlined into their callers (``inline="always"``): a call from one compiled
# function to another increments and decrements the reference count of every array it
# passes, 14 of them in `Arrays`, which cost more than most helpers' own work. `_advance` is
# not, so that the cycle's rules (`_tick` and below) are compiled once (inlined into each of
# the fast DRAM's call sites too, a cold compile of the fast path took ~190 s, not ~35 s).

# `state`: the controller's scalars.
(
    S_CYCLE,  # the next cycle to simulate
    S_WAKE,  # no command can issue and no transaction can move before this cycle
    S_QUEUED,  # transactions in the command queues, all banks
    S_FULL_MASK,  # banks whose command queue is full (bit mask)
    S_WAITING_READS,  # banks with a transaction in the read queue (bit mask)
    S_WAITING_WRITES,  # ... in the write buffer (S_WAITING_READS + 1)
    S_MAY_MOVE,  # a transaction might move into a command queue
    S_QUEUE_INDEX,  # the bank served last (round-robin)
    S_DRAINING,  # writes left in the current write-buffer drain
    S_NEXT_REFRESH,  # cycle of the next refresh request
    S_NEXT_REFRESH_RANK,
    S_REFRESHING_RANK,  # -1: none
    S_REFRESHES_QUEUED,  # ranks waiting in `refreshes`
    S_READS,  # read-queue length (`queues[0]`)
    S_WRITES,  # write-buffer length (`queues[1]`, S_READS + 1)
    S_FREE,  # free transaction slots (on `free`)
    S_DONE,  # completions in `done` not yet reported
    S_LOGGED,  # commands in `log` not yet reported (-1: no log kept)
) = range(18)
N_STATE = 18

# `timing`: constants (cycles, and the controller's sizes).
(
    T_RD_TO_RD, T_RD_TO_WR, T_RD_TO_RD_OTHER, T_RD_TO_WR_OTHER, T_RD_TO_PRE, T_WR_TO_RD,
    T_WR_TO_WR, T_WR_TO_RD_OTHER, T_WR_TO_WR_OTHER, T_WR_TO_PRE, T_ACT_TO_ACT_SAME_BANK,
    T_ACT_TO_ACT, T_ACT_TO_COL, T_ACT_TO_PRE, T_PRE_TO_ACT, T_REF_TO_ACT, T_FAW, T_READ_DELAY,
    T_REFRESH_INTERVAL, T_RANKS, T_BANKS_PER_RANK, T_BANKS, T_CMD_QUEUE, T_TRANS_QUEUE,
    T_WRITE_DRAIN,
) = range(25)  # fmt: skip
N_TIMING = 25

# `bank[field, bank]`: the earliest cycle of each command; the open row (-1: closed) and the
# column commands it served since activation; the command queue's length; the transactions
# waiting for the bank in the read queue and in the write buffer; its cached candidates'
# count (-1: stale).
(
    B_RD, B_WR, B_ACT, B_PRE, B_REF, B_ROW, B_HITS, B_QUEUE, B_WAITING_READS, B_WAITING_WRITES,
    B_CANDIDATES,
) = range(11)  # fmt: skip
N_BANK = 11
# `rank[field, rank]`: the earliest cycle of each command; its open banks, since when it has
# been in its state (some bank open, or none) and its cycles in each; its activation window's
# length (the window itself: `window[rank]`).
R_RD, R_WR, R_ACT, R_REF, R_OPEN, R_SINCE, R_ACTIVE, R_IDLE, R_WINDOW = range(9)
N_RANK = 9
#: An activation window holds at most four activations (a fifth waits for the first to end).
WINDOW_SLOTS = 4
# `pool[slot, field]`: one transaction. P_NEXT chains the reads of one address (-1: last);
# P_TOKEN is the caller's integer token (-1 for `ChannelController.add`, which keeps tokens).
P_ADDRESS, P_WRITE, P_RANK, P_BANK, P_ROW, P_COLUMN, P_ADDED, P_NEXT, P_TOKEN = range(9)
N_POOL = 9
# `counts`: ChannelCounts' fields, in its order.
(
    C_READS_DONE, C_WRITES_DONE, C_READ_LATENCY, C_READ_CMDS, C_WRITE_CMDS, C_READ_ROW_HITS,
    C_WRITE_ROW_HITS, C_ACT, C_PRE, C_REF, C_WRITE_BUF_HITS, C_WRITE_MERGES, C_READ_MERGES,
) = range(13)  # fmt: skip
#: Commands `log` holds; `advance` returns to have it read before it could overflow.
LOG_SLOTS = 1024
#: Queued refreshes (one per rank at most, in practice).
REFRESH_SLOTS = 64
N_COUNTS = len(fields(ChannelCounts))


@njit(cache=True, inline="always")
def _emit(c: Arrays, slot: int, cycle: int) -> None:
    """Report that transaction `slot` completes at `cycle`."""
    n = c.state[S_DONE]
    c.done[n, 0] = slot
    c.done[n, 1] = cycle
    c.state[S_DONE] = n + 1


@njit(cache=True, inline="always")
def _log(c: Arrays, cycle: int, command: int, index: int, row: int) -> None:
    n = c.state[S_LOGGED]
    if n >= 0:
        c.log[n, 0] = cycle
        c.log[n, 1] = command
        c.log[n, 2] = index
        c.log[n, 3] = row
        c.state[S_LOGGED] = n + 1


@njit(cache=True, inline="always")
def _release(c: Arrays, slot: int) -> None:
    c.free[c.state[S_FREE]] = slot
    c.state[S_FREE] += 1


@njit(cache=True, inline="always")
def _delete(row: Any, position: int, length: int) -> None:
    """Remove `row[position]` from the first `length` entries of `row` (order kept)."""
    for i in range(position, length - 1):
        row[i] = row[i + 1]


@njit(cache=True, inline="always")
def _add(
    c: Any,
    address: int,
    is_write: bool,
    rank_index: int,
    bank_index: int,
    row: int,
    column: int,
    token: int,
) -> int:
    """Accept a request at cycle state[S_CYCLE] (a free slot must exist); returns its slot
    (-1: its queue is full)."""
    now = c.state[S_CYCLE]
    source = 1 if is_write else 0
    if c.state[S_READS + source] >= c.timing[T_TRANS_QUEUE]:
        return -1
    c.state[S_FREE] -= 1
    slot = c.free[c.state[S_FREE]]
    p = c.pool[slot]
    p[P_ADDRESS], p[P_WRITE], p[P_RANK], p[P_BANK] = address, source, rank_index, bank_index
    p[P_ROW], p[P_COLUMN], p[P_ADDED], p[P_NEXT], p[P_TOKEN] = row, column, now, -1, token
    if is_write:
        c.counts[C_WRITES_DONE] += 1
        _emit(c, slot, now + 1)
        if _pending(c, 1, address, bank_index) >= 0:
            c.counts[C_WRITE_MERGES] += 1
            _release(c, slot)
        else:
            _wait(c, 1, slot, bank_index)
    else:
        if _pending(c, 1, address, bank_index) >= 0:
            c.counts[C_WRITE_BUF_HITS] += 1
            c.counts[C_READS_DONE] += 1
            c.counts[C_READ_LATENCY] += 1
            _emit(c, slot, now + 1)
            _release(c, slot)
            return slot
        head = _pending(c, 0, address, bank_index)
        if head < 0:
            _wait(c, 0, slot, bank_index)
        else:
            while c.pool[head, P_NEXT] >= 0:
                head = c.pool[head, P_NEXT]
            c.pool[head, P_NEXT] = slot
            c.counts[C_READ_MERGES] += 1
    c.state[S_MAY_MOVE] = 1
    if c.state[S_WAKE] > now:
        c.state[S_WAKE] = now
    return slot


@njit(cache=True, inline="always")
def _wait(c: Arrays, source: int, slot: int, bank_index: int) -> None:
    """Append `slot` to the read queue (source 0) or the write buffer (1), counted in its bank."""
    n = c.state[S_READS + source]
    c.queues[source, n] = slot
    c.state[S_READS + source] = n + 1
    c.bank[B_WAITING_READS + source, bank_index] += 1
    c.state[S_WAITING_READS + source] |= 1 << bank_index


@njit(cache=True, inline="always")
def _pending(c: Arrays, source: int, address: int, index: int) -> int:
    """The queued read (source 0) or write (1) of `address`, whose bank is `index`, not yet
    commanded (-1: none): in the read queue or write buffer, or in the bank's command queue.
    (DRAMsim3's pending-read and pending-write maps: reads of one address merge into the
    first, writes into the one buffered.)"""
    for i in range(c.state[S_READS + source]):
        slot = c.queues[source, i]
        if c.pool[slot, P_ADDRESS] == address:
            return slot
    for i in range(c.bank[B_QUEUE, index]):
        slot = c.commands[index, i]
        if c.pool[slot, P_WRITE] == source and c.pool[slot, P_ADDRESS] == address:
            return slot
    return -1


@njit(cache=True)
def _advance(c: Arrays, until: int) -> bool:
    """Simulate the cycles before `until`; returns early (False) when `log` is nearly full."""
    cycle = c.state[S_CYCLE]
    wake = c.state[S_WAKE]
    while cycle < until:
        if cycle < wake:
            if wake >= until:
                break
            cycle = wake
        c.state[S_CYCLE] = cycle
        wake = _tick(c, cycle)
        cycle += 1
        if c.state[S_LOGGED] >= LOG_SLOTS - 2:
            c.state[S_CYCLE] = cycle
            c.state[S_WAKE] = wake
            return False
    c.state[S_WAKE] = wake
    if until > c.state[S_CYCLE]:
        c.state[S_CYCLE] = until
    return True


@njit(cache=True, inline="always")
def _tick(c: Arrays, now: int) -> int:
    """Simulate cycle `now`; return the next cycle at which anything can happen."""
    changed = False
    if now >= c.state[S_NEXT_REFRESH]:
        # Only reached exactly at the refresh cycle: wake never passes it.
        n = c.state[S_REFRESHES_QUEUED]
        if n >= REFRESH_SLOTS:
            raise RuntimeError("DRAM refresh queue overflow")
        c.refreshes[n] = c.state[S_NEXT_REFRESH_RANK]
        c.state[S_REFRESHES_QUEUED] = n + 1
        c.state[S_NEXT_REFRESH_RANK] = (c.state[S_NEXT_REFRESH_RANK] + 1) % c.timing[T_RANKS]
        c.state[S_NEXT_REFRESH] += c.timing[T_REFRESH_INTERVAL]
        changed = True
    earliest = c.state[S_NEXT_REFRESH]
    issued = False
    if c.state[S_REFRESHES_QUEUED]:
        found, when = _refresh_step(c, now)
        if found:
            issued = True
        elif when < earliest:
            earliest = when
    if not issued:
        found, when = _issue_from_queues(c, now)
        if found:
            issued = True
        elif when < earliest:
            earliest = when
    if _schedule_transaction(c):
        return now + 1
    if issued or changed:
        return now + 1
    return earliest


@njit(cache=True, inline="always")
def _issue_from_queues(c: Arrays, now: int) -> tuple[bool, int]:
    """Issue the first ready command, round-robin over the per-bank queues.

    In each queue, only three commands can be first to become ready: a precharge for the
    head (when allowed), the oldest row-hit read and the oldest row-hit write that passes
    no older read of its column (later hits of the same kind share their timing). These
    candidates depend on the queue and its bank's state only, so they are cached per bank
    and rebuilt when either changes.
    """
    if not c.state[S_QUEUED]:
        return False, NEVER
    skip_rank = c.state[S_REFRESHING_RANK]
    per_rank = c.timing[T_BANKS_PER_RANK]
    banks = c.timing[T_BANKS]
    start = c.state[S_QUEUE_INDEX]
    earliest = NEVER
    for k in range(1, banks + 1):
        index = (start + k) % banks
        if not c.bank[B_QUEUE, index]:
            continue
        r = index // per_rank
        if r == skip_rank:
            continue
        if c.bank[B_CANDIDATES, index] < 0:
            _candidates(c, index)
        for choice in range(c.bank[B_CANDIDATES, index]):
            kind = c.candidates[index, choice, 0]
            position = c.candidates[index, choice, 1]
            if kind == RD:
                ready = max(c.bank[B_RD, index], c.rank[R_RD, r])
            elif kind == WR:
                ready = max(c.bank[B_WR, index], c.rank[R_WR, r])
            elif kind == PRE:
                ready = c.bank[B_PRE, index]
            else:
                ready = max(c.bank[B_ACT, index], c.rank[R_ACT, r])
                if c.rank[R_WINDOW, r] >= 4 and c.window[r, 0] > ready:
                    ready = c.window[r, 0]
            if ready <= now:
                c.state[S_QUEUE_INDEX] = index
                if kind >= RD:  # RD or WR (candidates are never REF)
                    _column(c, now, index, r, position)
                elif kind == PRE:
                    _precharge(c, now, index, r)
                else:
                    _activate(c, now, index, r, c.pool[c.commands[index, 0], P_ROW])
                return True, now
            if ready < earliest:
                earliest = ready
    return False, earliest


@njit(cache=True, inline="always")
def _candidates(c: Arrays, index: int) -> None:
    """Cache the (command, queue position) pairs that may issue next for bank `index`, in
    queue order (a precharge of the head first)."""
    row = c.bank[B_ROW, index]
    if row < 0:  # closed: the oldest command gets the activation
        c.candidates[index, 0, 0] = ACT
        c.candidates[index, 0, 1] = 0
        c.bank[B_CANDIDATES, index] = 1
        return
    found = 0  # row hits, written from entry 1 (entry 0 is left for a precharge)
    have_read = have_write = hit_pending = False
    length = c.bank[B_QUEUE, index]
    for position in range(length):
        slot = c.commands[index, position]
        if c.pool[slot, P_ROW] != row:
            continue
        hit_pending = True
        kind = -1
        if c.pool[slot, P_WRITE]:
            if not have_write and not (position and _read_before(c, index, position, slot)):
                kind = WR
                have_write = True
        elif not have_read:
            kind = RD
            have_read = True
        if kind >= 0:
            found += 1
            c.candidates[index, found, 0] = kind
            c.candidates[index, found, 1] = position
        if have_read and have_write:
            break
    n = found
    if c.pool[c.commands[index, 0], P_ROW] != row and (
        not hit_pending or c.bank[B_HITS, index] >= ROW_HIT_CAP
    ):
        # Row conflict at the head: precharge, unless a row hit is pending and the open
        # row has served fewer than ROW_HIT_CAP column commands (DRAMsim3).
        c.candidates[index, 0, 0] = PRE
        c.candidates[index, 0, 1] = 0
        n += 1
    else:
        for i in range(found):
            c.candidates[index, i, 0] = c.candidates[index, i + 1, 0]
            c.candidates[index, i, 1] = c.candidates[index, i + 1, 1]
    c.bank[B_CANDIDATES, index] = n


@njit(cache=True, inline="always")
def _read_before(c: Arrays, index: int, position: int, write: int) -> bool:
    """A write may not pass an older read of the same row and column (write after read)."""
    for i in range(position):
        other = c.commands[index, i]
        if (
            not c.pool[other, P_WRITE]
            and c.pool[other, P_ROW] == c.pool[write, P_ROW]
            and c.pool[other, P_COLUMN] == c.pool[write, P_COLUMN]
        ):
            return True
    return False


@njit(cache=True, inline="always")
def _refresh_step(c: Arrays, now: int) -> tuple[bool, int]:
    """Precharge the refreshing rank's open banks, then refresh it (DRAMsim3 FinishRefresh)."""
    r = c.refreshes[0]
    c.state[S_REFRESHING_RANK] = r
    per_rank = c.timing[T_BANKS_PER_RANK]
    first = r * per_rank
    ready_banks = 0
    earliest_pre = NEVER
    latest_ref = 0
    rank_ref = c.rank[R_REF, r]
    for index in range(first, first + per_rank):
        if c.bank[B_ROW, index] >= 0:
            ready = c.bank[B_PRE, index]
            if ready <= now:
                _precharge(c, now, index, r)
                return True, now
            if ready < earliest_pre:
                earliest_pre = ready
        else:
            ready = max(c.bank[B_REF, index], rank_ref)
            if ready <= now:
                ready_banks += 1
            elif ready > latest_ref:
                latest_ref = ready
    if ready_banks == per_rank:
        _refresh(c, now, r)
        return True, now
    return False, earliest_pre if earliest_pre < NEVER else latest_ref


@njit(cache=True, inline="always")
def _rank_state_change(c: Arrays, now: int, r: int, delta: int) -> None:
    before = c.rank[R_OPEN, r]
    after = before + delta
    c.rank[R_OPEN, r] = after
    if (before == 0) != (after == 0):
        span = now - c.rank[R_SINCE, r]
        if before == 0:
            c.rank[R_IDLE, r] += span
        else:
            c.rank[R_ACTIVE, r] += span
        c.rank[R_SINCE, r] = now


@njit(cache=True, inline="always")
def _later(array: Any, field: int, index: int, cycle: int) -> None:
    """array[field, index] = max(array[field, index], cycle)."""
    if cycle > array[field, index]:
        array[field, index] = cycle


@njit(cache=True, inline="always")
def _activate(c: Arrays, now: int, index: int, r: int, row: int) -> None:
    c.bank[B_CANDIDATES, index] = -1
    c.bank[B_ROW, index] = row
    c.bank[B_HITS, index] = 0
    _later(c.bank, B_ACT, index, now + c.timing[T_ACT_TO_ACT_SAME_BANK])
    t = now + c.timing[T_ACT_TO_COL]
    _later(c.bank, B_RD, index, t)
    _later(c.bank, B_WR, index, t)
    _later(c.bank, B_PRE, index, now + c.timing[T_ACT_TO_PRE])
    _later(c.rank, R_ACT, r, now + c.timing[T_ACT_TO_ACT])
    n = c.rank[R_WINDOW, r]
    if n and now >= c.window[r, 0]:
        _delete(c.window[r], 0, n)
        n -= 1
    if n >= WINDOW_SLOTS:
        raise RuntimeError("DRAM activation window overflow")
    c.window[r, n] = now + c.timing[T_FAW]
    c.rank[R_WINDOW, r] = n + 1
    c.counts[C_ACT] += 1
    _rank_state_change(c, now, r, 1)
    _log(c, now, ACT, index, row)


@njit(cache=True, inline="always")
def _precharge(c: Arrays, now: int, index: int, r: int) -> None:
    _log(c, now, PRE, index, c.bank[B_ROW, index])
    c.bank[B_CANDIDATES, index] = -1
    c.bank[B_ROW, index] = -1
    c.bank[B_HITS, index] = 0
    t = now + c.timing[T_PRE_TO_ACT]
    _later(c.bank, B_ACT, index, t)
    _later(c.bank, B_REF, index, t)
    c.counts[C_PRE] += 1
    _rank_state_change(c, now, r, -1)


@njit(cache=True, inline="always")
def _refresh(c: Arrays, now: int, r: int) -> None:
    t = now + c.timing[T_REF_TO_ACT]
    _later(c.rank, R_ACT, r, t)
    _later(c.rank, R_REF, r, t)
    _delete(c.refreshes, 0, c.state[S_REFRESHES_QUEUED])
    c.state[S_REFRESHES_QUEUED] -= 1
    c.state[S_REFRESHING_RANK] = -1
    c.counts[C_REF] += 1
    _log(c, now, REF, r * c.timing[T_BANKS_PER_RANK], -1)


@njit(cache=True, inline="always")
def _column(c: Arrays, now: int, index: int, r: int, position: int) -> None:
    slot = c.commands[index, position]
    _delete(c.commands[index], position, c.bank[B_QUEUE, index])
    c.bank[B_QUEUE, index] -= 1
    c.state[S_QUEUED] -= 1
    c.state[S_FULL_MASK] &= ~(1 << index)
    c.bank[B_CANDIDATES, index] = -1
    c.state[S_MAY_MOVE] = 1
    hit = c.bank[B_HITS, index] != 0
    c.bank[B_HITS, index] += 1
    if c.pool[slot, P_WRITE]:
        c.counts[C_WRITE_CMDS] += 1
        if hit:
            c.counts[C_WRITE_ROW_HITS] += 1
        _later(c.bank, B_PRE, index, now + c.timing[T_WR_TO_PRE])
        same_rd, same_wr = c.timing[T_WR_TO_RD], c.timing[T_WR_TO_WR]
        other_rd, other_wr = c.timing[T_WR_TO_RD_OTHER], c.timing[T_WR_TO_WR_OTHER]
        _log(c, now, WR, index, c.pool[slot, P_ROW])
        _release(c, slot)  # answered when it was accepted
    else:
        c.counts[C_READ_CMDS] += 1
        if hit:
            c.counts[C_READ_ROW_HITS] += 1
        _later(c.bank, B_PRE, index, now + c.timing[T_RD_TO_PRE])
        same_rd, same_wr = c.timing[T_RD_TO_RD], c.timing[T_RD_TO_WR]
        other_rd, other_wr = c.timing[T_RD_TO_RD_OTHER], c.timing[T_RD_TO_WR_OTHER]
        finished = now + c.timing[T_READ_DELAY]
        read = slot  # the first of the reads of its address (the others merged into it)
        while read >= 0:
            c.counts[C_READS_DONE] += 1
            c.counts[C_READ_LATENCY] += finished - c.pool[read, P_ADDED]
            _emit(c, read, finished)
            following = c.pool[read, P_NEXT]
            _release(c, read)
            read = following
        _log(c, now, RD, index, c.pool[slot, P_ROW])
    for other in range(c.timing[T_RANKS]):
        if other == r:
            _later(c.rank, R_RD, other, now + same_rd)
            _later(c.rank, R_WR, other, now + same_wr)
        else:
            _later(c.rank, R_RD, other, now + other_rd)
            _later(c.rank, R_WR, other, now + other_wr)


@njit(cache=True, inline="always")
def _schedule_transaction(c: Arrays) -> bool:
    """Move one transaction into its bank's command queue (DRAMsim3 ScheduleTransaction).

    Returns whether the controller's state changed (a move, or a drain stopped). Skipped
    while nothing has changed since it last found no move (S_MAY_MOVE).
    """
    if not c.state[S_MAY_MOVE]:
        return False
    writes = c.state[S_WRITES]
    draining_before = c.state[S_DRAINING]
    # DRAMsim3 controller.cc ScheduleTransaction: drain when the write buffer is full, or
    # when it holds more than the idle threshold (its literal 8) and every command queue is
    # empty (CommandQueue::QueueEmpty).
    if c.state[S_DRAINING] == 0 and (
        writes >= c.timing[T_TRANS_QUEUE]
        or (c.state[S_QUEUED] == 0 and writes > c.timing[T_WRITE_DRAIN])
    ):
        c.state[S_DRAINING] = writes
    source = 1 if c.state[S_DRAINING] > 0 else 0
    if not c.state[S_WAITING_READS + source] & ~c.state[S_FULL_MASK]:
        # Every transaction waiting there is for a full command queue.
        c.state[S_MAY_MOVE] = 0
        return False
    size = c.timing[T_CMD_QUEUE]
    for position in range(c.state[S_READS + source]):
        slot = c.queues[source, position]
        index = c.pool[slot, P_BANK]
        if c.bank[B_QUEUE, index] < size:
            if source:
                address = c.pool[slot, P_ADDRESS]
                if _pending(c, 0, address, index) >= 0:
                    c.state[S_DRAINING] = 0  # a read of this address must go first
                    for i in range(c.state[S_READS]):
                        if c.pool[c.queues[0, i], P_ADDRESS] == address:
                            # DRAMsim3 would pick the full write buffer again every cycle and
                            # never move that read (a livelock); move a read instead.
                            moved = _move_first(c)
                            return moved or draining_before > 0
                    # Stopping a drain that was under way changes the next cycle's choice.
                    return draining_before > 0
                c.state[S_DRAINING] -= 1
            _enqueue(c, source, position)
            return True
    c.state[S_MAY_MOVE] = 0
    return False


@njit(cache=True, inline="always")
def _move_first(c: Arrays) -> bool:
    """Move the oldest read whose command queue has room."""
    for position in range(c.state[S_READS]):
        if c.bank[B_QUEUE, c.pool[c.queues[0, position], P_BANK]] < c.timing[T_CMD_QUEUE]:
            _enqueue(c, 0, position)
            return True
    return False


@njit(cache=True, inline="always")
def _enqueue(c: Arrays, source: int, position: int) -> None:
    """Move the transaction at `position` of the read queue (source 0) or the write buffer
    (1) to the end of its bank's command queue (which has room)."""
    slot = c.queues[source, position]
    _delete(c.queues[source], position, c.state[S_READS + source])
    c.state[S_READS + source] -= 1
    index = c.pool[slot, P_BANK]
    bit = 1 << index
    c.bank[B_WAITING_READS + source, index] -= 1
    if not c.bank[B_WAITING_READS + source, index]:
        c.state[S_WAITING_READS + source] &= ~bit
    n = c.bank[B_QUEUE, index]
    c.commands[index, n] = slot
    c.bank[B_QUEUE, index] = n + 1
    c.state[S_QUEUED] += 1
    if n + 1 >= c.timing[T_CMD_QUEUE]:
        c.state[S_FULL_MASK] |= bit
    c.bank[B_CANDIDATES, index] = -1


# `layout`: where each array starts in the controller's one block of memory (`mem`), and
# how many transaction slots it has. One block, so that a compiled call takes two arrays.
(
    L_STATE, L_TIMING, L_COUNTS, L_BANK, L_RANK, L_WINDOW, L_COMMANDS, L_CANDIDATES, L_QUEUES,
    L_REFRESHES, L_LOG, L_POOL, L_FREE, L_DONE, L_END, L_SLOTS,
) = range(16)  # fmt: skip
N_LAYOUT = 16


class Arrays(NamedTuple):
    """A controller's arrays, as the compiled functions take them (shapes above)."""

    state: Any
    timing: Any
    counts: Any
    bank: Any
    rank: Any
    window: Any
    commands: Any
    candidates: Any
    queues: Any
    refreshes: Any
    log: Any
    pool: Any
    free: Any
    done: Any


def _layout(timing: Any, slots: int) -> Any:
    """The `layout` of a controller with `timing`'s sizes and `slots` transaction slots."""
    nb, ranks = int(timing[T_BANKS]), int(timing[T_RANKS])
    sizes = [
        N_STATE,
        N_TIMING,
        N_COUNTS,
        N_BANK * nb,
        N_RANK * ranks,
        ranks * WINDOW_SLOTS,
        nb * int(timing[T_CMD_QUEUE]),
        nb * 3 * 2,
        2 * int(timing[T_TRANS_QUEUE]),
        REFRESH_SLOTS,
        LOG_SLOTS * 4,
        slots * N_POOL,
        slots,
        slots * 2,
    ]
    layout = np.zeros(N_LAYOUT, np.int64)
    layout[1 : L_END + 1] = np.cumsum(sizes)
    layout[L_SLOTS] = slots
    return layout


@njit(cache=True, inline="always")
def _views(mem: Any, layout: Any) -> Arrays:
    """The controller's `Arrays`: views of `mem` (shapes in the comments above)."""
    timing = mem[layout[L_TIMING] : layout[L_COUNTS]]
    nb, ranks, slots = timing[T_BANKS], timing[T_RANKS], layout[L_SLOTS]
    return Arrays(
        mem[layout[L_STATE] : layout[L_TIMING]],
        timing,
        mem[layout[L_COUNTS] : layout[L_BANK]],
        mem[layout[L_BANK] : layout[L_RANK]].reshape((N_BANK, nb)),
        mem[layout[L_RANK] : layout[L_WINDOW]].reshape((N_RANK, ranks)),
        mem[layout[L_WINDOW] : layout[L_COMMANDS]].reshape((ranks, WINDOW_SLOTS)),
        mem[layout[L_COMMANDS] : layout[L_CANDIDATES]].reshape((nb, timing[T_CMD_QUEUE])),
        mem[layout[L_CANDIDATES] : layout[L_QUEUES]].reshape((nb, 3, 2)),
        mem[layout[L_QUEUES] : layout[L_REFRESHES]].reshape((2, timing[T_TRANS_QUEUE])),
        mem[layout[L_REFRESHES] : layout[L_LOG]],
        mem[layout[L_LOG] : layout[L_POOL]].reshape((LOG_SLOTS, 4)),
        mem[layout[L_POOL] : layout[L_FREE]].reshape((slots, N_POOL)),
        mem[layout[L_FREE] : layout[L_DONE]],
        mem[layout[L_DONE] : layout[L_END]].reshape((slots, 2)),
    )


@njit(cache=True)
def _run(mem: Any, layout: Any, until: int) -> int:
    """Simulate the cycles before `until`. Returns the completions to report, or -1 if it
    stopped early for `log` to be read (call again)."""
    c = _views(mem, layout)
    if not _advance(c, until):
        return -1
    return c.state[S_DONE]


@njit(cache=True)
def _accept(
    mem: Any, layout: Any, address: int, is_write: bool, rank: int, bank: int, row: int, column: int
) -> int:
    """Accept a request (`_add`); returns its slot, -1 if its queue is full."""
    return _add(_views(mem, layout), address, is_write, rank, bank, row, column, -1)


@njit(cache=True, inline="always")
def _next_activity(mem: Any, layout: Any) -> int:
    """The earliest cycle at which a queued request may progress; NEVER if none can."""
    timing = mem[layout[L_TIMING] : layout[L_COUNTS]]
    return next_activity(mem[layout[L_STATE] : layout[L_TIMING]], timing)


@njit(cache=True, inline="always")
def next_activity(state: Any, timing: Any) -> int:
    """`_next_activity` of a controller's `state` and `timing` arrays."""
    if not (state[S_READS] or state[S_QUEUED]):
        buffered = state[S_WRITES]
        if not buffered or (
            state[S_DRAINING] == 0
            and buffered < timing[T_TRANS_QUEUE]
            and buffered <= timing[T_WRITE_DRAIN]
        ):
            return NEVER
    return max(state[S_WAKE], state[S_CYCLE])


# ------------------------------------------------------------------ the fixed-latency model
# `components.dram.FixedLatencyDram`'s state, one array: the next cycle, the latency (tCK),
# then `counts` (ChannelCounts' fields, C_* above).
X_CYCLE, X_LATENCY, X_COUNTS = range(3)


def fixed_latency_memory(latency: int) -> Any:
    """The fixed-latency model's array, at cycle 0 with nothing counted."""
    mem = np.zeros(X_COUNTS + N_COUNTS, np.int64)
    mem[X_LATENCY] = latency
    return mem


@njit(cache=True, inline="always")
def fixed_latency_advance(mem: Any, until: int) -> None:
    """Time runs to `until` (nothing else changes with it)."""
    if until > mem[X_CYCLE]:
        mem[X_CYCLE] = until


@njit(cache=True, inline="always")
def fixed_latency_add(mem: Any, is_write: bool) -> int:
    """Accept a request at cycle mem[X_CYCLE] (there is always room): count it, and return
    its completion cycle, the fixed latency later."""
    latency = mem[X_LATENCY]
    counts = mem[X_COUNTS:]
    if is_write:
        counts[C_WRITES_DONE] += 1
        counts[C_WRITE_CMDS] += 1
    else:
        counts[C_READS_DONE] += 1
        counts[C_READ_CMDS] += 1
        counts[C_READ_LATENCY] += latency
    return mem[X_CYCLE] + latency


class ChannelController:
    """The memory controller and DRAM state of one channel.

    Drive it with `advance(cycle)` (simulate every cycle before `cycle`), then `can_accept` /
    `add` at that cycle. `on_complete(token, cycle)` reports each request's completion cycle
    as soon as it is known (at acceptance for writes, at the READ command for reads). The
    state is in integer arrays (module comments above) that compiled functions update; the
    properties below read it back as Python objects.
    """

    mem: Any  # the memory block (`_layout`)
    layout: Any
    arrays: Arrays  # its views

    def __init__(
        self, config: DramConfig, mapping: AddressMapping, on_complete: CompletionCallback
    ) -> None:
        c = config
        self.config = config
        self.mapping = mapping
        self.on_complete = on_complete
        self.ranks = c.ranks
        self.banks_per_rank = c.banks
        nb = c.ranks * c.banks
        if nb > MAX_BANKS:  # DramConfig.validate says so first, naming the field
            raise ValueError(f"at most {MAX_BANKS} banks per channel (bit masks), got {nb}")
        self.num_banks = nb
        self.trans_queue_size = c.trans_queue_size
        burst = c.burst_cycles
        rl = c.AL + c.CL
        wl = c.AL + c.CWL
        read_delay = rl + burst
        write_delay = wl + burst
        timing = np.zeros(N_TIMING, np.int64)
        # Command-to-command delays (DRAMsim3 timing.cc, one bank group).
        timing[T_RD_TO_RD] = max(burst, c.tCCD)
        timing[T_RD_TO_WR] = rl + burst - wl + c.tRTRS
        timing[T_RD_TO_RD_OTHER] = burst + c.tRTRS
        timing[T_RD_TO_WR_OTHER] = read_delay + burst + c.tRTRS - write_delay
        timing[T_RD_TO_PRE] = c.AL + c.tRTP
        timing[T_WR_TO_RD] = write_delay + c.tWTR
        timing[T_WR_TO_WR] = max(burst, c.tCCD)
        timing[T_WR_TO_RD_OTHER] = write_delay + burst + c.tRTRS - read_delay
        timing[T_WR_TO_WR_OTHER] = burst
        timing[T_WR_TO_PRE] = wl + burst + c.tWR
        timing[T_ACT_TO_ACT_SAME_BANK] = c.tRAS + c.tRP  # tRC
        timing[T_ACT_TO_ACT] = c.tRRD
        timing[T_ACT_TO_COL] = c.tRCD - c.AL
        timing[T_ACT_TO_PRE] = c.tRAS
        timing[T_PRE_TO_ACT] = c.tRP
        timing[T_REF_TO_ACT] = c.tRFC
        timing[T_FAW] = c.tFAW
        timing[T_READ_DELAY] = read_delay
        timing[T_REFRESH_INTERVAL] = c.tREFI // c.ranks if c.refresh else NEVER
        timing[T_RANKS] = c.ranks
        timing[T_BANKS_PER_RANK] = c.banks
        timing[T_BANKS] = nb
        timing[T_CMD_QUEUE] = c.cmd_queue_size
        timing[T_TRANS_QUEUE] = c.trans_queue_size
        timing[T_WRITE_DRAIN] = c.write_drain_threshold
        self.tokens: list[Any] = []  # per transaction slot, its request's token
        self._command_log: list[tuple[int, int, int, int]] | None = None
        # Transaction slots: those in the queues, plus reads merged into one of them.
        self._allocate(timing, 2 * c.trans_queue_size + nb * c.cmd_queue_size)
        state, bank = self.arrays.state, self.arrays.bank
        state[S_NEXT_REFRESH] = timing[T_REFRESH_INTERVAL]
        state[S_REFRESHING_RANK] = -1
        state[S_MAY_MOVE] = 1
        state[S_LOGGED] = -1
        bank[B_ROW] = -1
        bank[B_CANDIDATES] = -1
        state[S_FREE] = len(self.tokens)
        self.arrays.free[:] = np.arange(len(self.tokens) - 1, -1, -1)

    def _allocate(self, timing: Any, slots: int) -> None:
        """A memory block for `slots` transaction slots, holding what the old one held (the
        new slots are not yet free)."""
        layout = _layout(timing, slots)
        mem = np.zeros(int(layout[L_END]), np.int64)
        if self.tokens:  # copy every array, the slots' arrays row by row
            old, old_layout = self.mem, self.layout
            mem[: layout[L_POOL]] = old[: old_layout[L_POOL]]
            for name, row in ((L_POOL, N_POOL), (L_FREE, 1), (L_DONE, 2)):
                at, was = int(layout[name]), int(old_layout[name])
                used = len(self.tokens) * row
                mem[at : at + used] = old[was : was + used]
        else:
            mem[layout[L_TIMING] : layout[L_COUNTS]] = timing
        self.tokens += [None] * (slots - len(self.tokens))
        self.mem, self.layout = mem, layout
        self.arrays = _views(mem, layout)

    def reserve(self, slots: int) -> None:
        """Make at least `slots` transaction slots free (doubling them as often as needed):
        compiled callers that add requests themselves call this first."""
        while self.arrays.state[S_FREE] < slots:
            old = len(self.tokens)
            self._allocate(self.arrays.timing, 2 * old)
            free = int(self.arrays.state[S_FREE])
            self.arrays.free[free : free + old] = np.arange(2 * old - 1, old - 1, -1)
            self.arrays.state[S_FREE] = free + old

    # ----------------------------------------------------------------- requests in
    def can_accept(self, is_write: bool) -> bool:
        """Whether a request would be accepted now (DRAMsim3 WillAcceptTransaction)."""
        return bool(self.arrays.state[S_WRITES if is_write else S_READS] < self.trans_queue_size)

    def add(self, address: int, is_write: bool, token: Any) -> None:
        """Accept a request at cycle `self.cycle` (call `can_accept` first)."""
        self.reserve(1)
        _, rank, bank, row, column = self.mapping.decode(address)
        slot = _accept(
            self.mem,
            self.layout,
            address,
            is_write,
            rank,
            rank * self.banks_per_rank + bank,
            row,
            column,
        )
        if slot < 0:
            queue = "write buffer" if is_write else "read queue"
            raise RuntimeError(f"DRAM {queue} full: call can_accept before add")
        self.tokens[slot] = token
        self._report()

    def _report(self) -> None:
        """Hand the completions (and logged commands) the compiled code noted to Python."""
        state = self.arrays.state
        if state[S_DONE]:
            done = self.arrays.done[: state[S_DONE]].tolist()
            state[S_DONE] = 0
            tokens = self.tokens
            for slot, cycle in done:
                self.on_complete(tokens[slot], cycle)
        if state[S_LOGGED] > 0:
            assert self._command_log is not None
            self._command_log += [tuple(row) for row in self.arrays.log[: state[S_LOGGED]].tolist()]
            state[S_LOGGED] = 0

    # ----------------------------------------------------------------- time
    def advance(self, until: int) -> None:
        """Simulate every cycle before `until` (requests for those cycles must be added)."""
        logging = self._command_log is not None
        while True:
            reported = _run(self.mem, self.layout, until)
            if reported or logging:
                self._report()
            if reported >= 0:
                return

    @property
    def cycle(self) -> int:
        """The next cycle to simulate."""
        return int(self.arrays.state[S_CYCLE])

    @property
    def wake(self) -> int:
        """No command can issue and no transaction can move before this cycle."""
        return int(self.arrays.state[S_WAKE])

    def next_activity_for_requests(self) -> int:
        """The earliest cycle at which a queued request may progress; NEVER if none can.

        Refresh alone never counts: `advance` catches up on refreshes whenever it is next
        called, so an idle controller needs no wake-ups. Writes at or below the drain
        threshold with nothing else queued stay in the write buffer (as in DRAMsim3) and need
        none either.
        """
        return int(_next_activity(self.mem, self.layout))

    # ----------------------------------------------------------------- reading the state
    def _transaction(self, slot: int) -> Transaction:
        address, write, rank, bank, row, column, added = self.arrays.pool[slot, :P_NEXT].tolist()
        return Transaction(address, bool(write), rank, bank, row, column, added, self.tokens[slot])

    def _waiting(self, source: int) -> list[Transaction]:
        slots = self.arrays.queues[source, : self.arrays.state[S_READS + source]]
        return [self._transaction(s) for s in slots.tolist()]

    @property
    def read_queue(self) -> list[Transaction]:
        """The transactions waiting for a command queue, oldest first: reads."""
        return self._waiting(0)

    @property
    def write_buffer(self) -> list[Transaction]:
        """... writes."""
        return self._waiting(1)

    @property
    def cmd_queues(self) -> list[list[Transaction]]:
        """Per bank, its command queue (oldest first)."""
        return [
            [
                self._transaction(s)
                for s in self.arrays.commands[b, : self.arrays.bank[B_QUEUE, b]].tolist()
            ]
            for b in range(self.num_banks)
        ]

    @property
    def queued(self) -> int:
        """Transactions in the command queues, all banks."""
        return int(self.arrays.state[S_QUEUED])

    @property
    def full_mask(self) -> int:
        """Bit mask of the banks whose command queue is full."""
        return int(self.arrays.state[S_FULL_MASK])

    @property
    def waiting_mask(self) -> list[int]:
        """Per source (0: read queue, 1: write buffer), the banks with a transaction there."""
        return [int(self.arrays.state[S_WAITING_READS]), int(self.arrays.state[S_WAITING_WRITES])]

    @property
    def waiting_count(self) -> list[list[int]]:
        """Per source, the transactions waiting there for each bank."""
        return [
            self.arrays.bank[B_WAITING_READS].tolist(),
            self.arrays.bank[B_WAITING_WRITES].tolist(),
        ]

    @property
    def command_log(self) -> list[tuple[int, int, int, int]] | None:
        """Every command issued, (cycle, command, bank, row), if logging was switched on by
        setting it to a list (None: not kept)."""
        return self._command_log

    @command_log.setter
    def command_log(self, log: list[tuple[int, int, int, int]] | None) -> None:
        self._command_log = log
        self.arrays.state[S_LOGGED] = -1 if log is None else 0

    @property
    def counts(self) -> ChannelCounts:
        """What the channel did so far."""
        return ChannelCounts(*self.arrays.counts.tolist())

    @property
    def outstanding(self) -> int:
        """Requests accepted whose DRAM command has not issued yet (reads and writes)."""
        return int(
            self.arrays.state[S_READS] + self.arrays.state[S_WRITES] + self.arrays.state[S_QUEUED]
        )

    @property
    def reads_waiting(self) -> int:
        """Reads accepted and not yet answered (their READ command has not issued)."""
        pool = self.arrays.pool
        heads = self.arrays.queues[0, : self.arrays.state[S_READS]].tolist()
        for b in range(self.num_banks):
            queue = self.arrays.commands[b, : self.arrays.bank[B_QUEUE, b]].tolist()
            heads += [s for s in queue if not pool[s, P_WRITE]]
        count = 0
        for s in heads:  # each with the reads merged into it
            while s >= 0:
                count += 1
                s = int(pool[s, P_NEXT])
        return count

    # ----------------------------------------------------------------- end
    def standby_cycles(self, end: int) -> tuple[int, int]:
        """(rank-cycles with some bank open, rank-cycles all precharged) before cycle `end`."""
        rank = self.arrays.rank
        active = int(rank[R_ACTIVE].sum())
        idle = int(rank[R_IDLE].sum())
        for r in range(self.ranks):
            span = end - int(rank[R_SINCE, r])
            if rank[R_OPEN, r]:
                active += span
            else:
                idle += span
        return active, idle


class AddressMapping:
    """DRAMsim3's address mapping: drop the burst offset, then slice fixed bit fields.

    `order` names the fields from the most to the least significant, two letters each
    (``rochrababgco`` = row, channel, rank, bank, bank group, column).
    """

    FIELDS = ("ch", "ra", "bg", "ba", "ro", "co")

    def __init__(self, order: str, widths: dict[str, int], offset_bits: int) -> None:
        tokens = [order[i : i + 2] for i in range(0, len(order), 2)]
        if sorted(tokens) != sorted(self.FIELDS) or len(order) != 12:
            raise ValueError(
                f"address mapping {order!r} must name each of {', '.join(self.FIELDS)} once"
            )
        self.order = order
        self.widths = dict(widths)
        self.offset_bits = offset_bits
        position = 0
        self.positions: dict[str, int] = {}
        for token in reversed(tokens):
            self.positions[token] = position
            position += widths[token]
        p, w = self.positions, self.widths
        self._fields = [(p[name], (1 << w[name]) - 1) for name in ("ch", "ra", "ba", "ro", "co")]

    def decode(self, address: int) -> tuple[int, int, int, int, int]:
        """(channel, rank, bank, row, column) of a byte address (high bits beyond wrap)."""
        block = address >> self.offset_bits
        (cp, cm), (rp, rm), (bp, bm), (op, om), (lp, lm) = self._fields
        return (
            (block >> cp) & cm,
            (block >> rp) & rm,
            (block >> bp) & bm,
            (block >> op) & om,
            (block >> lp) & lm,
        )

    def encode(self, channel: int, rank: int, bank: int, row: int, column: int) -> int:
        """The byte address of a burst (the inverse of `decode`, bank group 0, offset 0)."""
        block = 0
        for name, value in (("ch", channel), ("ra", rank), ("ba", bank), ("ro", row)):
            block |= (value & ((1 << self.widths[name]) - 1)) << self.positions[name]
        block |= (column & ((1 << self.widths["co"]) - 1)) << self.positions["co"]
        return block << self.offset_bits
