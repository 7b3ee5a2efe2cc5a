"""Kernel control and the filter engine on the fast path: `FastCompute`, a
`streamray_des.kernel.fast_engine.FastEngine` logic at one event per SIMD group, the fast host
of `components.kernel_control`'s plans and rules (`plan_request`, `step_end`,
`filter_accelerator.group_span`), beside the detailed SimPy `KernelControl` and
`FilterEngine`.

A request's plan is compiled once per process (`_PlanCache`, shared by every run, core and
stream of a compute configuration) and run by the compiled group loop
(`components.kernel_loop.run_groups`), which hands back the parts only this host can do:
lane-sent addresses (`GroupPricer.addresses`), results on the message path, and a phase's
spill pass on the lanes' bank ports (`SpillPorts`). Operands arrive as records from the
memory side's pricer (`eager_operands`) or as message-path operands (`operand`). Cycles are
core cycles throughout.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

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
    plan_request,
    step_overlaps,
)
from components.kernel_loop import (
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
from components.messages import (
    AddressToAfu,
    KernelDone,
    KernelRequest,
    LaneResult,
    MaskedKernelRequest,
    TimedLaneOperand,
)
from streamray_des.kernel.clock import NEVER
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.trace import Cause

#: Plans kernel control keeps (by kernel and verdicts) before it starts afresh: a conf 64x64
#: stream has ~5,000 distinct masks, so at 4,096 the cache cleared inside a stream and rebuilt
#: its common plans.
PLAN_CACHE_SIZE = 16384

#: Steps whose gathers' slots and operand records kernel control holds before it forgets
#: those before the last (a run reads only its current step's).
STEPS_HELD = 16

_group_span = python_of(group_span)

BUSY = Cause.BUSY.value
#: An operand record's cause code, by the cause's name (`CAUSE_NAMES`).
CAUSE_CODES = {name: code for code, name in enumerate(CAUSE_NAMES)}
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

    __slots__ = ("entries", "issues", "loop", "phases", "source", "spills")

    def __init__(self, phases: list[Any], cache: _PlanCache) -> None:
        self.source = phases  # `plan_request`'s phases, as planned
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
        #: `components.kernel_loop`'s arrays, with the groups its records cover and the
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

    @staticmethod
    def _key(request: MaskedKernelRequest) -> tuple[Any, ...]:
        """What a request's plan depends on: its kernel and verdicts."""
        return (
            request.kernel,
            request.n_elements,
            request.n_active,
            getattr(request, "active_mask", ()),
        )

    def phases(self, request: MaskedKernelRequest) -> list[Any]:
        """`plan_request`'s phases for `request`, uncompiled: the plan a run compiled if this
        cache holds it, else planned now (and not kept)."""
        plan = self.plans.get(self._key(request))
        if plan is not None:
            return plan.source
        phases = self.phase_plans.setdefault(request.kernel, {})
        return plan_request(request, self.microcode[request.kernel], self.params, phases)

    def plan(self, request: MaskedKernelRequest) -> _CompiledPlan:
        """`plan_request`'s phases for `request`, compiled, memoised by (kernel, verdicts): a
        plan does not depend on the step but for the step id it stamps, and kernel control
        takes the step from the request."""
        key = self._key(request)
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
#: Plan caches kept (the least recently used is dropped beyond this many configurations): a
#: whole conf 64x64 stream at N = 16 leaves ~5,000 plans holding ~60 MB, so a full cache may
#: hold ~200 MB.
PLAN_CACHES_KEPT = 2


def plan_cache_for(params: ComputeParams, microcode: MicroCodeStore) -> _PlanCache:
    """The shared `_PlanCache` of `params` and `microcode` (the most recently used last)."""
    key = (params, id(microcode))
    cache = _PLAN_CACHES.pop(key, None)
    if cache is None or cache.microcode is not microcode:
        while len(_PLAN_CACHES) >= PLAN_CACHES_KEPT:
            del _PLAN_CACHES[next(iter(_PLAN_CACHES))]
        cache = _PlanCache(params, microcode)
    _PLAN_CACHES[key] = cache
    return cache


def request_phases(params: ComputeParams, microcode: MicroCodeStore, request: Any) -> list[Any]:
    """`plan_request`'s phases for `request` on `params`: from the process's plan cache of
    `params` when there is one (the plans a run just compiled, not planned twice), else
    planned now. Creates no cache and reorders none (`plan_cache_for` does)."""
    cache = _PLAN_CACHES.get((params, id(microcode)))
    if cache is not None and cache.microcode is microcode:
        return cache.phases(request)
    return plan_request(request, microcode[request.kernel], params)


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
        #: the compiled loop's (`components.kernel_loop`): where its request stands and
        #: the cycles it added per cause code (folded into `by_cause` by `settle`)
        self.loop_state = np.zeros(N_STATE, dtype=np.int64)
        self.loop_state[K_SYNC] = params.control.barrier_sync_cycles
        self.loop_state[K_LANES] = lanes
        #: cause names by the loop's codes (code 0: the accelerator's own operand wait)
        wait_cause = params.accelerator.operand_wait_cause
        self.loop_cause_names = [wait_cause, *CAUSE_NAMES[1:], KERNEL_DEPENDENCY, ""]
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
        feeds_next = getattr(request, "feeds_next", True)
        self.loop_state[K_OVERLAP] = step_overlaps(self.params.control, feeds_next)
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
