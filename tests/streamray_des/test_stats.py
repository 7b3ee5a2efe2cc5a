"""Statistics: declaration rules, hierarchical names, levels and the DataFrame export."""

from __future__ import annotations

import pytest

from streamray_des.kernel.block import Block, Simulation


def test_counters_export_with_hierarchical_names():
    sim = Simulation()
    engine = Block(sim, "filter_engine")
    lanes = [Block(engine, f"lane{i}") for i in range(4)]
    counters = [
        lane.stats.counter("busy_cycles", "cycles", "cycles issuing an operation") for lane in lanes
    ]
    counters[3].add(5)
    counters[3].value += 2
    frame = sim.counters_frame()
    assert list(frame.columns) == ["name", "value", "unit", "description"]
    row = frame.set_index("name").loc["filter_engine.lane3.busy_cycles"]
    assert row.value == 7 and row.unit == "cycles"
    assert row.description == "cycles issuing an operation"
    assert sim.stats.value("filter_engine.lane0.busy_cycles") == 0


def test_declaration_needs_unit_and_description_and_is_unique():
    sim = Simulation()
    block = Block(sim, "bank")
    with pytest.raises(ValueError, match="needs a unit"):
        block.stats.counter("reads", "", "reads served")
    with pytest.raises(ValueError, match="needs a description"):
        block.stats.counter("reads", "accesses", "")
    block.stats.counter("reads", "accesses", "reads served")
    with pytest.raises(ValueError, match=r"'bank\.reads' is declared twice"):
        block.stats.counter("reads", "accesses", "reads served")


def test_level_is_time_weighted():
    sim = Simulation()
    block = Block(sim, "queue")
    depth = block.stats.level("depth", "requests", "requests waiting")

    def driver():
        depth.set(2)  # 2 for cycles [0, 4)
        yield sim.env.timeout(4)
        depth.add(4)  # 6 for [4, 6)
        yield sim.env.timeout(2)
        depth.set(0)  # 0 for [6, 10)
        yield sim.env.timeout(4)

    sim.env.process(driver())
    sim.run(max_cycles=100)
    assert depth.integral() == 2 * 4 + 6 * 2
    assert depth.mean() == pytest.approx(20 / 10)
    values = sim.counters_frame().set_index("name")["value"]
    assert values["queue.depth.mean"] == pytest.approx(2.0)
    assert values["queue.depth.max"] == 6


def test_probe_reads_value_at_export():
    sim = Simulation()
    block = Block(sim, "dram")
    state = {"hits": 0}
    block.stats.probe("row_hits", "accesses", "reads that hit the open row", lambda: state["hits"])
    state["hits"] = 9
    assert sim.stats.to_dict()["dram.row_hits"] == 9


def test_unknown_statistic_lookup():
    with pytest.raises(KeyError, match=r"no statistic named 'x\.y'"):
        Simulation().stats["x.y"]
