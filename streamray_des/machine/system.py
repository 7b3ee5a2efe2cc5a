"""The system builder: makes each block of a core from its config section, in either fidelity,
and lays the one netlist between them (`streamray_des.machine.topology.CORE_NETLIST`, by
`streamray_des.machine.wiring`; latencies in the config's `links` section). Like a gem5 or SST
configuration script, it names each block as the netlist does.

A machine of C cores (``core.cores``) has C such cores (named ``core{c}.…``; a single core's
blocks are top level) sharing one DRAM; a `WorkQueue` hands the streams to the cores' stream
controls in order, each taking the next when it starts a fill.

`run_machine(arch, jobs, mode)` builds and runs the machine: ``detailed`` with the SimPy blocks
(every AGU lane, bank port and mux its own block, one message per element), ``fast`` with the
blocks' shared logics on a `FastEngine` (one event per SIMD group on the compute side).
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import pandas as pd

from components.afu import AddressFetchUnit, AfuConfig, FastAfu
from components.dram import Dram, DramConfig
from components.fast_compute import FastCompute
from components.fast_dram import DramDoor, FastDram
from components.fast_pricing import GroupPricer
from components.filter_accelerator import FilterEngine, SpillPorts
from components.interconnect import FastInterconnect, Interconnect, InterconnectConfig
from components.kernel_control import ComputeParams, KernelControl, MicroCodeStore
from components.ray_buffer import FastRayBuffer, RayBuffer, RayBufferConfig
from components.scratchpad import FastScratchpad, Scratchpad, ScratchpadConfig
from components.stream_control import ControlLog, FastStreamControl, StreamControl
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.kernel.trace import Cause
from streamray_des.machine.config import ArchConfig
from streamray_des.machine.counter_docs import counter_doc
from streamray_des.machine.microcode_cache import stored_microcode
from streamray_des.machine.replay import (
    LANE_RESULT_BYTES,
    StreamJob,
    WorkQueue,
    require_finished,
)
from streamray_des.machine.topology import LinkConfig
from streamray_des.machine.wiring import connect_blocks, route_logics

Mode = Literal["fast", "detailed"]
MODES: tuple[str, ...] = ("fast", "detailed")
#: Guard against a run that never ends (core cycles).
DEFAULT_MAX_CYCLES = 10**11


@dataclass(frozen=True)
class BlockConfigs:
    """The configs of one core's blocks, derived from the architecture config."""

    afu: AfuConfig
    ray_buffer: RayBufferConfig
    interconnect: InterconnectConfig
    scratchpad: ScratchpadConfig
    compute: ComputeParams
    dram: DramConfig
    cores: int
    clock_mhz: float
    links: LinkConfig


def block_configs(arch: ArchConfig) -> BlockConfigs:
    """Each block's config from `arch` (the shared fields come from their one owner)."""
    return BlockConfigs(
        afu=arch.afu,
        ray_buffer=arch.ray_buffer,
        interconnect=arch.interconnect,
        scratchpad=arch.scratchpad,
        compute=ComputeParams.from_arch(arch),
        dram=arch.dram,
        cores=arch.core.cores,
        clock_mhz=arch.core.clock_mhz,
        links=arch.links,
    )


_MICROCODE_CACHE: dict[Any, MicroCodeStore] = {}


def microcode_for(params: ComputeParams) -> MicroCodeStore:
    """The micro-code store for `params`: built once per distinct units/placement/slack, and
    kept on disk for later processes (`streamray_des.machine.microcode_cache`)."""
    key = (params.units, params.integer_units, params.accelerator.forwarding_slack_cycles)
    store = _MICROCODE_CACHE.get(key)
    if store is None:
        store = stored_microcode(key, lambda: MicroCodeStore.for_params(params))
        _MICROCODE_CACHE[key] = store
    return store


@dataclass
class CoreRun:
    """One core's raw outcome: its stream control's log and kernel control's cycles by cause
    (within kernel requests; ``idle`` excluded)."""

    core: int
    prefix: str
    log: ControlLog
    kernel_causes: dict[str, int]


@dataclass
class MachineRun:
    """A finished run: mode, cycles (the last core's finish), per-core outcomes, every counter
    (name, value, unit, description; per-core names carry the ``core{c}.`` prefix), the
    DRAM's statistics and the work queue's hand-outs."""

    mode: str
    arch: ArchConfig
    cycles: int
    cores: list[CoreRun]
    counters: pd.DataFrame
    dram: Any
    handed: list[tuple[int, int, int]] = field(default_factory=list)
    intervals: pd.DataFrame | None = None
    levels: pd.DataFrame | None = None  # traced links' queue depths (`Simulation.levels_frame`)

    def counter_values(self) -> dict[str, float]:
        """Every counter as {name: value}."""
        return dict(zip(self.counters["name"], self.counters["value"], strict=True))


class CoreBlock(Block):
    """A container naming one core's blocks ``core{c}.…`` in a multicore machine."""


def _prefix(cores: int, core: int) -> str:
    return "" if cores == 1 else f"core{core}."


# =============================================================================== detailed
def build_detailed(
    arch: ArchConfig,
    jobs: Sequence[StreamJob],
    trace: bool | Sequence[str] = (),
    progress: Callable[[int], None] | None = None,
) -> tuple[Simulation, list[StreamControl], WorkQueue, Dram]:
    """The SimPy machine: C cores of blocks sharing one `Dram`, fed by one `WorkQueue`."""
    configs = block_configs(arch)
    patterns = ["kernel_control", "core*.kernel_control"]
    if trace is True:
        sim = Simulation(arch.clock(), trace=True)
    else:
        sim = Simulation(arch.clock(), trace=[*patterns, *(trace or ())])
    dram = Dram(sim, "dram", configs.dram)
    queue = WorkQueue(jobs, progress)
    microcode = microcode_for(configs.compute)
    controls = []
    for core in range(configs.cores):
        parent: Block | Simulation = sim if configs.cores == 1 else CoreBlock(sim, f"core{core}")
        controls.append(_build_core(sim, parent, core, configs, queue, dram, microcode))
    return sim, controls, queue, dram


def _build_core(
    sim: Simulation,
    parent: Block | Simulation,
    core: int,
    configs: BlockConfigs,
    queue: WorkQueue,
    dram: Dram,
    microcode: MicroCodeStore,
) -> StreamControl:
    from streamray_des.machine.replay import DramPort

    params = configs.compute
    lanes = params.simd_width
    control = StreamControl(
        parent,
        "stream_control",
        core=core,
        queue=queue,
        simd_width=lanes,
        record_bytes=configs.ray_buffer.record_bytes,
    )
    afu = AddressFetchUnit(parent, "afu", configs.afu)
    ray_buffer = RayBuffer(parent, "ray_buffer", configs.ray_buffer)
    interconnect = Interconnect(parent, "interconnect", configs.interconnect)
    scratchpad = Scratchpad(parent, "scratchpad", configs.scratchpad)
    kernel_control = KernelControl(parent, "kernel_control", params, microcode)
    filter_engine = FilterEngine(
        parent,
        "filter_engine",
        params.accelerator,
        simd_width=lanes,
        units=params.units,
        buffer_access_cycles=params.buffer_access_cycles,
        port_recovery_cycles=params.port_recovery_cycles,
    )
    # Each lane sits beside its own bank: its spill pass books that port of the active buffer
    # directly, on the ray buffer's calendar (as `FastCompute.use_pricer` does on the fast one).
    filter_engine.spill_ports = SpillPorts(ray_buffer.schedule, lambda: afu.active_buffer)
    blocks: dict[str, Block] = {
        "stream_control": control,
        "afu": afu,
        "ray_buffer": ray_buffer,
        "interconnect": interconnect,
        "scratchpad": scratchpad,
        "kernel_control": kernel_control,
        "filter_engine": filter_engine,
        "ray_buffer_dram_port": DramPort(parent, "ray_buffer_dram_port", dram, core),
        "scratchpad_dram_port": DramPort(parent, "scratchpad_dram_port", dram, core),
    }
    connect_blocks(sim, blocks, configs.links, banks=configs.ray_buffer.banks, lanes=lanes)
    return control


def _kernel_causes_from_intervals(intervals: pd.DataFrame, block: str, end: int) -> dict[str, int]:
    rows = intervals[intervals.block == block]
    causes: dict[str, int] = {}
    for start, stop, state in zip(rows.start, rows["end"], rows.state, strict=True):
        length = min(int(stop), end) - int(start)
        if length > 0 and state != Cause.IDLE.value:
            causes[str(state)] = causes.get(str(state), 0) + length
    return causes


#: Cycles between progress reports of a detailed run that stops at a given cycle.
STOP_CHUNK = 250


def run_detailed(
    arch: ArchConfig,
    jobs: Sequence[StreamJob],
    *,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    trace: bool | Sequence[str] = (),
    progress: Callable[[int], None] | None = None,
    stop_at: int | None = None,
    cycles_done: Callable[[int], None] | None = None,
) -> MachineRun:
    """Build and run the SimPy machine on `jobs` (`progress(1)` as each stream finishes).

    `stop_at`: stop at that cycle if the streams are not done by then (a timeline window's
    end); `cycles_done(cycle)` is told the cycle reached every `STOP_CHUNK` cycles. A run
    stopped early has ``cycles == stop_at`` and its unfinished cores' figures end there."""
    sim, controls, queue, dram = build_detailed(arch, jobs, trace, progress)
    if stop_at is None:
        sim.run(max_cycles=max_cycles)
        require_finished(controls)
    else:
        now = 0
        while now < stop_at and not all(c.done.triggered for c in controls):
            now = min(stop_at, now + STOP_CHUNK)
            sim.env.run(until=now)
            if cycles_done is not None:
                cycles_done(now)
        sim.finish(check=all(c.done.triggered for c in controls))
    finished = all(c.done.triggered for c in controls)
    cycles = max((c.log.finish for c in controls), default=0) if finished else int(stop_at or 0)
    intervals = sim.intervals_frame()
    cores = []
    for control in controls:
        prefix = _prefix(len(controls), control.core)
        end = control.log.finish if control.done.triggered else cycles
        causes = _kernel_causes_from_intervals(intervals, f"{prefix}kernel_control", end)
        cores.append(CoreRun(control.core, prefix, control.log, causes))
    counters = sim.counters_frame()[["name", "value", "unit", "description"]]
    return MachineRun(
        "detailed",
        arch,
        cycles,
        cores,
        counters,
        dram.result(),
        queue.handed,
        intervals,
        sim.levels_frame(),
    )


# =============================================================================== fast
def run_fast(
    arch: ArchConfig,
    jobs: Sequence[StreamJob],
    *,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    progress: Callable[[int], None] | None = None,
) -> MachineRun:
    """Build the same machine from the blocks' fast logics on one `FastEngine`, and run it."""
    configs = block_configs(arch)
    links = configs.links
    engine = FastEngine()
    dram = FastDram(configs.dram, configs.clock_mhz, links.from_dram)
    engine.add(dram, "dram")
    dram.fast_engine = engine
    queue = WorkQueue(jobs, progress)
    microcode = microcode_for(configs.compute)
    built = []
    for core in range(configs.cores):
        built.append(_fast_core(engine, dram, core, configs, queue, microcode))
    collecting = gc.isenabled()
    gc.disable()  # the run allocates many short-lived objects and frees them by count
    try:
        engine.run(max_cycles)
    finally:
        if collecting:
            gc.enable()
    controls = [parts["stream_control"] for parts in built]
    require_finished(controls)
    cycles = max((c.log.finish for c in controls), default=0)
    rows: list[tuple[str, float, str, str]] = []
    cores = []
    for core, parts in enumerate(built):
        parts["kernel_control"].pricer.merge_counts()
        prefix = _prefix(configs.cores, core)
        control: FastStreamControl = parts["stream_control"]
        compute: FastCompute = parts["kernel_control"]
        compute.settle()
        cores.append(CoreRun(core, prefix, control.log, dict(compute.by_cause)))
        for block in ("afu", "ray_buffer", "interconnect", "scratchpad", "stream_control"):
            for key, value in parts[block].counts.items():
                rows.append((f"{prefix}{block}.{key}", float(value), *counter_doc(block, key)))
        for key, value in compute.counts.items():
            doc = counter_doc("kernel_control", key)
            rows.append((f"{prefix}kernel_control.{key}", float(value), *doc))
        for key, per_lane in compute.lane_totals().items():
            doc = counter_doc("filter_engine.lane", key)
            for lane, value in enumerate(per_lane):
                rows.append((f"{prefix}filter_engine.lane{lane}.{key}", float(value), *doc))
    result = dram.result(cycles)
    for key, value in {**dram.counts, **_dram_probes(result)}.items():
        rows.append((f"dram.{key}", float(value), *counter_doc("dram", key)))
    counters = pd.DataFrame(rows, columns=["name", "value", "unit", "description"])
    return MachineRun("fast", arch, cycles, cores, counters, result, queue.handed)


def _dram_probes(result: Any) -> dict[str, float]:
    counts = result.counts
    return {
        "activates": counts.num_act_cmds,
        "precharges": counts.num_pre_cmds,
        "refreshes": counts.num_ref_cmds,
        "read_row_hits": counts.num_read_row_hits,
        "write_row_hits": counts.num_write_row_hits,
        "energy_pj": result.energy_pj,
    }


def _fast_core(
    engine: FastEngine,
    dram: FastDram,
    core: int,
    configs: BlockConfigs,
    queue: WorkQueue,
    microcode: MicroCodeStore,
) -> dict[str, Any]:
    prefix = _prefix(configs.cores, core)
    lanes = configs.compute.simd_width
    links = configs.links
    names = {}
    # Each logic's lookahead to the DRAM (`FastEngine.horizon`, cycles): a batch's requests
    # reach the DRAM over a `to_dram` link, no earlier than the batch; stream control's reach
    # the requesters over its links first, and a fill's answers reach stream control (the
    # group's `GroupAck`) before anything else.
    ahead = links.to_dram
    from_control = (
        min(links.control_to_afu, links.control_to_kernel, links.control_to_scratchpad) + ahead
    )
    lookahead = {"stream_control": from_control, "fills": links.acks_to_control + from_control}

    def add(logic: Any, name: str) -> Any:
        logic.lookahead = lookahead.get(name, ahead)
        names[name] = prefix + name
        engine.add(logic, prefix + name)
        logic.fast_engine = engine
        return logic

    afu = add(FastAfu(configs.afu), "afu")
    ray_buffer = add(FastRayBuffer(configs.ray_buffer), "ray_buffer")
    interconnect = add(FastInterconnect(configs.interconnect), "interconnect")
    scratchpad = add(FastScratchpad(configs.scratchpad), "scratchpad")
    control = add(
        FastStreamControl(core, queue, lanes, configs.ray_buffer.record_bytes), "stream_control"
    )
    compute = add(FastCompute(configs.compute, microcode), "kernel_control")
    pricer = GroupPricer(
        afu,
        ray_buffer,
        interconnect,
        compute,
        LANE_RESULT_BYTES,
        links=links,
    )
    pricer.dram, pricer.fast_engine = dram, engine
    add(pricer.completions, "fills")
    logics = {
        "afu": afu,
        "ray_buffer": ray_buffer,
        "interconnect": interconnect,
        "scratchpad": scratchpad,
        "stream_control": control,
        "kernel_control": compute,
    }
    route_logics(
        engine,
        names,
        logics,
        links,
        lambda requester: DramDoor(dram, requester),
        banks=configs.ray_buffer.banks,
        lanes=lanes,
    )
    pricer.completions.control = control
    control.start()
    return logics


def run_machine(
    arch: ArchConfig,
    jobs: Sequence[StreamJob],
    mode: str = "fast",
    *,
    max_cycles: int = DEFAULT_MAX_CYCLES,
    trace: bool | Sequence[str] = (),
    progress: Callable[[int], None] | None = None,
) -> MachineRun:
    """Run `jobs` on the machine `arch` describes, in `mode` (``fast`` or ``detailed``);
    `progress(1)` each time a core finishes a stream."""
    if mode == "fast":
        return run_fast(arch, jobs, max_cycles=max_cycles, progress=progress)
    if mode == "detailed":
        return run_detailed(arch, jobs, max_cycles=max_cycles, trace=trace, progress=progress)
    raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")


__all__ = [
    "MODES",
    "BlockConfigs",
    "CoreRun",
    "MachineRun",
    "block_configs",
    "build_detailed",
    "microcode_for",
    "run_detailed",
    "run_fast",
    "run_machine",
]
