"""Results of one simulated run, as pandas DataFrames (also written as CSV and JSON).

Definitions (see also `streamray_des/machine/SYSTEM.md`):
- **cycles**: core cycles until the last core's stream control has received its last
  `KernelDone` (trailing write-backs that nothing waits for are not counted).
- **busy / stall cycles**: per core, every cycle up to ``cycles`` is exactly one of: *busy* (kernel
  control issuing useful work, including micro-code decode), or a stall by cause: ``partition``
  (comparator partition and register-file spills), ``kernel_dependency`` (draining a phase and the
  barrier), ``bank_conflict`` / ``interconnect_conflict`` / ``dram_wait`` (the lanes waiting for
  operands, by their largest wait; ``dram_wait`` also counts the first, unoverlapped fill),
  ``hop_latency`` (an operand that waited at no bank, mux slot or DRAM, late for its path's latency,
  mux hops included), ``buffer_swap_wait`` (the next stream's fill not done at the boundary) and
  ``idle`` (stream-control sequencing between steps, and a core's time after it ran out of streams).
  Machine figures sum over cores, so busy + Σ stalls = cores × cycles. ``stalls.csv`` charges each
  cause to the block it waits on (`CAUSE_BLOCK`): every one is a cycle of kernel control's issue
  slot (or stream control's, between steps) lost to that block. ``request_waits.csv`` is another
  measure: Σ over requests of the cycles each waited for a busy bank or mux; requests overlap (up to
  N per cycle), so these sum past the run's cycles and are not core cycles.
- **stall-adjusted SIMD utilisation** per stage (T/I/S, secondary rays as in Table 4):
  useful lane-cycles / offered lane-cycles, where useful = Σ over the stage's SIMD groups of
  (elements in the group × its issue cycles) for the kernels' own work (not partition, spill
  or barrier), and offered = N × the cycles the stage's steps held kernel control (request
  accepted to `KernelDone`). With no stalls and no partition it equals the oracle
  Σ n_in / Σ N·⌈n_in/N⌉ of `workloads.utilization`.
- **paper SIMD utilisation** (Table 4's figure, `utilization_paper`; DESIGN.md "What Table 4
  measures"): the same useful lane-cycles / N × (the stage's issue cycles + its operand
  stalls), where the issue cycles are every group's issue slots, partition and spill
  included (kernel control's ``busy`` but for decode, + ``partition``), and the operand
  stalls are the cycles its groups waited for operands (alignment: ``bank_conflict``,
  ``interconnect_conflict``, ``hop_latency``, ``dram_wait`` inside a request). Left out: decode,
  phase drains and barriers (``kernel_dependency``) and the stream-control round trip.
  A step's operand stalls are the cycles kernel control held it beyond its no-stall
  schedule (`step_plan_cycles`: its plan run with every operand on time, by
  `step_end` and `group_span`): a group that waits delays the rest of the step by as
  much, and only a group that waits lengthens a step. One exception: when an earlier
  group of the operand phase would outlast its last group (possible with
  ``partition_schedule = "fused"``), up to `StepPlanCycles.hidden_cycles` of the wait hide
  under that drain; the core's operand stalls not accounted for by the excesses are then
  shared among such steps in proportion to those cycles (`stage_cycles`), so every core's
  total is kernel control's own count. 0 <= stall-adjusted <= paper <= 1.
- **no-stall SIMD utilisation** (`utilization_no_stall`): the same useful lane-cycles / N ×
  the kernels' own issue slots (the issue cycles less partition and spill): the machine
  with no stalls, the paper's "oracle system with no stalls" on this machine's kernels. It
  differs from the workload's oracle Σ n_in / Σ N·⌈n_in/N⌉ where a phase runs on fewer
  rays than the step took in (the active rays of a shader) or a step-wide group holds
  fewer than N. ``utilization_no_operand_stall``: over the issue cycles, partition in.
  paper <= no operand stall <= no stall <= 1.
- **op mix** (Table 6): the lanes' executed ops: load, store, scatter_gather, partition and
  compute (+/−, ×, 1/x, √x, bit masking, compares); address arithmetic is not an op here
  ("subsumed by load and store operations").
- **energy**: `components.energy.energy_by_block` over each core's counters (dynamic +
  leakage from area), plus the DRAM's own IDD energy; power per core excludes the DRAM.
- **rays/s, fps**: the machine's throughput with every core working as the cores that got
  streams did: time = Σ over cores of the cycle each finished / cores (= ``cycles`` when the
  queue kept every core busy; with fewer streams than cores, the idle cores are assumed to
  work in parallel, at no extra DRAM contention). rays/s = traced rays (every generation) /
  time; a frame of ``frame.width_px × frame.height_px × frame.samples_per_pixel`` camera rays
  takes time × frame camera rays / simulated camera rays. Power per core is the mean over the
  cores that got streams.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from components.energy import energy_by_block, energy_inputs
from components.fast_compute import request_phases
from components.filter_accelerator import group_span
from components.kernel_control import (
    ComputeParams,
    PhasePlan,
    step_end,
    step_overlaps,
    useful_lane_cycles,
)
from components.messages import MaskedKernelRequest
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.outputs import Staging, check_output_dir, dumps_strict
from streamray_des.kernel.trace import Cause
from streamray_des.machine.replay import (
    StepJob,
    WorkloadSource,
    stream_jobs,
)
from streamray_des.machine.system import MachineRun, microcode_for, run_machine
from workloads.recorder import STAGE_NAMES as STAGES
from workloads.utilization import LaneTally
from workloads.workload_format import FIRST_SECONDARY_GENERATION

STALL_CAUSES: tuple[str, ...] = tuple(c.value for c in Cause if c is not Cause.BUSY)
COMPUTE_KINDS: tuple[str, ...] = ("add_sub", "mul", "reciprocal", "sqrt", "bitmask", "compare")
OP_MIX_KINDS: tuple[str, ...] = ("load", "store", "compute", "scatter_gather", "partition")

#: The block each stall cause is charged to: the block the issue slot waited on.
CAUSE_BLOCK: dict[str, str] = {
    Cause.BANK_CONFLICT.value: "ray_buffer",
    Cause.INTERCONNECT_CONFLICT.value: "interconnect",
    Cause.DRAM_WAIT.value: "dram",
    Cause.KERNEL_DEPENDENCY.value: "kernel_control",
    Cause.PARTITION.value: "filter_engine",
    Cause.BUFFER_SWAP_WAIT.value: "stream_control",
    Cause.HOP_LATENCY.value: "interconnect",
    Cause.IDLE.value: "stream_control",
}
#: Columns of ``stalls.csv`` and ``request_waits.csv``.
STALL_COLUMNS: tuple[str, ...] = ("core", "block", "cause", "core_cycles")
REQUEST_WAIT_COLUMNS: tuple[str, ...] = ("core", "block", "cause", "request_cycles")


@dataclass
class SimulationResult:
    """One run's figures (the `--json` contract) and its tables (`frames`)."""

    scene: str
    mode: str
    config: Any  # the `ArchConfig` simulated
    streams_simulated: int
    streams_total: int
    cycles: int
    busy_cycles: int
    stall_cycles: dict[str, int]
    utilization: dict[str, float]  # stall-adjusted (module docstring)
    utilization_paper: dict[str, float]  # Table 4's figure (module docstring)
    oracle_utilization: dict[str, float]
    op_mix: dict[str, float]
    buffer_hit_rate: float
    energy_pj: float
    power_mw_per_core: float
    fps: float
    rays_per_second: float
    seconds: float
    #: Table 4's figure with no stall, and with no operand stall (module docstring)
    utilization_no_stall: dict[str, float] = field(default_factory=dict)
    utilization_no_operand_stall: dict[str, float] = field(default_factory=dict)
    op_counts: dict[str, int] = field(default_factory=dict)
    frames: dict[str, pd.DataFrame] = field(default_factory=dict)
    simulated: str = ""  # what was simulated (the traced or recorded frame and its streams)
    cores_with_work: int = 0  # cores that got at least one stream

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of `streamray simulate --json` (DESIGN.md keys, and a few more)."""
        return {
            "scene": self.scene,
            "config": self.config.to_dict(),
            "frame": frame_of(self.config),
            "simulated": self.simulated,
            "cores_with_work": self.cores_with_work,
            "mode": self.mode,
            "streams_simulated": self.streams_simulated,
            "streams_total": self.streams_total,
            "cycles": self.cycles,
            "busy_cycles": self.busy_cycles,
            "stall_cycles": self.stall_cycles,
            "utilization": self.utilization,
            "utilization_paper": self.utilization_paper,
            "oracle_utilization": self.oracle_utilization,
            "utilization_no_stall": self.utilization_no_stall,
            "utilization_no_operand_stall": self.utilization_no_operand_stall,
            "op_mix": self.op_mix,
            "buffer_hit_rate": self.buffer_hit_rate,
            "energy_pj": self.energy_pj,
            "power_mw_per_core": self.power_mw_per_core,
            "fps": self.fps,
            "rays_per_second": self.rays_per_second,
            "seconds": self.seconds,
            "op_counts": self.op_counts,
        }

    def write(self, directory: str | Path) -> list[Path]:
        """Write every table as ``<name>.csv`` and the figures as ``result.json``."""
        out = check_output_dir(directory)
        written = [out / f"{name}.csv" for name in self.frames] + [out / "result.json"]
        with Staging() as staging:  # every file or none
            for frame, path in zip(self.frames.values(), written, strict=False):
                frame.to_csv(staging.path(path), index=False)
            staging.path(written[-1]).write_text(dumps_strict(self.to_dict(), indent=2) + "\n")
        return written


def frame_of(arch: Any) -> dict[str, Any]:
    """The frame the fps is for (``frame.*``), as `--json` gives it."""
    frame = arch.frame
    width, height, spp = frame.width_px, frame.height_px, frame.samples_per_pixel
    return {
        "width_px": width,
        "height_px": height,
        "spp": spp,
        "label": f"{width}x{height} px at {spp} spp",
    }


def simulated_text(settings: dict[str, Any], streams: int, streams_total: int) -> str:
    """What a run simulated, from its workload's settings: e.g. "1 of 1 streams (64x64 px
    each) of the 64x64 px frame at 1 spp"."""
    size = settings.get("stream_size", "?")
    width, height, spp = (settings.get(k) for k in ("width", "height", "spp"))
    frame = f"the {width}x{height} px frame at {spp} spp" if width and height else "a frame"
    return f"{streams:,} of {streams_total:,} streams ({size} px each) of {frame}"


def _core_counters(counters: pd.DataFrame, prefix: str) -> pd.DataFrame:
    """One core's counters with its prefix stripped (links and the DRAM left out)."""
    names = counters["name"].astype(str)
    keep = ~names.str.startswith("link.") & ~names.str.startswith("dram.")
    if prefix:
        keep &= names.str.startswith(prefix)
    frame = counters[keep].copy()
    frame["name"] = frame["name"].astype(str).str.slice(len(prefix))
    return frame


def _counter_sum(counters: pd.DataFrame, suffix: str) -> float:
    names = counters["name"].astype(str)
    return float(counters.loc[names.str.endswith(suffix), "value"].sum())


#: Kernel-control causes that are not operand waits (the rest, inside a request, are).
NOT_OPERAND_CAUSES: frozenset[str] = frozenset(
    c.value for c in (Cause.BUSY, Cause.PARTITION, Cause.KERNEL_DEPENDENCY, Cause.IDLE)
)
#: Columns of ``stages.csv`` (after ``stage`` and ``rays``), summed over a stage's steps.
STAGE_SUMS: tuple[str, ...] = (
    "steps",
    "groups",
    "useful_lane_cycles",
    "offered_lane_cycles",
    "issue_cycles",
    "partition_cycles",
    "operand_stall_cycles",
    "paper_offered_lane_cycles",
    "issue_offered_lane_cycles",
    "kernel_offered_lane_cycles",
)
_step_end = python_of(step_end)
_group_span = python_of(group_span)


@dataclass(frozen=True)
class StepPlanCycles:
    """What kernel control's plan of one step costs with every operand on time (cycles, but
    `useful_lane_cycles`): the terms of the stage utilisations (module docstring)."""

    groups: int  # SIMD groups issued (spill pass excluded)
    useful_lane_cycles: int  # `useful_lane_cycles`
    issue_cycles: int  # Σ initiation intervals of every issue, spill pass included
    partition_cycles: int  # of which partition work (partition groups, fused slots, spill)
    schedule_cycles: int  # decode + every phase's issue, drain, spill and barrier
    hidden_cycles: int  # operand-phase wait an earlier group's drain could hide (0: none)


def step_plan_cycles(
    params: ComputeParams,
    kernel: str,
    n_in: int,
    n_active: int,
    mask: tuple[bool, ...],
    overlap: bool = False,
) -> StepPlanCycles:
    """`StepPlanCycles` of a step of `kernel` with `n_in` rays and verdicts `mask` (its
    `n_active` kept), from `plan_request` (memoised per machine, kernel and mask); `overlap`:
    its last phase overlaps the next step (`kernel_control.step_overlaps`)."""
    return _step_plan_cycles(params, kernel, n_in, n_active, mask, overlap)


@functools.lru_cache(maxsize=16384)  # as many as kernel control's plan cache
def _step_plan_cycles(
    params: ComputeParams,
    kernel: str,
    n_in: int,
    n_active: int,
    mask: tuple[bool, ...],
    overlap: bool,
) -> StepPlanCycles:
    request = MaskedKernelRequest(0, kernel, n_in, n_active, mask)
    plan = request_phases(params, microcode_for(params), request)  # a run's, if it planned it
    return plan_cycles(plan, n_in, params, overlap)


def plan_cycles(
    phases: Sequence[PhasePlan], n_in: int, params: ComputeParams, overlap: bool = False
) -> StepPlanCycles:
    """`StepPlanCycles` of kernel control's plan `phases` for a step of `n_in` rays: its
    phases run with every operand on time, each group ``initiation_interval`` after the
    previous one started and done `group_span` after it started, each phase closed by
    `step_end` (kernel control's rules; `overlap`: the last phase overlaps the next step)."""
    sync = params.control.barrier_sync_cycles
    schedule = params.control.request_decode_cycles if phases else 0
    issue = partition = hidden = groups = 0
    partition_work = Cause.PARTITION.value  # once: an enum member's value is a property
    for index, phase in enumerate(phases):
        t, end = 0, 0
        for g in phase.groups:
            end = max(end, t + _group_span(g.latency_cycles, g.initiation_interval))
            t += g.initiation_interval
            issue += g.initiation_interval
            groups += 1
            if g.work == partition_work:
                partition += g.initiation_interval
            else:
                partition += g.partition_slots
        spill = 0
        if phase.spill is not None:
            spill = _group_span(phase.spill.latency_cycles, phase.spill.initiation_interval)
            issue += phase.spill.initiation_interval
            partition += phase.spill.initiation_interval
        final = overlap and index == len(phases) - 1
        following, _wait = _step_end(end, t, spill, sync, final)
        schedule += following
        if phase.groups and any(g.needs_operands for g in phase.groups):
            last = phase.groups[-1]
            own_end = (
                t
                - last.initiation_interval
                + _group_span(last.latency_cycles, last.initiation_interval)
            )
            hidden += end - own_end
    useful = useful_lane_cycles(phases, n_in)
    return StepPlanCycles(groups, useful, issue, partition, schedule, hidden)


def stage_cycles(
    steps: Iterable[tuple[StepJob, int, int]],
    kernel_causes: dict[str, int],
    arch: Any,
    plans: Callable[[StepJob], StepPlanCycles] | None = None,
) -> dict[tuple[str, str], dict[str, float]]:
    """One core's `STAGE_SUMS` per (stage, rays) with rays "all" or "secondary", from its
    stream control's log of (step, sent, received) and kernel control's cycles by cause (the
    module docstring's definitions; `kernel_causes` gives the core's operand stalls).
    `plans(step)`: the step's `StepPlanCycles` (default: `step_plan_cycles` on `arch`)."""
    params = ComputeParams.from_arch(arch)
    lanes = params.simd_width
    links = arch.links
    if plans is None:
        known: dict[tuple[Any, ...], StepPlanCycles] = {}  # this call's memo

        def plans(step: StepJob) -> StepPlanCycles:
            key = (step.kernel, len(step.ray_ids), step.mask, step.feeds_next)
            plan = known.get(key)
            if plan is None:
                plan = known[key] = step_plan_cycles(
                    params,
                    step.kernel,
                    len(step.ray_ids),
                    step.n_active,
                    step.mask,
                    step_overlaps(params.control, step.feeds_next),
                )
            return plan

    hold = links.kernel_hold_cycles
    rows: list[tuple[StepJob, int, StepPlanCycles]] = []
    hidden_total = 0
    excess_total = 0
    for step, sent, received in steps:
        held = hold(sent, received)
        plan = plans(step)
        rows.append((step, held, plan))
        hidden_total += plan.hidden_cycles
        excess_total += held - plan.schedule_cycles
    operand_total = sum(v for k, v in kernel_causes.items() if k not in NOT_OPERAND_CAUSES)
    residual = operand_total - excess_total  # hidden under drains (0 unless hidden_total)
    if not hidden_total:
        return _integer_stage_sums(rows, lanes)
    out: dict[tuple[str, str], dict[str, float]] = {}
    for step, held, plan in rows:
        stall = float(held - plan.schedule_cycles)
        stall += residual * plan.hidden_cycles / hidden_total
        for row_key in _row_keys(step):
            row = out.setdefault(row_key, dict.fromkeys(STAGE_SUMS, 0.0))
            row["steps"] += 1
            row["groups"] += plan.groups
            row["useful_lane_cycles"] += plan.useful_lane_cycles
            row["offered_lane_cycles"] += lanes * held
            row["issue_cycles"] += plan.issue_cycles
            row["partition_cycles"] += plan.partition_cycles
            row["operand_stall_cycles"] += stall
            row["paper_offered_lane_cycles"] += lanes * (plan.issue_cycles + stall)
            row["issue_offered_lane_cycles"] += lanes * plan.issue_cycles
            row["kernel_offered_lane_cycles"] += lanes * (plan.issue_cycles - plan.partition_cycles)
    return out


def _row_keys(step: StepJob) -> tuple[tuple[str, str], ...]:
    """The `stage_cycles` rows a step counts in: its stage's "all", and "secondary" too."""
    stage = STAGES[step.stage]
    if step.generation >= FIRST_SECONDARY_GENERATION:
        return (stage, "all"), (stage, "secondary")
    return ((stage, "all"),)


def _integer_stage_sums(
    rows: Sequence[tuple[StepJob, int, StepPlanCycles]], lanes: int
) -> dict[tuple[str, str], dict[str, float]]:
    """`stage_cycles`'s rows when no operand stall is shared out (every term an integer):
    the steps of one row and plan counted together, the same sums in the same row order."""
    tally: dict[tuple[tuple[tuple[str, str], ...], int], list[Any]] = {}
    for step, held, plan in rows:
        key = (_row_keys(step), id(plan))
        entry = tally.get(key)
        if entry is None:
            tally[key] = [plan, 1, held]
        else:
            entry[1] += 1
            entry[2] += held
    sums: dict[tuple[str, str], list[int]] = {}
    for (keys, _), (plan, count, held) in tally.items():
        issue = plan.issue_cycles
        stall = held - count * plan.schedule_cycles
        terms = (
            count,
            count * plan.groups,
            count * plan.useful_lane_cycles,
            lanes * held,
            count * issue,
            count * plan.partition_cycles,
            stall,
            lanes * (count * issue + stall),
            lanes * count * issue,
            lanes * count * (issue - plan.partition_cycles),
        )
        for row_key in keys:
            row = sums.setdefault(row_key, [0] * len(STAGE_SUMS))
            for i, term in enumerate(terms):
                row[i] += term
    return {k: dict(zip(STAGE_SUMS, map(float, row), strict=True)) for k, row in sums.items()}


def utilization_of(row: dict[str, float]) -> tuple[float, float]:
    """(stall-adjusted, paper) utilisation of a stage's `STAGE_SUMS` (1.0 with no steps)."""
    useful = row.get("useful_lane_cycles", 0.0)
    offered = row.get("offered_lane_cycles", 0.0)
    paper = row.get("paper_offered_lane_cycles", 0.0)
    return (useful / offered if offered else 1.0, useful / paper if paper else 1.0)


def no_stall_utilizations(row: dict[str, float]) -> tuple[float, float]:
    """(no stall, no operand stall) utilisation of a stage's `STAGE_SUMS`: the useful
    lane-cycles over the kernels' own issue slots (the machine with no stalls: neither
    operand waits nor partition), and over the issued work (partition in); 1.0 with no
    steps."""
    useful = row.get("useful_lane_cycles", 0.0)
    kernel = row.get("kernel_offered_lane_cycles", 0.0)
    issued = row.get("issue_offered_lane_cycles", 0.0)
    return (useful / kernel if kernel else 1.0, useful / issued if issued else 1.0)


def stage_lane_cycles(run: MachineRun) -> pd.DataFrame:
    """Per stage and ray class, summed over the cores: `STAGE_SUMS`, the stall-adjusted
    ``utilization`` and the paper's ``utilization_paper`` (module docstring)."""
    totals: dict[tuple[str, str], dict[str, float]] = {}
    for core in run.cores:
        for key, row in stage_cycles(core.log.steps, core.kernel_causes, run.arch).items():
            into = totals.setdefault(key, dict.fromkeys(STAGE_SUMS, 0.0))
            for name, value in row.items():
                into[name] += value
    table = []
    for rays in ("all", "secondary"):
        for stage in STAGES:
            row = totals.get((stage, rays), dict.fromkeys(STAGE_SUMS, 0.0))
            adjusted, paper = utilization_of(row)
            no_stall, no_operand_stall = no_stall_utilizations(row)
            sums = [row[name] for name in STAGE_SUMS]
            table.append((stage, rays, *sums, adjusted, paper, no_stall, no_operand_stall))
    frame = pd.DataFrame(
        table,
        columns=[
            "stage",
            "rays",
            *STAGE_SUMS,
            "utilization",
            "utilization_paper",
            "utilization_no_stall",
            "utilization_no_operand_stall",
        ],
    )
    for name in STAGE_SUMS:
        if name != "operand_stall_cycles":
            frame[name] = frame[name].round().astype("int64")
    return frame


def summarize(
    run: MachineRun,
    *,
    scene: str,
    streams_total: int,
    oracle: LaneTally | None = None,
    simulated: str = "",
) -> SimulationResult:
    """Turn a `MachineRun` into figures and tables (definitions in the module docstring)."""
    arch = run.arch
    clock = arch.clock()
    cycles = run.cycles
    seconds = clock.cycles_to_seconds(cycles)
    counters = run.counters
    lanes = arch.core.simd_width

    # -- busy and stalls, per core
    core_rows: list[list[Any]] = []
    stall_rows = []
    wait_rows = []
    totals: dict[str, int] = dict.fromkeys(STALL_CAUSES, 0)
    busy_total = 0
    for core in run.cores:
        causes = dict(core.kernel_causes)
        busy = causes.pop(Cause.BUSY.value, 0)
        causes[Cause.DRAM_WAIT.value] = (
            causes.get(Cause.DRAM_WAIT.value, 0) + core.log.first_fill_wait
        )
        causes[Cause.BUFFER_SWAP_WAIT.value] = (
            causes.get(Cause.BUFFER_SWAP_WAIT.value, 0) + core.log.swap_wait
        )
        accounted = busy + sum(causes.values())
        causes[Cause.IDLE.value] = causes.get(Cause.IDLE.value, 0) + cycles - accounted
        busy_total += busy
        for cause, value in causes.items():
            totals[cause] = totals.get(cause, 0) + value
            if value:
                stall_rows.append((core.core, CAUSE_BLOCK[cause], cause, value))
        core_counters = _core_counters(counters, core.prefix)
        for block, counter, cause in (
            ("ray_buffer", "ray_buffer.conflict_wait_cycles", Cause.BANK_CONFLICT.value),
            (
                "interconnect",
                "interconnect.conflict_wait_cycles",
                Cause.INTERCONNECT_CONFLICT.value,
            ),
        ):
            waited = _counter_sum(core_counters, counter)
            if waited:
                wait_rows.append((core.core, block, cause, int(waited)))
        core_rows.append(
            [core.core, len(core.log.streams), len(core.log.steps), core.log.finish, busy]
        )

    # -- utilisation
    stages = stage_lane_cycles(run)
    secondary = stages[stages.rays == "secondary"].set_index("stage")
    utilization = {s: float(secondary["utilization"][s]) for s in STAGES}
    utilization_paper = {s: float(secondary["utilization_paper"][s]) for s in STAGES}
    no_stall = {s: float(secondary["utilization_no_stall"][s]) for s in STAGES}
    no_operand_stall = {s: float(secondary["utilization_no_operand_stall"][s]) for s in STAGES}
    oracle_util = oracle.utilization(lanes, "secondary") if oracle is not None else {}
    if oracle is not None:
        stages["oracle_utilization"] = [
            oracle.utilization(lanes, rays)[stage]
            for stage, rays in zip(stages.stage, stages.rays, strict=True)
        ]

    # -- op mix and hit rate
    op_counts = {
        kind: int(_counter_sum(counters, f".ops_{kind}"))
        for kind in (*COMPUTE_KINDS, "load", "store", "scatter_gather", "partition")
    }
    mix_counts = {
        "load": op_counts["load"],
        "store": op_counts["store"],
        "compute": sum(op_counts[k] for k in COMPUTE_KINDS),
        "scatter_gather": op_counts["scatter_gather"],
        "partition": op_counts["partition"],
    }
    total_ops = sum(mix_counts.values())
    op_mix = {k: (v / total_ops if total_ops else 0.0) for k, v in mix_counts.items()}
    hits = _counter_sum(counters, "ray_buffer.hits")
    misses = _counter_sum(counters, "ray_buffer.misses")
    hit_rate = hits / (hits + misses) if hits + misses else 1.0

    # -- energy
    inputs = energy_inputs(arch)
    energy_frames = []
    for core, row in zip(run.cores, core_rows, strict=True):
        frame = energy_by_block(
            _core_counters(counters, core.prefix),
            cycles,
            clock,
            table=inputs.table,
            areas=inputs.areas,
            config=inputs.config,
        )
        frame.insert(0, "core", core.core)
        energy_frames.append(frame)
        row.append(float(frame["energy_pj"].sum()))
        row.append(float(frame["energy_pj"].sum()) * 1e-9 / seconds if seconds else 0.0)
    names = counters["name"].astype(str)
    dram_counters = counters[names.str.startswith("dram.")]
    dram_frame = energy_by_block(
        dram_counters, cycles, clock, table=inputs.table, config=inputs.config
    )
    dram_frame.insert(0, "core", -1)
    energy = pd.concat([*energy_frames, dram_frame], ignore_index=True)
    energy_pj = float(energy["energy_pj"].sum())
    cores_frame = pd.DataFrame(
        core_rows,
        columns=[
            "core",
            "streams",
            "steps",
            "finish_cycles",
            "busy_cycles",
            "energy_pj",
            "power_mw",
        ],
    )
    working = cores_frame[cores_frame["streams"] > 0]
    power_per_core = float(working["power_mw"].mean()) if len(working) else 0.0

    # -- throughput: every core working as the ones that got streams did
    rays = sum(core.log.rays for core in run.cores)
    primary = sum(core.log.primary_rays for core in run.cores)
    core_seconds = sum(clock.cycles_to_seconds(core.log.finish) for core in run.cores)
    machine_seconds = core_seconds / arch.core.cores
    rays_per_second = rays / machine_seconds if machine_seconds else 0.0
    frame_seconds = machine_seconds * arch.frame.primary_rays / primary if primary else 0.0
    fps = 1.0 / frame_seconds if frame_seconds else 0.0

    stall_cycles = {k: int(v) for k, v in totals.items()}
    summary = pd.DataFrame(
        [
            {
                "scene": scene,
                "frame": frame_of(arch)["label"],
                "simulated": simulated,
                "mode": run.mode,
                "cores": arch.core.cores,
                "cores_with_work": int((cores_frame["streams"] > 0).sum()),
                "simd_width": lanes,
                "cycles": cycles,
                "busy_cycles": busy_total,
                "seconds": seconds,
                "streams_simulated": sum(len(c.log.streams) for c in run.cores),
                "streams_total": streams_total,
                "rays": rays,
                "rays_per_second": rays_per_second,
                "fps": fps,
                "buffer_hit_rate": hit_rate,
                "energy_pj": energy_pj,
                "power_mw_per_core": power_per_core,
            }
        ]
    )
    frames = {
        "summary": summary,
        "stages": stages,
        "stalls": pd.DataFrame(stall_rows, columns=list(STALL_COLUMNS)),
        "request_waits": pd.DataFrame(wait_rows, columns=list(REQUEST_WAIT_COLUMNS)),
        "op_mix": pd.DataFrame(
            [(k, mix_counts[k], op_mix[k]) for k in OP_MIX_KINDS],
            columns=["category", "ops", "fraction"],
        ),
        "energy": energy,
        "cores": cores_frame,
        "counters": counters,
    }
    return SimulationResult(
        scene=scene,
        mode=run.mode,
        config=arch,
        streams_simulated=sum(len(c.log.streams) for c in run.cores),
        streams_total=streams_total,
        cycles=cycles,
        busy_cycles=busy_total,
        stall_cycles=stall_cycles,
        utilization=utilization,
        utilization_paper=utilization_paper,
        oracle_utilization=oracle_util,
        utilization_no_stall=no_stall,
        utilization_no_operand_stall=no_operand_stall,
        op_mix=op_mix,
        buffer_hit_rate=hit_rate,
        energy_pj=energy_pj,
        power_mw_per_core=power_per_core,
        fps=fps,
        rays_per_second=rays_per_second,
        seconds=seconds,
        op_counts=op_counts,
        frames=frames,
        simulated=simulated,
        cores_with_work=int((cores_frame["streams"] > 0).sum()),
    )


def check_recorded_workload(source: WorkloadSource, arch: Any, where: Any = None) -> None:
    """Refuse a workload `arch` cannot replay as recorded: another stream size than
    ``core.stream_size`` (its streams would not fit the ray buffer's slots as recorded), or
    traced on another BVH leaf size than ``frame.bvh_leaf_size`` (its filter steps are that
    tree's)."""
    recorded = str(source.settings.get("stream_size", ""))
    if recorded and recorded != arch.core.stream_size:
        raise BadInputError(
            where if where is not None else source.scene,
            "settings.stream_size",
            f"recorded with {recorded} streams but core.stream_size is "
            f"{arch.core.stream_size} (use --set stream_size={recorded})",
        )
    leaf = source.settings.get("bvh", {}).get("max_leaf_size")
    if leaf is not None and int(leaf) != arch.frame.bvh_leaf_size:
        raise BadInputError(
            where if where is not None else source.scene,
            "settings.bvh.max_leaf_size",
            f"traced on BVH leaves of <= {leaf} triangles but frame.bvh_leaf_size is "
            f"{arch.frame.bvh_leaf_size} (use --set frame.bvh_leaf_size={leaf})",
        )


def simulate_workload(
    source: WorkloadSource,
    arch: Any,
    *,
    mode: str = "fast",
    streams: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> SimulationResult:
    """Replay the first `streams` streams of `source` (all if None) on `arch` in `mode`;
    `progress(1)` each time a core finishes simulating a stream."""
    if streams is not None and streams < 1:
        raise BadInputError(None, "--streams", f"must be >= 1, got {streams}")
    check_recorded_workload(source, arch)
    lanes = arch.core.simd_width
    tally = LaneTally((lanes,))
    jobs = stream_jobs(source, streams, tally)
    run = run_machine(arch, jobs, mode, progress=progress)
    simulated = simulated_text(source.settings, len(jobs), source.streams_total)
    return summarize(
        run,
        scene=source.scene,
        streams_total=source.streams_total,
        oracle=tally,
        simulated=simulated,
    )


__all__ = [
    "NOT_OPERAND_CAUSES",
    "STAGE_SUMS",
    "SimulationResult",
    "StepPlanCycles",
    "check_recorded_workload",
    "plan_cycles",
    "simulate_workload",
    "stage_cycles",
    "stage_lane_cycles",
    "step_plan_cycles",
    "summarize",
    "utilization_of",
]
