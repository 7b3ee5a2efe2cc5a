"""Kernel control's group loop on the fast path, compiled: one call runs a kernel request's
phases (`components.fast_compute.FastCompute`'s rules) until the request ends, waits for a
group's operands, or needs its host for what only the host can do, booking each group's results
on the memory side's arrays as it goes (`components.fast_pricing.route_results`).

Every request runs here. The loop returns to its host (`FastCompute`), which does the part and
calls it again where it stopped, for:
- ``ADDRESSES``: a group whose lanes send addresses (``filter_engine`` placement), after its
  operands: the host prices them (`GroupPricer.addresses`) and records their operands;
- ``RESULTS``: a masked group's results when the memory side does not price them here
  (`GroupPricer.eager` false): the host sends them on the message path, with the group's ray
  ids in ``scratch[:elements]`` and its end in ``state[K_RESULT_END]``;
- ``SPILL``: a phase's spill pass, at the phase's end: the host books it on the lanes' bank
  ports (`FastCompute._spill_pass`) once every access booked before it is on them, and puts
  its cycles in ``state[K_SPILL_CYCLES]``; the loop then closes the phase with them.

A plan is two arrays (`plan_arrays`): one row per group issue, in phase order, and one row per
phase. The step's operand records are rows [operands arrived, latest arrival (cycle), lowest
lane arriving then, cause code] (`components.interconnect.CAUSE_NAMES`; code 0: no wait
named, the accelerator's ``operand_wait_cause``). Cycles are core cycles throughout.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from components.fast_pricing import route_results
from components.kernel_control import step_end

# `entries[k]`: one group issue of the plan, phases in order (E_ADDRESS: the group whose
# operands its lanes' addresses fetch, -1 if none).
E_GROUP, E_ELEMENTS, E_NEEDS, E_II, E_SPAN, E_MASK, E_ADDRESS = range(7)
N_ENTRY = 7
# `phases[p]`: its first entry, the entry after its last, 1 if it ends in a spill pass.
P_START, P_STOP, P_SPILL = range(3)

# `state`: where the request stands (kept between calls while it waits), the machine's
# constants, then the cycles added per cause code since `FastCompute.settle` last folded them
# into its `by_cause` (from K_CAUSES), then the log of cause codes seen for the first time
# (from K_FIRSTS).
(
    K_PHASE,  # the phase it is in
    K_ENTRY,  # the entry it is at (index into `entries`)
    K_T,  # the cycle the next group may issue at
    K_PHASE_END,  # the latest end of the phase's groups so far (-1: none yet)
    K_STEP,  # the request's step (stamped on its results)
    K_WAIT_GROUP,  # the group it waits for, and its elements (WAITING)
    K_WAIT_ELEMENTS,
    K_SEEN,  # bit mask of the cause codes seen so far (a FastCompute's lifetime)
    K_SYNC,  # the barrier's sync cycles
    K_LANES,  # SIMD width
    K_BANKS,  # ray-buffer banks
    K_DELAY,  # the interconnect's hop delay (cycles)
    K_RESIDENT,  # ray slots held in the buffer (a result to a slot beyond is a miss)
    K_OVERLAP,  # 1: the request's last phase may overlap the next step (`step_end`)
    K_EAGER,  # 1: the loop routes results itself (the memory side prices eagerly)
    K_PART,  # how far entry K_ENTRY got before the loop returned to its host (PART_*)
    K_RESULT_END,  # RESULTS: the cycle the group's results are sent
    K_SPILL_CYCLES,  # SPILL: the pass's cycles (the host's answer)
) = range(18)
# cause codes: the operand causes 0..3 (records' codes), the phases' barriers, and the
# operand stall counter (a count, not a cause)
CAUSE_DEPENDENCY = 4
CAUSE_STALL = 5
N_CAUSES = 6
K_CAUSES = 18
K_FIRSTS = K_CAUSES + N_CAUSES
N_STATE = K_FIRSTS + N_CAUSES

# what the loop returns: the request done, waiting for operands, or a part for its host
DONE, WAITING, ADDRESSES, RESULTS, SPILL = range(5)
# `state[K_PART]`: entry K_ENTRY not begun; its operands taken and addresses sent; its results
# sent too; the phase's groups all issued and its spill pass booked
PART_FRESH, PART_ADDRESSED, PART_SENT, PART_SPILLED = range(4)


def plan_arrays(phases: list[tuple[list[tuple[Any, ...]], Any]]) -> tuple[Any, Any]:
    """`entries` and `phases` of a plan's (group entries, spill pass) pairs."""
    rows: list[list[int]] = []
    spans: list[list[int]] = []
    for groups, spill in phases:
        start = len(rows)
        for group, elements, needs, ii, span, address_group, _n, _offsets, issue in groups:
            mask = int(bool(issue.mask))
            rows.append([group, elements, int(bool(needs)), ii, span, mask, address_group])
        spans.append([start, len(rows), int(spill is not None)])
    entries = np.array(rows, dtype=np.int64).reshape(len(rows), N_ENTRY)
    return entries, np.array(spans, dtype=np.int64).reshape(len(spans), 3)


@njit(cache=True, inline="always")
def _add_cause(state: Any, n_firsts: int, code: int, cycles: int) -> int:
    """Add `cycles` to cause `code`; log the code the first time it is seen. Returns the new
    length of the log."""
    state[K_CAUSES + code] += cycles
    bit = 1 << code
    if not state[K_SEEN] & bit:
        state[K_SEEN] |= bit
        state[K_FIRSTS + n_firsts] = code
        n_firsts += 1
    return n_firsts


@njit(cache=True, inline="always")
def _hold(state: Any, phase: int, k: int, t: int, phase_end: int, part: int) -> None:
    """Keep where the request stands in `state` (its phase, entry, next issue cycle, the
    phase's latest end so far, and how far entry `k` got), for the next call."""
    state[K_PHASE], state[K_ENTRY], state[K_T] = phase, k, t
    state[K_PHASE_END], state[K_PART] = phase_end, part


@njit(cache=True)
def run_groups(
    entries: Any,
    phases: Any,
    state: Any,
    start: int,
    now: int,
    records: Any,
    scratch: Any,
    slots: Any,
    has_slots: bool,
    booked: Any,
    counts: Any,
    lane_results: Any,
    routes: Any,
    lengths: Any,
    wires: Any,
    pending: Any,
    pending_count: int,
    misses: Any,
) -> tuple[int, int, int, int, int]:
    """Run the request of `state` from cycle `now` (`FastCompute._advance`'s loop); if
    `start` >= 0, a new request of step `start` whose first group may issue at `now`.

    A group needing operands issues once `records` holds all of them, at their latest arrival
    (the stall is its record's cause's); its ray ids are then those of its slots, and its
    results (a masked group) are routed at its end into `pending` from row `pending_count`
    (with ``state[K_EAGER]``; else the host sends them: RESULTS). A result group whose
    results hold misses is logged in `misses` as (group, first row, row after its last).
    ``scratch[:lanes]`` holds a group's ray ids; ``scratch[lanes + g]`` the elements whose ray
    ids group g's operands brought. A phase closes by `step_end`, with its spill pass's cycles
    (the host's, SPILL).

    Returns (DONE, WAITING, or a part for the host: ADDRESSES, RESULTS, SPILL; the cycle
    reached, the new pending row count, misses logged, cause codes logged). WAITING leaves
    the group waited for in `state`; a part leaves where to go on (K_PART), and the host
    calls again with the cycle returned.
    """
    lanes = state[K_LANES]
    ids, recorded = scratch[:lanes], scratch[lanes:]
    if start >= 0:
        state[K_PHASE] = state[K_ENTRY] = 0
        state[K_T], state[K_PHASE_END], state[K_STEP] = now, -1, start
        state[K_PART] = PART_FRESH
        recorded[:] = 0
    phase, k, t = state[K_PHASE], state[K_ENTRY], state[K_T]
    phase_end, part = state[K_PHASE_END], state[K_PART]
    step, sync = state[K_STEP], state[K_SYNC]
    banks, delay, resident = state[K_BANKS], state[K_DELAY], state[K_RESIDENT]
    eager = state[K_EAGER] != 0
    n_misses = n_firsts = 0
    n_slots = slots.shape[0]
    while True:
        if t > now:
            now = t
        if phase >= phases.shape[0]:
            _hold(state, phase, k, t, phase_end, PART_FRESH)
            return DONE, now, pending_count, n_misses, n_firsts
        if k < phases[phase, P_START]:
            k = phases[phase, P_START]
        stop = phases[phase, P_STOP]
        while k < stop and part != PART_SPILLED:
            group, elements = entries[k, E_GROUP], entries[k, E_ELEMENTS]
            if part == PART_FRESH:
                if t > now:
                    now = t
                if entries[k, E_NEEDS]:
                    if (
                        group >= records.shape[0]
                        or records[group, 0] == 0
                        or records[group, 0] < elements
                    ):
                        _hold(state, phase, k, t, phase_end, PART_FRESH)
                        state[K_WAIT_GROUP], state[K_WAIT_ELEMENTS] = group, elements
                        return WAITING, now, pending_count, n_misses, n_firsts
                    if records[group, 1] > now:
                        now = records[group, 1]
                    code = records[group, 3]
                    records[group, 0], records[group, 1] = 0, -1
                    records[group, 2], records[group, 3] = 0, 0
                    stall = now - t
                    if stall:
                        n_firsts = _add_cause(state, n_firsts, code, stall)
                        state[K_CAUSES + CAUSE_STALL] += stall
                    recorded[group] = elements
                if entries[k, E_ADDRESS] >= 0:
                    _hold(state, phase, k, t, phase_end, PART_ADDRESSED)
                    return ADDRESSES, now, pending_count, n_misses, n_firsts
            end = now + entries[k, E_SPAN]
            if part != PART_SENT:
                if end > phase_end:
                    phase_end = end
                if entries[k, E_MASK]:
                    known = recorded[group]
                    recorded[group] = 0
                    begin = group * lanes
                    if known >= elements and has_slots and begin + elements <= n_slots:
                        for lane in range(elements):
                            ids[lane] = slots[begin + lane]
                    else:
                        for lane in range(elements):
                            ids[lane] = begin + lane
                        if has_slots:
                            for lane in range(min(known, n_slots - begin)):
                                ids[lane] = slots[begin + lane]
                    if not eager:
                        _hold(state, phase, k, t, phase_end, PART_SENT)
                        state[K_RESULT_END] = end
                        return RESULTS, now, pending_count, n_misses, n_firsts
                    first = pending_count
                    pending_count, missing = route_results(
                        booked, counts, lane_results, routes, lengths, ids, elements, step,
                        group, end, banks, delay, wires, pending, pending_count, resident,
                    )  # fmt: skip
                    if missing:
                        misses[n_misses, 0] = group
                        misses[n_misses, 1] = first
                        misses[n_misses, 2] = pending_count
                        n_misses += 1
            part = PART_FRESH
            t = now + entries[k, E_II]
            k += 1
        spill = 0
        if phases[phase, P_SPILL]:
            if part != PART_SPILLED:
                _hold(state, phase, k, t, phase_end, PART_SPILLED)
                return SPILL, now, pending_count, n_misses, n_firsts
            spill = state[K_SPILL_CYCLES]
        part = PART_FRESH
        final = state[K_OVERLAP] != 0 and phase == phases.shape[0] - 1
        t, wait = step_end(phase_end, t, spill, sync, final)
        if wait:
            n_firsts = _add_cause(state, n_firsts, CAUSE_DEPENDENCY, wait)
        phase_end = -1
        state[K_PHASE_END] = -1
        phase += 1


__all__ = [
    "ADDRESSES",
    "CAUSE_DEPENDENCY",
    "CAUSE_STALL",
    "DONE",
    "K_BANKS",
    "K_CAUSES",
    "K_DELAY",
    "K_EAGER",
    "K_ENTRY",
    "K_FIRSTS",
    "K_LANES",
    "K_OVERLAP",
    "K_RESIDENT",
    "K_RESULT_END",
    "K_SPILL_CYCLES",
    "K_SYNC",
    "K_WAIT_ELEMENTS",
    "K_WAIT_GROUP",
    "N_CAUSES",
    "N_STATE",
    "RESULTS",
    "SPILL",
    "WAITING",
    "plan_arrays",
    "run_groups",
]
