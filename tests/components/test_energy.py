"""Energy model: the table's anchors, a tiny run by hand, totals, leakage and de-duplication."""

from __future__ import annotations

import math

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.energy import (
    EnergyConfig,
    compute_side_areas,
    energy_by_block,
    energy_events,
    energy_inputs,
    event_energies,
    lane_area_mm2,
    memory_side_areas,
    sram_access_pj,
    sram_area_mm2,
)
from components.kernel_control import ComputeParams, MicroCodeStore, build_compute_side
from components.kernel_schedule import DagNode, ExecutionUnitsConfig
from components.messages import KernelRequest
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.clock import Clock
from streamray_des.kernel.params import ConfigError
from streamray_des.kernel.testing import Sink, Source

# Round numbers for hand-working: no scaling, FP add 1 pJ, FP mul 2 pJ, SRAM 64-bit reads of
# 8 KB 16 pJ / 32 KB 32 pJ / 1 MB 160 pJ, leakage 10 mW/mm^2.
ROUND = EnergyConfig(
    scale_45_to_90nm=1.0,
    fp_add_pj_45nm=1.0,
    fp_mul_pj_45nm=2.0,
    sram_8kb_pj_45nm=16.0,
    sram_32kb_pj_45nm=32.0,
    sram_1mb_pj_45nm=160.0,
    leakage_mw_per_mm2=10.0,
)


def frame(rows: dict[str, float]) -> pd.DataFrame:
    return pd.DataFrame(
        [(n, v, "u", "d") for n, v in rows.items()],
        columns=["name", "value", "unit", "description"],
    )


def test_sram_energy_hits_horowitz_points_and_scales_with_root_size():
    c = EnergyConfig()
    assert sram_access_pj(8, 64, c) == pytest.approx(10.0 * 4)
    assert sram_access_pj(32, 64, c) == pytest.approx(20.0 * 4)
    assert sram_access_pj(1024, 64, c) == pytest.approx(100.0 * 4)
    # Below 8 KB the 8->32 KB slope (exponent 0.5) continues: 2 KB costs half of 8 KB.
    assert sram_access_pj(2, 64, c) == pytest.approx(sram_access_pj(8, 64, c) / 2)
    # Linear in the bits an access moves.
    assert sram_access_pj(8, 32, c) == pytest.approx(sram_access_pj(8, 64, c) / 2)
    sizes = [1, 2, 4, 8, 16, 43, 256, 512, 2048]
    energies = [sram_access_pj(kb, 64, c) for kb in sizes]
    assert energies == sorted(energies)
    with pytest.raises(ValueError):
        sram_access_pj(0, 64, c)


def test_table_scales_45nm_figures_to_90nm():
    table = event_energies(register_file_kb=8)
    assert table["fp_add"] == pytest.approx(0.9 * 4)
    assert table["fp_mul"] == pytest.approx(3.7 * 4)
    assert table["int_add"] == pytest.approx(0.1 * 4)
    # A register-file word read of an 8 KB file: half Horowitz's 64-bit 8 KB read, scaled.
    assert table["rf_read"] == pytest.approx(10.0 / 2 * 4)
    assert table["fp_reciprocal"] == pytest.approx(2 * table["fp_mul"] + table["fp_add"])
    smaller = event_energies(register_file_kb=2)
    assert smaller["rf_read"] == pytest.approx(table["rf_read"] / 2)


def test_sram_area_by_hand():
    # 1 KB = 8192 bits x 1 um^2 / 0.6 efficiency = 13653 um^2 = 0.013653 mm^2.
    assert sram_area_mm2(1, EnergyConfig()) == pytest.approx(8192 / 0.6 / 1e6)
    units = ExecutionUnitsConfig()
    c = EnergyConfig()
    # Default lane: 2 adders, 2 multipliers, 1/x, sqrt, 2 bitmask units, 2 comparators and
    # two 8 KB register files of 2.5x cells.
    expected = (
        2 * 0.04 + 2 * 0.08 + 0.06 + 0.06 + 2 * 0.005 + 2 * 0.005 + 2 * 8 * 8192 * 2.5 / 0.6 / 1e6
    )
    assert lane_area_mm2(units, 8, c) == pytest.approx(expected)


def test_memory_side_areas_by_hand():
    c = EnergyConfig()
    areas = memory_side_areas(2, 2, 64, 32, "neighbours", c)
    # Two buffers of 2 banks of 32 KB; 2 AGU lanes; 2 muxes of 4 inputs; a dual-ported 32 KB
    # scratchpad.
    assert sorted(areas) == [
        "afu.agu0",
        "afu.agu1",
        "interconnect.mux0",
        "interconnect.mux1",
        "ray_buffer.buf0_bank0",
        "ray_buffer.buf0_bank1",
        "ray_buffer.buf1_bank0",
        "ray_buffer.buf1_bank1",
        "scratchpad",
    ]
    assert areas["ray_buffer.buf1_bank0"] == pytest.approx(32 * 8192 / 0.6 / 1e6)
    assert areas["interconnect.mux0"] == pytest.approx(4 * 0.01)
    assert areas["scratchpad"] == pytest.approx(1.5 * 32 * 8192 / 0.6 / 1e6)
    # Table 1's area ratios at N = 12: full 3x, simple 0.5x the neighbour muxes.
    neighbours = memory_side_areas(12, 12, 512, 32, "neighbours")["interconnect.mux0"]
    assert memory_side_areas(12, 12, 512, 32, "full")["interconnect.mux0"] == pytest.approx(
        3 * neighbours
    )
    assert memory_side_areas(12, 12, 512, 32, "simple")["interconnect.mux0"] == pytest.approx(
        0.5 * neighbours
    )
    with pytest.raises(ValueError):
        memory_side_areas(12, 12, 512, 32, "ring")


def test_energy_inputs_from_the_architecture_config():
    from streamray_des.machine.config import load_config

    arch = load_config(overrides=["simd_width=8", "buffer_kb=256", "interconnect=full"])
    inputs = energy_inputs(arch)
    # 8 lanes, 8 banks of 32 KB in each of two buffers, 8 AGUs, 8 full (8-input) muxes.
    assert inputs.table["bank_access"] == pytest.approx(sram_access_pj(32, 256, inputs.config))
    assert sum(1 for b in inputs.areas if b.startswith("ray_buffer.")) == 16
    assert sum(1 for b in inputs.areas if b.startswith("filter_engine.lane")) == 8
    assert inputs.areas["interconnect.mux0"] == pytest.approx(8 * 0.01)
    assert "kernel_control" in inputs.areas and "scratchpad" in inputs.areas


def test_tiny_run_by_hand():
    counters = frame(
        {
            "filter_engine.lane0.ops_add_sub": 10,  # 10 x 1 pJ
            "filter_engine.lane0.ops_mul": 3,  # 3 x 2 pJ
            "filter_engine.lane0.rf_reads": 4,  # 8 KB file, 32-bit: 16 / 2 = 8 pJ each
            "filter_engine.lane0.busy_cycles": 99,  # not an energy event
            "dram.energy_pj": 500.0,  # the DRAM's own figure, taken as is
            "dram.activates": 7,  # covered by dram.energy_pj: not counted again
        }
    )
    table = event_energies(ROUND, register_file_kb=8)
    clock = Clock(500)  # 2 ns cycles: 1000 cycles = 2 us
    areas = {"filter_engine.lane0": 2.0, "kernel_control": 0.5}
    result = energy_by_block(counters, 1000, clock, table=table, areas=areas, config=ROUND)
    by_block = result.set_index("block")
    assert by_block.loc["filter_engine.lane0", "dynamic_pj"] == pytest.approx(10 + 6 + 32)
    assert by_block.loc["dram", "dynamic_pj"] == pytest.approx(500)
    # Leakage: 2 mm^2 x 10 mW/mm^2 x 2 us = 40 nJ = 40,000 pJ; kernel control 10,000 pJ.
    assert by_block.loc["filter_engine.lane0", "leakage_pj"] == pytest.approx(40_000)
    assert by_block.loc["kernel_control", "leakage_pj"] == pytest.approx(10_000)
    assert by_block.loc["kernel_control", "dynamic_pj"] == 0
    assert by_block.loc["dram", "leakage_pj"] == 0
    assert result["energy_pj"].sum() == pytest.approx(48 + 500 + 50_000)
    # Power: lane0 (40,048 pJ over 2 us) = 20.024 mW.
    assert by_block.loc["filter_engine.lane0", "power_mw"] == pytest.approx(40_048e-9 / 2e-6)


def test_one_address_in_each_placement_by_hand():
    """What one gather address costs where it is computed (ROUND: no scaling, SRAM 16 pJ per
    64-bit read of 8 KB, wires 0.12 pJ/bit over 1 mm).

    ray_engine: the AGU's multiply (3.1) and add (0.1), and its base and stride read from its
    0.25 KB register file: 16 x sqrt(0.25 / 8) = 2.828 pJ per 64 bits, 1.414 per 32-bit word,
    so 3.2 + 2 x 1.414 = 6.028 pJ. filter_engine: the lane's multiply with the stride read
    from its 8 KB register file (3.1 + 8), its add with the base (0.1 + 8), and the address's
    slot on the lane's mux: 256 bits counted (30.72 pJ), 32 moved, 224 x 0.12 = 26.88 pJ
    taken back: 11.1 + 8.1 + 3.84 = 23.04 pJ.
    """
    table = event_energies(ROUND)
    separated = energy_events(frame({"afu.address_computations": 1}), table)
    assert separated["pj"].sum() == pytest.approx(3.2 + 2 * 16 * math.sqrt(0.25 / 8) / 2)
    assert separated["pj"].sum() == pytest.approx(6.0284, abs=1e-4)
    baseline = frame(
        {
            "filter_engine.lane0.ops_address_mul": 1,
            "filter_engine.lane0.ops_address_add": 1,
            "interconnect.mux_transfers": 1,  # the address's slot, at the full width
            "interconnect.addresses": 1,
        }
    )
    events = energy_events(baseline, table).set_index("event")["pj"]
    assert events["lane_address_mul"] == pytest.approx(11.1)
    assert events["lane_address_add"] == pytest.approx(8.1)
    assert events["mux_transfer"] == pytest.approx(30.72)
    assert events["mux_address_narrowing"] == pytest.approx(-26.88)
    assert events.sum() == pytest.approx(23.04)
    # Only the bits moved: an address's slot is 32/256 of an operand's.
    assert events["mux_transfer"] + events["mux_address_narrowing"] == pytest.approx(
        table["mux_transfer"] * 32 / 256
    )


def test_dram_commands_count_when_no_energy_is_reported():
    counters = frame({"dram.activates": 2, "dram.bursts": 3})
    events = energy_events(counters, event_energies(ROUND))
    assert events["pj"].sum() == pytest.approx(2 * 2000 + 3 * 1500)


def test_aggregates_are_not_counted_twice():
    counters = frame(
        {
            "interconnect.mux_transfers": 10,  # the aggregate of the two muxes below
            "interconnect.mux0.transfers": 4,
            "interconnect.mux1.transfers": 6,
            "afu.address_computations": 5,
            "afu.lane0.address_computations": 2,
            "afu.lane1.address_computations": 3,
            "ray_buffer.bank_accesses": 8,  # banks count reads/writes, not mapped: kept
            "ray_buffer.bank0.reads": 8,
        }
    )
    table = event_energies(ROUND)
    events = energy_events(counters, table)
    assert set(events["block"]) == {
        "interconnect.mux0",
        "interconnect.mux1",
        "afu.lane0",
        "afu.lane1",
        "ray_buffer",
    }
    assert events["pj"].sum() == pytest.approx(
        10 * table["mux_transfer"] + 5 * table["agu_address"] + 8 * table["bank_access"]
    )


def test_an_aggregate_is_dropped_for_parts_at_any_depth_and_only_for_its_own():
    """A block's count is dropped when a block inside it (a dotted prefix, at any depth)
    counts the same event; a name that merely starts with the same letters is not inside."""
    counters = frame(
        {
            "core.interconnect.transfers": 9,  # its grandchild counts transfers: dropped
            "core.interconnect.mux1.port0.transfers": 9,
            "core.interconnect.mux1.transfers": 1,  # the part below it: dropped too
            "core.interconnect.mux10.transfers": 2,  # not inside mux1: kept
            "afu.address_computations": 5,  # no part counts addresses: kept
        }
    )
    table = event_energies(ROUND)
    events = energy_events(counters, table)
    assert list(events["block"]) == [
        "core.interconnect.mux1.port0",
        "core.interconnect.mux10",
        "afu",
    ]
    assert events["pj"].sum() == pytest.approx(
        11 * table["mux_transfer"] + 5 * table["agu_address"]
    )


def test_leakage_scales_with_cycles():
    counters = frame({"filter_engine.lane0.ops_mul": 100})
    areas = {"filter_engine.lane0": 1.0}
    clock = Clock(500)
    one = energy_by_block(counters, 1000, clock, areas=areas).iloc[0]
    two = energy_by_block(counters, 2000, clock, areas=areas).iloc[0]
    assert two.dynamic_pj == pytest.approx(one.dynamic_pj)
    assert two.leakage_pj == pytest.approx(2 * one.leakage_pj)
    # The same cycles at 750 MHz take two thirds of the time: two thirds of the leakage.
    fast = energy_by_block(counters, 1000, Clock(750), areas=areas).iloc[0]
    assert fast.leakage_pj == pytest.approx(one.leakage_pj * 500 / 750)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    counts=st.dictionaries(
        st.sampled_from(
            [
                "filter_engine.lane0.ops_add_sub",
                "filter_engine.lane1.ops_mul",
                "filter_engine.lane1.rf_writes",
                "kernel_control.microcode_reads",
                "interconnect.mux_transfers",
                "interconnect.mux2.transfers",
                "ray_buffer.bank_accesses",
                "scratchpad.scratchpad_accesses",
                "dram.energy_pj",
                "dram.bursts",
            ]
        ),
        st.integers(0, 10_000),
    ),
    cycles=st.integers(0, 10**7),
    lane_area=st.floats(0, 5),
)
def test_total_equals_sum_over_blocks(counts, cycles, lane_area):
    """Both totals equal the energy worked out here: each counter x its event's table entry,
    the aggregate ``mux_transfers`` dropped when mux2 counts its own, the DRAM's bursts
    dropped when it reports its energy, plus leakage (areas x 10 mW/mm^2 x 2 ns a cycle)."""
    counters = frame(counts)
    areas = {"filter_engine.lane0": lane_area, "kernel_control": 0.3, "never_active": 0.1}
    clock = Clock(500)
    table = event_energies()
    event_of = {
        "filter_engine.lane0.ops_add_sub": "fp_add",
        "filter_engine.lane1.ops_mul": "fp_mul",
        "filter_engine.lane1.rf_writes": "rf_write",
        "kernel_control.microcode_reads": "microcode_read",
        "interconnect.mux_transfers": "mux_transfer",
        "interconnect.mux2.transfers": "mux_transfer",
        "ray_buffer.bank_accesses": "bank_access",
        "scratchpad.scratchpad_accesses": "scratchpad_access",
        "dram.bursts": "dram_burst",
    }
    shadowed = {"interconnect.mux_transfers": "interconnect.mux2.transfers",
                "dram.bursts": "dram.energy_pj"}  # fmt: skip
    expected = 0.0
    for name, count in counts.items():
        if name == "dram.energy_pj":
            expected += count
        elif shadowed.get(name) not in counts:
            expected += count * table[event_of[name]]
    expected += (lane_area + 0.4) * 10.0 * 1e-3 * cycles * 2e-9 * 1e12  # mW x s -> pJ
    result = energy_by_block(counters, cycles, clock, areas=areas)
    assert math.isclose(result["energy_pj"].sum(), expected, rel_tol=1e-9, abs_tol=1e-6)
    assert (result["energy_pj"] >= 0).all()


def test_energy_of_a_simulated_step():
    units = ExecutionUnitsConfig(comparator_units=2)
    params = ComputeParams(simd_width=4, units=units)
    microcode = MicroCodeStore.from_dags(
        {"k": {"only": [DagNode(0, "add_sub", (), "test"), DagNode(1, "mul", (0,), "test")]}},
        units,
    )
    sim = Simulation()
    source = Source(sim, "stream_control", [(0, KernelRequest(0, "k", 8, 8))])
    build_compute_side(sim, params, microcode)
    control = sim.block("kernel_control")
    sink = Sink(sim, "sink", count=1)
    sim.connect(source.out, control.in_ports["request"], latency_cycles=0)
    sim.connect(control.out_ports["done"], sink.inp, latency_cycles=0)
    end = sim.run(max_cycles=1000)
    counters = sim.counters_frame()
    areas = compute_side_areas(4, units, params.accelerator.register_file_kb)
    result = energy_by_block(counters, end, sim.clock, areas=areas).set_index("block")
    table = event_energies(register_file_kb=params.accelerator.register_file_kb)
    # Each lane: 2 elements, each an add and a mul; partition: check + 1 update (compare x 2).
    stats = sim.stats.to_dict()
    lane = "filter_engine.lane0"
    expected = (
        2 * table["fp_add"]
        + 2 * table["fp_mul"]
        + 4 * table["compare"]
        + stats[lane + ".rf_reads"] * table["rf_read"]
        + stats[lane + ".rf_writes"] * table["rf_write"]
    )
    assert result.loc[lane, "dynamic_pj"] == pytest.approx(expected)
    assert result.loc["kernel_control", "dynamic_pj"] == pytest.approx(
        stats["kernel_control.microcode_reads"] * table["microcode_read"]
    )
    # The blocks' energies add up to every counted event's plus the leakage of every area.
    leakage = sum(areas.values()) * 10.0 * sim.clock.cycles_to_seconds(end) * 1e9
    assert result["energy_pj"].sum() == pytest.approx(energy_events(counters)["pj"].sum() + leakage)


def test_energy_config_errors():
    with pytest.raises(ConfigError):
        EnergyConfig(leakage_mw_per_mm2=-1)
    with pytest.raises(ConfigError):
        EnergyConfig(sram_array_efficiency=0)
    with pytest.raises(ConfigError):
        EnergyConfig(mux_transfer_bits=0)
