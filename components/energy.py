"""The energy model: a per-event energy table at 90 nm, leakage from area, energy per block.

Every block counts its activity (ALU ops by kind, register-file words, bank and scratchpad
accesses, mux transfers, AGU address computations, micro-code words, DRAM energy); this module
turns those counters into dynamic energy with a table of picojoules per event, and adds leakage
from each block's area over the simulated time.

Sources and scaling (each value's source is next to it):

- ALU energies: M. Horowitz, "Computing's energy problem (and what we can do about it)",
  ISSCC 2014, Figure 1.1.9 (45 nm, 0.9 V): 32-bit FP add 0.9 pJ, FP mult 3.7 pJ; 32-bit int add
  0.1 pJ, int mult 3.1 pJ; SRAM read of 64 bits: 8 KB 10 pJ, 32 KB 20 pJ, 1 MB 100 pJ.
- Scaling 45 nm → 90 nm: dynamic energy C·V² with capacitance ∝ feature size and the 90 nm
  supply (1.2 V against 0.9 V) gives 2 × (1.2/0.9)² ≈ 3.6; we use (90/45)² = 4 (the classic
  constant-voltage rule, the brief's choice; within 10 % of the C·V² figure).
- SRAM energy by size: CACTI's access energy grows roughly with the square root of capacity
  (bitline and wordline lengths ∝ √bits); Horowitz's three points follow it (8→32 KB doubles:
  exponent 0.5; 32 KB→1 MB ×5: exponent 0.46). `sram_access_pj` interpolates them piecewise in
  log-log (extrapolating with the nearest segment's slope), and scales linearly with the bits
  an access moves (bitline energy ∝ columns read).
- Register files are SRAM arrays of their size (CACTI-style), per 32-bit word.
- Area: 6T SRAM cell 1.0 µm² at 90 nm (Intel's 90 nm process, Thompson et al., IEDM 2002),
  array efficiency 60 % (CACTI's typical data-array share of a mid-sized SRAM macro);
  multi-ported register-file cells ×2.5 (assumption: two read ports and one write port).
  ALU areas: assumption, a 90 nm single-precision adder ~0.04 mm² and multiplier ~0.08 mm²
  (order of published 32-bit FPUs at 90 nm, ~0.1 mm² for a fused multiply-add).
- Wires: Keckler, Dally et al., "GPUs and the future of parallel computing", IEEE Micro 2011:
  256 bits over 10 mm of on-chip wire cost 310 pJ at 40 nm (≈ 0.12 pJ/bit/mm).
- Leakage density: assumption (paper silent), 10 mW/mm² at 90 nm, between low-power
  (~1 mW/mm²) and high-performance (tens of mW/mm²) 90 nm processes; sweep it.

Counters map to events by their leaf name (`COUNTER_EVENTS`); when a block and one of its
descendants both count the same event (an aggregate and its parts), only the descendants'
counts are used, so nothing is counted twice. A counter named ``energy_pj`` (the DRAM block's
own IDD model) is taken as picojoules directly.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import pandas as pd

from components.kernel_schedule import ExecutionUnitsConfig
from streamray_des.kernel.clock import Clock
from streamray_des.kernel.params import Config, param

#: Counter leaf name -> energy event. Lane-side memory ops (ops_load, ops_store,
#: ops_scatter_gather, ops_address_send) are not here: the banks, scratchpad and interconnect
#: count those transfers themselves; the partition's move is counted as register-file words.
COUNTER_EVENTS: dict[str, str] = {
    "ops_add_sub": "fp_add",
    "ops_mul": "fp_mul",
    "ops_reciprocal": "fp_reciprocal",
    "ops_sqrt": "fp_sqrt",
    "ops_bitmask": "bitmask",
    "ops_compare": "compare",
    "ops_address_mul": "lane_address_mul",
    "ops_address_add": "lane_address_add",
    "rf_reads": "rf_read",
    "rf_writes": "rf_write",
    "spill_bank_accesses": "bank_access",
    "microcode_reads": "microcode_read",
    "bank_accesses": "bank_access",
    "scratchpad_accesses": "scratchpad_access",
    "transfers": "mux_transfer",
    "mux_transfers": "mux_transfer",
    "addresses": "mux_address_narrowing",
    "address_computations": "agu_address",
    "activates": "dram_activate",
    "bursts": "dram_burst",
}
#: Counters in picojoules already (the DRAM's own energy).
DIRECT_PJ_COUNTERS: tuple[str, ...] = ("energy_pj",)
#: Events that a block's own ``energy_pj`` replaces (DRAM commands).
_DRAM_EVENTS = ("dram_activate", "dram_burst")

_HOROWITZ_SRAM_KB = (8.0, 32.0, 1024.0)  # Horowitz ISSCC 2014: 64-bit reads at 45 nm


def _log_axis(value: float) -> str | None:
    """SRAM energies are interpolated on log-log axes (`sram_access_pj`): they must be > 0."""
    return None if value > 0 else "must be > 0 (SRAM sizes are interpolated on log-log axes)"


@dataclass(frozen=True)
class EnergyConfig(Config):
    """The energy table's anchors (45 nm figures scaled to 90 nm), areas and leakage."""

    scale_45_to_90nm: float = param(
        4.0, "factor", "(90/45)^2 constant-voltage rule; C*V^2 with 1.2 V vs 0.9 V gives 3.6", min=0
    )
    fp_add_pj_45nm: float = param(0.9, "pJ", "Horowitz ISSCC 2014: 32-bit FP add, 45 nm", min=0)
    fp_mul_pj_45nm: float = param(3.7, "pJ", "Horowitz ISSCC 2014: 32-bit FP mult, 45 nm", min=0)
    int_add_pj_45nm: float = param(0.1, "pJ", "Horowitz ISSCC 2014: 32-bit int add, 45 nm", min=0)
    int_mul_pj_45nm: float = param(3.1, "pJ", "Horowitz ISSCC 2014: 32-bit int mult, 45 nm", min=0)
    sram_8kb_pj_45nm: float = param(
        10.0, "pJ per 64-bit read", "Horowitz ISSCC 2014: 8 KB SRAM, 45 nm", check=_log_axis
    )
    sram_32kb_pj_45nm: float = param(
        20.0, "pJ per 64-bit read", "Horowitz ISSCC 2014: 32 KB SRAM, 45 nm", check=_log_axis
    )
    sram_1mb_pj_45nm: float = param(
        100.0, "pJ per 64-bit read", "Horowitz ISSCC 2014: 1 MB SRAM, 45 nm", check=_log_axis
    )
    sram_write_factor: float = param(
        1.0, "x read", "CACTI: write energy of an SRAM array is close to its read energy", min=0
    )
    bitmask_fraction_of_int_add: float = param(
        0.5, "x int add", "assumption: logic/select ops have no carry chain, ~half an add", min=0
    )
    compare_fraction_of_int_add: float = param(
        1.0, "x int add", "a magnitude compare is a 32-bit subtract", min=0
    )
    wire_pj_per_bit_mm_45nm: float = param(
        0.12,
        "pJ/bit/mm",
        "Keckler et al., IEEE Micro 2011: 256 bits over 10 mm cost 310 pJ at 40 nm",
        min=0,
    )
    mux_wire_mm: float = param(
        1.0, "mm", "assumption: a 4:1 mux and a wire to a neighbour lane ~1 mm away", min=0
    )
    mux_transfer_bits: int = param(
        256, "bits", "one 32-byte operand (LaneOperand) per mux slot", min=1
    )
    address_bits: int = param(
        32,
        "bits",
        "an address crossing a lane's mux to its AGU (filter_engine): AddressToAfu's 4 bytes; "
        "wire energy is per bit moved (Keckler et al. 2011), so its slot costs 32 bits, not 256",
        min=1,
    )
    address_operand_reads: int = param(
        2,
        "words per address",
        "base and stride of base + index x stride, read from the register file of the unit "
        "that computes the address: the AGU's own small one (section 3: 'each AGU is "
        "supported by an integer unit and a small register file') or, filter_engine, the "
        "lane's, which addresses share with data (section 3, 'Placing integer units')",
        min=0,
    )
    bank_access_bits: int = param(
        256, "bits", "one 32-byte record slice per bank access (the bank port width)", min=1
    )
    scratchpad_access_bits: int = param(
        256, "bits", "one 32-byte scene record slice (SceneBroadcast) per access", min=1
    )
    dual_port_factor: float = param(
        1.5, "x single-port", "assumption: dual-ported cells have longer, loaded bitlines", min=1
    )
    microcode_word_bits: int = param(
        256, "bits", "assumption: horizontal micro-code, one control bit per wire of a lane", min=1
    )
    microcode_store_kb: int = param(
        16, "KB", "assumption: nine kernels of up to ~700 ops each as 256-bit words", min=1
    )
    dram_activate_pj: float = param(
        2000.0,
        "pJ",
        "fallback only (the DRAM block reports its own IDD energy): ~2 nJ per DDR3 rank ACT",
        min=0,
    )
    dram_burst_pj: float = param(
        1500.0, "pJ", "fallback only: ~1.5 nJ per 64-byte DDR3 burst incl. I/O", min=0
    )
    leakage_mw_per_mm2: float = param(
        10.0, "mW/mm^2", "assumption, 90 nm between LP (~1) and HP (tens) processes", min=0
    )
    sram_cell_um2: float = param(1.0, "um^2/bit", "Intel 90 nm 6T cell (IEDM 2002)", min=0)
    sram_array_efficiency: float = param(
        0.6, "fraction", "CACTI: data array share of a mid-sized SRAM macro", min=0.01, max=1
    )
    register_file_cell_factor: float = param(
        2.5, "x SRAM cell", "assumption: 2-read/1-write register-file cell", min=1
    )
    fp_add_area_mm2: float = param(0.04, "mm^2", "assumption: 90 nm 32-bit FP adder", min=0)
    fp_mul_area_mm2: float = param(0.08, "mm^2", "assumption: 90 nm 32-bit FP multiplier", min=0)
    fp_reciprocal_area_mm2: float = param(
        0.06, "mm^2", "assumption: seed table + Newton-Raphson multiply-add", min=0
    )
    fp_sqrt_area_mm2: float = param(0.06, "mm^2", "assumption: as 1/x plus a multiply", min=0)
    bitmask_area_mm2: float = param(0.005, "mm^2", "assumption: 32-bit logic/select unit", min=0)
    comparator_area_mm2: float = param(0.005, "mm^2", "assumption: 32-bit comparator", min=0)
    agu_area_mm2: float = param(0.03, "mm^2", "assumption: integer affine unit (mul + add)", min=0)
    sequencer_area_mm2: float = param(
        0.05, "mm^2", "assumption: kernel-control sequencer and barrier logic", min=0
    )
    agu_register_file_kb: float = param(
        0.25, "KB", "assumption: the AGU's small register file (section 3), 64 words", min=0
    )
    mux_input_area_mm2: float = param(
        0.01,
        "mm^2 per input per lane",
        "assumption: a 256-bit mux input and its wiring; inputs 4 (neighbours), N (full), 2 "
        "(simple: own bank + scratchpad) give Table 1's area ratios 1 : 3 : 0.5 at N = 12",
        min=0,
    )

    @property
    def scale(self) -> float:
        return self.scale_45_to_90nm


def sram_access_pj(kb: float, bits: int, config: EnergyConfig) -> float:
    """Energy of one access moving `bits` bits of an SRAM array of `kb` KB, at 90 nm (pJ)."""
    if kb <= 0:
        raise ValueError("SRAM size must be > 0 KB")
    points = (config.sram_8kb_pj_45nm, config.sram_32kb_pj_45nm, config.sram_1mb_pj_45nm)
    logs = [math.log(k) for k in _HOROWITZ_SRAM_KB]
    values = [math.log(p) for p in points]
    x = math.log(kb)
    segment = 0 if x <= logs[1] else 1
    slope = (values[segment + 1] - values[segment]) / (logs[segment + 1] - logs[segment])
    per_64_bits = math.exp(values[segment] + slope * (x - logs[segment]))
    return per_64_bits * bits / 64 * config.scale


def sram_area_mm2(kb: float, config: EnergyConfig, cell_factor: float = 1.0) -> float:
    """Area of an SRAM macro of `kb` KB at 90 nm (mm²)."""
    bits = kb * 1024 * 8
    return bits * config.sram_cell_um2 * cell_factor / config.sram_array_efficiency / 1e6


@dataclass(frozen=True)
class EventEnergies:
    """Picojoules per event at 90 nm, for one set of storage sizes."""

    pj: Mapping[str, float]

    def __getitem__(self, event: str) -> float:
        return self.pj[event]


def event_energies(
    config: EnergyConfig | None = None,
    *,
    register_file_kb: float = 8,
    bank_kb: float = 512 / 12,
    scratchpad_kb: float = 32,
) -> EventEnergies:
    """The energy table for these sizes (defaults: the paper preset's 8 KB register files,
    512 KB buffers in 12 banks, 32 KB scratchpad)."""
    c = config if config is not None else EnergyConfig()
    s = c.scale
    fp_add, fp_mul = c.fp_add_pj_45nm * s, c.fp_mul_pj_45nm * s
    int_add, int_mul = c.int_add_pj_45nm * s, c.int_mul_pj_45nm * s
    rf_read = sram_access_pj(register_file_kb, 32, c)
    agu_rf_read = sram_access_pj(c.agu_register_file_kb, 32, c) if c.agu_register_file_kb else 0.0
    wire_pj_per_bit = c.wire_pj_per_bit_mm_45nm * s * c.mux_wire_mm
    table = {
        "fp_add": fp_add,
        "fp_mul": fp_mul,
        # 1/x: seed table + one Newton-Raphson step = two multiplies and an add (the unit's
        # latency reason in ExecutionUnitsConfig); sqrt: one multiply more.
        "fp_reciprocal": 2 * fp_mul + fp_add,
        "fp_sqrt": 3 * fp_mul + fp_add,
        "bitmask": c.bitmask_fraction_of_int_add * int_add,
        "compare": c.compare_fraction_of_int_add * int_add,
        "int_add": int_add,
        "int_mul": int_mul,
        "rf_read": rf_read,
        "rf_write": rf_read * c.sram_write_factor,
        "bank_access": sram_access_pj(bank_kb, c.bank_access_bits, c),
        "scratchpad_access": sram_access_pj(scratchpad_kb, c.scratchpad_access_bits, c)
        * c.dual_port_factor,
        "mux_transfer": wire_pj_per_bit * c.mux_transfer_bits,
        # An address takes one slot of its lane's mux (counted in mux_transfers at the full
        # width) but moves only its own bits: this takes the difference back off.
        "mux_address_narrowing": wire_pj_per_bit * (c.address_bits - c.mux_transfer_bits),
        # base + index x stride: the affine unit's multiply and add, and its base and stride
        # read from the AGU's register file (the index arrives with the request).
        "agu_address": int_mul + int_add + c.address_operand_reads * agu_rf_read,
        # The same arithmetic on a filter lane (filter_engine): the multiply reads the stride,
        # the add the base, from the lane's register file (the index is the lane's own value,
        # read or forwarded as the schedule has it: counted in rf_reads).
        "lane_address_mul": int_mul + c.address_operand_reads / 2 * rf_read,
        "lane_address_add": int_add + c.address_operand_reads / 2 * rf_read,
        "microcode_read": sram_access_pj(c.microcode_store_kb, c.microcode_word_bits, c),
        "dram_activate": c.dram_activate_pj,
        "dram_burst": c.dram_burst_pj,
    }
    return EventEnergies(table)


# --------------------------------------------------------------------------- areas
def lane_area_mm2(
    units: ExecutionUnitsConfig, register_file_kb: float, config: EnergyConfig | None = None
) -> float:
    """One filter-accelerator lane: its execution units and two register files (mm²)."""
    c = config if config is not None else EnergyConfig()
    return (
        units.add_sub_units * c.fp_add_area_mm2
        + units.mul_units * c.fp_mul_area_mm2
        + units.reciprocal_units * c.fp_reciprocal_area_mm2
        + units.sqrt_units * c.fp_sqrt_area_mm2
        + units.bitmask_units * c.bitmask_area_mm2
        + units.comparator_units * c.comparator_area_mm2
        + 2 * sram_area_mm2(register_file_kb, c, c.register_file_cell_factor)
    )


def kernel_control_area_mm2(config: EnergyConfig | None = None) -> float:
    """Kernel control: the micro-code store and the sequencer (mm²)."""
    c = config if config is not None else EnergyConfig()
    return sram_area_mm2(c.microcode_store_kb, c) + c.sequencer_area_mm2


def compute_side_areas(
    simd_width: int,
    units: ExecutionUnitsConfig,
    register_file_kb: float,
    config: EnergyConfig | None = None,
) -> dict[str, float]:
    """{block: mm²} for kernel control and every filter lane (for `energy_by_block`)."""
    lane = lane_area_mm2(units, register_file_kb, config)
    areas = {"kernel_control": kernel_control_area_mm2(config)}
    areas.update({f"filter_engine.lane{i}": lane for i in range(simd_width)})
    return areas


def mux_inputs(interconnect: str, simd_width: int) -> int:
    """Inputs of one lane's multiplexer in each interconnect variant (Table 1)."""
    inputs = {"neighbours": 4, "full": simd_width, "simple": 2}
    if interconnect not in inputs:
        raise ValueError(f"unknown interconnect {interconnect!r}")
    return inputs[interconnect]


def memory_side_areas(
    simd_width: int,
    banks: int,
    buffer_kb: float,
    scratchpad_kb: float,
    interconnect: str = "neighbours",
    config: EnergyConfig | None = None,
) -> dict[str, float]:
    """{block: mm²} for the two banked ray buffers, the AGU lanes, the muxes, the scratchpad.

    Block names follow the memory side (``ray_buffer.buf0_bank3``, ``afu.agu2``,
    ``interconnect.mux5``).
    """
    c = config if config is not None else EnergyConfig()
    bank = sram_area_mm2(buffer_kb / banks, c)
    areas = {f"ray_buffer.buf{buffer}_bank{b}": bank for buffer in (0, 1) for b in range(banks)}
    agu = c.agu_area_mm2 + sram_area_mm2(c.agu_register_file_kb, c, c.register_file_cell_factor)
    areas.update({f"afu.agu{a}": agu for a in range(simd_width)})
    mux = mux_inputs(interconnect, simd_width) * c.mux_input_area_mm2
    areas.update({f"interconnect.mux{q}": mux for q in range(simd_width)})
    areas["scratchpad"] = sram_area_mm2(scratchpad_kb, c, c.dual_port_factor)
    return areas


@dataclass(frozen=True)
class EnergyInputs:
    """What `energy_by_block` needs for one architecture: its config, table and block areas."""

    config: EnergyConfig
    table: EventEnergies
    areas: Mapping[str, float]


def energy_inputs(arch: Any) -> EnergyInputs:
    """The energy config, table and areas of an `ArchConfig`.

    Reads ``core.simd_width``, ``ray_buffer`` (buffer_kb, banks), ``interconnect.interconnect``,
    ``execution_units``, ``energy``, ``filter_accelerator`` (register_file_kb) and
    ``scratchpad`` (scratchpad_kb).
    """
    core = arch.core
    buffer_kb, banks = arch.ray_buffer.buffer_kb, arch.ray_buffer.banks
    interconnect = arch.interconnect.interconnect
    config = arch.energy
    units = arch.execution_units
    register_file_kb = arch.filter_accelerator.register_file_kb
    scratchpad_kb = arch.scratchpad.scratchpad_kb
    bank_kb = buffer_kb / banks
    table = event_energies(
        config, register_file_kb=register_file_kb, bank_kb=bank_kb, scratchpad_kb=scratchpad_kb
    )
    areas = compute_side_areas(core.simd_width, units, register_file_kb, config)
    areas.update(
        memory_side_areas(
            core.simd_width,
            banks,
            buffer_kb,
            scratchpad_kb,
            interconnect,
            config,
        )
    )
    return EnergyInputs(config, table, areas)


# --------------------------------------------------------------------------- accounting
EVENT_COLUMNS = ("block", "counter", "event", "count", "pj_each", "pj")
BLOCK_COLUMNS = ("block", "dynamic_pj", "area_mm2", "leakage_pj", "energy_pj", "power_mw")


def event_rows(
    counters: Iterable[tuple[Any, Any]],
    table: EventEnergies | None = None,
    events: Mapping[str, str] | None = None,
) -> list[tuple[str, str, str, float, float, float]]:
    """`energy_events`' rows (`EVENT_COLUMNS`) of (counter name, value) pairs."""
    table = table if table is not None else event_energies()
    events = events if events is not None else COUNTER_EVENTS
    rows: list[tuple[str, str, str, float]] = []
    direct: set[str] = set()
    for name, value in counters:
        block, _, leaf = str(name).rpartition(".")
        if leaf in DIRECT_PJ_COUNTERS:
            rows.append((block, leaf, "direct_pj", float(value)))
            direct.add(block)
        elif leaf in events:
            rows.append((block, leaf, events[leaf], float(value)))
    # (event, block) where a block inside `block` counts the same event: the aggregate's
    # parts are counted, so it is dropped
    parents = set()
    for other, _, event, _ in rows:
        dot = other.find(".")
        while dot >= 0:
            parents.add((event, other[:dot]))
            dot = other.find(".", dot + 1)
    kept = []
    for block, leaf, event, count in rows:
        if event in _DRAM_EVENTS and block in direct:
            continue  # the block's own energy_pj already covers its commands
        if block and (event, block) in parents:
            continue
        each = 1.0 if event == "direct_pj" else float(table[event])
        kept.append((block, leaf, event, count, each, count * each))
    return kept


def energy_events(
    counters: pd.DataFrame,
    table: EventEnergies | None = None,
    events: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """Dynamic energy per counted event: columns block, counter, event, count, pj_each, pj.

    `counters` is ``Simulation.counters_frame()`` (columns name, value, ...). Aggregates whose
    parts are also counted are dropped (see the module docstring).
    """
    pairs = zip(counters["name"], counters["value"], strict=True)
    return pd.DataFrame(event_rows(pairs, table, events), columns=list(EVENT_COLUMNS))


def block_rows(
    counters: Iterable[tuple[Any, Any]],
    cycles: int,
    clock: Clock,
    *,
    table: EventEnergies | None = None,
    areas: Mapping[str, float] | None = None,
    config: EnergyConfig | None = None,
    events: Mapping[str, str] | None = None,
) -> list[tuple[str, float, float, float, float, float]]:
    """`energy_by_block`'s rows (`BLOCK_COLUMNS`, by block name) of (counter name, value)
    pairs. A block's dynamic energy is its events' sum, compensated (Kahan) as pandas'
    group sums are."""
    c = config if config is not None else EnergyConfig()
    seconds = clock.cycles_to_seconds(cycles)
    sums: dict[str, list[float]] = {}  # block -> [sum, compensation]
    for block, *_, pj in event_rows(counters, table, events):
        acc = sums.setdefault(block, [0.0, 0.0])
        y = pj - acc[1]
        t = acc[0] + y
        acc[1] = t - acc[0] - y
        if acc[1] != acc[1]:  # an infinite term: no compensation (as pandas)
            acc[1] = 0.0
        acc[0] = t
    area = dict(areas or {})
    rows = []
    for block in sorted(set(sums) | set(area)):
        dyn = sums[block][0] if block in sums else 0.0
        mm2 = float(area.get(block, 0.0))
        leak = mm2 * c.leakage_mw_per_mm2 * seconds * 1e9  # mW x s = mJ = 1e9 pJ
        total = dyn + leak
        power = total * 1e-9 / seconds if seconds > 0 else 0.0  # pJ/s -> mW
        rows.append((block, dyn, mm2, leak, total, power))
    return rows


def energy_by_block(
    counters: pd.DataFrame, cycles: int, clock: Clock, **prices: Any
) -> pd.DataFrame:
    """Dynamic + leakage energy per block over `cycles` core cycles of `clock`.

    Columns: block, dynamic_pj, area_mm2, leakage_pj, energy_pj, power_mw. Blocks with activity
    or with an area in ``areas`` ({block: mm²}, e.g. `compute_side_areas`) appear; leakage is
    ``area × leakage_mw_per_mm2 × time``. `prices`: `block_rows`' table, areas, config and
    events.
    """
    pairs = zip(counters["name"], counters["value"], strict=True)
    return pd.DataFrame(block_rows(pairs, cycles, clock, **prices), columns=list(BLOCK_COLUMNS))
