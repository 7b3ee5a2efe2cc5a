"""List scheduling of a kernel's dataflow graph on one filter-engine lane's execution units.

Kernel control (issue 6) holds, for each kernel, its phases and a schedule on the filter
engine's units. This module derives that schedule instead of typing cycle counts in: given the
kernel's operations and dependences (``DagNode``s, one per op of one element, as recorded by
``workloads.op_counting``) and the units of :class:`ExecutionUnitsConfig`, it computes

- a **list schedule** of one SIMD group (all N lanes run the same micro-code in lock step, so a
  lane's schedule is the group's): priority = longest latency-weighted path to a sink, ties to
  the lower op id; every unit is pipelined and accepts one op per cycle;
- the **latency** of one group: the cycle at which its last result is ready, alone in the
  machine;
- the **initiation interval** (II) for back-to-back groups: the resource bound
  ``max over units of ceil(ops on that unit / units of that kind)``. Groups of a stream step are
  independent (no loop-carried dependence), so the recurrence bound is zero and a modulo
  schedule at this II always exists; :func:`list_schedule` builds one explicitly (the same list
  scheduler over a modulo reservation table) and reports its single-group latency too
  (``modulo_latency_cycles``, ≥ the list latency), so that ``G`` back-to-back groups of one
  phase take ``(G − 1) · II + modulo_latency_cycles`` cycles, or ``G · latency`` when running
  the list schedule group after group is shorter (always for one group):
  :meth:`PhaseSchedule.cycles` takes the better.

Phases are separated by a barrier: each phase is scheduled alone (dependences from earlier
phases are satisfied by the barrier) and a kernel's figures are the sums over its phases.

Address arithmetic (``integer_units``): every gather/scatter *access* (one field block of one
element, however many words) needs one integer multiply-add (``base + index × stride``) that
depends on the per-element index. With ``"ray_engine"`` (StreamRay) it runs on the lane's AGU
affine unit in the ray engine; with ``"filter_engine"`` (Table 7's baseline) it is an integer
multiply on a × unit followed by an integer add on a +/− unit, sharing their issue slots, and
the address then crosses the lane's interconnect port to the AGU, sharing it with data. The
difference in cycles therefore comes from the schedule, not from a constant. Broadcast and
sequential accesses use the AGU's sequential/broadcast modes (a pointer increment inside the
AFU) and add no op in either placement.
"""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

from components.choices import IntegerUnits
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.params import Config, param

INTEGER_UNIT_PLACEMENTS: tuple[str, ...] = ("ray_engine", "filter_engine")

#: When each phase runs: once per stream step, per input element, or per active element.
PHASE_APPLIES_TO: dict[str, str] = {
    "setup": "step",
    "test": "input",
    "partition": "input",
    "shade": "active",
}
PHASE_ORDER: tuple[str, ...] = ("setup", "test", "partition", "shade")

#: Which unit kind executes each op kind. Compares run on the comparators, which also do the
#: partition (paper, section 3: "comparators partition the input set"); memory ops occupy the
#: lane's single interconnect/register-file port; address ops are added by this module.
UNIT_OF_OP: dict[str, str] = {
    "add_sub": "add_sub",
    "mul": "mul",
    "reciprocal": "reciprocal",
    "sqrt": "sqrt",
    "compare": "comparator",
    "bitmask": "bitmask",
    "partition": "comparator",
    "load": "memory_port",
    "store": "memory_port",
    "scatter_gather": "memory_port",
    "address_mad": "agu",
    "address_mul": "mul",
    "address_add": "add_sub",
    "address_send": "memory_port",
}
UNIT_KINDS: tuple[str, ...] = (
    "add_sub",
    "mul",
    "reciprocal",
    "sqrt",
    "bitmask",
    "comparator",
    "memory_port",
    "agu",
)


@dataclass(frozen=True)
class ExecutionUnitsConfig(Config):
    """Execution units of one filter-accelerator lane and their latencies (all pipelined).

    Counts are units per lane; latencies are core clock cycles from issue to a usable result.
    Each field's metadata holds its unit and the one-line reason for its default. Unit mixes
    are sized against the op mixes `components.kernel_catalogue` measures.
    """

    add_sub_units: int = param(
        2, "units/lane", "adds are 12-30% of per-element ops in every kernel", min=1
    )
    mul_units: int = param(
        2, "units/lane", "muls are at least as frequent as adds in every kernel", min=1
    )
    reciprocal_units: int = param(1, "units/lane", "1/x is rare (at most ~13 per element)", min=1)
    sqrt_units: int = param(1, "units/lane", "sqrt is rare (shading normalisations only)", min=1)
    bitmask_units: int = param(
        2, "units/lane", "selects/masks are ~25-40% of traversal and intersection ops", min=1
    )
    comparator_units: int = param(
        2, "units/lane", "compares are ~20% of box-test ops and also do the partition", min=1
    )
    memory_ports: int = param(
        1, "ports/lane", "one transfer per lane per cycle over the 4xN mux (issue 6)", min=1
    )
    agu_units: int = param(
        1, "units/lane", "one AGU integer affine unit per lane, one address per cycle", min=1
    )
    add_sub_latency_cycles: int = param(
        2, "cycles", "32-bit FP add in 90 nm at 500 MHz: align+add+normalise, two stages", min=1
    )
    mul_latency_cycles: int = param(
        3, "cycles", "32-bit FP multiply: partial-product array + round, three stages", min=1
    )
    reciprocal_latency_cycles: int = param(
        6, "cycles", "table seed plus one Newton-Raphson step (two dependent multiply-adds)", min=1
    )
    sqrt_latency_cycles: int = param(
        8, "cycles", "table seed plus Newton-Raphson, one multiply longer than 1/x", min=1
    )
    bitmask_latency_cycles: int = param(1, "cycles", "logic ops and 2:1 selects: one stage", min=1)
    compare_latency_cycles: int = param(
        1, "cycles", "magnitude compare of two floats: one stage", min=1
    )
    partition_latency_cycles: int = param(
        2, "cycles", "mask check + pointer update, then the move to a register file", min=1
    )
    memory_latency_cycles: int = param(
        3, "cycles", "2-cycle ray-buffer bank access (Table 2) + 1-cycle mux transfer", min=1
    )
    agu_latency_cycles: int = param(
        1, "cycles", "integer affine base + index x stride in one AGU stage", min=1
    )
    address_transfer_latency_cycles: int = param(
        1, "cycles", "filter_engine placement: an address crosses the mux to the AGU", min=1
    )

    def units(self, unit_kind: str) -> int:
        """Number of units of ``unit_kind`` (see :data:`UNIT_KINDS`) in one lane."""
        name = "memory_ports" if unit_kind == "memory_port" else f"{unit_kind}_units"
        return int(getattr(self, name))

    def latency(self, op_kind: str) -> int:
        """Cycles from issue of an ``op_kind`` op to its result being usable."""
        table = {
            "add_sub": self.add_sub_latency_cycles,
            "mul": self.mul_latency_cycles,
            "reciprocal": self.reciprocal_latency_cycles,
            "sqrt": self.sqrt_latency_cycles,
            "compare": self.compare_latency_cycles,
            "bitmask": self.bitmask_latency_cycles,
            "partition": self.partition_latency_cycles,
            "load": self.memory_latency_cycles,
            "store": self.memory_latency_cycles,
            "scatter_gather": self.memory_latency_cycles,
            "address_mad": self.agu_latency_cycles,
            "address_mul": self.mul_latency_cycles,
            "address_add": self.add_sub_latency_cycles,
            "address_send": self.address_transfer_latency_cycles,
        }
        if op_kind not in table:
            raise ValueError(f"unknown op kind {op_kind!r}")
        return table[op_kind]


@dataclass(frozen=True)
class DagNode:
    """One operation of one element: its kind, the ops it depends on, and its phase.

    ``access`` groups the words of one gather/scatter of one field block (``-1`` otherwise);
    ``address_preds`` are the ops producing the per-element index that access is addressed by.
    """

    id: int
    kind: str
    preds: tuple[int, ...] = ()
    phase: str = "main"
    access: int = -1
    address_preds: tuple[int, ...] = ()


@dataclass(frozen=True)
class PhaseSchedule:
    """The schedule of one phase for one SIMD group (cycles are core clock cycles)."""

    phase: str
    issue_cycle: Mapping[int, int]
    latency_cycles: int
    initiation_interval: int
    modulo_issue_cycle: Mapping[int, int]
    modulo_latency_cycles: int
    ops_per_unit: Mapping[str, int]
    bottleneck_unit: str

    def cycles(self, groups: int) -> int:
        """Cycles for ``groups`` groups of this phase (0 for none).

        The better of the two schedules the micro-code store can hold: the modulo schedule,
        one group every II cycles (``(G − 1)·II + modulo latency``), or the list schedule run
        group after group (``G · latency``, which wins for a single group).
        """
        if groups < 0:
            raise ValueError("groups must be ≥ 0")
        if groups == 0:
            return 0
        pipelined = (groups - 1) * self.initiation_interval + self.modulo_latency_cycles
        return min(pipelined, groups * self.latency_cycles)


@dataclass(frozen=True)
class KernelSchedule:
    """A kernel's phases, scheduled one after another with a barrier between them."""

    phases: tuple[PhaseSchedule, ...]
    integer_units: str

    @property
    def latency_cycles(self) -> int:
        """Cycles for one group through every phase (sum of the phases' list latencies)."""
        return sum(p.latency_cycles for p in self.phases)

    @property
    def initiation_interval(self) -> int:
        """Steady-state cycles per group, summed over phases (each phase pipelined alone)."""
        return sum(p.initiation_interval for p in self.phases)

    def phase(self, name: str) -> PhaseSchedule:
        for p in self.phases:
            if p.phase == name:
                return p
        raise KeyError(name)

    def cycles(self, groups_per_phase: Mapping[str, int]) -> int:
        """Cycles of one stream step: each phase's groups back to back, then a barrier."""
        return sum(p.cycles(groups_per_phase.get(p.phase, 0)) for p in self.phases)


def _check_dag(nodes: Sequence[DagNode]) -> dict[int, DagNode]:
    by_id: dict[int, DagNode] = {}
    for n in nodes:
        if n.id in by_id:
            raise ValueError(f"duplicate op id {n.id}")
        if n.kind not in UNIT_OF_OP:
            raise ValueError(f"op {n.id}: unknown kind {n.kind!r}")
        by_id[n.id] = n
    return by_id


def _topological(by_id: Mapping[int, DagNode], preds: Mapping[int, tuple[int, ...]]) -> list[int]:
    indegree = {i: len(preds[i]) for i in by_id}
    succs: dict[int, list[int]] = defaultdict(list)
    for i in by_id:
        for p in preds[i]:
            succs[p].append(i)
    order = sorted(i for i, d in indegree.items() if d == 0)
    head = 0
    while head < len(order):
        i = order[head]
        head += 1
        for s in succs[i]:
            indegree[s] -= 1
            if indegree[s] == 0:
                order.append(s)
    if len(order) != len(by_id):
        raise ValueError("the dependence graph has a cycle")
    return order


def _cycle_driven(
    by_id: Mapping[int, DagNode],
    preds: Mapping[int, tuple[int, ...]],
    succs: Mapping[int, list[int]],
    latency: Mapping[int, int],
    unit: Mapping[int, str],
    height: Mapping[int, int],
    units: ExecutionUnitsConfig,
    initiation_interval: int | None,
) -> dict[int, int]:
    """Cycle-driven list scheduling; issue cycle per op.

    Each cycle, ready ops issue in priority order (greater height, then lower id) while their
    unit kind has a free slot: a slot *in this cycle* (``initiation_interval`` None: one group
    alone) or *in this cycle modulo the II* (a modulo reservation table: every group starts II
    cycles after the previous one, so its ops at cycle c share the units with the other groups'
    ops at c ± k·II). An op whose unit has no free slot waits for the next cycle; with II at
    the resource bound every unit has a free residue left, so every op is placed.
    """
    waiting = {i: len(preds[i]) for i in by_id}
    earliest = dict.fromkeys(by_id, 0)
    ready = [i for i in by_id if waiting[i] == 0]
    issue: dict[int, int] = {}
    table: dict[str, Counter[int]] = defaultdict(Counter)
    cycle = 0
    while ready:
        candidates = sorted(
            (i for i in ready if earliest[i] <= cycle), key=lambda i: (-height[i], i)
        )
        slot = cycle if initiation_interval is None else cycle % initiation_interval
        for i in candidates:
            if table[unit[i]][slot] < units.units(unit[i]):
                table[unit[i]][slot] += 1
                issue[i] = cycle
                ready.remove(i)
                for s in succs[i]:
                    earliest[s] = max(earliest[s], cycle + latency[i])
                    waiting[s] -= 1
                    if waiting[s] == 0:
                        ready.append(s)
        if ready:
            cycle = max(cycle + 1, min(earliest[i] for i in ready))
    return issue


def list_schedule(
    nodes: Sequence[DagNode], units: ExecutionUnitsConfig, phase: str | None = None
) -> PhaseSchedule:
    """List-schedule ``nodes`` as one phase (predecessors outside ``nodes`` are ignored).

    Each cycle, ready ops (all predecessors' results available) issue in priority order
    (longest latency-weighted path to a sink, then lower id) while their unit kind has a free
    issue slot. Returns issue cycles, latency, the resource-bound II and a modulo schedule at
    that II.
    """
    by_id = _check_dag(nodes)
    name = phase if phase is not None else (nodes[0].phase if nodes else "main")
    preds = {i: tuple(p for p in dict.fromkeys(n.preds) if p in by_id) for i, n in by_id.items()}
    latency = {i: units.latency(n.kind) for i, n in by_id.items()}
    unit = {i: UNIT_OF_OP[n.kind] for i, n in by_id.items()}
    order = _topological(by_id, preds)
    succs: dict[int, list[int]] = defaultdict(list)
    for i in order:
        for p in preds[i]:
            succs[p].append(i)
    height: dict[int, int] = {}
    for i in reversed(order):
        height[i] = latency[i] + max((height[s] for s in succs[i]), default=0)

    ops_per_unit = Counter(unit.values())
    for kind, count in ops_per_unit.items():
        if units.units(kind) < 1:  # pragma: no cover - the config forbids it
            raise ValueError(f"no {kind} unit for {count} ops")

    # -- list schedule, then a modulo schedule at the resource-bound II ----------------------
    issue = _cycle_driven(by_id, preds, succs, latency, unit, height, units, None)
    list_latency = max((issue[i] + latency[i] for i in issue), default=0)
    bound = {k: math.ceil(c / units.units(k)) for k, c in ops_per_unit.items()}
    ii = max(bound.values(), default=0)
    bottleneck = min((k for k in bound if bound[k] == ii), key=UNIT_KINDS.index, default="")
    modulo_issue = _cycle_driven(by_id, preds, succs, latency, unit, height, units, ii or None)
    modulo_latency = max((modulo_issue[i] + latency[i] for i in modulo_issue), default=0)
    return PhaseSchedule(
        phase=name,
        issue_cycle=issue,
        latency_cycles=list_latency,
        initiation_interval=ii,
        modulo_issue_cycle=modulo_issue,
        modulo_latency_cycles=modulo_latency,
        ops_per_unit=dict(ops_per_unit),
        bottleneck_unit=bottleneck,
    )


def add_address_arithmetic(
    nodes: Sequence[DagNode], integer_units: IntegerUnits | str
) -> list[DagNode]:
    """``nodes`` plus one address computation per gather/scatter access, on the placed units.

    ``"ray_engine"``: one ``address_mad`` on the lane's AGU; ``"filter_engine"``: an
    ``address_mul`` (× unit), an ``address_add`` (+/− unit) and an ``address_send`` (the address
    crossing the lane's mux port to the AGU, which it shares with data). Each word of the access
    then depends on the address; the address depends on the access's per-element index.
    """
    if integer_units not in INTEGER_UNIT_PLACEMENTS:
        raise BadInputError(
            "execution units", "integer_units", f"must be one of {INTEGER_UNIT_PLACEMENTS}"
        )
    _check_dag(nodes)
    next_id = max((n.id for n in nodes), default=-1) + 1
    address_of: dict[tuple[str, int], int] = {}
    extra: list[DagNode] = []
    result: list[DagNode] = []
    for n in nodes:
        if n.access < 0 or n.kind != "scatter_gather":
            result.append(n)
            continue
        key = (n.phase, n.access)
        if key not in address_of:
            if integer_units == "ray_engine":
                mad = DagNode(next_id, "address_mad", n.address_preds, n.phase)
                extra.append(mad)
                address_of[key] = next_id
                next_id += 1
            else:
                mul = DagNode(next_id, "address_mul", n.address_preds, n.phase)
                add = DagNode(next_id + 1, "address_add", (next_id,), n.phase)
                send = DagNode(next_id + 2, "address_send", (next_id + 1,), n.phase)
                extra.extend((mul, add, send))
                address_of[key] = next_id + 2
                next_id += 3
        result.append(replace(n, preds=(*n.preds, address_of[key])))
    return extra + result


def phase_order(nodes: Iterable[DagNode]) -> tuple[str, ...]:
    """Phase names in order of first appearance."""
    return tuple(dict.fromkeys(n.phase for n in nodes))


def schedule_kernel(
    nodes: Sequence[DagNode],
    units: ExecutionUnitsConfig | None = None,
    integer_units: IntegerUnits | str = "ray_engine",
    phases: Sequence[str] | None = None,
) -> KernelSchedule:
    """Schedule every phase of a kernel (with its address arithmetic placed) and collect them."""
    units = units if units is not None else ExecutionUnitsConfig()
    with_addresses = add_address_arithmetic(nodes, integer_units)
    names = tuple(phases) if phases is not None else phase_order(nodes)
    scheduled = tuple(
        list_schedule([n for n in with_addresses if n.phase == name], units, name) for name in names
    )
    return KernelSchedule(phases=scheduled, integer_units=str(integer_units))
