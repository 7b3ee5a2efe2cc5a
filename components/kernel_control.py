"""Kernel control: the micro-code store, phase dispatch to the filter engine, and barriers.

The **micro-code store** (`MicroCodeStore`) holds, for each kernel, its phases and each phase's
schedule on one lane's units, derived at construction by list scheduling the kernel's dataflow
graph (`components.kernel_schedule`, graphs from `components.kernel_catalogue`); no cycle count
is typed in. All N lanes run one micro-code in lock step, so a kernel whose elements take
different paths (outcomes) runs, per phase, the micro-code of its costliest path (largest II,
then latency): the lanes on a shorter path are predicated off. The partition phase's cycles
come from the mask (`components.filter_accelerator.partition_timing`).

**Dispatch** of one `KernelRequest` (one filter step):

1. ``request_decode_cycles`` to find the kernel's entry in the store (BUSY);
2. for each phase with work, in the kernel's order (``setup`` once per step as one group of all
   lanes; ``test`` and ``partition`` over the step's elements; ``shade`` over its active
   elements): ceil(elements / N) groups, each issued ``II`` cycles after the previous one
   started and complete ``latency`` cycles after it started (the modulo schedule's latency).
   A group of the operand phase does not start before its operands are at every lane holding
   an element (the stall is recorded with the cause the filter engine reports);
3. after the partition phase, the register-file spill pass, if any: the lanes' bank accesses
   (`filter_accelerator.book_spill_pass`); its no-contention cycles are PARTITION, its waits
   for busy ports BANK_CONFLICT;
4. a barrier after each phase: wait for the last group to complete (drain) and
   ``barrier_sync_cycles`` for the lanes' done flags (KERNEL_DEPENDENCY);
5. `KernelDone` when the last phase's barrier is passed; every request is answered once.
   With ``step_overlap = "independent"`` and a request whose successor takes none of its
   output (``feeds_next`` false, `feeds_next_step`), at the end of its last issue slot
   instead: its last phase drains under the next step (`step_end`).

`plan_request` builds the sequence of `GroupIssue`s a request needs. The `KernelControl` SimPy
process runs the plan against the `FilterEngine` (detailed); the fast path
(`components.fast_compute.FastCompute` and its compiled loop) runs the same plan, with the
barrier's cycles from `step_end` (`phase_barrier` but for the step overlap) and each group's
completion from `filter_accelerator.group_span`. Tests check the two against hand-worked cycles
and each other.
"""

from __future__ import annotations

import math
from collections.abc import Generator, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numba import njit
from simpy.events import Event

from components.filter_accelerator import (
    ADDRESS_KINDS,
    FilterAcceleratorConfig,
    FilterEngine,
    GroupCompleted,
    GroupIssue,
    GroupStarted,
    PartitionTiming,
    mask_runs,
    op_counts,
    ops_tuple,
    partition_dag,
    partition_timing,
    scheduled_rf_accesses,
    spill_cycles,
    spill_records_per_lane,
)
from components.kernel_schedule import (
    INTEGER_UNIT_PLACEMENTS,
    PHASE_APPLIES_TO,
    PHASE_ORDER,
    DagNode,
    ExecutionUnitsConfig,
    add_address_arithmetic,
    list_schedule,
)
from components.messages import KernelDone, KernelRequest, MaskedKernelRequest
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.params import Config, param
from streamray_des.kernel.trace import Cause
from workloads.ray_layout import KERNEL_RAY_ACCESS

PARTITION = "partition"


class KernelRequestError(ModelError):
    """A kernel request kernel control cannot run: unknown kernel, inconsistent counts or mask.

    A model error (stream control sent it), not bad user input; a workload reader validates
    user files before they reach the model.
    """


@dataclass(frozen=True)
class KernelControlConfig(Config):
    """Kernel control's sequencing overheads (cycles)."""

    request_decode_cycles: int = param(
        1,
        "cycles",
        "paper silent; one micro-code store read to find the kernel's entry point",
        min=0,
    )
    barrier_sync_cycles: int = param(
        1,
        "cycles",
        "paper silent; one register stage for the AND of the N lanes' done flags",
        min=0,
    )
    partition_schedule: Literal["phase", "fused"] = param(
        "phase",
        "mode",
        "issue 6: the partition is a phase after compute, on the critical path; 'fused' "
        "schedules it with the test phase (no barrier between them), as a modulo scheduler could",
    )
    step_overlap: Literal["none", "independent"] = param(
        "none",
        "mode",
        "the paper describes synchronisation only 'across these intra-kernel phase boundaries' "
        "and puts the partition 'in the critical path' ('each step requires that an input "
        "stream be partitioned'): 'none' drains every step before the next; 'independent' "
        "answers a step at its last issue slot, not waiting for its last phase's drain, when "
        "the step after it takes none of its output (`feeds_next_step`), a what-if",
    )


@dataclass(frozen=True)
class ComputeParams:
    """Everything the compute side's timing depends on, gathered from the architecture config.

    simd_width: lanes N (``core.simd_width``); integer_units: ``core.integer_units``;
    buffer_access_cycles, port_recovery_cycles: ``ray_buffer.buffer_access_cycles`` and
    ``ray_buffer.port_recovery_cycles`` (the spill pass's issue slots, `spill_cycles`).
    """

    simd_width: int = 12
    integer_units: str = "ray_engine"
    buffer_access_cycles: int = 2
    port_recovery_cycles: int = 0
    units: ExecutionUnitsConfig = field(default_factory=ExecutionUnitsConfig)
    accelerator: FilterAcceleratorConfig = field(default_factory=FilterAcceleratorConfig)
    control: KernelControlConfig = field(default_factory=KernelControlConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.simd_width, int) or self.simd_width < 1:
            raise BadInputError("compute", "simd_width", "must be an integer >= 1 lanes")
        if self.integer_units not in INTEGER_UNIT_PLACEMENTS:
            raise BadInputError(
                "compute", "integer_units", f"must be one of {', '.join(INTEGER_UNIT_PLACEMENTS)}"
            )
        if not isinstance(self.buffer_access_cycles, int) or self.buffer_access_cycles < 1:
            raise BadInputError("compute", "buffer_access_cycles", "must be an integer >= 1")
        if not isinstance(self.port_recovery_cycles, int) or self.port_recovery_cycles < 0:
            raise BadInputError("compute", "port_recovery_cycles", "must be an integer >= 0")

    @classmethod
    def from_arch(cls, arch: Any) -> ComputeParams:
        """From an `ArchConfig`: its core's lanes and integer-unit placement, the spill
        passes' bank access time (``ray_buffer.buffer_access_cycles``) and its
        ``execution_units``, ``filter_accelerator`` and ``kernel_control`` sections."""
        return cls(
            simd_width=arch.core.simd_width,
            integer_units=arch.core.integer_units,
            buffer_access_cycles=arch.ray_buffer.buffer_access_cycles,
            port_recovery_cycles=arch.ray_buffer.port_recovery_cycles,
            units=arch.execution_units,
            accelerator=arch.filter_accelerator,
            control=arch.kernel_control,
        )


# --------------------------------------------------------------------------- micro-code
@dataclass(frozen=True)
class PhaseMicroCode:
    """One phase of one kernel as the lanes run it (cycles per SIMD group, figures per element).

    For the partition phase the timing fields are unused (the mask decides them).
    """

    phase: str
    applies_to: str  # "step" | "input" | "active"
    outcome: str  # the path whose micro-code this is (the costliest)
    initiation_interval: int
    latency_cycles: int
    ops: tuple[tuple[str, int], ...]  # lane ops per element by kind (address ops included)
    rf_reads: int  # register-file words read per element
    rf_writes: int  # register-file words written per element
    gathers: bool  # the phase gathers per-element data
    address_offsets: tuple[int, ...] = ()  # filter_engine: cycles after start, per access
    address_ops: tuple[tuple[str, int], ...] = ()  # the address arithmetic among `ops`
    address_kinds: tuple[str, ...] = ()  # per address: "operand", "gather" or "scatter"
    prologue_ii: int = 0  # address-only prologue (operand phase, filter_engine)
    prologue_latency: int = 0
    prologue_offsets: tuple[int, ...] = ()


@dataclass(frozen=True)
class KernelMicroCode:
    """A kernel's phases in order; ``operand_phase`` is the one that waits for LaneOperands.

    The partition phase's timing is `partition_timing(runs, units, partition_nodes)`.
    """

    kernel: str
    phases: tuple[PhaseMicroCode, ...]
    operand_phase: str | None
    partition_nodes: tuple[DagNode, ...] = ()  # the kernel's own partition ops (move, store)
    fused_source: str | None = None  # the phase the partition can be fused with (test)
    fused_nodes: tuple[DagNode, ...] = ()  # that phase's and its partition's ops (placed)
    integer_units: str = "ray_engine"
    _partition: dict[tuple[int, ExecutionUnitsConfig, int], PartitionTiming] = field(
        default_factory=dict, compare=False, repr=False
    )
    _fused: dict[tuple[int, ExecutionUnitsConfig, int], PhaseMicroCode] = field(
        default_factory=dict, compare=False, repr=False
    )
    _last_partition: list[Any] = field(default_factory=list, compare=False, repr=False)

    def phase(self, name: str) -> PhaseMicroCode:
        for p in self.phases:
            if p.phase == name:
                return p
        raise KeyError(name)

    def partition(
        self, runs: int, units: ExecutionUnitsConfig, forwarding_slack_cycles: int = 1
    ) -> PartitionTiming:
        """The partition of a group whose mask has `runs` runs (memoised per kernel)."""
        last = self._last_partition
        if last and last[0] is units and last[1] == forwarding_slack_cycles:
            timing = last[2].get(runs)
            if timing is not None:
                return timing
        key = (runs, units, forwarding_slack_cycles)
        timing = self._partition.get(key)
        if timing is None:
            timing = partition_timing(runs, units, self.partition_nodes, forwarding_slack_cycles)
            self._partition[key] = timing
        # the units of the last call (usually every call's): found by identity, not hashed
        if not (last and last[0] is units and last[1] == forwarding_slack_cycles):
            last[:] = [units, forwarding_slack_cycles, {}]
        last[2][runs] = timing
        return timing

    def fused(
        self, runs: int, units: ExecutionUnitsConfig, forwarding_slack_cycles: int = 1
    ) -> PhaseMicroCode:
        """`fused_source`'s micro-code with the partition of a `runs`-run group scheduled in."""
        if self.fused_source is None:
            raise KernelRequestError(f"kernel {self.kernel} has no phase to fuse the partition")
        key = (runs, units, forwarding_slack_cycles)
        code = self._fused.get(key)
        if code is None:
            source = [n for n in self.fused_nodes if n.phase != PARTITION]
            base = [n for n in self.fused_nodes if n.phase == PARTITION]
            first = max(n.id for n in self.fused_nodes) + 1
            if not base:  # a hand graph without partition ops: the move follows the sinks
                used = {p for n in source for p in n.preds}
                sinks = sorted((n.id for n in source if n.id not in used), reverse=True)
                base = [DagNode(first, PARTITION, tuple(sinks), PARTITION)]
                first += 1
            nodes = source + partition_dag(runs, base, first)
            code = _phase_microcode(
                self.fused_source,
                "fused",
                nodes,
                nodes,
                units,
                self.integer_units,
                self.fused_source == self.operand_phase,
                forwarding_slack_cycles,
            )
            self._fused[key] = code
        return code


def _address_sends(nodes: Sequence[DagNode], modulo_issue: Mapping[int, int]) -> tuple[int, ...]:
    """Cycles after a group's start at which each address leaves the lane (its send issues)."""
    return tuple(
        modulo_issue[n.id] for n in sorted(nodes, key=lambda n: n.id) if n.kind == "address_send"
    )


def _address_kinds(nodes: Sequence[DagNode], operand_phase: bool) -> tuple[str, ...]:
    """What each address (in `_address_sends` order) is for: operand, gather or scatter.

    An address whose access has a data operand is a scatter's; the first gather address of the
    operand phase fetches the element's operand; other gathers' data lies within it.
    """
    sends = sorted((n for n in nodes if n.kind == "address_send"), key=lambda n: n.id)
    address_ids = {n.id for n in nodes if n.kind in ADDRESS_KINDS}
    scatters = {
        p
        for n in nodes
        if n.kind == "scatter_gather" and not _is_gather(n, address_ids)
        for p in n.preds
    }
    kinds: list[str] = []
    for send in sends:
        if send.id in scatters:
            kinds.append("scatter")
        elif operand_phase and "operand" not in kinds:
            kinds.append("operand")
        else:
            kinds.append("gather")
    return tuple(kinds)


def _is_gather(node: DagNode, address_ids: set[int]) -> bool:
    """A scatter_gather op with no data operand (only its address): it brings data in."""
    return node.kind == "scatter_gather" and all(p in address_ids for p in node.preds)


def _phase_microcode(
    phase: str,
    outcome: str,
    nodes: Sequence[DagNode],
    all_nodes: Sequence[DagNode],
    units: ExecutionUnitsConfig,
    integer_units: str,
    is_operand_phase: bool,
    forwarding_slack_cycles: int,
) -> PhaseMicroCode:
    schedule = list_schedule(nodes, units, phase)
    counts = op_counts(nodes)
    reads, writes = scheduled_rf_accesses(
        nodes, all_nodes, schedule.modulo_issue_cycle, units, forwarding_slack_cycles
    )
    address_ids = {n.id for n in nodes if n.kind in ADDRESS_KINDS or n.kind == "address_mad"}
    offsets: tuple[int, ...] = ()
    kinds: tuple[str, ...] = ()
    address_ops: dict[str, int] = {}
    prologue: tuple[int, int, tuple[int, ...]] = (0, 0, ())
    if integer_units == "filter_engine":
        offsets = _address_sends(nodes, schedule.modulo_issue_cycle)
        kinds = _address_kinds(nodes, is_operand_phase)
        address_ops = {k: v for k, v in counts.items() if k in ADDRESS_KINDS}
        if is_operand_phase and offsets:
            only = [n for n in nodes if n.kind in ADDRESS_KINDS]
            pro = list_schedule(only, units, phase)
            prologue = (
                pro.initiation_interval,
                pro.modulo_latency_cycles,
                _address_sends(only, pro.modulo_issue_cycle),
            )
    return PhaseMicroCode(
        phase=phase,
        applies_to=PHASE_APPLIES_TO[phase],
        outcome=outcome,
        initiation_interval=schedule.initiation_interval,
        latency_cycles=schedule.modulo_latency_cycles,
        ops=ops_tuple(counts),
        rf_reads=reads,
        rf_writes=writes,
        gathers=any(_is_gather(n, address_ids) for n in nodes),
        address_offsets=offsets,
        address_ops=ops_tuple(address_ops),
        address_kinds=kinds,
        prologue_ii=prologue[0],
        prologue_latency=prologue[1],
        prologue_offsets=prologue[2],
    )


def build_kernel_microcode(
    kernel: str,
    dags: Mapping[str, Sequence[DagNode]],
    units: ExecutionUnitsConfig,
    integer_units: str,
    forwarding_slack_cycles: int = 1,
) -> KernelMicroCode:
    """Micro-code of one kernel from its per-outcome dataflow graphs.

    Phases are those the graphs name, in `PHASE_ORDER`, with ``partition`` always present
    (its graph nodes are replaced by the comparators' partition graph). Per phase, the
    costliest outcome's schedule (largest II, then latency) is the micro-code.
    """
    if not dags:
        raise BadInputError("kernel control", kernel, "a kernel needs at least one outcome graph")
    placed = {o: add_address_arithmetic(nodes, integer_units) for o, nodes in dags.items()}
    names = {n.phase for nodes in placed.values() for n in nodes}
    unknown = names - set(PHASE_ORDER)
    if unknown:
        raise BadInputError(
            "kernel control", kernel, f"unknown phases {sorted(unknown)}; known {PHASE_ORDER}"
        )
    names.add(PARTITION)
    ordered = [p for p in PHASE_ORDER if p in names]
    operand_phase = next(
        (
            p
            for p in ordered
            if PHASE_APPLIES_TO[p] == "input"
            and p != PARTITION
            and any(
                n.kind == "scatter_gather" and n.phase == p and not n.preds
                for nodes in dags.values()
                for n in nodes
            )
        ),
        None,
    )
    partition_nodes = max(
        (tuple(n for n in nodes if n.phase == PARTITION) for nodes in dags.values()),
        key=len,
    )
    phases: list[PhaseMicroCode] = []
    fused_source: str | None = None
    fused_nodes: tuple[DagNode, ...] = ()
    for p in ordered:
        if p == PARTITION:
            phases.append(PhaseMicroCode(p, "input", "", 0, 0, (), 0, 0, False))
            continue
        candidates = [
            _phase_microcode(
                p,
                outcome,
                [n for n in nodes if n.phase == p],
                nodes,
                units,
                integer_units,
                p == operand_phase,
                forwarding_slack_cycles,
            )
            for outcome, nodes in sorted(placed.items())
            if any(n.phase == p for n in nodes)
        ]
        chosen = max(candidates, key=lambda m: (m.initiation_interval, m.latency_cycles, m.outcome))
        phases.append(chosen)
        if PHASE_APPLIES_TO[p] == "input" and PARTITION in ordered[ordered.index(p) + 1 :]:
            fused_source = p
            fused_nodes = tuple(n for n in placed[chosen.outcome] if n.phase in (p, PARTITION))
    return KernelMicroCode(
        kernel,
        tuple(phases),
        operand_phase,
        partition_nodes,
        fused_source,
        fused_nodes,
        integer_units,
    )


class MicroCodeStore:
    """Every kernel's micro-code, built once for one set of units and integer placement."""

    def __init__(
        self,
        kernels: Mapping[str, KernelMicroCode],
        units: ExecutionUnitsConfig,
        integer_units: str,
        forwarding_slack_cycles: int = 1,
    ) -> None:
        self.kernels = dict(kernels)
        self.units = units
        self.integer_units = integer_units
        self.forwarding_slack_cycles = forwarding_slack_cycles

    @classmethod
    def from_dags(
        cls,
        dags: Mapping[str, Mapping[str, Sequence[DagNode]]],
        units: ExecutionUnitsConfig,
        integer_units: str = "ray_engine",
        forwarding_slack_cycles: int = 1,
    ) -> MicroCodeStore:
        """From ``{kernel: {outcome: dag}}`` (hand-made graphs, or the catalogue's)."""
        slack = forwarding_slack_cycles
        return cls(
            {k: build_kernel_microcode(k, d, units, integer_units, slack) for k, d in dags.items()},
            units,
            integer_units,
            slack,
        )

    @classmethod
    def for_params(
        cls, params: ComputeParams, kernels: Iterable[str] | None = None
    ) -> MicroCodeStore:
        """The catalogue's micro-code for these compute parameters."""
        return cls.from_catalogue(
            params.units,
            params.integer_units,
            kernels,
            params.accelerator.forwarding_slack_cycles,
        )

    @classmethod
    def from_catalogue(
        cls,
        units: ExecutionUnitsConfig,
        integer_units: str = "ray_engine",
        kernels: Iterable[str] | None = None,
        forwarding_slack_cycles: int = 1,
    ) -> MicroCodeStore:
        """From `components.kernel_catalogue` (all kernels, or the named ones).

        Each kernel's micro-code is the masked union of all its paths (``union_dag``): a group
        whose lanes take different paths steps through each, the other lanes masked off.
        """
        from components import kernel_catalogue as catalogue

        names = list(kernels) if kernels is not None else list(catalogue.KERNELS)
        dags = {k: {"union": catalogue.union_dag(k)} for k in names}
        return cls.from_dags(dags, units, integer_units, forwarding_slack_cycles)

    def __getitem__(self, kernel: str) -> KernelMicroCode:
        try:
            return self.kernels[kernel]
        except KeyError:
            raise KernelRequestError(
                f"unknown kernel {kernel!r}; the micro-code store holds {', '.join(self.kernels)}"
            ) from None

    def __contains__(self, kernel: object) -> bool:
        return kernel in self.kernels


# --------------------------------------------------------------------------- the plan
@dataclass(frozen=True)
class PhasePlan:
    """The groups of one phase, then (partition only) the spill pass, then a barrier."""

    phase: str
    groups: tuple[GroupIssue, ...]
    spill: GroupIssue | None = None


def request_mask(request: KernelRequest) -> tuple[bool, ...]:
    """The step's per-element verdicts (validated); plain requests: first n_active active."""
    n, active = request.n_elements, request.n_active
    if not isinstance(n, int) or n < 0:
        raise KernelRequestError(f"{request}: n_elements must be >= 0")
    if not isinstance(active, int) or not 0 <= active <= n:
        raise KernelRequestError(f"{request}: n_active must be between 0 and n_elements={n}")
    mask = getattr(request, "active_mask", ())
    if isinstance(request, MaskedKernelRequest) and (mask or n == 0):
        if len(mask) != n:
            raise KernelRequestError(
                f"step {request.step}: active_mask has {len(mask)} verdicts for {n} elements"
            )
        verdicts = tuple(map(bool, mask))
        if verdicts.count(True) != active:
            raise KernelRequestError(
                f"step {request.step}: active_mask holds {sum(mask)} actives, n_active={active}"
            )
        return verdicts
    return (True,) * active + (False,) * (n - active)


def useful_lane_cycles(phases: Iterable[PhasePlan], n_elements: int) -> int:
    """Lane-cycles of a plan's busy groups that do real work on the step's `n_elements` rays:
    Σ lanes holding a ray × (initiation interval − partition slots), the stall-adjusted
    utilisation's numerator. A step-wide phase (``setup``) issues one group on all N lanes,
    but only min(n_elements, N) of them hold a ray: the paper counts a lane without a ray as
    underused, whatever it broadcasts."""
    total = 0
    busy = Cause.BUSY.value  # once: an enum member's value is a property
    for phase in phases:
        step_wide = PHASE_APPLIES_TO[phase.phase] == "step"
        for g in phase.groups:
            if g.work == busy:
                lanes = min(g.elements, n_elements) if step_wide else g.elements
                total += lanes * (g.initiation_interval - g.partition_slots)
    return total


def plan_request(
    request: KernelRequest,
    micro: KernelMicroCode,
    params: ComputeParams,
    phases: dict[Any, PhasePlan] | None = None,
) -> list[PhasePlan]:
    """The `GroupIssue`s one request needs, phase by phase (empty for a step of no elements).

    `phases`: a cache of this kernel's phase plans (one dict per micro-code and params),
    reused across requests: a phase is a function of its group count (the partition, of the
    mask), but for the step id its issues carry, which is then another request's."""
    mask = request_mask(request)
    n_lanes = params.simd_width
    n_elements, n_active = request.n_elements, request.n_active
    if n_elements == 0:
        return []
    fuse = params.control.partition_schedule == "fused" and micro.fused_source is not None
    slack = params.accelerator.forwarding_slack_cycles
    plans: list[PhasePlan] = []
    for code in micro.phases:
        if code.phase == PARTITION:
            if fuse:  # the partition ran inside the fused phase; only its spill remains
                last = plans[-1]
                plans[-1] = replace(last, spill=_spill_issue(request.step, mask, params))
            elif phases is None:
                plans.append(_partition_plan(request.step, mask, micro, params))
            else:
                plan = phases.get(mask)
                if plan is None:
                    plan = _partition_plan(request.step, mask, micro, params, phases)
                    phases[mask] = plan
                plans.append(plan)
            continue
        count = {"step": n_lanes, "input": n_elements, "active": n_active}[code.applies_to]
        if count == 0:
            continue
        key = (code.phase, count)
        if phases is not None and not fuse and key in phases:  # a fused phase: mask's too
            plans.append(phases[key])
            continue
        groups = 1 if code.applies_to == "step" else math.ceil(count / n_lanes)
        sizes = [n_lanes] if code.applies_to == "step" else _group_sizes(count, n_lanes)
        operand = code.phase == micro.operand_phase
        ahead = operand and bool(code.address_offsets)  # addresses one group ahead
        fused_here = fuse and code.phase == micro.fused_source
        issues: list[GroupIssue] = []
        if ahead:
            issues.append(
                GroupIssue(
                    step=request.step,
                    phase=code.phase,
                    group=-1,
                    elements=sizes[0],
                    initiation_interval=code.prologue_ii,
                    latency_cycles=code.prologue_latency,
                    ops=code.address_ops,
                    rf_reads=0,
                    rf_writes=0,
                    address_group=0,
                    address_elements=sizes[0],
                    address_offsets=code.prologue_offsets,
                    address_kinds=code.address_kinds,
                )
            )
        for g in range(groups):
            group_code, partition_slots = code, 0
            verdicts: tuple[bool, ...] = ()
            if fused_here:
                verdicts = mask[g * n_lanes : g * n_lanes + sizes[g]]
                group_code = micro.fused(mask_runs(verdicts), params.units, slack)
                partition_slots = max(0, group_code.initiation_interval - code.initiation_interval)
            target, target_elements = g, sizes[g]
            if ahead:
                target = g + 1 if g + 1 < groups else -1
                target_elements = sizes[g + 1] if g + 1 < groups else 0
            issues.append(
                GroupIssue(
                    step=request.step,
                    phase=code.phase,
                    group=g,
                    elements=sizes[g],
                    initiation_interval=group_code.initiation_interval,
                    latency_cycles=group_code.latency_cycles,
                    needs_operands=operand,
                    ops=group_code.ops,
                    rf_reads=group_code.rf_reads,
                    rf_writes=group_code.rf_writes,
                    address_group=target if group_code.address_offsets else -1,
                    address_elements=target_elements,
                    address_offsets=group_code.address_offsets,
                    address_kinds=group_code.address_kinds,
                    mask=verdicts,
                    partition_slots=partition_slots,
                )
            )
        plans.append(PhasePlan(code.phase, tuple(issues)))
        if phases is not None and not fuse:
            phases[key] = plans[-1]
    return plans


def _group_sizes(count: int, n_lanes: int) -> list[int]:
    full, rest = divmod(count, n_lanes)
    return [n_lanes] * full + ([rest] if rest else [])


def _partition_plan(
    step: int,
    mask: tuple[bool, ...],
    micro: KernelMicroCode,
    params: ComputeParams,
    groups: dict[Any, Any] | None = None,
) -> PhasePlan:
    """The partition phase of a step with verdicts `mask`. `groups`: a cache of group issues
    by (group, verdicts), shared by the steps whose masks have that group in common (an
    issue then carries another step's id, as `plan_request`'s cached phases do)."""
    n_lanes = params.simd_width
    slack = params.accelerator.forwarding_slack_cycles
    issues = []
    for g, first in enumerate(range(0, len(mask), n_lanes)):
        verdicts = mask[first : first + n_lanes]
        key = (PARTITION, g, verdicts)
        issue = groups.get(key) if groups is not None else None
        if issue is None:
            timing = micro.partition(mask_runs(verdicts), params.units, slack)
            issue = GroupIssue(
                step=step,
                phase=PARTITION,
                group=g,
                elements=len(verdicts),
                initiation_interval=timing.initiation_interval,
                latency_cycles=timing.latency_cycles,
                work=Cause.PARTITION.value,
                ops=timing.ops,
                rf_reads=timing.rf_reads,  # the move's record traffic is counted by the lane
                rf_writes=timing.rf_writes,
                mask=verdicts,
            )
            if groups is not None:
                groups[key] = issue
        issues.append(issue)
    return PhasePlan(PARTITION, tuple(issues), _spill_issue(step, mask, params))


#: The group index of a partition's spill pass (`_spill_issue`).
SPILL_GROUP = -2


@njit(cache=True, inline="always")
def phase_barrier(
    phase_end: int, issued_until: int, spill_cycles: int, sync_cycles: int
) -> tuple[int, int]:
    """The barrier after each phase of a kernel request, the one definition of its cycles.

    The next phase issues once this phase's last group has completed (`phase_end`, the latest
    issue + `group_span`), its spill pass has run (`spill_cycles`: from `phase_end` to the end
    of its last bank access, `filter_accelerator.book_spill_pass`; 0 when no lane overflows)
    and the lanes' done flags have synchronised (`sync_cycles`, ``barrier_sync_cycles``).
    Returns (the next phase's first issue cycle, the cycles kernel control waits in
    ``kernel_dependency`` after its last issue slot at `issued_until`; the spill pass is
    partition work). Both fidelities take the next phase's issue cycle from here, through
    `step_end`: `FastCompute`, the compiled kernel loop, and detailed kernel control
    (`KernelControl._barrier`, whose completion events must come by then).
    """
    return phase_end + spill_cycles + sync_cycles, phase_end - issued_until + sync_cycles


@njit(cache=True, inline="always")
def step_end(
    phase_end: int, issued_until: int, spill_cycles: int, sync_cycles: int, overlap: bool
) -> tuple[int, int]:
    """The barrier after a phase of a request, with step overlap: the one rule for when the
    next step may issue (and `KernelDone` leave).

    `overlap` is true only for a request's last phase when `step_overlaps` holds (the
    ``independent`` option, and the step after this one takes none of its output): the next
    step may then issue at `issued_until`, the end of this phase's last issue slot, with no
    wait, while this phase's groups drain under it (each later barrier waits only for its own
    step's groups). A last phase with a spill pass keeps its barrier: the spill reads what
    the partition moved. Otherwise it is `phase_barrier`. Returns (the next issue cycle, the
    cycles kernel control waits in ``kernel_dependency``), both in core cycles.
    """
    if overlap and spill_cycles == 0:
        return issued_until, 0
    return phase_barrier(phase_end, issued_until, spill_cycles, sync_cycles)


def step_overlaps(control: KernelControlConfig, feeds_next: bool) -> bool:
    """Whether a request's last phase may overlap the next step (`step_end`'s `overlap`):
    ``step_overlap = "independent"`` and the next step takes none of this one's output."""
    return control.step_overlap == "independent" and not feeds_next


def feeds_next_step(
    kernel: Any, kernel_names: Sequence[str], generation: Any, ray_offsets: Any, ray_ids: Any
) -> Any:
    """(steps,) bool: whether each step of a stream feeds the step after it, i.e. the next
    step takes this step's output (the last step of a stream: true, no overlap across the
    stream boundary). `kernel`: each step's kernel, an index into `kernel_names`;
    `generation`, `ray_offsets` (steps + 1) and `ray_ids`: the recorded stream's columns.

    A step's output is what its last phases write, from the kernels' phase structure: every
    kernel partitions all its input (``partition`` applies to each input element) into an
    active and an inactive sub-stream, storing their id lists and moving the records; a
    triangle test also scatters the hit fields (`workloads.ray_layout.KERNEL_RAY_ACCESS`'s
    writes) and a shading kernel's ``shade`` phase writes the spawned ray into the other
    generation's buffer. So step B takes step A's output when
    - every ray of B went through A (B's stream is one of A's two sub-streams, or part of it),
    - or they share a ray and A writes a field B's kernel reads,
    - or they share a ray of another generation (A's spawned ray).
    """
    ids = np.asarray(ray_ids, dtype=np.int64)
    offsets = np.asarray(ray_offsets, dtype=np.int64)
    count = len(offsets) - 1
    feeds = np.ones(max(count, 0), dtype=bool)
    if count < 2:
        return feeds
    sizes = np.diff(offsets)
    step_of = np.repeat(np.arange(count, dtype=np.int64), sizes)
    # each element: is its ray also in the step before (the previous occurrence of its id, in
    # an order by id, then step: elements are in step order; 16-bit ids sort by radix)
    small = len(ids) > 0 and ids.min() >= 0 and ids.max() < 1 << 16
    order = np.argsort(ids.astype(np.uint16) if small else ids, kind="stable")
    in_previous = np.zeros(len(ids), dtype=bool)
    by_id = ids[order]
    same = by_id[1:] == by_id[:-1]
    follows = step_of[order][1:] == step_of[order][:-1] + 1
    in_previous[order[1:]] = same & follows
    total = np.concatenate(([0], np.cumsum(in_previous, dtype=np.int64)))
    shared = (total[offsets[1:]] - total[offsets[:-1]])[1:]  # rays of step i + 1 in step i
    takes_all = shared == sizes[1:]
    reads_written = np.array(
        [[bool(set(KERNEL_RAY_ACCESS[a][1]) & set(KERNEL_RAY_ACCESS[b][0])) for b in kernel_names]
         for a in kernel_names],
        dtype=bool,
    )  # fmt: skip
    codes = np.asarray(kernel, dtype=np.int64)
    writes = reads_written[codes[:-1], codes[1:]]
    gens = np.asarray(generation)
    spawned = gens[1:] != gens[:-1]
    feeds[:-1] = takes_all | ((shared > 0) & (writes | spawned))
    return feeds


_step_end = python_of(step_end)


def _spill_issue(step: int, mask: tuple[bool, ...], params: ComputeParams) -> GroupIssue | None:
    """The register-file spill pass after a step's partition, if any lane overflows."""
    records = spill_records_per_lane(mask, params.simd_width, params.accelerator)
    cycles = spill_cycles(
        records, params.accelerator, params.buffer_access_cycles, params.port_recovery_cycles
    )
    if not cycles:
        return None
    return GroupIssue(
        step=step,
        phase="spill",
        group=SPILL_GROUP,
        elements=0,
        initiation_interval=cycles,
        latency_cycles=cycles,
        work=Cause.PARTITION.value,
        spill=tuple(records),
    )


# --------------------------------------------------------------------------- the block
#: Kernel control's counters: {name: (unit, description)}, for the detailed block and the
#: fast path's rows (`streamray_des.machine.counter_docs`).
COUNT_DOCS: dict[str, tuple[str, str]] = {
    "requests": ("requests", "kernel requests completed"),
    "groups_issued": ("groups", "SIMD groups issued"),
    "microcode_reads": ("words", "horizontal micro-code words read (one per issue cycle)"),
    "operand_stall_cycles": ("cycles", "cycles groups waited for their operands"),
}


class KernelControl(Block):
    """Runs kernel requests one at a time on the filter engine, phase by phase with barriers.

    Ports: ``request`` (KernelRequest in), ``done`` (KernelDone out) to stream control;
    ``issue`` (GroupIssue out), ``started`` and ``completed`` (in) to the `FilterEngine`.
    The micro-code store is built at construction from the catalogue unless one is given.
    """

    def __init__(
        self,
        parent: Block | Simulation,
        name: str,
        params: ComputeParams,
        microcode: MicroCodeStore | None = None,
    ) -> None:
        super().__init__(parent, name)
        self.config = params.control
        self.params = params
        if microcode is None:
            microcode = MicroCodeStore.for_params(params)
        if (
            microcode.units != params.units
            or microcode.integer_units != params.integer_units
            or microcode.forwarding_slack_cycles != params.accelerator.forwarding_slack_cycles
        ):
            raise BadInputError(
                "kernel control",
                "microcode",
                "was built for other units, integer placement or forwarding slack",
            )
        self.microcode = microcode
        self.request = self.in_port("request", KernelRequest)
        self.done = self.out_port("done", KernelDone)
        self.issue = self.out_port("issue", GroupIssue)
        self.started = self.in_port("started", GroupStarted)
        self.completed = self.in_port("completed", GroupCompleted)
        self.pending = self.tracker("kernel_requests")
        counter = self.stats.counter
        self.requests = counter("requests", *COUNT_DOCS["requests"])
        self.groups_issued = counter("groups_issued", *COUNT_DOCS["groups_issued"])
        self.microcode_words = counter("microcode_reads", *COUNT_DOCS["microcode_reads"])
        self.stall_by_operands = counter(
            "operand_stall_cycles", *COUNT_DOCS["operand_stall_cycles"]
        )
        #: step -> completions still to come of a step that overlapped the next (`step_end`)
        self._owed: dict[int, int] = {}
        self.process(self._run(), "run")

    def _issue(self, issue: GroupIssue) -> Generator[Event, Any, int]:
        """Issue one group: wait for it to start (operands), then for its issue slots.
        Returns the cycle it completes (as the filter engine reports it: `group_span` after
        it starts, a spill pass when its bank accesses end)."""
        issued = self.now
        self.timeline.close()
        yield self.issue.send(issue)
        started: GroupStarted = yield self.started.recv()
        completes = started.completes
        if started.stall_cycles:
            self.timeline.record(issued, self.now, Cause(started.stall_cause))
            self.stall_by_operands.value += started.stall_cycles
        self.timeline.enter(Cause(issue.work))
        self.groups_issued.value += 1
        self.microcode_words.value += issue.initiation_interval
        if issue.partition_slots:
            yield self.env.timeout(issue.initiation_interval - issue.partition_slots)
            self.timeline.enter(Cause.PARTITION)
            yield self.env.timeout(issue.partition_slots)
        else:
            yield self.env.timeout(issue.initiation_interval)
        return completes

    def _completions(
        self, outstanding: int, step: int, cause: Cause = Cause.KERNEL_DEPENDENCY
    ) -> Generator[Event, Any, None]:
        """Wait for `outstanding` of `step`'s groups to complete (in `cause`). Completions of an
        earlier step that overlapped this one (`step_end`) are taken as they come and not
        waited for."""
        self.timeline.enter(cause)
        owed = self._owed
        while outstanding:
            done: GroupCompleted = yield self.completed.recv()
            left = owed.get(done.step) if done.step != step else None
            if left is None:
                outstanding -= 1
            elif left > 1:
                owed[done.step] = left - 1
            else:
                del owed[done.step]

    def _barrier(
        self, phase: PhasePlan, phase_end: int, last: GroupIssue | None, overlap: bool = False
    ) -> Generator[Event, Any, None]:
        """The barrier after `phase` (its groups issued, the last completing at `phase_end`):
        its cycles are `step_end`'s (`phase_barrier`'s unless `overlap`); the groups'
        completions, the spill pass and the lanes' sync are the events that realise them. A
        barrier the next step may overlap waits for nothing: its completions are owed.

        The spill pass (if any) starts at `phase_end` and ends when the filter engine's lanes
        have made their bank accesses (`filter_accelerator.book_spill_pass`, on the ray
        buffer's ports): its issue slots are partition work, the cycles it then waits for
        busy ports ``bank_conflict``; its cycles are what `step_end` takes as the spill's."""
        spill = phase.spill
        issued_until = self.now
        sync = self.config.barrier_sync_cycles
        step = phase.groups[0].step if phase.groups else -1
        next_issue, _wait = _step_end(phase_end, issued_until, 0, sync, overlap)
        if spill is None and overlap and next_issue == issued_until:
            self._owed[step] = len(phase.groups)  # the next step issues while these drain
            return
        yield from self._completions(len(phase.groups), step)
        if spill is not None:
            if self.now != phase_end:
                raise ModelError(
                    f"kernel control: step {spill.step}'s spill pass would start at "
                    f"{self.now}, not at its partition's end {phase_end}"
                )
            ends = yield from self._issue(replace(spill, last=True) if spill is last else spill)
            waits = Cause.BANK_CONFLICT if ends > self.now else Cause.KERNEL_DEPENDENCY
            yield from self._completions(1, spill.step, waits)
            self.timeline.enter(Cause.KERNEL_DEPENDENCY)  # the lanes' sync
            spill_cycles = self.now - phase_end
            next_issue, _wait = _step_end(phase_end, issued_until, spill_cycles, sync, overlap)
        if next_issue < self.now:
            raise ModelError(
                f"kernel control: step {phase.groups[0].step if phase.groups else '?'}'s "
                f"barrier ended at {self.now}, after step_end's {next_issue}"
            )
        if next_issue > self.now:
            yield self.env.timeout(next_issue - self.now)

    def _run(self) -> Generator[Event, Any, None]:
        while True:
            self.timeline.enter(Cause.IDLE)
            request: KernelRequest = yield self.request.recv()
            self.pending.register(request, tag=request.step)
            self.timeline.enter(Cause.BUSY)
            micro = self.microcode[request.kernel]
            plans = plan_request(request, micro, self.params)
            if self.config.request_decode_cycles:
                yield self.env.timeout(self.config.request_decode_cycles)
            last = _last_issue(plans)
            overlap = step_overlaps(self.config, getattr(request, "feeds_next", True))
            for index, phase in enumerate(plans):
                phase_end = self.now
                for issue in phase.groups:
                    ends = yield from self._issue(
                        replace(issue, last=True) if issue is last else issue
                    )
                    phase_end = max(phase_end, ends)
                final = overlap and index == len(plans) - 1
                yield from self._barrier(phase, phase_end, last, final)
            self.pending.answer(request.step)
            self.requests.value += 1
            yield self.done.send(KernelDone(request.step, request.n_active))


def _last_issue(plans: Sequence[PhasePlan]) -> GroupIssue | None:
    """The request's final group (the last phase's spill pass, else its last group)."""
    if not plans:
        return None
    final = plans[-1]
    return final.spill if final.spill is not None else final.groups[-1]


def build_compute_side(
    sim: Simulation,
    params: ComputeParams,
    microcode: MicroCodeStore | None = None,
) -> tuple[KernelControl, FilterEngine]:
    """Kernel control and the filter engine, wired together (latency 0, side by side)."""
    control = KernelControl(sim, "kernel_control", params, microcode)
    engine = FilterEngine(
        sim,
        "filter_engine",
        params.accelerator,
        simd_width=params.simd_width,
        units=params.units,
        buffer_access_cycles=params.buffer_access_cycles,
        port_recovery_cycles=params.port_recovery_cycles,
    )
    sim.connect(control.issue, engine.issue, latency_cycles=0)
    sim.connect(engine.started, control.started, latency_cycles=0)
    # Room for every group's completion: a phase never has more groups in flight than this.
    sim.connect(engine.completed, control.completed, latency_cycles=0, capacity=1 << 16)
    return control, engine
