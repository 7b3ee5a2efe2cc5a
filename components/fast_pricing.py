"""Fast path: a SIMD group's gathers and scatters priced in one call on per-resource arrays.

The detailed blocks move one message per element: AGU -> bank port -> mux route -> lane, and
lane -> mux route -> AGU -> bank port for a result. Every hop books its resource with the
blocks' own rules (`components.afu.reserve_agu`: busy-until;
`components.ray_buffer.book_bank_port`, the bank-port rule itself, called here on the ray
buffer's own port calendar; `components.interconnect.book_route`: each hop the first free slot
of its mux at or after the cycle the transfer is ready), inlined, on numpy arrays the fast
path's logics share (`AguSchedule.free_at`, `BankSchedule.ports`,
`MuxCalendar`), by the numba functions below. Every link's latency comes from the builder
(the config's `links`): the memory side's and the lanes' as the `wires` array (`wires_of`),
the ack and DRAM links' as the pricer's attributes.

A step's gathers (ray-engine placement, every interconnect) are booked access by access in
cycle order, a cycle's in the ray buffer's same-cycle order (`price_gathers_in_order`): the
AGU when the AFU accepts the step, each bank access when its request reaches the buffer, and
the route when the data reaches the interconnect. So a gather that waited for its bank books
its muxes after later elements that reached the interconnect first, as the SimPy interconnect
does (under ``neighbours`` a route of several hops then finds their slots taken), and a read
copied through the lane's bank (``simple``; ``neighbours`` with ``aligned`` stream assembly:
the rule is `components.ray_buffer.via_lane`) does not take that bank before the direct reads
ready earlier. A bank's calendar lets a gap left by a booking made for a later cycle still be
used (in ready order, the calendar is busy-until). The results pending then (a previous
step's, some still on their way to the AFU) are booked in the same time order: each takes its
AGU at its arrival and its write's bank accesses (through the lane's bank too when copied)
when they are ready.

Exactness: what is booked at other moments is where the fast path's cycles can differ from
detailed (`tests/system/test_fidelity.py` bounds it): a result's route is booked when its lane
sends it, and fills and broadcasts when they are issued, so a transfer ready earlier but
booked later takes the next free slot; a group's lane-sent addresses (``filter_engine``) and
the reads they start are booked when kernel control issues the group, in time order among
themselves (`price_addresses`), so a later group's or a result's access ready earlier than
one of them but booked after it waits for it; a result's write is booked at once when the
AFU takes it (`write_results`, its bank copy included). A capacity miss is left
to the message path (the AFU sends its `BankRequest` at the cycle the AGU has it ready): the
DRAM's timing is the DRAM block's.

Records across banks (``record_layout = "across_banks"``: block ``j`` of slot ``s`` in bank
``(s + j) mod B``, the rule `components.ray_buffer.bank_of_block`): with the ray engine and
one-block results, a step's gathers are booked block by block in time order
(`price_gathers_in_order`: each block on its bank's AGU, port, copy and route; the operand
arrives with its last block); with lane-sent addresses (``filter_engine``) a group's
addresses start each block's read the same way (`price_addresses`); fills write each block
(`FillCompletions`); results stay one block, so `route_results` and `write_results` address
block 0's bank, as under ``one_bank``. With results of several blocks, the message path.

Counts (AFU, ray buffer, interconnect energy activities) are those the message path would
have counted for the same elements; `COUNT_NAMES` gives each block's names.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from components.afu import FILL_STEP, TAKE_RESULTS, AfuRequest, StepGathers, reserve_agu
from components.dram import DramRequest
from components.interconnect import (
    CAUSE_NONE,
    RING_SLOTS,
    book_route,
    book_transfer,
    latest_block,
    operand_cause,
)
from components.ray_buffer import (
    ONE_BANK,
    PORT_CALENDAR_CYCLES,
    READ,
    UNMOVED_FILL_CYCLES,
    WRITE,
    BankRequest,
    GroupAck,
    arbitration_order,
    bank_of_block,
    block_bytes,
    book_bank_port,
    copy_reach,
    home_lane_of_bank,
    record_blocks,
    same_cycle_order,
    via_lane,
)
from components.rule_counts import (
    A_BANK_REQUESTS,
    A_COMPUTED,
    A_RECEIVED,
    COUNT_NAMES,
    I_ADDRESSES,
    I_OPERANDS,
    I_RESULTS,
    OVERFLOW,
    R_BANK_ACCESSES,
    R_CONFLICT,
    R_COPIES,
    R_HITS,
)
from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.model_errors import ModelError

# indices into the `wires` array: the latencies (cycles) of the links a priced chain crosses
W_AFU_TO_BUFFER, W_BANK_TO_INTERCONNECT, W_INTERCONNECT_TO_AFU = 0, 1, 2
W_INTERCONNECT_TO_LANE, W_LANE_TO_INTERCONNECT = 3, 4
#: (`LinkConfig` field, index) of every latency in `wires`.
WIRE_FIELDS = (
    ("afu_to_buffer", W_AFU_TO_BUFFER),
    ("bank_to_interconnect", W_BANK_TO_INTERCONNECT),
    ("interconnect_to_afu", W_INTERCONNECT_TO_AFU),
    ("interconnect_to_lane", W_INTERCONNECT_TO_LANE),
    ("lane_to_interconnect", W_LANE_TO_INTERCONNECT),
)


def wires_of(links: Any) -> Any:
    """The `wires` array of a `links` section (`streamray_des.machine.topology.LinkConfig`)."""
    wires = np.zeros(len(WIRE_FIELDS), dtype=np.int64)
    for name, index in WIRE_FIELDS:
        wires[index] = getattr(links, name)
    return wires


# =============================================================================== rules
# Helpers are inlined into their callers (``inline="always"``): a call between compiled
# functions increments and decrements every array argument's reference count, which cost
# more than a mux or bank booking (a step's gather pricing took 18.6 us on the conf slice
# with calls, 11.5 us inlined).
@njit(cache=True, inline="always")
def book_bank(
    ports: Any, counts: Any, buffer: int, bank: int, ready: int, occupancy: int, recovery: int
) -> tuple[int, int]:
    """`components.ray_buffer.book_bank_port` plus the buffer's access counts: (end cycle,
    waited cycles); an aliased calendar is counted in ``OVERFLOW`` (the run then fails)."""
    start, aliased = book_bank_port(ports, buffer, bank, ready, occupancy, recovery)
    if aliased:
        counts[OVERFLOW] += 1
    counts[R_BANK_ACCESSES] += 1
    counts[R_CONFLICT] += start - ready
    return start + occupancy, start - ready


@njit(cache=True, inline="always")
def _note(records: Any, group: int, arrival: int, lane: int, cause: int) -> None:
    """Fold one lane's arrival into group record ``records[group]`` [count, latest, lowest
    lane there, cause] (indexed, not a row view: a view costs two reference counts)."""
    records[group, 0] += 1
    if arrival > records[group, 1] or (arrival == records[group, 1] and lane < records[group, 2]):
        records[group, 1] = arrival
        records[group, 2] = lane
        records[group, 3] = cause


@njit(cache=True, inline="always")
def _clear_records(records: Any, elements: int, lanes: int) -> None:
    """Reset the group records [arrived, latest arrival, its lowest lane, cause] of a step."""
    for g in range((elements + lanes - 1) // lanes):
        records[g, 0] = 0
        records[g, 1] = -1
        records[g, 2] = 0
        records[g, 3] = 0


@njit(cache=True, inline="always")
def _gather_address(
    agu_free: Any,
    counts: Any,
    miss_ready: Any,
    access: int,
    slot: int,
    bank: int,
    now: int,
    lanes: int,
    agu_cycles: int,
    resident: int,
) -> int:
    """A gathered access's address (`slot`'s block in `bank`) on that bank's AGU, accepted at
    `now`: the cycle it is ready, or -1 for a capacity miss (``miss_ready[access]`` then holds
    that cycle; else -1)."""
    ready = reserve_agu(agu_free, bank % lanes, now, agu_cycles)
    counts[A_COMPUTED] += 1
    counts[A_BANK_REQUESTS] += 1
    if slot >= resident:
        miss_ready[access] = ready
        return -1
    miss_ready[access] = -1
    return ready


@njit(cache=True, inline="always")
def _heap_push(heap: Any, size: int, key: int) -> int:
    """Push `key` on the binary min-heap ``heap[:size]``; returns the new size."""
    at = size
    heap[at] = key
    while at:
        parent = (at - 1) >> 1
        if heap[parent] <= key:
            break
        heap[at] = heap[parent]
        at = parent
    heap[at] = key
    return size + 1


@njit(cache=True, inline="always")
def _heap_pop(heap: Any, size: int) -> int:
    """Remove the least key of ``heap[:size]`` (returned; the heap holds size - 1 after)."""
    least = heap[0]
    size -= 1
    last = heap[size]
    at = 0
    while True:
        child = 2 * at + 1
        if child >= size:
            break
        if child + 1 < size and heap[child + 1] < heap[child]:
            child += 1
        if heap[child] >= last:
            break
        heap[at] = heap[child]
        at = child
    if size:
        heap[at] = last
    return least


#: The stream-assembly rule in its Python form (the compiled functions call `via_lane`).
_via_lane = python_of(via_lane)
#: The record-layout rule and its block counts in their Python forms (`bank_of_block`).
_bank_of_block = python_of(bank_of_block)
_record_blocks = python_of(record_blocks)
_block_bytes = python_of(block_bytes)

#: `price_gathers_in_order`'s event keys: (cycle << CYCLE_SHIFT) | (rank << 2) | stage, where
#: rank is the access's place in the same-cycle order (`same_cycle_rank`; a step of fewer
#: than 2**21 accesses).
CYCLE_SHIFT = 24
#: `_book_in_time_order`'s bound that takes every event.
ALL_EVENTS = np.iinfo(np.int64).max


@njit(cache=True)
def same_cycle_rank(elements: int, blocks: int, lanes: int) -> tuple[Any, Any]:
    """Each of a step's block accesses, as a read and as a write (access ``a = element *
    blocks + block``, entry ``2a + kind``), ranked by the ray buffer's same-cycle order
    (`components.ray_buffer.same_cycle_order` of its group, lane, kind and block), and the
    entry at each rank. The step is one, so its field orders nothing here."""
    entries = []
    for i in range(elements):
        for j in range(blocks):
            for kind in (READ, WRITE):
                order = same_cycle_order(0, i // lanes, i % lanes, kind, j)
                entries.append((order, 2 * (i * blocks + j) + kind))
    entries.sort()
    rank = np.empty(len(entries), dtype=np.int64)
    entry_at = np.empty(len(entries), dtype=np.int64)
    for r in range(len(entries)):
        rank[entries[r][1]] = r
        entry_at[r] = entries[r][1]
    return rank, entry_at


@njit(cache=True)
def price_addresses(
    agu_free: Any,
    ports: Any,
    booked: Any,
    counts: Any,
    lane_operands: Any,
    lane_addresses: Any,
    routes: Any,
    lengths: Any,
    order_lane: Any,
    order_access: Any,
    order_offset: Any,
    slots: Any,
    begin: int,
    buffer: int,
    occupancy: int,
    recovery: int,
    resident: int,
    banks: int,
    lanes: int,
    reach: int,
    delay: int,
    wires: Any,
    agu_cycles: int,
    record: Any,
    miss_ready: Any,
    heap: Any,
    waits: Any,
    latest: Any,
    blocks: int,
    layout: int,
    rank: Any,
    entry_at: Any,
) -> None:
    """A filter-lane group's addresses (filter-engine placement), sent at ``begin + offset``:
    one slot of the lane's mux, the lane's AGU; access 0 of an element of the announced
    gather (`slots`, empty when none) starts its read of each of the record's `blocks`
    blocks (block ``j`` of slot ``s`` in bank ``bank_of_block(s, j)``; one block under
    ``one_bank``), each on the lane's AGU in turn, as `AfuLogic._address`. The reads are
    booked in time order with `price_gathers_in_order`'s rule (`_book_in_time_order`: a read
    more than `reach` hops from its lane is copied through the lane's bank; the operand
    arrives with its latest block).

    The (lane, access, offset) triples come in the order the interconnect books them
    (send cycle, then lane, then access). record: one row, the group's [arrived, latest,
    lane, cause]; miss_ready[lane * blocks + j]: the cycle a missing element's block-j
    address is ready (-1: resident). `heap` and `waits` are scratch of an entry per block
    access (``lanes * blocks``), `latest` of a row per lane; `rank` and `entry_at`:
    `same_cycle_rank` of a step of `lanes` elements of `blocks` blocks.
    """
    size = 0
    no_results, no_order = np.empty((0, 5), dtype=np.int64), np.empty(0, dtype=np.int64)
    for k in range(order_lane.shape[0]):
        lane = order_lane[k]
        access = order_access[k]
        lane_addresses[lane] += 1
        counts[I_ADDRESSES] += 1
        at_mux = begin + order_offset[k] + wires[W_LANE_TO_INTERCONNECT]
        # first what reaches the ray buffer or the interconnect before this address reaches
        # its mux: every access of an earlier cycle, and in this cycle the lanes up to this
        # one (the interconnect's same-cycle order: lane, then data before addresses)
        last = lane * blocks + blocks - 1  # the lane's last block access: its highest rank
        before = (at_mux << CYCLE_SHIFT) | ((rank[2 * last + WRITE] + 1) << 2)
        if size and heap[0] < before:
            size = _book_in_time_order(
                ports, booked, counts, lane_operands, routes, lengths, slots, buffer,
                occupancy, recovery, banks, lanes, reach, delay, wires, record, heap, size,
                waits, blocks, layout, latest, no_results, no_order, 0, buffer, occupancy,
                rank, entry_at, before,
            )  # fmt: skip
        at_afu = book_transfer(booked, counts, lane, at_mux, delay) + wires[W_INTERCONNECT_TO_AFU]
        if access != 0 or lane >= slots.shape[0]:
            # another field block, or no announced element: the AGU cycle only
            reserve_agu(agu_free, lane, at_afu, agu_cycles)
            counts[A_RECEIVED] += 1
            continue
        latest[lane, 0] = -1
        latest[lane, 1] = CAUSE_NONE
        latest[lane, 2] = blocks
        for j in range(blocks):  # the lane's AGU forwards one request per record block
            ready = reserve_agu(agu_free, lane, at_afu, agu_cycles)
            counts[A_RECEIVED] += 1
            counts[A_BANK_REQUESTS] += 1
            block = lane * blocks + j
            if slots[lane] >= resident:
                miss_ready[block] = ready
                continue
            counts[R_HITS] += 1
            waits[block] = 0
            at_buffer = ready + wires[W_AFU_TO_BUFFER]
            key = (at_buffer << CYCLE_SHIFT) | (rank[2 * block + READ] << 2)
            size = _heap_push(heap, size, key)
    _book_in_time_order(
        ports, booked, counts, lane_operands, routes, lengths, slots, buffer, occupancy,
        recovery, banks, lanes, reach, delay, wires, record, heap, size, waits, blocks, layout,
        latest, no_results, no_order, 0, buffer, occupancy, rank, entry_at, ALL_EVENTS,
    )  # fmt: skip


@njit(cache=True, inline="always")
def route_results(
    booked: Any,
    counts: Any,
    lane_results: Any,
    routes: Any,
    lengths: Any,
    ray_ids: Any,
    elements: int,
    step: int,
    group: int,
    sent: int,
    banks: int,
    delay: int,
    wires: Any,
    pending: Any,
    count: int,
    resident: int,
) -> tuple[int, int]:
    """A group's results sent by lanes 0..elements-1 (``ray_ids[lane]``) at `sent`: each
    books its route to the bank's side now and waits in `pending` (rows [cycle it reaches the
    AFU, slot, lane, step, group]) from row `count` for its AGU. Returns the new row count
    and how many of them are misses."""
    missing = 0
    for lane in range(elements):
        slot = ray_ids[lane]
        lane_results[lane] += 1
        counts[I_RESULTS] += 1
        at_mux = sent + wires[W_LANE_TO_INTERCONNECT]
        bank = bank_of_block(slot, 0, banks, ONE_BANK)  # a result is one block (`eager`)
        arrival, _wait = book_route(booked, counts, routes, lengths, bank, lane, at_mux, delay)
        pending[count, 0] = arrival + wires[W_INTERCONNECT_TO_AFU]
        pending[count, 1] = slot
        pending[count, 2] = lane
        pending[count, 3] = step
        pending[count, 4] = group
        count += 1
        if slot >= resident:
            missing += 1
    return count, missing


@njit(cache=True, inline="always")
def write_results(
    agu_free: Any,
    ports: Any,
    counts: Any,
    pending: Any,
    count: int,
    until: int,
    buffer: int,
    occupancy: int,
    recovery: int,
    resident: int,
    banks: int,
    lanes: int,
    reach: int,
    wires: Any,
    agu_cycles: int,
    computed: bool,
    misses: Any,
    order: Any,
) -> tuple[int, int]:
    """The AFU takes the pending results that reached it by `until`, in (arrival, sending)
    order (its arbitration order): the AGU (the lane's own when the result is copied, else the
    bank's home), then the write into `buffer` (through the lane's own bank when the slot's
    bank is more than `reach` hops away, `via_lane`). Capacity misses go to `misses` as rows
    [AGU ready, slot, lane, step, group].
    `order` (an entry per pending row) is scratch. Returns (rows still pending, misses)."""
    # the rows taken, by arrival then sending (row) order: an insertion sort, in place (the
    # rows come nearly in arrival order; numpy's selection and sort allocated five arrays)
    taken = 0
    for row in range(count):
        arrived = pending[row, 0]
        if arrived <= until:
            k = taken
            while k > 0 and pending[order[k - 1], 0] > arrived:
                order[k] = order[k - 1]
                k -= 1
            order[k] = row
            taken += 1
    missed = 0
    for k in range(taken):
        row = order[k]
        arrived, slot, lane = pending[row, 0], pending[row, 1], pending[row, 2]
        pending[row, 0] = NEVER
        bank = bank_of_block(slot, 0, banks, ONE_BANK)  # a result is one block (`eager`)
        copied = via_lane(bank % lanes, lane, reach) >= 0
        agu = lane if copied else bank % lanes
        ready = reserve_agu(agu_free, agu, arrived, agu_cycles)
        counts[A_COMPUTED if computed else A_RECEIVED] += 1
        counts[A_BANK_REQUESTS] += 1
        if slot >= resident:
            misses[missed, 0] = ready
            misses[missed, 1] = slot
            misses[missed, 2] = lane
            misses[missed, 3] = pending[row, 3]
            misses[missed, 4] = pending[row, 4]
            missed += 1
            continue
        counts[R_HITS] += 1
        at = ready + wires[W_AFU_TO_BUFFER]
        if copied:  # into the lane's bank, out, then to its own
            at, _w = book_bank(ports, counts, buffer, lane, at, occupancy, recovery)
            at, _w = book_bank(ports, counts, buffer, lane, at, occupancy, recovery)
            counts[R_COPIES] += 1
        book_bank(ports, counts, buffer, bank, at, occupancy, recovery)
    if taken:  # compact, keeping the sending order
        kept = 0
        for row in range(count):
            if pending[row, 0] != NEVER:
                if kept != row:
                    for column in range(pending.shape[1]):
                        pending[kept, column] = pending[row, column]
                kept += 1
        count = kept
    return count, missed


@njit(cache=True)
def price_gathers_in_order(
    agu_free: Any,
    ports: Any,
    booked: Any,
    counts: Any,
    lane_operands: Any,
    routes: Any,
    lengths: Any,
    slots: Any,
    now: int,
    buffer: int,
    occupancy: int,
    recovery: int,
    resident: int,
    banks: int,
    lanes: int,
    reach: int,
    delay: int,
    wires: Any,
    agu_cycles: int,
    records: Any,
    miss_ready: Any,
    heap: Any,
    waits: Any,
    blocks: int,
    layout: int,
    latest: Any,
    pending: Any,
    count: int,
    result_buffer: int,
    result_occupancy: int,
    misses: Any,
    order: Any,
    rank: Any,
    entry_at: Any,
) -> tuple[int, int]:
    """A step's gathers accepted by the AFU at `now` (ray-engine placement), in every variant and
    record layout: each element reads
    `blocks` blocks of its record, block ``j`` of slot ``s`` in bank ``bank_of_block(s, j)``
    (one block under ``one_bank``): ``elements * blocks`` accesses, as the AFU issues them
    (element, then block order), each on its bank's AGU, its bank port and its route to the
    lane. A read more than `reach` hops from its lane (`via_lane`) is read, written into the
    lane's bank and read there, and the lane's bank serves its own direct reads too. Each
    access is booked when it is ready, in cycle order and, within a cycle, in the ray
    buffer's same-cycle order (`same_cycle_rank`: group, lane, reads before writes, block),
    so the port order is the message path's for the step's
    gathers; the operand arrives with its latest block (`latest_block`).

    Stages: 0 first read, 1 copy in, 2 copy out, 3 the route to the lane (at the cycle the
    data reaches the interconnect). Banks are booked on their port calendar (`book_bank`: what
    the step's accesses cannot order among the results, fills and misses booked at other
    moments, a gap can still take). `occupancy`: cycles of one block's access. `heap`,
    `waits` and `miss_ready` hold an entry per access (access ``a = element * blocks + j``;
    `miss_ready[a]`: the cycle a missing block's address is ready, else -1), `latest` a row
    per element [latest arrival, its cause, blocks to come].

    The `count` results pending (`route_results`' rows, on their way to the AFU or there) are
    written in the same time order (`_result_events`): the AFU takes each at its arrival (those
    there by `now` before the step's gathers, the later ones after, as the message path's AFU
    handles them), and each write (through the lane's bank when copied, `via_lane`) books its
    bank accesses when ready, interleaved with the gathers' (a result arriving after `now` no
    longer waits behind gathers that are ready after it, nor takes a port before gathers
    ready before it). At equal cycles a result goes first (its step is earlier: the key's
    middle field is the result's index in `order`, then `count` + the access's rank). Capacity
    misses go to `misses` as `write_results`' do. `heap` then needs ``accesses + count``
    entries and `order` ``count``. `rank` and `entry_at`: `same_cycle_rank` of the step's
    accesses (`GroupPricer.ranks`). Returns (missing accesses, results that missed)."""
    _clear_records(records, slots.shape[0], lanes)
    missing = 0
    results = count
    # the pending results by arrival, then sending order (the AFU's arbitration order)
    for row in range(results):
        k = row
        while k > 0 and pending[order[k - 1], 0] > pending[row, 0]:
            order[k] = order[k - 1]
            k -= 1
        order[k] = row
    first_late = 0  # the results there by `now` take their AGU before the step's gathers
    while first_late < results and pending[order[first_late], 0] <= now:
        first_late += 1
    size, missed = _result_events(
        agu_free, counts, pending, order, 0, first_late, heap, 0, 0, resident, banks, lanes,
        reach, wires, agu_cycles, misses,
    )  # fmt: skip
    for i in range(slots.shape[0]):
        slot = slots[i]
        latest[i, 0] = -1
        latest[i, 1] = CAUSE_NONE
        latest[i, 2] = blocks
        for j in range(blocks):
            access = i * blocks + j
            bank = bank_of_block(slot, j, banks, layout)
            ready = _gather_address(agu_free, counts, miss_ready, access, slot, bank, now,
                                    lanes, agu_cycles, resident)  # fmt: skip
            if ready < 0:
                missing += 1
                continue
            counts[R_HITS] += 1
            waits[access] = 0
            at_buffer = ready + wires[W_AFU_TO_BUFFER]
            at = results + rank[2 * access + READ]
            size = _heap_push(heap, size, (at_buffer << CYCLE_SHIFT) | (at << 2))
    size, missed = _result_events(
        agu_free, counts, pending, order, first_late, results, heap, size, missed, resident,
        banks, lanes, reach, wires, agu_cycles, misses,
    )  # fmt: skip
    _book_in_time_order(
        ports, booked, counts, lane_operands, routes, lengths, slots, buffer, occupancy,
        recovery, banks, lanes, reach, delay, wires, records, heap, size, waits, blocks, layout,
        latest, pending, order, results, result_buffer, result_occupancy, rank, entry_at,
        ALL_EVENTS,
    )  # fmt: skip
    return missing, missed


@njit(cache=True)
def _book_in_time_order(
    ports: Any,
    booked: Any,
    counts: Any,
    lane_operands: Any,
    routes: Any,
    lengths: Any,
    slots: Any,
    buffer: int,
    occupancy: int,
    recovery: int,
    banks: int,
    lanes: int,
    reach: int,
    delay: int,
    wires: Any,
    records: Any,
    heap: Any,
    size: int,
    waits: Any,
    blocks: int,
    layout: int,
    latest: Any,
    pending: Any,
    order: Any,
    results: int,
    result_buffer: int,
    result_occupancy: int,
    rank: Any,
    entry_at: Any,
    until: int,
) -> int:
    """The gathers' and results' bank accesses and routes on ``heap[:size]`` whose keys are
    below `until`, booked in cycle order and, within a cycle, by the key's rank
    (`price_gathers_in_order` gives the keys and stages; `price_addresses` the reads its
    lane-sent addresses start): the one definition of how a read is copied through its
    lane's bank (`via_lane`) and when each of its accesses books its port and its route.
    An element's operand arrives with its latest block (``latest[i]``); each group's record
    is ``records[i // lanes]``. Returns the heap's size (the events left, at `until` on)."""
    while size and heap[0] < until:
        key = _heap_pop(heap, size)
        size -= 1
        cycle = key >> CYCLE_SHIFT
        event, stage = (key >> 2) & ((1 << (CYCLE_SHIFT - 2)) - 1), key & 3
        if event < results:  # a result's write: stage 1 into the lane's bank, 2 out, 3 home
            row = order[event]
            lane = pending[row, 2]
            if stage == 3:
                book_bank(ports, counts, result_buffer, bank_of_block(pending[row, 1], 0, banks,
                          ONE_BANK), cycle, result_occupancy, recovery)  # fmt: skip
            else:
                end, _w = book_bank(
                    ports, counts, result_buffer, lane, cycle, result_occupancy, recovery
                )
                size = _heap_push(heap, size, (end << CYCLE_SHIFT) | (event << 2) | (stage + 1))
            continue
        access = entry_at[event - results] >> 1
        read = (results + rank[2 * access + READ]) << 2
        write = (results + rank[2 * access + WRITE]) << 2
        i = access // blocks
        lane = i % lanes
        bank = bank_of_block(slots[i], access % blocks, banks, layout)
        copied = via_lane(bank % lanes, lane, reach) >= 0
        if stage == 3:
            arrival, mux_wait = book_route(
                booked, counts, routes, lengths, lane if copied else bank, lane, cycle, delay
            )
            arrival += wires[W_INTERCONNECT_TO_LANE]
            latest[i, 0], latest[i, 1] = latest_block(
                latest[i, 0], latest[i, 1], arrival, operand_cause(waits[access], mux_wait, 0)
            )
            latest[i, 2] -= 1
            if latest[i, 2] == 0:
                counts[I_OPERANDS] += 1
                lane_operands[lane] += 1
                _note(records, i // lanes, latest[i, 0], lane, latest[i, 1])
            continue
        end, wait = book_bank(
            ports, counts, buffer, bank if stage == 0 else lane, cycle, occupancy, recovery
        )
        waits[access] += wait
        if stage == 0 and copied:  # the copy into the lane's bank: a write
            counts[R_COPIES] += 1
            size = _heap_push(heap, size, (end << CYCLE_SHIFT) | write | 1)
        elif stage == 1:  # the copy read back: a read
            size = _heap_push(heap, size, (end << CYCLE_SHIFT) | read | 2)
        else:
            at_mux = end + wires[W_BANK_TO_INTERCONNECT]
            size = _heap_push(heap, size, (at_mux << CYCLE_SHIFT) | read | 3)
    return size


@njit(cache=True, inline="always")
def _result_events(
    agu_free: Any,
    counts: Any,
    pending: Any,
    order: Any,
    begin: int,
    end: int,
    heap: Any,
    size: int,
    missed: int,
    resident: int,
    banks: int,
    lanes: int,
    reach: int,
    wires: Any,
    agu_cycles: int,
    misses: Any,
) -> tuple[int, int]:
    """`price_gathers_in_order`'s results ``order[begin:end]`` (rows of `pending`, in the
    AFU's order): each takes its AGU at its arrival (the lane's own when it is copied through
    the lane's bank, `via_lane`, else the bank's home, as `write_results`), then its first
    bank access goes on the heap as event ``k`` (its index in `order`): stage 1 (into the
    lane's bank) when copied, else 3 (its own bank). A capacity miss goes to `misses` (row
    `missed` on). Returns (heap size, misses)."""
    for k in range(begin, end):
        row = order[k]
        arrived, slot, lane = pending[row, 0], pending[row, 1], pending[row, 2]
        bank = bank_of_block(slot, 0, banks, ONE_BANK)  # a result is one block (`eager`)
        copied = via_lane(bank % lanes, lane, reach) >= 0
        ready = reserve_agu(agu_free, lane if copied else bank % lanes, arrived, agu_cycles)
        counts[A_COMPUTED] += 1
        counts[A_BANK_REQUESTS] += 1
        if slot >= resident:
            for column in range(5):
                misses[missed, column] = pending[row, column]
            misses[missed, 0] = ready
            missed += 1
            continue
        counts[R_HITS] += 1
        if copied:
            counts[R_COPIES] += 1
        at = ready + wires[W_AFU_TO_BUFFER]
        size = _heap_push(heap, size, (at << CYCLE_SHIFT) | (k << 2) | (1 if copied else 3))
    return size, missed


# =============================================================================== glue
class FillCompletions:
    """A `FastEngine` logic: the DRAM's answers to fill reads priced by `GroupPricer.fill`.

    Each writes its record into its bank(s) of the idle buffer (the record-layout rule,
    `components.ray_buffer.bank_of_block`: one access of the record under ``one_bank``, one
    per block on adjacent banks under ``across_banks``; the port rule, `BankSchedule.reserve`)
    and, the last of its group, acknowledges the group to stream control (`GroupAck`), as
    `RayBufferLogic._fill_blocks` and `_finish` do."""

    at: Any
    emit: Any
    fast_engine: Any

    def __init__(self, pricer: GroupPricer) -> None:
        self.pricer = pricer
        self.left: dict[int, int] = {}  # fill group tag -> elements not yet written
        self.control: Any = None  # stream control (its acks)

    def key_of(self, msg: Any) -> Any:
        tag, group, lane, _buffer, _slot = msg.tag
        return arbitration_order(FILL_STEP, group, lane, "fill", tag)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.fast_engine.now
        pricer = self.pricer
        schedule = pricer.ray_buffer.schedule
        counts = pricer.ray_buffer.counts
        banks, layout, width = pricer.banks, pricer.layout, pricer.bank_width
        record_bytes = pricer.record_bytes
        blocks = int(_record_blocks(record_bytes, width, layout))
        for _key, response in batch:
            tag, _group, _lane, buffer, slot = response.tag
            end = now
            for block in range(blocks):
                bank = int(_bank_of_block(slot, block, banks, layout))
                data_bytes = int(_block_bytes(record_bytes, width, layout, block))
                start, block_end = schedule.reserve(buffer, bank, now, data_bytes)
                counts["bank_accesses"] += 1
                counts["conflict_wait_cycles"] += start - now
                end = max(end, block_end)
            left = self.left[tag] - 1
            if left:
                self.left[tag] = left
            else:
                del self.left[tag]
                ack_at = end + pricer.acks_latency
                self.fast_engine.push(ack_at, self.control, GroupAck(tag))


class GroupPricer:
    """The fast path's memory side for gathers, scatters and lane addresses, one call per SIMD
    group (or step), on the AFU's, ray buffer's and interconnect's shared arrays.

    `attach` swaps those logics' schedules for the array ones (their message path, used for
    fills, broadcasts and capacity misses, books the same arrays). The AFU calls `gathers` and
    `announce`; kernel control calls `addresses` and `results`; `merge_counts` adds the counts
    to the logics' own at the end of a run.
    """

    def __init__(
        self,
        afu: Any,
        ray_buffer: Any,
        interconnect: Any,
        compute: Any,
        result_bytes: int,
        *,
        links: Any,
    ) -> None:
        #: Cycles of the links a priced chain crosses (`wires_of`), of the ray buffer ->
        #: stream control link (a group's `GroupAck`) and of the ray buffer -> DRAM link: the
        #: builder passes the config's `links` section (`streamray_des.machine.topology`).
        self.wires = wires_of(links)
        self.acks_latency, self.to_dram_latency = links.acks_to_control, links.to_dram
        config = interconnect.config
        lanes = self.lanes = config.simd_width
        self.banks = ray_buffer.config.banks
        self.afu, self.ray_buffer, self.interconnect, self.compute = (
            afu,
            ray_buffer,
            interconnect,
            compute,
        )
        #: the count array of the rules (`components.rule_counts`): the interconnect's, which
        #: its own bookings count into too (`merge_counts` adds it into the blocks' counts)
        self.counts = interconnect.calendar.counts
        #: hops a transfer may take before the AFU copies it through the lane's own bank
        #: (`via_lane`)
        self.reach = copy_reach(config.interconnect, config.stream_assembly)
        afu.pricer = self
        self.agu_free = afu.agus.free_at
        self.ports = ray_buffer.schedule.ports
        self.recovery = ray_buffer.config.port_recovery_cycles
        self.booked = interconnect.calendar.booked
        self.delay = config.interconnect_delay_cycles
        self.agu_cycles = afu.config.agu_cycles_per_address
        self.resident = ray_buffer.config.resident_slots
        self.ray_engine = afu.config.integer_units == "ray_engine"
        #: the record layout (`components.ray_buffer.bank_of_block`) and the bank width
        self.layout = ray_buffer.config.layout
        self.bank_width = ray_buffer.config.bank_width_bytes
        result_blocks = int(_record_blocks(result_bytes, self.bank_width, self.layout))
        #: whether the pricer books the step's accesses (else the message path does): a
        #: step's gathers (ray engine, `price_gathers_in_order`) or a group's lane-sent
        #: addresses (``filter_engine``, `price_addresses`), each in time order, bank copies
        #: included. Records across banks: with results of one block (results are routed
        #: and written as block 0)
        self.eager = self.layout == ONE_BANK or result_blocks == 1
        self.operand_routes = interconnect.operand_routes
        self.result_routes = interconnect.result_routes
        self.lane_operands = np.zeros(lanes, dtype=np.int64)
        self.lane_results = np.zeros(lanes, dtype=np.int64)
        self.lane_addresses = np.zeros(lanes, dtype=np.int64)
        self._orders: dict[tuple[tuple[int, ...], int], tuple[Any, Any, Any]] = {}
        self._ranks: dict[int, tuple[Any, Any, int]] = {}  # `ranks`' tables, by blocks
        self._no_slots = np.zeros(0, dtype=np.int64)
        self.result_bytes = result_bytes
        self.record_bytes = ray_buffer.config.record_bytes
        self.completions = FillCompletions(self)
        compute.use_pricer(self)
        self.dram: Any = None  # the DRAM (`FastDram`), for fills (set by the system builder)
        self.fast_engine: Any = None
        self.pending = np.empty((1024, 5), dtype=np.int64)  # results on their way to the AFU
        self.pending_count = 0
        self.misses = np.empty((1024, 5), dtype=np.int64)
        self._taking = np.empty(1024, dtype=np.int64)  # `write_results`' scratch
        self._miss_ready = np.empty(4096, dtype=np.int64)  # per-step scratch of `gathers`
        self._records = np.empty((4096, 4), dtype=np.int64)
        self._heap = np.empty(4096, dtype=np.int64)  # scratch of a step's or group's pricing
        self._waits = np.empty(4096, dtype=np.int64)
        self._latest = np.empty((4096, 3), dtype=np.int64)  # per element (records across banks)

    # -- gathers (AFU)
    def gathers(self, request: StepGathers, now: int) -> None:
        """The AFU accepts a step's gathers at `now` (`take_gathers`; without eager pricing,
        as the message path's requests)."""
        if self.eager:
            self.take_gathers(request.step, request.slots, request.buffer, request.data_bytes, now)
        else:
            self._gathers_as_messages(request, now)

    def take_gathers(self, step: int, slots: Any, buffer: int, data_bytes: int, now: int) -> None:
        """The AFU accepts the gathers of `step` (its `slots` in stream order, from `buffer`,
        `data_bytes` each) at `now`, with eager pricing: price them (ray engine) or keep them
        for the lanes' addresses (filter engine); tell kernel control the arrivals."""
        self._tell_compute(step, slots, data_bytes)
        groups = -(-len(slots) // self.lanes)
        if not self.ray_engine:
            self.take_results(now)
        self.afu.counts["groups"] += groups
        if not self.ray_engine:
            return
        self._price_gathers(step, slots, buffer, data_bytes, now)

    def _price_gathers(self, step: int, slots: Any, buffer: int, data_bytes: int, now: int) -> None:
        """`take_gathers` with the ray engine (`price_gathers_in_order`): every block of every
        gather (one per element under ``one_bank``) and the pending results in time order;
        missing blocks go on as the message path's requests."""
        width = self.bank_width
        blocks = int(_record_blocks(data_bytes, width, self.layout))
        accesses = len(slots) * blocks
        self._room_in_order(accesses)
        if len(self._miss_ready) < accesses:
            self._miss_ready = np.empty(2 * accesses, dtype=np.int64)
        if len(self._latest) < len(slots):
            self._latest = np.empty((2 * len(slots), 3), dtype=np.int64)
        if len(self._records) < -(-len(slots) // self.lanes):
            self._records = np.empty((2 * len(slots), 4), dtype=np.int64)
        records, miss_ready = self._records, self._miss_ready
        routes, lengths = self.operand_routes
        # one block's access (a whole record's under ``one_bank``)
        occupancy = self.ray_buffer.schedule.occupancy(
            int(_block_bytes(data_bytes, width, self.layout, 0))
        )
        active = self.afu.active_buffer
        missing, missed = price_gathers_in_order(
            self.agu_free, self.ports, self.booked, self.counts,
            self.lane_operands, routes, lengths, slots, now, buffer, occupancy, self.recovery,
            self.resident, self.banks, self.lanes, self.reach, self.delay, self.wires,
            self.agu_cycles, records, miss_ready, self._heap, self._waits, blocks, self.layout,
            self._latest, self.pending, self.pending_count, active,
            self.ray_buffer.schedule.occupancy(self.result_bytes), self.misses, self._taking,
            *self.ranks(len(slots), blocks),
        )  # fmt: skip
        self.pending_count = 0
        if missed:
            self._send_write_misses(active, missed)
        if missing:
            lanes = self.lanes
            for access in np.flatnonzero(miss_ready[:accesses] >= 0).tolist():
                i, block = divmod(access, blocks)
                self._send_miss(
                    step, i // lanes, i % lanes, buffer, int(slots[i]), "read",
                    int(_block_bytes(data_bytes, width, self.layout, block)),
                    int(miss_ready[access]), block, blocks,
                )  # fmt: skip
        self.compute.eager_operands(step, records[: -(-len(slots) // self.lanes)])

    def _tell_compute(self, step: int, slots: Any, data_bytes: int) -> None:
        """Kernel control learns `step`'s slots in stream order and bytes per operand."""
        self.compute.step_slots[step] = slots
        self.compute.operand_bytes[step] = data_bytes

    def _gathers_as_messages(self, request: StepGathers, now: int) -> None:
        """The message path: one `AfuRequest` per SIMD group, as stream control's."""
        self._tell_compute(request.step, request.slots, request.data_bytes)
        afu, lanes = self.afu, self.lanes
        ids = tuple(request.slots.tolist())
        for group in range(request.groups):
            afu._tag += 1
            afu._request(
                AfuRequest(
                    -afu._tag,
                    request.step,
                    group,
                    request.buffer,
                    "gather",
                    ids[group * lanes : (group + 1) * lanes],
                    data_bytes=request.data_bytes,
                ),
                now,
            )

    def _send_miss(
        self,
        step: int,
        group: int,
        lane: int,
        buffer: int,
        slot: int,
        kind: str,
        data_bytes: int,
        ready: int,
        block: int = 0,
        blocks: int = 1,
    ) -> None:
        """A capacity miss (block `block` of `blocks` of the element's access) goes on as the
        message path's `BankRequest`, at its AGU's cycle."""
        afu = self.afu
        bank = int(_bank_of_block(slot, block, self.banks, self.layout))
        via = _via_lane(home_lane_of_bank(bank, self.lanes), lane, self.reach)
        afu._tag += 1
        size = data_bytes + 8 if kind == "write" else 8
        request = BankRequest(
            afu._tag, step, group, lane, buffer, slot, kind, data_bytes, via, -1, 1, size,
            block, blocks,
        )  # fmt: skip
        afu.emit("to_buffer", ready, request)

    # -- fills (AFU)
    def fill(self, request: Any, now: int) -> None:
        """The AFU accepts a fill group at `now`: each record's address from its bank's AGU,
        its DRAM read issued when the buffer has the request (a record beyond the buffer's
        capacity stays in DRAM), its write when the DRAM answers (`FillCompletions`)."""
        afu, counts = self.afu, self.ray_buffer.counts
        afu.counts["groups"] += 1
        slots = request.elements()
        agus, lanes, banks = afu.agus, self.lanes, self.banks
        config = self.ray_buffer.config
        dram, completions = self.dram, self.completions
        completions.left[request.tag] = len(slots)
        self.record_bytes = request.data_bytes
        done = -1  # when the group's last out-of-buffer record is done (all of them: acked)
        for k, slot in enumerate(slots):
            # the record's address on the AGU of its block 0's bank (`bank_of_block`)
            _start, ready = agus.reserve(int(_bank_of_block(slot, 0, banks, ONE_BANK)) % lanes, now)
            at_buffer = ready + int(self.wires[W_AFU_TO_BUFFER])
            if slot < self.resident:
                counts["hits"] += 1
                counts["dram_reads"] += 1
                address = config.record_address(request.buffer, slot)
                tag = (request.tag, request.group, k % lanes, request.buffer, slot)
                read = DramRequest(address, False, request.data_bytes, tag, "rb")
                dram.submit(at_buffer + self.to_dram_latency, read, completions)
            else:
                counts["misses"] += 1
                completions.left[request.tag] -= 1
                done = max(done, at_buffer + UNMOVED_FILL_CYCLES)
        n = len(slots)
        self.counts[A_COMPUTED] += n
        self.counts[A_BANK_REQUESTS] += n
        if not completions.left[request.tag]:
            del completions.left[request.tag]
            ack = GroupAck(request.tag)
            self.fast_engine.push(done + self.acks_latency, completions.control, ack)

    # -- lanes (kernel control)
    def _order(self, offsets: tuple[int, ...], elements: int) -> tuple[Any, Any, Any]:
        key = (offsets, elements)
        order = self._orders.get(key)
        if order is None:
            triples = sorted(
                (offset, lane, access)
                for lane in range(elements)
                for access, offset in enumerate(offsets)
            )
            order = self._orders[key] = (
                np.array([t[1] for t in triples], dtype=np.int64),
                np.array([t[2] for t in triples], dtype=np.int64),
                np.array([t[0] for t in triples], dtype=np.int64),
            )
        return order

    def addresses(
        self, step: int, group: int, elements: int, offsets: tuple[int, ...], begin: int
    ) -> list[int]:
        """Lanes 0..elements-1 send group `group`'s addresses at ``begin + offset``: price
        them and the reads they start; the group's record [arrived, latest, lane, cause]."""
        if not self.eager:
            self.compute.send_addresses(step, group, elements, offsets, begin)
            return [0, -1, 0, 0]
        slots_of_step = self.compute.step_slots.get(step)
        lanes = self.lanes
        slots = self._no_slots
        if slots_of_step is not None and group >= 0 and group * lanes < len(slots_of_step):
            slots = slots_of_step[group * lanes : (group + 1) * lanes]
        order_lane, order_access, order_offset = self._order(offsets, elements)
        # results reaching the AFU before the first of these addresses can go first
        until = begin
        if len(order_offset):
            wires = self.wires
            first_at_afu = (
                begin + int(order_offset[0]) + int(wires[W_LANE_TO_INTERCONNECT]) + self.delay
                + int(wires[W_INTERCONNECT_TO_AFU])
            )  # fmt: skip
            until = first_at_afu - 1
        self.take_results(until)
        record = np.array([[0, -1, 0, 0]], dtype=np.int64)
        routes, lengths = self.operand_routes
        buffer = self.afu.active_buffer
        data_bytes = self.compute.operand_bytes.get(step, 32)
        width = self.bank_width
        blocks = int(_record_blocks(data_bytes, width, self.layout))
        miss_ready = np.full(lanes * blocks, -1, dtype=np.int64)
        if len(self._heap) < lanes * blocks:
            self._heap = np.empty(2 * lanes * blocks, dtype=np.int64)
            self._waits = np.empty(2 * lanes * blocks, dtype=np.int64)
        # one block's access (a whole record's under ``one_bank``), as `_price_gathers`
        occupancy = self.ray_buffer.schedule.occupancy(
            int(_block_bytes(data_bytes, width, self.layout, 0))
        )
        price_addresses(
            self.agu_free, self.ports, self.booked, self.counts, self.lane_operands,
            self.lane_addresses, routes, lengths, order_lane, order_access, order_offset,
            slots, begin, buffer, occupancy, self.recovery, self.resident, self.banks,
            self.lanes, self.reach, self.delay, self.wires, self.agu_cycles, record,
            miss_ready, self._heap, self._waits, self._latest, blocks, self.layout,
            *self.ranks(lanes, blocks),
        )  # fmt: skip
        for access in np.flatnonzero(miss_ready >= 0).tolist():
            lane, block = divmod(access, blocks)
            self._send_miss(
                step, group, lane, buffer, int(slots[lane]), "read",
                int(_block_bytes(data_bytes, width, self.layout, block)),
                int(miss_ready[access]), block, blocks,
            )  # fmt: skip
        return record[0].tolist()

    def results(self, step: int, group: int, ray_ids: Any, sent: int) -> None:
        """Lanes 0.. send a group's results at `sent`: their routes are booked now; each waits
        for the AFU (`take_results`) from the cycle it reaches it."""
        if not self.eager:
            self.compute.send_results(step, group, ray_ids, sent)
            return
        self.room_for_results(len(ray_ids))
        routes, lengths = self.result_routes
        first = self.pending_count
        self.pending_count, missing = route_results(
            self.booked, self.counts, self.lane_results, routes, lengths, ray_ids,
            len(ray_ids), step, group, sent, self.banks, self.delay, self.wires, self.pending,
            self.pending_count, self.resident,
        )  # fmt: skip
        if missing:
            self.write_misses_at(step, group, first, self.pending_count)

    def write_misses_at(self, step: int, group: int, first: int, stop: int) -> None:
        """Rows `first`..`stop` of `pending` (a group's results) hold misses: the AFU takes
        the results at each cycle a miss reaches it (a write miss goes to DRAM then)."""
        rows = self.pending[first:stop]
        for cycle in np.unique(rows[rows[:, 1] >= self.resident, 0]).tolist():
            self.afu.at(cycle, (step, group, -1, 2, 0), TAKE_RESULTS)

    def room_for_results(self, results: int) -> None:
        """Rows in `pending` for `results` more (the table doubled past what is needed)."""
        needed = self.pending_count + results
        if needed > len(self.pending):
            grown = np.empty((2 * needed, 5), dtype=np.int64)
            grown[: self.pending_count] = self.pending[: self.pending_count]
            self.pending = grown

    def ranks(self, elements: int, blocks: int) -> tuple[Any, Any]:
        """`same_cycle_rank` for a step of `elements` elements of `blocks` blocks each: one
        table per `blocks`, for the most elements seen (doubled as steps grow). A step of
        fewer elements uses its first entries: the order ranks all of an element's accesses
        before the next element's, which is checked when a table is built (else the step
        gets its own table)."""
        table = self._ranks.get(blocks)
        if table is not None and table[2] >= elements:
            return table[0], table[1]
        size = max(elements, 2 * table[2] if table is not None else 64)
        rank, entry_at = same_cycle_rank(size, blocks, self.lanes)
        if not np.all(np.diff((entry_at >> 1) // blocks) >= 0):
            return same_cycle_rank(elements, blocks, self.lanes)
        self._ranks[blocks] = (rank, entry_at, size)
        return rank, entry_at

    def _room_in_order(self, accesses: int) -> None:
        """`price_gathers_in_order`'s scratch for `accesses` gathered accesses and every
        pending result: heap entries for both, waits, `misses` rows and `_taking` entries."""
        self._room_for_misses()
        events = accesses + self.pending_count
        if len(self._heap) < events:
            self._heap = np.empty(2 * events, dtype=np.int64)
        if len(self._waits) < accesses:
            self._waits = np.empty(2 * accesses, dtype=np.int64)

    def _room_for_misses(self) -> None:
        """Rows in `misses` for every pending result (`write_results` may miss them all), and
        entries in its scratch `_taking`."""
        if len(self.misses) < self.pending_count:
            self.misses = np.empty((len(self.pending), 5), dtype=np.int64)
            self._taking = np.empty(len(self.pending), dtype=np.int64)

    def take_results(self, until: int) -> None:
        """The AFU takes the results that reached it by `until` (into its active buffer)."""
        if not self.pending_count:
            return
        self._room_for_misses()
        buffer = self.afu.active_buffer
        self.pending_count, missed = write_results(
            self.agu_free, self.ports, self.counts, self.pending, self.pending_count, until,
            buffer, self.ray_buffer.schedule.occupancy(self.result_bytes), self.recovery,
            self.resident,
            self.banks, self.lanes, self.reach, self.wires, self.agu_cycles, self.ray_engine,
            self.misses, self._taking,
        )  # fmt: skip
        self._send_write_misses(buffer, missed)

    def _send_write_misses(self, buffer: int, missed: int) -> None:
        """The first `missed` rows of `misses` (results to slots beyond the buffer) go on as
        the message path's writes."""
        for ready, slot, lane, step, group in self.misses[:missed].tolist():
            self._send_miss(step, group, lane, buffer, slot, "write", self.result_bytes, ready)

    def merge_counts(self) -> None:
        """Add the priced elements' counts to the AFU's, ray buffer's, interconnect's own."""
        self.take_results(NEVER)
        counts = self.counts.tolist()
        if counts[OVERFLOW]:
            raise ModelError(
                f"fast path: mux or bank bookings spanned more than {RING_SLOTS} or "
                f"{PORT_CALENDAR_CYCLES} cycles (raise components.interconnect.RING_SLOTS or "
                "components.ray_buffer.PORT_CALENDAR_CYCLES)"
            )
        blocks = {"afu": self.afu, "ray_buffer": self.ray_buffer, "interconnect": self.interconnect}
        for block, name, index in COUNT_NAMES:
            blocks[block].counts[name] += counts[index]
        self.interconnect.calendar.release()
        self.counts[:] = 0


__all__ = [
    "COUNT_NAMES",
    "FillCompletions",
    "GroupPricer",
    "book_bank",
    "price_addresses",
    "route_results",
    "wires_of",
    "write_results",
]
