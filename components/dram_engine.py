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
which nothing can change, so its cost is per command, not per cycle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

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


class ChannelController:
    """The memory controller and DRAM state of one channel.

    Drive it with `advance(cycle)` (simulate every cycle before `cycle`), then `can_accept` /
    `add` at that cycle. `on_complete(token, cycle)` reports each request's completion cycle
    as soon as it is known (at acceptance for writes, at the READ command for reads).
    """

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
        self.num_banks = nb
        burst = c.burst_cycles
        rl = c.AL + c.CL
        wl = c.AL + c.CWL
        self.read_delay = rl + burst
        write_delay = wl + burst
        # Command-to-command delays (DRAMsim3 timing.cc, one bank group).
        self.rd_to_rd = max(burst, c.tCCD)
        self.rd_to_wr = rl + burst - wl + c.tRTRS
        self.rd_to_rd_other_rank = burst + c.tRTRS
        self.rd_to_wr_other_rank = self.read_delay + burst + c.tRTRS - write_delay
        self.rd_to_pre = c.AL + c.tRTP
        self.wr_to_rd = write_delay + c.tWTR
        self.wr_to_wr = max(burst, c.tCCD)
        self.wr_to_rd_other_rank = write_delay + burst + c.tRTRS - self.read_delay
        self.wr_to_wr_other_rank = burst
        self.wr_to_pre = wl + burst + c.tWR
        self.act_to_act_same_bank = c.tRAS + c.tRP  # tRC
        self.act_to_act = c.tRRD
        self.act_to_col = c.tRCD - c.AL
        self.act_to_pre = c.tRAS
        self.pre_to_act = c.tRP
        self.ref_to_act = c.tRFC
        self.tFAW = c.tFAW
        # Earliest cycle for each command, per bank and per rank; the constraint on a bank is
        # the larger of the two (every DRAMsim3 update targets one bank or a whole rank).
        self.bank_rd = [0] * nb
        self.bank_wr = [0] * nb
        self.bank_act = [0] * nb
        self.bank_pre = [0] * nb
        self.bank_ref = [0] * nb
        self.rank_rd = [0] * c.ranks
        self.rank_wr = [0] * c.ranks
        self.rank_act = [0] * c.ranks
        self.rank_ref = [0] * c.ranks
        self.four_activate_window: list[list[int]] = [[] for _ in range(c.ranks)]
        self.open_row = [-1] * nb
        self.row_hit_count = [0] * nb
        # Queues.
        self.cmd_queues: list[list[Transaction]] = [[] for _ in range(nb)]
        self.candidates: list[tuple[tuple[int, int], ...] | None] = [None] * nb
        self.queued = 0  # transactions in the command queues, all banks
        # Bit masks over banks: command queue full; and, per source (0: read queue, 1: write
        # buffer), banks with a transaction waiting there (with its count per bank). They let
        # a scan that cannot move anything fail at once.
        self.full_mask = 0
        self.waiting_mask = [0, 0]
        self.waiting_count = [[0] * nb, [0] * nb]
        self.may_move = True  # a transaction might move into a command queue
        self.cmd_queue_size = c.cmd_queue_size
        self.queue_index = 0
        # Per last-served bank, every bank in round-robin order, starting with the next one.
        self.rotation = [tuple((i + k) % nb for k in range(1, nb + 1)) for i in range(nb)]
        self.read_queue: list[Transaction] = []
        self.write_buffer: list[Transaction] = []
        self.trans_queue_size = c.trans_queue_size
        self.write_buf_size = c.write_buf_size
        self.pending_reads: dict[int, list[Transaction]] = {}
        self.pending_writes: dict[int, Transaction] = {}
        self.write_draining = 0
        # Refresh.
        self.refresh_interval = c.tREFI // c.ranks if c.refresh else NEVER
        self.next_refresh_cycle = self.refresh_interval
        self.next_refresh_rank = 0
        self.refresh_queue: list[int] = []
        self.refreshing_rank = -1
        # Time.
        self.cycle = 0  # the next cycle to simulate
        self.wake = 0  # no command can issue and no transaction can move before this cycle
        # Background: per rank, cycles with some bank open vs all banks precharged.
        self.open_banks = [0] * c.ranks
        self.rank_state_since = [0] * c.ranks
        self.active_cycles = [0] * c.ranks
        self.idle_cycles = [0] * c.ranks
        self.counts = ChannelCounts()
        self.command_log: list[tuple[int, int, int, int]] | None = None  # (cycle, cmd, bank, row)

    # ----------------------------------------------------------------- requests in
    def can_accept(self, is_write: bool) -> bool:
        """Whether a request would be accepted now (DRAMsim3 WillAcceptTransaction)."""
        if is_write:
            return len(self.write_buffer) < self.trans_queue_size
        return len(self.read_queue) < self.trans_queue_size

    def add(self, address: int, is_write: bool, token: Any) -> None:
        """Accept a request at cycle `self.cycle` (call `can_accept` first)."""
        now = self.cycle
        counts = self.counts
        if is_write:
            if len(self.write_buffer) >= self.trans_queue_size:
                raise RuntimeError("DRAM write buffer full: call can_accept before add")
            if address in self.pending_writes:
                counts.num_write_merges += 1
            else:
                trans = self._decode(address, True, now, token)
                self.pending_writes[address] = trans
                self.write_buffer.append(trans)
                self._waiting(trans)
            counts.num_writes_done += 1
            self.on_complete(token, now + 1)
        else:
            if len(self.read_queue) >= self.trans_queue_size:
                raise RuntimeError("DRAM read queue full: call can_accept before add")
            if address in self.pending_writes:
                counts.num_write_buf_hits += 1
                counts.num_reads_done += 1
                counts.total_read_latency_cycles += 1
                self.on_complete(token, now + 1)
                return
            trans = self._decode(address, False, now, token)
            waiting = self.pending_reads.get(address)
            if waiting is None:
                self.pending_reads[address] = [trans]
                self.read_queue.append(trans)
                self._waiting(trans)
            else:
                waiting.append(trans)
                counts.num_read_merges += 1
        self.may_move = True
        if self.wake > now:
            self.wake = now

    def _waiting(self, trans: Transaction) -> None:
        """Count `trans`, just placed in the read queue or write buffer, in its bank."""
        source = 1 if trans.is_write else 0
        self.waiting_count[source][trans.bank] += 1
        self.waiting_mask[source] |= 1 << trans.bank

    def _decode(self, address: int, is_write: bool, now: int, token: Any) -> Transaction:
        _, rank, bank, row, column = self.mapping.decode(address)
        return Transaction(
            address, is_write, rank, rank * self.banks_per_rank + bank, row, column, now, token
        )

    @property
    def outstanding(self) -> int:
        """Requests accepted whose DRAM command has not issued yet (reads and writes)."""
        return len(self.read_queue) + len(self.write_buffer) + self.queued

    @property
    def reads_waiting(self) -> int:
        """Reads accepted and not yet answered (their READ command has not issued)."""
        return sum(len(waiting) for waiting in self.pending_reads.values())

    # ----------------------------------------------------------------- time
    def advance(self, until: int) -> None:
        """Simulate every cycle before `until` (requests for those cycles must be added)."""
        cycle = self.cycle
        wake = self.wake
        tick = self._tick
        while cycle < until:
            if cycle < wake:
                if wake >= until:
                    break
                cycle = wake
            self.cycle = cycle
            wake = tick(cycle)
            cycle += 1
        self.wake = wake
        if until > self.cycle:
            self.cycle = until

    def next_activity_for_requests(self) -> int:
        """The earliest cycle at which a queued request may progress; NEVER if none can.

        Refresh alone never counts: `advance` catches up on refreshes whenever it is next
        called, so an idle controller needs no wake-ups. Writes below the drain threshold
        with no read waiting stay in the write buffer (as in DRAMsim3) and need none either.
        """
        if not (self.read_queue or self.queued):
            buffered = len(self.write_buffer)
            if not buffered or (
                self.write_draining == 0
                and buffered < self.trans_queue_size
                and buffered < self.write_buf_size
            ):
                return NEVER
        return max(self.wake, self.cycle)

    def _tick(self, now: int) -> int:
        """Simulate cycle `now`; return the next cycle at which anything can happen."""
        changed = False
        if now >= self.next_refresh_cycle:
            # Only reached exactly at the refresh cycle: wake never passes it.
            self.refresh_queue.append(self.next_refresh_rank)
            self.next_refresh_rank = (self.next_refresh_rank + 1) % self.ranks
            self.next_refresh_cycle += self.refresh_interval
            changed = True
        earliest = self.next_refresh_cycle
        issued = False
        if self.refresh_queue:
            found, when = self._refresh_step(now)
            if found:
                issued = True
            elif when < earliest:
                earliest = when
        if not issued:
            found, when = self._issue_from_queues(now)
            if found:
                issued = True
            elif when < earliest:
                earliest = when
        if self._schedule_transaction() or issued or changed:
            return now + 1
        return earliest

    # ----------------------------------------------------------------- command choice
    def _issue_from_queues(self, now: int) -> tuple[bool, int]:
        """Issue the first ready command, round-robin over the per-bank queues.

        In each queue, only three commands can be first to become ready: a precharge for the
        head (when allowed), the oldest row-hit read and the oldest row-hit write that passes
        no older read of its column (later hits of the same kind share their timing). These
        candidates depend on the queue and its bank's state only, so they are cached per bank
        and rebuilt when either changes.
        """
        if not self.queued:
            return False, NEVER
        queues = self.cmd_queues
        candidates = self.candidates
        skip_rank = self.refreshing_rank
        bpr = self.banks_per_rank
        bank_rd, rank_rd = self.bank_rd, self.rank_rd
        bank_wr, rank_wr = self.bank_wr, self.rank_wr
        bank_pre, bank_act, rank_act = self.bank_pre, self.bank_act, self.rank_act
        earliest = NEVER
        for index in self.rotation[self.queue_index]:
            queue = queues[index]
            if not queue:
                continue
            rank = index // bpr
            if rank == skip_rank:
                continue
            choices = candidates[index]
            if choices is None:
                choices = candidates[index] = self._candidates(index)
            for kind, position in choices:
                if kind == RD:
                    ready = bank_rd[index]
                    if rank_rd[rank] > ready:
                        ready = rank_rd[rank]
                elif kind == WR:
                    ready = bank_wr[index]
                    if rank_wr[rank] > ready:
                        ready = rank_wr[rank]
                elif kind == PRE:
                    ready = bank_pre[index]
                else:
                    ready = bank_act[index]
                    if rank_act[rank] > ready:
                        ready = rank_act[rank]
                    window = self.four_activate_window[rank]
                    if len(window) >= 4 and window[0] > ready:
                        ready = window[0]
                if ready <= now:
                    self.queue_index = index
                    if kind >= RD:  # RD or WR (candidates are never REF)
                        self._column(now, index, rank, queue, position, queue[position])
                    elif kind == PRE:
                        self._precharge(now, index, rank)
                    else:
                        self._activate(now, index, rank, queue[0].row)
                    return True, now
                if ready < earliest:
                    earliest = ready
        return False, earliest

    def _candidates(self, bank: int) -> tuple[tuple[int, int], ...]:
        """(command, queue position) that may issue next for `bank`, in queue order."""
        queue = self.cmd_queues[bank]
        row = self.open_row[bank]
        if row < 0:
            return ((ACT, 0),)  # closed: the oldest command gets the activation
        found: list[tuple[int, int]] = []
        have_read = have_write = hit_pending = False
        for position, trans in enumerate(queue):
            if trans.row != row:
                continue
            hit_pending = True
            if trans.is_write:
                if not have_write and not (position and self._read_before(queue, position, trans)):
                    found.append((WR, position))
                    have_write = True
            elif not have_read:
                found.append((RD, position))
                have_read = True
            if have_read and have_write:
                break
        if queue[0].row != row and (not hit_pending or self.row_hit_count[bank] >= ROW_HIT_CAP):
            # Row conflict at the head: precharge, unless a row hit is pending and the open
            # row has served fewer than ROW_HIT_CAP column commands (DRAMsim3).
            found.insert(0, (PRE, 0))
        return tuple(found)

    @staticmethod
    def _read_before(queue: list[Transaction], position: int, write: Transaction) -> bool:
        """A write may not pass an older read of the same row and column (write after read)."""
        for index in range(position):
            other = queue[index]
            if not other.is_write and other.row == write.row and other.column == write.column:
                return True
        return False

    def _refresh_step(self, now: int) -> tuple[bool, int]:
        """Precharge the refreshing rank's open banks, then refresh it (DRAMsim3 FinishRefresh)."""
        rank = self.refresh_queue[0]
        self.refreshing_rank = rank
        first = rank * self.banks_per_rank
        ready_banks = 0
        earliest_pre = NEVER
        latest_ref = 0
        rank_ref = self.rank_ref[rank]
        for bank in range(first, first + self.banks_per_rank):
            if self.open_row[bank] >= 0:
                ready = self.bank_pre[bank]
                if ready <= now:
                    self._precharge(now, bank, rank)
                    return True, now
                if ready < earliest_pre:
                    earliest_pre = ready
            else:
                ready = max(self.bank_ref[bank], rank_ref)
                if ready <= now:
                    ready_banks += 1
                elif ready > latest_ref:
                    latest_ref = ready
        if ready_banks == self.banks_per_rank:
            self._refresh(now, rank)
            return True, now
        return False, earliest_pre if earliest_pre < NEVER else latest_ref

    # ----------------------------------------------------------------- command effects
    def _rank_state_change(self, now: int, rank: int, delta: int) -> None:
        before = self.open_banks[rank]
        after = before + delta
        self.open_banks[rank] = after
        if (before == 0) != (after == 0):
            span = now - self.rank_state_since[rank]
            if before == 0:
                self.idle_cycles[rank] += span
            else:
                self.active_cycles[rank] += span
            self.rank_state_since[rank] = now

    def _activate(self, now: int, bank: int, rank: int, row: int) -> None:
        self.candidates[bank] = None
        self.open_row[bank] = row
        self.row_hit_count[bank] = 0
        t = now + self.act_to_act_same_bank
        if t > self.bank_act[bank]:
            self.bank_act[bank] = t
        t = now + self.act_to_col
        if t > self.bank_rd[bank]:
            self.bank_rd[bank] = t
        if t > self.bank_wr[bank]:
            self.bank_wr[bank] = t
        t = now + self.act_to_pre
        if t > self.bank_pre[bank]:
            self.bank_pre[bank] = t
        t = now + self.act_to_act
        if t > self.rank_act[rank]:
            self.rank_act[rank] = t
        window = self.four_activate_window[rank]
        if window and now >= window[0]:
            del window[0]
        window.append(now + self.tFAW)
        self.counts.num_act_cmds += 1
        self._rank_state_change(now, rank, +1)
        if self.command_log is not None:
            self.command_log.append((now, ACT, bank, row))

    def _precharge(self, now: int, bank: int, rank: int) -> None:
        if self.command_log is not None:
            self.command_log.append((now, PRE, bank, self.open_row[bank]))
        self.candidates[bank] = None
        self.open_row[bank] = -1
        self.row_hit_count[bank] = 0
        t = now + self.pre_to_act
        if t > self.bank_act[bank]:
            self.bank_act[bank] = t
        if t > self.bank_ref[bank]:
            self.bank_ref[bank] = t
        self.counts.num_pre_cmds += 1
        self._rank_state_change(now, rank, -1)

    def _refresh(self, now: int, rank: int) -> None:
        t = now + self.ref_to_act
        if t > self.rank_act[rank]:
            self.rank_act[rank] = t
        if t > self.rank_ref[rank]:
            self.rank_ref[rank] = t
        del self.refresh_queue[0]
        self.refreshing_rank = -1
        self.counts.num_ref_cmds += 1
        if self.command_log is not None:
            self.command_log.append((now, REF, rank * self.banks_per_rank, -1))

    def _column(
        self,
        now: int,
        bank: int,
        rank: int,
        queue: list[Transaction],
        position: int,
        trans: Transaction,
    ) -> None:
        del queue[position]
        self.queued -= 1
        self.full_mask &= ~(1 << bank)
        self.candidates[bank] = None
        self.may_move = True
        counts = self.counts
        hit = self.row_hit_count[bank] != 0
        self.row_hit_count[bank] += 1
        if trans.is_write:
            counts.num_write_cmds += 1
            if hit:
                counts.num_write_row_hits += 1
            t = now + self.wr_to_pre
            if t > self.bank_pre[bank]:
                self.bank_pre[bank] = t
            same_rd, same_wr = self.wr_to_rd, self.wr_to_wr
            other_rd, other_wr = self.wr_to_rd_other_rank, self.wr_to_wr_other_rank
            self.pending_writes.pop(trans.address, None)
            if self.command_log is not None:
                self.command_log.append((now, WR, bank, trans.row))
        else:
            counts.num_read_cmds += 1
            if hit:
                counts.num_read_row_hits += 1
            t = now + self.rd_to_pre
            if t > self.bank_pre[bank]:
                self.bank_pre[bank] = t
            same_rd, same_wr = self.rd_to_rd, self.rd_to_wr
            other_rd, other_wr = self.rd_to_rd_other_rank, self.rd_to_wr_other_rank
            done = now + self.read_delay
            waiting = self.pending_reads.pop(trans.address)
            for read in waiting:
                counts.num_reads_done += 1
                counts.total_read_latency_cycles += done - read.added
                self.on_complete(read.token, done)
            if self.command_log is not None:
                self.command_log.append((now, RD, bank, trans.row))
        rank_rd, rank_wr = self.rank_rd, self.rank_wr
        for other in range(self.ranks):
            if other == rank:
                t_rd, t_wr = now + same_rd, now + same_wr
            else:
                t_rd, t_wr = now + other_rd, now + other_wr
            if t_rd > rank_rd[other]:
                rank_rd[other] = t_rd
            if t_wr > rank_wr[other]:
                rank_wr[other] = t_wr

    # ----------------------------------------------------------------- transactions
    def _schedule_transaction(self) -> bool:
        """Move one transaction into its bank's command queue (DRAMsim3 ScheduleTransaction).

        Returns whether the controller's state changed (a move, or a drain stopped). Skipped
        while nothing has changed since it last found no move (`may_move`).
        """
        if not self.may_move:
            return False
        write_buffer = self.write_buffer
        draining_before = self.write_draining
        if self.write_draining == 0 and (
            len(write_buffer) >= self.trans_queue_size
            or (not self.read_queue and len(write_buffer) >= self.write_buf_size)
        ):
            self.write_draining = len(write_buffer)
        source = 1 if self.write_draining > 0 else 0
        if not self.waiting_mask[source] & ~self.full_mask:
            # Every transaction waiting there is for a full command queue.
            self.may_move = False
            return False
        queue = write_buffer if source else self.read_queue
        cmd_queues = self.cmd_queues
        size = self.cmd_queue_size
        for position, trans in enumerate(queue):
            target = cmd_queues[trans.bank]
            if len(target) < size:
                if trans.is_write:
                    if trans.address in self.pending_reads:
                        self.write_draining = 0  # a read of this address must go first
                        if any(read.address == trans.address for read in self.read_queue):
                            # DRAMsim3 would pick the full write buffer again every cycle and
                            # never move that read (a livelock); move a read instead.
                            return self._move_first(self.read_queue) or draining_before > 0
                        # Stopping a drain that was under way changes the next cycle's choice.
                        return draining_before > 0
                    self.write_draining -= 1
                self._enqueue(queue, position, trans)
                return True
        self.may_move = False
        return False

    def _move_first(self, queue: list[Transaction]) -> bool:
        """Move the oldest transaction of `queue` whose command queue has room."""
        for position, trans in enumerate(queue):
            target = self.cmd_queues[trans.bank]
            if len(target) < self.cmd_queue_size:
                self._enqueue(queue, position, trans)
                return True
        return False

    def _enqueue(self, queue: list[Transaction], position: int, trans: Transaction) -> None:
        """Move `trans`, at `position` of the read queue or write buffer `queue`, to the end
        of its bank's command queue (which has room)."""
        del queue[position]
        bank = trans.bank
        bit = 1 << bank
        source = 1 if trans.is_write else 0
        counts = self.waiting_count[source]
        counts[bank] -= 1
        if not counts[bank]:
            self.waiting_mask[source] &= ~bit
        target = self.cmd_queues[bank]
        target.append(trans)
        self.queued += 1
        if len(target) >= self.cmd_queue_size:
            self.full_mask |= bit
        self.candidates[bank] = None

    # ----------------------------------------------------------------- end
    def standby_cycles(self, end: int) -> tuple[int, int]:
        """(rank-cycles with some bank open, rank-cycles all precharged) before cycle `end`."""
        active = sum(self.active_cycles)
        idle = sum(self.idle_cycles)
        for rank in range(self.ranks):
            span = end - self.rank_state_since[rank]
            if self.open_banks[rank]:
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
