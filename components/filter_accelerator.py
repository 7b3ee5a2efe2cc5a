"""The filter engine: N accelerator lanes in lock step, with comparators that partition.

Each lane (`FilterLane`, a child block ``filter_engine.lane<i>`` with its own timeline) has the
execution units of `components.kernel_schedule.ExecutionUnitsConfig` (+/−, ×, 1/x, √x, bit
masking, comparators) and two register files (active and inactive) of
`FilterAcceleratorConfig.register_file_kb` each. `FilterEngine` receives one `GroupIssue`
(a horizontal micro-code sequence for one SIMD group) at a time from kernel control, holds it
until every lane with an element has its operand, runs it on the lanes in lock step, and
reports `GroupStarted` and `GroupCompleted` back.

Timing rules shared with the transaction-level path (`components.kernel_control`):

- **Partition cost follows the mask.** A group's partition is a small dataflow graph scheduled
  on the comparators by the same list scheduler as the kernels: per element a mask check
  (``compare``), then one pointer update (``compare``) per *run of equal mask bits* across the
  group's lanes (the active and inactive set pointers are shared by the lanes; a run of equal
  verdicts advances one pointer in one update, every change of verdict needs another), chained
  because each update starts from the pointer the previous one left, then the move of the
  element into the active or inactive register file (``partition``). A coherent group (all
  active or all inactive) has one run; an alternating one has as many runs as lanes — the
  paper's "little coherence ... causes repeated updates of the active and inactive set
  pointers" (section 4.3). See `mask_runs`, `partition_dag`, `partition_timing`.
- **Register-file spill.** Element ``e`` of a step lives on lane ``e mod N``. After the
  partition, a lane's active elements sit in its active register file and its inactive ones in
  the inactive file, ``record_bytes`` each. Records beyond a file's capacity spill to the lane's
  own ray-buffer bank (lane ``i``: bank ``i`` of the active buffer): each spilled record is
  written out and read back (two passes through the single-ported bank port),
  ``ceil(record_bytes / bank_port_bytes)`` accesses per pass, each booked on the port with the
  bank-port rule (`components.ray_buffer.book_bank_port`, the buffer access time, on the ray
  buffer's own calendar, so a scatter still draining delays it and later accesses wait for
  it). Lanes spill in parallel (each to its own bank); the lock-step pass ends when the last
  lane's last access does. The rule is `book_spill_pass`, called by this engine and by the fast
  path's `FastCompute` (through `SpillPorts`); `spill_cycles` is its no-contention case (the
  spill issue's slots). See `spill_records_per_lane`.
- **Operands.** Element ``e`` of the step's operand phase (its first per-input phase that
  gathers) is group ``e // N``, lane ``e mod N``. A group cannot issue before the `LaneOperand`
  of every lane holding an element has arrived; the lock-step engine stalls until then. The
  stall's cause is the operand's ``cause`` attribute when the memory side sends one (a
  `Cause` value: bank_conflict, interconnect_conflict, dram_wait), else
  `FilterAcceleratorConfig.operand_wait_cause`. Lanes whose operand port is not connected do
  not wait (operands modelled as present, as in the fast path without arrivals).
- **Addresses** (``integer_units = "filter_engine"``): the lanes compute the addresses on their
  own units (the scheduled ``address_mul``/``address_add`` ops) and send one `AddressToAfu` per
  element per access when it is ready (modulo issue of its ``address_add`` + the add latency
  after the group starts). In the operand phase the addresses of group ``g + 1`` are computed
  during group ``g`` (software-pipelined one group ahead: an address needs only the element's
  index, and group ``g + 1`` cannot issue before the data they fetch is back), with a prologue
  group computing group 0's; in other phases a group's addresses are its own. Sending never
  stalls the lanes (each lane's output queue decouples it; back-pressure delays only the
  messages).

Counters per lane (for the energy model): ops by kind (``ops_<kind>``), register-file word
reads and writes, active/inactive moves, spilled records and their bank accesses, addresses and
results sent.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, Literal

import numpy as np
import simpy
from numba import njit
from simpy.events import Event

from components.kernel_schedule import DagNode, ExecutionUnitsConfig, list_schedule
from components.messages import AddressToAfu, LaneOperand, LaneResult
from components.ray_buffer import (
    PORT_CALENDAR_CYCLES,
    BankSchedule,
    RayBufferConfig,
    book_bank_port,
)
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.link import Message, message
from streamray_des.kernel.model_errors import ModelError
from streamray_des.kernel.params import Config, param
from streamray_des.kernel.trace import Cause

#: Op kinds a lane counts (one counter each, ``ops_<kind>``): the kernel DAGs' kinds plus the
#: address arithmetic of the filter-engine placement.
LANE_OP_KINDS: tuple[str, ...] = (
    "add_sub",
    "mul",
    "reciprocal",
    "sqrt",
    "bitmask",
    "compare",
    "partition",
    "load",
    "store",
    "scatter_gather",
    "address_mul",
    "address_add",
    "address_send",
)

_OPERAND_CAUSES = ("bank_conflict", "interconnect_conflict", "dram_wait", "hop_latency")
#: The address-arithmetic op kinds of the filter-engine placement.
ADDRESS_KINDS: tuple[str, ...] = ("address_mul", "address_add", "address_send")


@dataclass(frozen=True)
class FilterAcceleratorConfig(Config):
    """One filter-accelerator lane's storage and partition parameters (units: see each)."""

    register_file_kb: int = param(
        8,
        "KB per register file (two per lane)",
        "Table 2 sweeps 2, 4, 8 KB; 8 KB holds 256 records, so a 64x64 step on 12 lanes "
        "(342 per lane) spills only when one side of the partition exceeds 256",
        min=1,
        max=64,
    )
    record_bytes: int = param(
        32,
        "bytes per element",
        "paper silent; the box test's working set (origin, 1/d, t_min, t_max: 8 words), as "
        "LaneOperand's default size",
        min=4,
    )
    bank_port_bytes: int = param(
        32,
        "bytes per bank access",
        "RayBufferConfig.bank_width_bytes: one record slice per access of the lane's own bank port",
        min=1,
    )
    forwarding_slack_cycles: int = param(
        1,
        "cycles",
        "Figure 3: results pass unit to unit through pipeline registers; a value consumed more "
        "than this after it is ready (or in another phase) goes through the register file",
        min=0,
    )
    operand_wait_cause: Literal[
        "bank_conflict", "interconnect_conflict", "dram_wait", "hop_latency"
    ] = param(
        "hop_latency",
        "cause",
        "an operand late without waiting at a bank, a mux slot or the DRAM is late for its "
        "path's latency, mux hops included (no contention); used when the operand message "
        "carries no cause",
    )

    @property
    def register_file_bytes(self) -> int:
        """Bytes per register file."""
        return self.register_file_kb * 1024

    @property
    def records_per_register_file(self) -> int:
        """Whole element records one register file holds."""
        return self.register_file_bytes // self.record_bytes

    @property
    def record_words(self) -> int:
        """32-bit words per record (register-file accesses per record moved)."""
        return math.ceil(self.record_bytes / 4)


# --------------------------------------------------------------------------- pure rules
def ops_tuple(ops: Mapping[str, int]) -> tuple[tuple[str, int], ...]:
    """Ops per element as a sorted tuple of (kind, count), zero counts dropped."""
    return tuple(sorted((k, v) for k, v in ops.items() if v))


def mask_runs(mask: Sequence[bool]) -> int:
    """Maximal runs of equal verdicts across a group's lanes (0 for an empty group).

    ``mask_runs([True, True, False, True]) == 3``.
    """
    if not mask:
        return 0
    return 1 + sum(map(operator.ne, mask[:-1], mask[1:]))


def partition_dag(
    runs: int, base: Sequence[DagNode] = (), first_id: int | None = None
) -> list[DagNode]:
    """The partition of one group as a dataflow graph for the comparators.

    Each ``partition`` op of ``base`` (the kernel's own partition-phase ops: the move, and the
    store of the partitioned id list) is preceded by a mask check (compare) and ``runs``
    chained pointer updates (compare); the check depends on the move's first operand (the
    filter's mask, as `workloads.op_counting` records it). ``base`` defaults to a lone move.
    New ops are numbered from `first_id` (default: after ``base``'s ids).
    """
    if runs < 1:
        raise ValueError("a partitioned group has at least one run")
    nodes = list(base) or [DagNode(0, "partition", (), "partition")]
    next_id = max(n.id for n in nodes) + 1 if first_id is None else first_id
    out: list[DagNode] = []
    for n in nodes:
        if n.kind == "partition":
            # The mask check reads the move's first operand, the filter's mask.
            out.append(DagNode(next_id, "compare", n.preds[:1], "partition"))
            for _ in range(runs):  # pointer updates, one per run of equal verdicts
                out.append(DagNode(next_id + 1, "compare", (next_id,), "partition"))
                next_id += 1
            n = replace(n, preds=(*n.preds, next_id))
            next_id += 1
        out.append(n)
    return out


def scheduled_rf_accesses(
    phase_nodes: Sequence[DagNode],
    all_nodes: Sequence[DagNode],
    issue: Mapping[int, int],
    units: ExecutionUnitsConfig,
    forwarding_slack_cycles: int,
) -> tuple[int, int]:
    """Register-file (reads, writes) in words per element for one scheduled phase.

    A value passes from unit to unit through the pipeline registers and the lane's muxes when
    its consumer (in the same phase) issues at most `forwarding_slack_cycles` after it is
    ready; otherwise it is written to the register file and read back. Values crossing a phase
    barrier, or from outside the graph (ray data, scene constants), are register-file reads;
    results with no consumer (the mask, the outputs) are written. AGU ops (``address_mad``)
    run in the ray engine and touch neither. `issue` is the phase's modulo schedule.
    """
    in_phase = {n.id: n for n in phase_nodes}
    consumers: dict[int, list[DagNode]] = {}
    kinds = {n.id: n.kind for n in all_nodes}
    for n in all_nodes:
        for p in dict.fromkeys(n.preds):
            consumers.setdefault(p, []).append(n)

    def forwarded(producer: DagNode, consumer: DagNode) -> bool:
        if producer.id not in in_phase or consumer.id not in in_phase:
            return False
        ready = issue[producer.id] + units.latency(producer.kind)
        return issue[consumer.id] - ready <= forwarding_slack_cycles

    reads = writes = 0
    for n in phase_nodes:
        if n.kind == "address_mad":
            continue
        for p in dict.fromkeys(n.preds):
            if kinds.get(p) == "address_mad":
                continue  # the address was formed in the AGU
            if p in in_phase and forwarded(in_phase[p], n):
                continue
            reads += 1
        data_preds = [p for p in n.preds if kinds.get(p) not in (*ADDRESS_KINDS, "address_mad")]
        produces = n.kind not in ("store", "address_send") and not (
            n.kind == "scatter_gather" and data_preds
        )
        if produces:
            users = [c for c in consumers.get(n.id, []) if c.kind != "address_mad"]
            if not users or not all(forwarded(n, c) for c in users):
                writes += 1
    return reads, writes


def op_counts(nodes: Sequence[DagNode]) -> dict[str, int]:
    """Ops per element by kind that run on the lane (AGU ``address_mad`` ops run in the AFU)."""
    counts: dict[str, int] = {}
    for n in nodes:
        if n.kind != "address_mad":
            counts[n.kind] = counts.get(n.kind, 0) + 1
    return counts


@dataclass(frozen=True)
class PartitionTiming:
    """One group's partition: issue interval and latency (cycles), and per-element figures."""

    initiation_interval: int
    latency_cycles: int
    ops: tuple[tuple[str, int], ...]
    rf_reads: int
    rf_writes: int


@lru_cache(maxsize=4096)
def partition_timing(
    runs: int,
    units: ExecutionUnitsConfig,
    base: tuple[DagNode, ...] = (),
    forwarding_slack_cycles: int = 1,
) -> PartitionTiming:
    """List-schedule `partition_dag(runs, base)` on the lane's units (cached)."""
    nodes = partition_dag(runs, base)
    schedule = list_schedule(nodes, units, "partition")
    reads, writes = scheduled_rf_accesses(
        nodes, nodes, schedule.modulo_issue_cycle, units, forwarding_slack_cycles
    )
    return PartitionTiming(
        initiation_interval=schedule.initiation_interval,
        latency_cycles=schedule.modulo_latency_cycles,
        ops=ops_tuple(op_counts(nodes)),
        rf_reads=reads,
        rf_writes=writes,
    )


def lane_counts(mask: Sequence[bool], simd_width: int) -> tuple[list[int], list[int]]:
    """(active, inactive) elements per lane when element ``e`` lives on lane ``e mod N``."""
    verdicts = tuple(map(bool, mask))
    active = [verdicts[lane::simd_width].count(True) for lane in range(simd_width)]
    inactive = [len(verdicts[lane::simd_width]) - a for lane, a in enumerate(active)]
    return active, inactive


def spill_records_per_lane(
    mask: Sequence[bool], simd_width: int, config: FilterAcceleratorConfig
) -> list[int]:
    """Records each lane spills: what exceeds its active and inactive register files."""
    capacity = config.records_per_register_file
    if -(-len(mask) // simd_width) <= capacity:  # no lane holds more records than that
        return [0] * simd_width
    active, inactive = lane_counts(mask, simd_width)
    return [
        max(0, a - capacity) + max(0, i - capacity) for a, i in zip(active, inactive, strict=True)
    ]


def spill_accesses_per_pass(config: FilterAcceleratorConfig) -> int:
    """Bank accesses per spilled record and pass (out, or back): one per ``bank_port_bytes``
    chunk of the record."""
    return math.ceil(config.record_bytes / config.bank_port_bytes)


def spill_accesses_per_record(config: FilterAcceleratorConfig) -> int:
    """Bank accesses per spilled record: out and back, each ceil(record/port) accesses."""
    return 2 * spill_accesses_per_pass(config)


@njit(cache=True)
def book_spill_pass(
    ports: Any,
    buffer: int,
    records: Any,
    accesses_per_pass: int,
    start: int,
    occupancy: int,
    recovery: int,
) -> tuple[int, bool]:
    """The register-file spill pass's timing, the one definition both fidelities call: lane
    ``i`` (``records[i]`` records spilled) books its own bank ``i`` of `buffer` (the active
    buffer) with the bank-port rule (`components.ray_buffer.book_bank_port`, on the ray
    buffer's own calendar `ports`), one access per ``bank_port_bytes`` chunk (holding the port
    `occupancy` cycles, then `recovery`): the write pass (every record out), then the read
    pass (every record back), each access ready when the lane's previous one ends and the
    first at `start`. Accesses booked before on the port (a scatter still draining) go first;
    the pass books all its accesses at `start`, so later ones wait for it or use its gaps.
    Returns (the cycle the last lane's last access ends, which ends the lock-step pass, or
    `start` if nothing spills; whether a booking aliased the calendar)."""
    end = start
    aliased = False
    for lane in range(records.shape[0]):
        ready = start
        for _access in range(2 * records[lane] * accesses_per_pass):
            begin, wrapped = book_bank_port(ports, buffer, lane, ready, occupancy, recovery)
            aliased = aliased or wrapped
            ready = begin + occupancy
        if ready > end:
            end = ready
    return end, aliased


class SpillPorts:
    """The lanes' own bank ports as the spill pass books them (`book_spill_pass`): on a ray
    buffer's port calendar (a `components.ray_buffer.BankSchedule`, shared with every other
    access of the banks) in the buffer `active_buffer()` names. Lane ``i`` sits beside bank
    ``i`` (`components.ray_buffer.home_lane_of_bank`) and books its port directly, no link.
    Both fidelities' compute sides hold one: the detailed `FilterEngine` (on the `RayBuffer`
    block's schedule, given by the system builder) and the fast path's `FastCompute` (on the
    fast ray buffer's, from its pricer). Without a ray buffer, `private` gives one of its own
    (no other traffic: the no-contention case)."""

    __slots__ = ("access_cycles", "active_buffer", "recovery", "schedule")

    def __init__(self, schedule: Any, active_buffer: Callable[[], int]) -> None:
        self.schedule = schedule
        self.active_buffer = active_buffer
        self.access_cycles = schedule.config.buffer_access_cycles
        self.recovery = schedule.config.port_recovery_cycles

    @classmethod
    def private(cls, lanes: int, access_cycles: int, recovery: int = 0) -> SpillPorts:
        """Ports of a buffer of its own, `lanes` banks, buffer 0 active."""
        config = RayBufferConfig(
            simd_width=lanes,
            banks=lanes,
            buffer_access_cycles=access_cycles,
            port_recovery_cycles=recovery,
        )
        return cls(BankSchedule(config), lambda: 0)

    def book(self, records: Any, accesses_per_pass: int, start: int) -> int:
        """Book a spill pass of `records` (per lane, an int64 array) starting at `start`:
        the cycle it ends (`book_spill_pass`)."""
        end, aliased = book_spill_pass(
            self.schedule.ports,
            self.active_buffer(),
            records,
            accesses_per_pass,
            start,
            self.access_cycles,
            self.recovery,
        )
        if aliased:
            raise ModelError(
                f"spill pass at {start}: a bank booked {PORT_CALENDAR_CYCLES} or more cycles "
                "apart (raise components.ray_buffer.PORT_CALENDAR_CYCLES)"
            )
        return int(end)


def spill_cycles(
    records_per_lane: Sequence[int],
    config: FilterAcceleratorConfig,
    buffer_access_cycles: int,
    port_recovery_cycles: int = 0,
) -> int:
    """Cycles of a spill pass on ports no other access uses: `book_spill_pass` from cycle 0
    on empty ports (the no-contention case of the one rule; the spill issue's slots)."""
    records = np.asarray(records_per_lane, dtype=np.int64)
    if not records.any():
        return 0
    per_pass = spill_accesses_per_pass(config)
    held = 2 * int(records.max()) * per_pass * (buffer_access_cycles + port_recovery_cycles)
    ports = np.zeros((1, len(records), 1 << max(1, held.bit_length())), dtype=np.int64)
    end, _aliased = book_spill_pass(
        ports, 0, records, per_pass, 0, buffer_access_cycles, port_recovery_cycles
    )
    return int(end)


@njit(cache=True, inline="always")
def group_span(latency_cycles: int, initiation_interval: int) -> int:
    """Cycles from a SIMD group's issue to its last result written (its completion): its
    pipeline latency, and never less than the issue slots it holds the lanes for. The one
    definition for both fidelities (the filter engine's completion, the fast path's plans)."""
    return max(latency_cycles, initiation_interval)


_group_span = python_of(group_span)


# --------------------------------------------------------------------------- messages
@message
class GroupIssue(Message):
    """Kernel control → filter engine: run one SIMD group of one phase (a micro-code sequence).

    ``elements`` lanes (0 .. elements−1) hold an element; the others idle through the group's
    ``initiation_interval`` issue slots. Per-element figures describe the micro-code executed.
    ``group == -1`` is an address prologue (computes group 0's addresses only).
    """

    step: int
    phase: str
    group: int
    elements: int
    initiation_interval: int
    latency_cycles: int
    work: str = "busy"  # Cause value the lanes record for their slots ("busy" or "partition")
    needs_operands: bool = False  # wait for the lanes' LaneOperands of (step, group)
    ops: tuple[tuple[str, int], ...] = ()  # ops per element by kind
    rf_reads: int = 0  # register-file words read per element
    rf_writes: int = 0  # register-file words written per element
    address_group: int = -1  # group whose addresses this one computes (-1: none)
    address_elements: int = 0  # lanes holding an element in address_group
    address_offsets: tuple[int, ...] = ()  # cycles after start each address is ready
    address_kinds: tuple[str, ...] = ()  # AddressToAfu.kind of each address
    mask: tuple[bool, ...] = ()  # partition groups: each lane's verdict
    spill: tuple[int, ...] = ()  # spill pass: records per lane (nothing else runs)
    partition_slots: int = 0  # fused partition: the last issue slots that are partition work
    last: bool = False  # the request's last group: the lanes idle once it completes


@message
class GroupStarted(Message):
    """Filter engine → kernel control: the group began issuing after ``stall_cycles``; it
    completes at ``completes`` (its `group_span` after it starts, or for a spill pass the end
    of its lanes' bank accesses, `book_spill_pass`)."""

    step: int
    group: int
    stall_cycles: int
    stall_cause: str
    completes: int = -1


@message
class GroupCompleted(Message):
    """Filter engine → kernel control: the group's last result is written (barrier input)."""

    step: int
    group: int


# --------------------------------------------------------------------------- blocks
#: A lane's counters beyond its ``ops_<kind>``: {name: (unit, description)}, for the detailed
#: lane and the fast path's rows (`streamray_des.machine.counter_docs`).
LANE_COUNT_DOCS: dict[str, tuple[str, str]] = {
    "rf_reads": ("words", "register-file words read"),
    "rf_writes": ("words", "register-file words written"),
    "moves_active": ("elements", "elements moved to the active register file"),
    "moves_inactive": ("elements", "elements moved to the inactive register file"),
    "spill_records": ("records", "records spilled to the bank and read back"),
    "spill_bank_accesses": ("accesses", "bank-port accesses made by register-file spills"),
    "addresses_sent": ("addresses", "addresses sent to the AFU (filter_engine placement)"),
    "results_sent": ("messages", "partition verdicts sent towards the scatter"),
    "operands_received": ("messages", "operands received from the interconnect"),
}


class FilterLane(Block):
    """One accelerator lane: its operand input, result and address outputs, and counters."""

    def __init__(self, parent: FilterEngine, name: str, index: int) -> None:
        super().__init__(parent, name)
        self.index = index
        self.operand = self.in_port("operand", LaneOperand)
        self.result = self.out_port("result", LaneResult)
        self.address = self.out_port("address", AddressToAfu)
        self.ops = {
            kind: self.stats.counter(f"ops_{kind}", "ops", f"{kind} operations executed")
            for kind in LANE_OP_KINDS
        }
        counter = self.stats.counter
        self.rf_reads = counter("rf_reads", *LANE_COUNT_DOCS["rf_reads"])
        self.rf_writes = counter("rf_writes", *LANE_COUNT_DOCS["rf_writes"])
        self.moves_active = counter("moves_active", *LANE_COUNT_DOCS["moves_active"])
        self.moves_inactive = counter("moves_inactive", *LANE_COUNT_DOCS["moves_inactive"])
        self.spilled_records = counter("spill_records", *LANE_COUNT_DOCS["spill_records"])
        self.spill_bank_accesses = counter(
            "spill_bank_accesses", *LANE_COUNT_DOCS["spill_bank_accesses"]
        )
        self.addresses_sent = counter("addresses_sent", *LANE_COUNT_DOCS["addresses_sent"])
        self.results_sent = counter("results_sent", *LANE_COUNT_DOCS["results_sent"])
        self.operands_received = counter("operands_received", *LANE_COUNT_DOCS["operands_received"])
        self.arrived: dict[tuple[int, int], tuple[int, LaneOperand]] = {}
        self.ray_ids: dict[tuple[int, int], int] = {}
        self.waiter: Event | None = None
        self.outbox: simpy.Store = simpy.Store(self.env)
        self.timeline.enter(Cause.IDLE)
        self.process(self._receive_operands(), "receive_operands")
        self.process(self._send_outputs(), "send_outputs")

    def _receive_operands(self) -> Generator[Event, Any, None]:
        if not self.operand.connected:
            return
        while True:
            operand = yield self.operand.recv()
            self.operands_received.value += 1
            self.arrived[(operand.step, operand.group)] = (self.now, operand)
            waiter = self.waiter
            if waiter is not None and not waiter.triggered:
                waiter.succeed()

    def _send_outputs(self) -> Generator[Event, Any, None]:
        while True:
            when, port, msg = yield self.outbox.get()
            if when > self.now:
                yield self.env.timeout(when - self.now)
            yield port.send(msg)

    def queue_output(self, when: int, port: Any, msg: Message) -> None:
        """Send `msg` on `port` at cycle `when` (later under back-pressure); never stalls."""
        if port.connected:
            self.outbox.put((when, port, msg))


class FilterEngine(Block):
    """N `FilterLane`s in lock step, driven one `GroupIssue` at a time by kernel control.

    simd_width: lanes (``core.simd_width``). units: the lanes' execution units.
    buffer_access_cycles, port_recovery_cycles: the ray buffer's access and port recovery
    cycles, for the spill pass's own ports when no ray buffer's are given (`spill_ports`).
    Wire ``kernel_control.issue -> issue`` and ``started``/``completed`` back with latency 0
    (the two sit side by side; the fast path assumes it).
    """

    def __init__(
        self,
        parent: Block | Simulation,
        name: str,
        config: FilterAcceleratorConfig,
        *,
        simd_width: int,
        units: ExecutionUnitsConfig,
        buffer_access_cycles: int,
        port_recovery_cycles: int = 0,
    ) -> None:
        super().__init__(parent, name)
        self.config = config
        self.simd_width = simd_width
        self.units = units
        self.buffer_access_cycles = buffer_access_cycles
        self.issue = self.in_port("issue", GroupIssue)
        self.started = self.out_port("started", GroupStarted)
        self.completed = self.out_port("completed", GroupCompleted)
        self.lanes = [FilterLane(self, f"lane{i}", i) for i in range(simd_width)]
        self.groups = self.stats.counter("groups", "groups", "SIMD groups executed")
        self._in_flight = 0
        self._slot_end = 0
        self._waiting = False
        self._request_open = False
        #: the lanes' own bank ports the spill pass books (the system builder gives the ray
        #: buffer's, `SpillPorts`); by default ports of its own (no other traffic)
        self.spill_ports = SpillPorts.private(
            simd_width, buffer_access_cycles, port_recovery_cycles
        )
        self.process(self._run(), "run")

    # -- lane states ----------------------------------------------------------------
    def _settle_lanes(self) -> None:
        """No group owns the issue slots: lanes wait (in-flight groups, barrier) or idle."""
        if self._waiting or self.now < self._slot_end:
            return
        busy = self._in_flight or self._request_open
        state = Cause.KERNEL_DEPENDENCY if busy else Cause.IDLE
        for lane in self.lanes:
            lane.timeline.enter(state)

    def _operand_arrival(self, issue: GroupIssue) -> tuple[int, str] | None:
        """Latest arrival (cycle, cause) of the group's operands; None while one is missing."""
        latest = -1
        default: str = self.config.operand_wait_cause
        cause = default
        for lane in self.lanes[: issue.elements]:
            if not lane.operand.connected:
                continue
            got = lane.arrived.get((issue.step, issue.group))
            if got is None:
                return None
            cycle, operand = got
            if cycle > latest:
                latest = cycle
                carried = getattr(operand, "cause", None)
                cause = str(carried) if carried in _OPERAND_CAUSES else default
        return latest, cause

    def _wait_operands(self, issue: GroupIssue) -> Generator[Event, Any, str]:
        """Wait until every lane holding an element has its operand; return the stall cause.

        A wait is recorded on every lane (lock step) under the cause of the latest operand.
        """
        since = self.now
        found = self._operand_arrival(issue)
        if found is None:
            self._waiting = True
            for lane in self.lanes:
                lane.timeline.close()
            while found is None:
                events = []
                for lane in self.lanes[: issue.elements]:
                    if lane.operand.connected:
                        lane.waiter = self.env.event()
                        events.append(lane.waiter)
                yield self.env.any_of(events)
                found = self._operand_arrival(issue)
            self._waiting = False
            for lane in self.lanes:
                lane.timeline.record(since, self.now, Cause(found[1]))
        for lane in self.lanes[: issue.elements]:
            got = lane.arrived.pop((issue.step, issue.group), None)
            if got is not None:
                lane.ray_ids[(issue.step, issue.group)] = got[1].ray_id
        return found[1]

    # -- the lock-step sequencer ------------------------------------------------------
    def _run(self) -> Generator[Event, Any, None]:
        while True:
            issue = yield self.issue.recv()
            issued = self.now
            cause: str = self.config.operand_wait_cause
            if issue.needs_operands:
                cause = yield from self._wait_operands(issue)
            self._in_flight += 1
            self._request_open = not issue.last
            self._slot_end = self.now + issue.initiation_interval
            self.groups.value += 1
            self._start_group(issue)
            complete = self.now + _group_span(issue.latency_cycles, issue.initiation_interval)
            if issue.spill:  # the lanes' bank accesses, booked on their ports now
                records = np.asarray(issue.spill, dtype=np.int64)
                accesses = spill_accesses_per_pass(self.config)
                complete = self.spill_ports.book(records, accesses, self.now)
            stall = self.now - issued
            started = GroupStarted(issue.step, issue.group, stall, cause, complete)
            yield self.started.send(started)
            self.env.process(self._finish_group(issue, self.now, complete))

    def _start_group(self, issue: GroupIssue) -> None:
        work = Cause(issue.work)
        if issue.spill:
            accesses = spill_accesses_per_record(self.config)
            for lane, records in zip(self.lanes, issue.spill, strict=True):
                lane.timeline.enter(work if records else Cause.KERNEL_DEPENDENCY)
                lane.spilled_records.value += records
                lane.spill_bank_accesses.value += records * accesses
            return
        record_words = self.config.record_words
        for i, lane in enumerate(self.lanes):
            if i < issue.elements:
                lane.timeline.enter(work)
                for kind, count in issue.ops:
                    if kind not in ADDRESS_KINDS:
                        lane.ops[kind].value += count
                lane.rf_reads.value += issue.rf_reads
                lane.rf_writes.value += issue.rf_writes
                if issue.mask:
                    # The move: read the record, write it into the active or inactive file.
                    lane.rf_reads.value += record_words
                    lane.rf_writes.value += record_words
                    if issue.mask[i]:
                        lane.moves_active.value += 1
                    else:
                        lane.moves_inactive.value += 1
            else:
                lane.timeline.enter(Cause.IDLE)
            if issue.address_group >= 0 and i < issue.address_elements:
                # Address ops are for the addressed group's elements (others are masked off).
                for kind, count in issue.ops:
                    if kind in ADDRESS_KINDS:
                        lane.ops[kind].value += count
                for access, offset in enumerate(issue.address_offsets):
                    lane.addresses_sent.value += 1
                    lane.queue_output(
                        self.now + offset,
                        lane.address,
                        AddressToAfu(
                            issue.step,
                            issue.phase,
                            issue.address_group,
                            i,
                            access,
                            issue.address_kinds[access],
                        ),
                    )

    def _finish_group(
        self, issue: GroupIssue, start: int, complete: int
    ) -> Generator[Event, Any, None]:
        slot_end = start + issue.initiation_interval
        if issue.partition_slots:
            # A fused partition: the group's last issue slots are the partition's extra ones.
            yield self.env.timeout(slot_end - issue.partition_slots - self.now)
            for lane in self.lanes[: issue.elements]:
                lane.timeline.enter(Cause.PARTITION)
        yield self.env.timeout(slot_end - self.now)
        self._settle_lanes()
        if complete > self.now:
            yield self.env.timeout(complete - self.now)
        self._in_flight -= 1
        self._settle_lanes()
        if issue.mask:
            for i, lane in enumerate(self.lanes[: issue.elements]):
                # The operand's ray id; without operands, the element's index in the step.
                element = issue.group * self.simd_width + i
                ray_id = lane.ray_ids.pop((issue.step, issue.group), element)
                if lane.result.connected:
                    lane.results_sent.value += 1
                lane.queue_output(
                    self.now,
                    lane.result,
                    LaneResult(issue.step, issue.group, i, ray_id, issue.mask[i]),
                )
        yield self.completed.send(GroupCompleted(issue.step, issue.group))
