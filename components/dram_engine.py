"""The DRAM timing engine: one memory controller per channel, stepped in DRAM clock cycles.

This is the state machine behind `components.dram.Dram`, free of SimPy so that it can be
driven directly (trace replay, tests) or from a SimPy process. It follows the rules of
DRAMsim3's JEDEC controller (``controller.cc``, ``command_queue.cc``, ``channel_state.cc``,
``timing.cc``, ``refresh.cc``), re-derived and written here from its documented behaviour:

* per channel, a read queue and a write buffer of transactions (``trans_queue_size`` each);
  one transaction per cycle moves into per-bank command queues (``cmd_queue_size`` each);
  writes are posted (answered one cycle after they are accepted) and drained in bursts when
  the write buffer is full; a read of an address with a pending write is answered from the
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
same command sequence, completion cycles and counts on random request streams, and cost
about a third of fast mode's time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

if TYPE_CHECKING:
    from components.dram import DramConfig

#: A cycle later than any simulation reaches (used as "never").
NEVER = 1 << 62

#: DRAMsim3 lets a precharge preempt pending row hits once the open row has served this
#: many column commands (``ArbitratePrecharge``: ``RowHitCount >= 4``), to bound starvation.
ROW_HIT_CAP = 4

# DRAM commands, as issued on the command bus.
ACT, PRE, RD, WR, REF = range(5)
COMMAND_NAMES = ("ACT", "PRE", "RD", "WR", "REF")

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
    T_RD_TO_RD, T_RD_TO_WR, T_RD_TO_RD_OTHER, T_RD_TO_WR_OTHER, T_RD_TO_PRE,
    T_WR_TO_RD, T_WR_TO_WR, T_WR_TO_RD_OTHER, T_WR_TO_WR_OTHER, T_WR_TO_PRE,
    T_ACT_TO_ACT_SAME_BANK, T_ACT_TO_ACT, T_ACT_TO_COL, T_ACT_TO_PRE, T_PRE_TO_ACT,
    T_REF_TO_ACT, T_FAW, T_READ_DELAY, T_REFRESH_INTERVAL,
    T_RANKS, T_BANKS_PER_RANK, T_BANKS, T_CMD_QUEUE, T_TRANS_QUEUE, T_WRITE_BUF,
) = range(25)  # fmt: skip
N_TIMING = 25

# `bank[field, bank]`: the earliest cycle of each command; the open row (-1: closed) and the
# column commands it served since activation; the command queue's length; the transactions
# waiting for the bank in the read queue and in the write buffer; its cached candidates'
# count (-1: stale).
(
    B_RD, B_WR, B_ACT, B_PRE, B_REF, B_ROW, B_HITS, B_QUEUE, B_WAITING_READS,
    B_WAITING_WRITES, B_CANDIDATES,
) = range(11)  # fmt: skip
N_BANK = 11
# `rank[field, rank]`: the earliest cycle of each command; its open banks, since when it has
# been in its state (some bank open, or none) and its cycles in each; its activation window's
# length (the window itself: `window[rank]`).
R_RD, R_WR, R_ACT, R_REF, R_OPEN, R_SINCE, R_ACTIVE, R_IDLE, R_WINDOW = range(9)
N_RANK = 9
#: An activation window holds at most four activations (a fifth waits for the first to end).
WINDOW_SLOTS = 4
# `pool[slot, field]`: one transaction. P_NEXT chains the reads of one address (-1: last).
P_ADDRESS, P_WRITE, P_RANK, P_BANK, P_ROW, P_COLUMN, P_ADDED, P_NEXT = range(8)
N_POOL = 8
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


@njit(cache=True)
def _emit(state: Any, done: Any, slot: int, cycle: int) -> None:
    """Report that transaction `slot` completes at `cycle`."""
    n = state[S_DONE]
    done[n, 0] = slot
    done[n, 1] = cycle
    state[S_DONE] = n + 1


@njit(cache=True)
def _log(state: Any, log: Any, cycle: int, command: int, bank: int, row: int) -> None:
    n = state[S_LOGGED]
    if n >= 0:
        log[n, 0] = cycle
        log[n, 1] = command
        log[n, 2] = bank
        log[n, 3] = row
        state[S_LOGGED] = n + 1


@njit(cache=True)
def _release(state: Any, free: Any, slot: int) -> None:
    free[state[S_FREE]] = slot
    state[S_FREE] += 1


@njit(cache=True)
def _delete(row: Any, position: int, length: int) -> None:
    """Remove `row[position]` from the first `length` entries of `row` (order kept)."""
    for i in range(position, length - 1):
        row[i] = row[i + 1]


@njit(cache=True)
def _add(
    state: Any,
    timing: Any,
    bank: Any,
    queues: Any,
    pool: Any,
    free: Any,
    commands: Any,
    done: Any,
    counts: Any,
    address: int,
    is_write: bool,
    rank: int,
    bank_index: int,
    row: int,
    column: int,
) -> int:
    """Accept a request at cycle state[S_CYCLE]; returns its slot (-1: its queue is full)."""
    now = state[S_CYCLE]
    source = 1 if is_write else 0
    if state[S_READS + source] >= timing[T_TRANS_QUEUE]:
        return -1
    state[S_FREE] -= 1
    slot = free[state[S_FREE]]
    p = pool[slot]
    p[P_ADDRESS], p[P_WRITE], p[P_RANK], p[P_BANK] = address, source, rank, bank_index
    p[P_ROW], p[P_COLUMN], p[P_ADDED], p[P_NEXT] = row, column, now, -1
    if is_write:
        counts[C_WRITES_DONE] += 1
        _emit(state, done, slot, now + 1)
        if _pending(state, bank, commands, queues, pool, 1, address, bank_index) >= 0:
            counts[C_WRITE_MERGES] += 1
            _release(state, free, slot)
        else:
            _wait(state, bank, queues, 1, slot, bank_index)
    else:
        if _pending(state, bank, commands, queues, pool, 1, address, bank_index) >= 0:
            counts[C_WRITE_BUF_HITS] += 1
            counts[C_READS_DONE] += 1
            counts[C_READ_LATENCY] += 1
            _emit(state, done, slot, now + 1)
            _release(state, free, slot)
            return slot
        head = _pending(state, bank, commands, queues, pool, 0, address, bank_index)
        if head < 0:
            _wait(state, bank, queues, 0, slot, bank_index)
        else:
            while pool[head, P_NEXT] >= 0:
                head = pool[head, P_NEXT]
            pool[head, P_NEXT] = slot
            counts[C_READ_MERGES] += 1
    state[S_MAY_MOVE] = 1
    if state[S_WAKE] > now:
        state[S_WAKE] = now
    return slot


@njit(cache=True)
def _wait(state: Any, bank: Any, queues: Any, source: int, slot: int, bank_index: int) -> None:
    """Append `slot` to the read queue (source 0) or the write buffer (1), counted in its bank."""
    n = state[S_READS + source]
    queues[source, n] = slot
    state[S_READS + source] = n + 1
    bank[B_WAITING_READS + source, bank_index] += 1
    state[S_WAITING_READS + source] |= 1 << bank_index


@njit(cache=True)
def _pending(
    state: Any,
    bank: Any,
    commands: Any,
    queues: Any,
    pool: Any,
    source: int,
    address: int,
    index: int,
) -> int:
    """The queued read (source 0) or write (1) of `address`, whose bank is `index`, not yet
    commanded (-1: none): in the read queue or write buffer, or in the bank's command queue.
    (DRAMsim3's pending-read and pending-write maps: reads of one address merge into the
    first, writes into the one buffered.)"""
    for i in range(state[S_READS + source]):
        slot = queues[source, i]
        if pool[slot, P_ADDRESS] == address:
            return slot
    for i in range(bank[B_QUEUE, index]):
        slot = commands[index, i]
        if pool[slot, P_WRITE] == source and pool[slot, P_ADDRESS] == address:
            return slot
    return -1


@njit(cache=True)
def _advance(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    window: Any,
    commands: Any,
    candidates: Any,
    queues: Any,
    refreshes: Any,
    pool: Any,
    free: Any,
    done: Any,
    counts: Any,
    log: Any,
    until: int,
) -> bool:
    """Simulate the cycles before `until`; returns early (False) when `log` is nearly full."""
    cycle = state[S_CYCLE]
    wake = state[S_WAKE]
    while cycle < until:
        if cycle < wake:
            if wake >= until:
                break
            cycle = wake
        state[S_CYCLE] = cycle
        wake = _tick(state, timing, bank, rank, window, commands, candidates, queues, refreshes,
                     pool, free, done, counts, log, cycle)  # fmt: skip
        cycle += 1
        if state[S_LOGGED] >= LOG_SLOTS - 2:
            state[S_CYCLE] = cycle
            state[S_WAKE] = wake
            return False
    state[S_WAKE] = wake
    if until > state[S_CYCLE]:
        state[S_CYCLE] = until
    return True


@njit(cache=True)
def _tick(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    window: Any,
    commands: Any,
    candidates: Any,
    queues: Any,
    refreshes: Any,
    pool: Any,
    free: Any,
    done: Any,
    counts: Any,
    log: Any,
    now: int,
) -> int:
    """Simulate cycle `now`; return the next cycle at which anything can happen."""
    changed = False
    if now >= state[S_NEXT_REFRESH]:
        # Only reached exactly at the refresh cycle: wake never passes it.
        n = state[S_REFRESHES_QUEUED]
        if n >= REFRESH_SLOTS:
            raise RuntimeError("DRAM refresh queue overflow")
        refreshes[n] = state[S_NEXT_REFRESH_RANK]
        state[S_REFRESHES_QUEUED] = n + 1
        state[S_NEXT_REFRESH_RANK] = (state[S_NEXT_REFRESH_RANK] + 1) % timing[T_RANKS]
        state[S_NEXT_REFRESH] += timing[T_REFRESH_INTERVAL]
        changed = True
    earliest = state[S_NEXT_REFRESH]
    issued = False
    if state[S_REFRESHES_QUEUED]:
        found, when = _refresh_step(state, timing, bank, rank, refreshes, candidates, counts,
                                    log, now)  # fmt: skip
        if found:
            issued = True
        elif when < earliest:
            earliest = when
    if not issued:
        found, when = _issue_from_queues(state, timing, bank, rank, window, commands, candidates,
                                         pool, free, done,
                                         counts, log, now)  # fmt: skip
        if found:
            issued = True
        elif when < earliest:
            earliest = when
    if _schedule_transaction(state, timing, bank, commands, queues, pool):
        return now + 1
    if issued or changed:
        return now + 1
    return earliest


@njit(cache=True)
def _issue_from_queues(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    window: Any,
    commands: Any,
    candidates: Any,
    pool: Any,
    free: Any,
    done: Any,
    counts: Any,
    log: Any,
    now: int,
) -> tuple[bool, int]:
    """Issue the first ready command, round-robin over the per-bank queues (the Python
    original's docstring: only a precharge for the head, the oldest row-hit read and the
    oldest row-hit write that passes no older read of its column can be first ready; they
    are cached per bank in `candidates` and rebuilt when the queue or the bank changes)."""
    if not state[S_QUEUED]:
        return False, NEVER
    skip_rank = state[S_REFRESHING_RANK]
    per_rank = timing[T_BANKS_PER_RANK]
    banks = timing[T_BANKS]
    start = state[S_QUEUE_INDEX]
    earliest = NEVER
    for k in range(1, banks + 1):
        index = (start + k) % banks
        if not bank[B_QUEUE, index]:
            continue
        r = index // per_rank
        if r == skip_rank:
            continue
        if bank[B_CANDIDATES, index] < 0:
            _candidates(bank, commands, candidates, pool, index)
        for c in range(bank[B_CANDIDATES, index]):
            kind = candidates[index, c, 0]
            position = candidates[index, c, 1]
            if kind == RD:
                ready = max(bank[B_RD, index], rank[R_RD, r])
            elif kind == WR:
                ready = max(bank[B_WR, index], rank[R_WR, r])
            elif kind == PRE:
                ready = bank[B_PRE, index]
            else:
                ready = max(bank[B_ACT, index], rank[R_ACT, r])
                if rank[R_WINDOW, r] >= 4 and window[r, 0] > ready:
                    ready = window[r, 0]
            if ready <= now:
                state[S_QUEUE_INDEX] = index
                if kind >= RD:  # RD or WR (candidates are never REF)
                    _column(state, timing, bank, rank, commands, candidates, pool, free,
                            done, counts, log, now, index, r,
                            position)  # fmt: skip
                elif kind == PRE:
                    _precharge(state, timing, bank, rank, counts, log, now, index, r)
                else:
                    _activate(state, timing, bank, rank, window, counts, log, now, index, r,
                              pool[commands[index, 0], P_ROW])  # fmt: skip
                return True, now
            if ready < earliest:
                earliest = ready
    return False, earliest


@njit(cache=True)
def _candidates(bank: Any, commands: Any, candidates: Any, pool: Any, index: int) -> None:
    """Cache the (command, queue position) pairs that may issue next for bank `index`, in
    queue order (a precharge of the head first)."""
    row = bank[B_ROW, index]
    if row < 0:  # closed: the oldest command gets the activation
        candidates[index, 0, 0] = ACT
        candidates[index, 0, 1] = 0
        bank[B_CANDIDATES, index] = 1
        return
    kinds = [0, 0]
    positions = [0, 0]
    found = 0
    have_read = have_write = hit_pending = False
    length = bank[B_QUEUE, index]
    for position in range(length):
        slot = commands[index, position]
        if pool[slot, P_ROW] != row:
            continue
        hit_pending = True
        if pool[slot, P_WRITE]:
            if not have_write and not (
                position and _read_before(commands, pool, index, position, slot)
            ):
                kinds[found] = WR
                positions[found] = position
                found += 1
                have_write = True
        elif not have_read:
            kinds[found] = RD
            positions[found] = position
            found += 1
            have_read = True
        if have_read and have_write:
            break
    n = 0
    if pool[commands[index, 0], P_ROW] != row and (
        not hit_pending or bank[B_HITS, index] >= ROW_HIT_CAP
    ):
        # Row conflict at the head: precharge, unless a row hit is pending and the open
        # row has served fewer than ROW_HIT_CAP column commands (DRAMsim3).
        candidates[index, 0, 0] = PRE
        candidates[index, 0, 1] = 0
        n = 1
    for i in range(found):
        candidates[index, n, 0] = kinds[i]
        candidates[index, n, 1] = positions[i]
        n += 1
    bank[B_CANDIDATES, index] = n


@njit(cache=True)
def _read_before(commands: Any, pool: Any, index: int, position: int, write: int) -> bool:
    """A write may not pass an older read of the same row and column (write after read)."""
    for i in range(position):
        other = commands[index, i]
        if (
            not pool[other, P_WRITE]
            and pool[other, P_ROW] == pool[write, P_ROW]
            and pool[other, P_COLUMN] == pool[write, P_COLUMN]
        ):
            return True
    return False


@njit(cache=True)
def _refresh_step(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    refreshes: Any,
    candidates: Any,
    counts: Any,
    log: Any,
    now: int,
) -> tuple[bool, int]:
    """Precharge the refreshing rank's open banks, then refresh it (DRAMsim3 FinishRefresh)."""
    r = refreshes[0]
    state[S_REFRESHING_RANK] = r
    per_rank = timing[T_BANKS_PER_RANK]
    first = r * per_rank
    ready_banks = 0
    earliest_pre = NEVER
    latest_ref = 0
    rank_ref = rank[R_REF, r]
    for index in range(first, first + per_rank):
        if bank[B_ROW, index] >= 0:
            ready = bank[B_PRE, index]
            if ready <= now:
                _precharge(state, timing, bank, rank, counts, log, now, index, r)
                return True, now
            if ready < earliest_pre:
                earliest_pre = ready
        else:
            ready = max(bank[B_REF, index], rank_ref)
            if ready <= now:
                ready_banks += 1
            elif ready > latest_ref:
                latest_ref = ready
    if ready_banks == per_rank:
        _refresh(state, timing, rank, refreshes, counts, log, now, r)
        return True, now
    return False, earliest_pre if earliest_pre < NEVER else latest_ref


@njit(cache=True)
def _rank_state_change(rank: Any, now: int, r: int, delta: int) -> None:
    before = rank[R_OPEN, r]
    after = before + delta
    rank[R_OPEN, r] = after
    if (before == 0) != (after == 0):
        span = now - rank[R_SINCE, r]
        if before == 0:
            rank[R_IDLE, r] += span
        else:
            rank[R_ACTIVE, r] += span
        rank[R_SINCE, r] = now


@njit(cache=True)
def _later(array: Any, field: int, index: int, cycle: int) -> None:
    """array[field, index] = max(array[field, index], cycle)."""
    if cycle > array[field, index]:
        array[field, index] = cycle


@njit(cache=True)
def _activate(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    window: Any,
    counts: Any,
    log: Any,
    now: int,
    index: int,
    r: int,
    row: int,
) -> None:
    bank[B_CANDIDATES, index] = -1
    bank[B_ROW, index] = row
    bank[B_HITS, index] = 0
    _later(bank, B_ACT, index, now + timing[T_ACT_TO_ACT_SAME_BANK])
    t = now + timing[T_ACT_TO_COL]
    _later(bank, B_RD, index, t)
    _later(bank, B_WR, index, t)
    _later(bank, B_PRE, index, now + timing[T_ACT_TO_PRE])
    _later(rank, R_ACT, r, now + timing[T_ACT_TO_ACT])
    n = rank[R_WINDOW, r]
    if n and now >= window[r, 0]:
        _delete(window[r], 0, n)
        n -= 1
    if n >= WINDOW_SLOTS:
        raise RuntimeError("DRAM activation window overflow")
    window[r, n] = now + timing[T_FAW]
    rank[R_WINDOW, r] = n + 1
    counts[C_ACT] += 1
    _rank_state_change(rank, now, r, 1)
    _log(state, log, now, ACT, index, row)


@njit(cache=True)
def _precharge(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    counts: Any,
    log: Any,
    now: int,
    index: int,
    r: int,
) -> None:
    _log(state, log, now, PRE, index, bank[B_ROW, index])
    bank[B_CANDIDATES, index] = -1
    bank[B_ROW, index] = -1
    bank[B_HITS, index] = 0
    t = now + timing[T_PRE_TO_ACT]
    _later(bank, B_ACT, index, t)
    _later(bank, B_REF, index, t)
    counts[C_PRE] += 1
    _rank_state_change(rank, now, r, -1)


@njit(cache=True)
def _refresh(
    state: Any, timing: Any, rank: Any, refreshes: Any, counts: Any, log: Any, now: int, r: int
) -> None:
    t = now + timing[T_REF_TO_ACT]
    _later(rank, R_ACT, r, t)
    _later(rank, R_REF, r, t)
    _delete(refreshes, 0, state[S_REFRESHES_QUEUED])
    state[S_REFRESHES_QUEUED] -= 1
    state[S_REFRESHING_RANK] = -1
    counts[C_REF] += 1
    _log(state, log, now, REF, r * timing[T_BANKS_PER_RANK], -1)


@njit(cache=True)
def _column(
    state: Any,
    timing: Any,
    bank: Any,
    rank: Any,
    commands: Any,
    candidates: Any,
    pool: Any,
    free: Any,
    done: Any,
    counts: Any,
    log: Any,
    now: int,
    index: int,
    r: int,
    position: int,
) -> None:
    slot = commands[index, position]
    _delete(commands[index], position, bank[B_QUEUE, index])
    bank[B_QUEUE, index] -= 1
    state[S_QUEUED] -= 1
    state[S_FULL_MASK] &= ~(1 << index)
    bank[B_CANDIDATES, index] = -1
    state[S_MAY_MOVE] = 1
    hit = bank[B_HITS, index] != 0
    bank[B_HITS, index] += 1
    if pool[slot, P_WRITE]:
        counts[C_WRITE_CMDS] += 1
        if hit:
            counts[C_WRITE_ROW_HITS] += 1
        _later(bank, B_PRE, index, now + timing[T_WR_TO_PRE])
        same_rd, same_wr = timing[T_WR_TO_RD], timing[T_WR_TO_WR]
        other_rd, other_wr = timing[T_WR_TO_RD_OTHER], timing[T_WR_TO_WR_OTHER]
        _log(state, log, now, WR, index, pool[slot, P_ROW])
        _release(state, free, slot)  # answered when it was accepted
    else:
        counts[C_READ_CMDS] += 1
        if hit:
            counts[C_READ_ROW_HITS] += 1
        _later(bank, B_PRE, index, now + timing[T_RD_TO_PRE])
        same_rd, same_wr = timing[T_RD_TO_RD], timing[T_RD_TO_WR]
        other_rd, other_wr = timing[T_RD_TO_RD_OTHER], timing[T_RD_TO_WR_OTHER]
        finished = now + timing[T_READ_DELAY]
        read = slot  # the first of the reads of its address (the others merged into it)
        while read >= 0:
            counts[C_READS_DONE] += 1
            counts[C_READ_LATENCY] += finished - pool[read, P_ADDED]
            _emit(state, done, read, finished)
            following = pool[read, P_NEXT]
            _release(state, free, read)
            read = following
        _log(state, log, now, RD, index, pool[slot, P_ROW])
    for other in range(timing[T_RANKS]):
        if other == r:
            _later(rank, R_RD, other, now + same_rd)
            _later(rank, R_WR, other, now + same_wr)
        else:
            _later(rank, R_RD, other, now + other_rd)
            _later(rank, R_WR, other, now + other_wr)


@njit(cache=True)
def _schedule_transaction(
    state: Any, timing: Any, bank: Any, commands: Any, queues: Any, pool: Any
) -> bool:
    """Move one transaction into its bank's command queue (DRAMsim3 ScheduleTransaction).

    Returns whether the controller's state changed (a move, or a drain stopped). Skipped
    while nothing has changed since it last found no move (S_MAY_MOVE).
    """
    if not state[S_MAY_MOVE]:
        return False
    writes = state[S_WRITES]
    draining_before = state[S_DRAINING]
    if state[S_DRAINING] == 0 and (
        writes >= timing[T_TRANS_QUEUE] or (state[S_READS] == 0 and writes >= timing[T_WRITE_BUF])
    ):
        state[S_DRAINING] = writes
    source = 1 if state[S_DRAINING] > 0 else 0
    if not state[S_WAITING_READS + source] & ~state[S_FULL_MASK]:
        # Every transaction waiting there is for a full command queue.
        state[S_MAY_MOVE] = 0
        return False
    size = timing[T_CMD_QUEUE]
    for position in range(state[S_READS + source]):
        slot = queues[source, position]
        index = pool[slot, P_BANK]
        if bank[B_QUEUE, index] < size:
            if source:
                address = pool[slot, P_ADDRESS]
                if _pending(state, bank, commands, queues, pool, 0, address, index) >= 0:
                    state[S_DRAINING] = 0  # a read of this address must go first
                    for i in range(state[S_READS]):
                        if pool[queues[0, i], P_ADDRESS] == address:
                            # DRAMsim3 would pick the full write buffer again every cycle and
                            # never move that read (a livelock); move a read instead.
                            moved = _move_first(state, timing, bank, commands, queues, pool)
                            return moved or draining_before > 0
                    # Stopping a drain that was under way changes the next cycle's choice.
                    return draining_before > 0
                state[S_DRAINING] -= 1
            _enqueue(state, timing, bank, commands, queues, pool, source, position)
            return True
    state[S_MAY_MOVE] = 0
    return False


@njit(cache=True)
def _move_first(state: Any, timing: Any, bank: Any, commands: Any, queues: Any, pool: Any) -> bool:
    """Move the oldest read whose command queue has room."""
    for position in range(state[S_READS]):
        if bank[B_QUEUE, pool[queues[0, position], P_BANK]] < timing[T_CMD_QUEUE]:
            _enqueue(state, timing, bank, commands, queues, pool, 0, position)
            return True
    return False


@njit(cache=True)
def _enqueue(
    state: Any,
    timing: Any,
    bank: Any,
    commands: Any,
    queues: Any,
    pool: Any,
    source: int,
    position: int,
) -> None:
    """Move the transaction at `position` of the read queue (source 0) or the write buffer
    (1) to the end of its bank's command queue (which has room)."""
    slot = queues[source, position]
    _delete(queues[source], position, state[S_READS + source])
    state[S_READS + source] -= 1
    index = pool[slot, P_BANK]
    bit = 1 << index
    bank[B_WAITING_READS + source, index] -= 1
    if not bank[B_WAITING_READS + source, index]:
        state[S_WAITING_READS + source] &= ~bit
    n = bank[B_QUEUE, index]
    commands[index, n] = slot
    bank[B_QUEUE, index] = n + 1
    state[S_QUEUED] += 1
    if n + 1 >= timing[T_CMD_QUEUE]:
        state[S_FULL_MASK] |= bit
    bank[B_CANDIDATES, index] = -1


# `layout`: where each array starts in the controller's one block of memory (`mem`), and
# how many transaction slots it has. One block, so that a compiled call takes two arrays.
(
    L_STATE, L_TIMING, L_COUNTS, L_BANK, L_RANK, L_WINDOW, L_COMMANDS, L_CANDIDATES,
    L_QUEUES, L_REFRESHES, L_LOG, L_POOL, L_FREE, L_DONE, L_END, L_SLOTS,
) = range(16)  # fmt: skip
N_LAYOUT = 16


def _layout(timing: Any, slots: int) -> Any:
    """The `layout` of a controller with `timing`'s sizes and `slots` transaction slots."""
    nb, ranks = int(timing[T_BANKS]), int(timing[T_RANKS])
    sizes = [
        N_STATE, N_TIMING, N_COUNTS, N_BANK * nb, N_RANK * ranks, ranks * WINDOW_SLOTS,
        nb * int(timing[T_CMD_QUEUE]), nb * 3 * 2, 2 * int(timing[T_TRANS_QUEUE]),
        REFRESH_SLOTS, LOG_SLOTS * 4, slots * N_POOL, slots, slots * 2,
    ]  # fmt: skip
    layout = np.zeros(N_LAYOUT, np.int64)
    layout[1 : L_END + 1] = np.cumsum(sizes)
    layout[L_SLOTS] = slots
    return layout


@njit(cache=True)
def _views(mem: Any, layout: Any) -> tuple[Any, ...]:
    """(state, timing, counts, bank, rank, window, commands, candidates, queues, refreshes,
    log, pool, free, done): views of `mem` (shapes in the comments above)."""
    timing = mem[layout[L_TIMING] : layout[L_COUNTS]]
    nb, ranks, slots = timing[T_BANKS], timing[T_RANKS], layout[L_SLOTS]
    return (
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
    state, timing, counts, bank, rank, window, commands, candidates, queues, refreshes, log, \
        pool, free, done = _views(mem, layout)  # fmt: skip
    if not _advance(state, timing, bank, rank, window, commands, candidates, queues, refreshes,
                    pool, free, done, counts, log, until):  # fmt: skip
        return -1
    return state[S_DONE]


@njit(cache=True)
def _accept(
    mem: Any,
    layout: Any,
    address: int,
    is_write: bool,
    rank_index: int,
    bank_index: int,
    row: Any,
    column: int,
) -> int:
    """Accept a request (`_add`); returns its slot, -1 if its queue is full."""
    views = _views(mem, layout)
    state, timing, counts, bank, commands, queues = (
        views[0],
        views[1],
        views[2],
        views[3],
        views[6],
        views[8],
    )
    pool, free, done = views[11], views[12], views[13]
    return _add(state, timing, bank, queues, pool, free, commands, done, counts, address,
                is_write, rank_index, bank_index, row, column)  # fmt: skip


@njit(cache=True)
def _next_activity(mem: Any, layout: Any) -> int:
    """The earliest cycle at which a queued request may progress; NEVER if none can."""
    state = mem[layout[L_STATE] : layout[L_TIMING]]
    timing = mem[layout[L_TIMING] : layout[L_COUNTS]]
    if not (state[S_READS] or state[S_QUEUED]):
        buffered = state[S_WRITES]
        if not buffered or (
            state[S_DRAINING] == 0
            and buffered < timing[T_TRANS_QUEUE]
            and buffered < timing[T_WRITE_BUF]
        ):
            return NEVER
    return max(state[S_WAKE], state[S_CYCLE])


class ChannelController:
    """The memory controller and DRAM state of one channel.

    Drive it with `advance(cycle)` (simulate every cycle before `cycle`), then `can_accept` /
    `add` at that cycle. `on_complete(token, cycle)` reports each request's completion cycle
    as soon as it is known (at acceptance for writes, at the READ command for reads). The
    state is in integer arrays (module comments above) that compiled functions update; the
    properties below read it back as Python objects.
    """

    # The memory block, its layout and its views (`_views`), set by `_allocate`.
    mem: Any
    layout: Any
    state: Any
    timing: Any
    counts_array: Any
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
        if nb > 62:
            raise ValueError(f"at most 62 banks per channel (bit masks), got {nb}")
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
        timing[T_WRITE_BUF] = c.write_buf_size
        self.tokens: list[Any] = []  # per transaction slot, its request's token
        self._command_log: list[tuple[int, int, int, int]] | None = None
        # Transaction slots: those in the queues, plus reads merged into one of them.
        self._allocate(timing, 2 * c.trans_queue_size + nb * c.cmd_queue_size)
        state, bank = self.state, self.bank
        state[S_NEXT_REFRESH] = timing[T_REFRESH_INTERVAL]
        state[S_REFRESHING_RANK] = -1
        state[S_MAY_MOVE] = 1
        state[S_LOGGED] = -1
        bank[B_ROW] = -1
        bank[B_CANDIDATES] = -1
        state[S_FREE] = len(self.tokens)
        self.free[:] = np.arange(len(self.tokens) - 1, -1, -1)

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
        (
            self.state, self.timing, self.counts_array, self.bank, self.rank, self.window,
            self.commands, self.candidates, self.queues, self.refreshes, self.log, self.pool,
            self.free, self.done,
        ) = _views(mem, layout)  # fmt: skip

    def _grow(self) -> None:
        """Double the transaction slots."""
        old = len(self.tokens)
        self._allocate(self.timing, 2 * old)
        free = int(self.state[S_FREE])
        self.free[free : free + old] = np.arange(2 * old - 1, old - 1, -1)
        self.state[S_FREE] = free + old

    # ----------------------------------------------------------------- requests in
    def can_accept(self, is_write: bool) -> bool:
        """Whether a request would be accepted now (DRAMsim3 WillAcceptTransaction)."""
        return bool(self.state[S_WRITES if is_write else S_READS] < self.trans_queue_size)

    def add(self, address: int, is_write: bool, token: Any) -> None:
        """Accept a request at cycle `self.cycle` (call `can_accept` first)."""
        if not self.state[S_FREE]:
            self._grow()
        _, rank, bank, row, column = self.mapping.decode(address)
        slot = _accept(
            self.mem, self.layout, address, is_write, rank, rank * self.banks_per_rank + bank,
            row, column,
        )  # fmt: skip
        if slot < 0:
            queue = "write buffer" if is_write else "read queue"
            raise RuntimeError(f"DRAM {queue} full: call can_accept before add")
        self.tokens[slot] = token
        self._report()

    def _report(self) -> None:
        """Hand the completions (and logged commands) the compiled code noted to Python."""
        state = self.state
        if state[S_DONE]:
            done = self.done[: state[S_DONE]].tolist()
            state[S_DONE] = 0
            tokens = self.tokens
            for slot, cycle in done:
                self.on_complete(tokens[slot], cycle)
        if state[S_LOGGED] > 0:
            assert self._command_log is not None
            self._command_log += [tuple(row) for row in self.log[: state[S_LOGGED]].tolist()]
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
        return int(self.state[S_CYCLE])

    @property
    def wake(self) -> int:
        """No command can issue and no transaction can move before this cycle."""
        return int(self.state[S_WAKE])

    def next_activity_for_requests(self) -> int:
        """The earliest cycle at which a queued request may progress; NEVER if none can.

        Refresh alone never counts: `advance` catches up on refreshes whenever it is next
        called, so an idle controller needs no wake-ups. Writes below the drain threshold
        with no read waiting stay in the write buffer (as in DRAMsim3) and need none either.
        """
        return int(_next_activity(self.mem, self.layout))

    # ----------------------------------------------------------------- reading the state
    def _transaction(self, slot: int) -> Transaction:
        address, write, rank, bank, row, column, added, _ = self.pool[slot].tolist()
        return Transaction(address, bool(write), rank, bank, row, column, added, self.tokens[slot])

    @property
    def read_queue(self) -> list[Transaction]:
        return [self._transaction(s) for s in self.queues[0, : self.state[S_READS]].tolist()]

    @property
    def write_buffer(self) -> list[Transaction]:
        return [self._transaction(s) for s in self.queues[1, : self.state[S_WRITES]].tolist()]

    @property
    def cmd_queues(self) -> list[list[Transaction]]:
        """Per bank, its command queue (oldest first)."""
        return [
            [self._transaction(s) for s in self.commands[b, : self.bank[B_QUEUE, b]].tolist()]
            for b in range(self.num_banks)
        ]

    @property
    def queued(self) -> int:
        """Transactions in the command queues, all banks."""
        return int(self.state[S_QUEUED])

    @property
    def full_mask(self) -> int:
        """Bit mask of the banks whose command queue is full."""
        return int(self.state[S_FULL_MASK])

    @property
    def waiting_mask(self) -> list[int]:
        """Per source (0: read queue, 1: write buffer), the banks with a transaction there."""
        return [int(self.state[S_WAITING_READS]), int(self.state[S_WAITING_WRITES])]

    @property
    def waiting_count(self) -> list[list[int]]:
        """Per source, the transactions waiting there for each bank."""
        return [self.bank[B_WAITING_READS].tolist(), self.bank[B_WAITING_WRITES].tolist()]

    @property
    def command_log(self) -> list[tuple[int, int, int, int]] | None:
        """Every command issued, (cycle, command, bank, row), if logging was switched on by
        setting it to a list (None: not kept)."""
        return self._command_log

    @command_log.setter
    def command_log(self, log: list[tuple[int, int, int, int]] | None) -> None:
        self._command_log = log
        self.state[S_LOGGED] = -1 if log is None else 0

    @property
    def counts(self) -> ChannelCounts:
        """What the channel did so far."""
        return ChannelCounts(*self.counts_array.tolist())

    @property
    def outstanding(self) -> int:
        """Requests accepted whose DRAM command has not issued yet (reads and writes)."""
        return int(self.state[S_READS] + self.state[S_WRITES] + self.state[S_QUEUED])

    @property
    def reads_waiting(self) -> int:
        """Reads accepted and not yet answered (their READ command has not issued)."""
        pool = self.pool
        heads = self.queues[0, : self.state[S_READS]].tolist()
        for b in range(self.num_banks):
            queue = self.commands[b, : self.bank[B_QUEUE, b]].tolist()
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
        rank = self.rank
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
        self.total_bits = position + offset_bits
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
