"""Block construction order, naming and hierarchy."""

from __future__ import annotations

import pytest

from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.model_errors import WiringError


def test_full_names_follow_hierarchy():
    sim = Simulation()
    engine = Block(sim, "filter_engine")
    lane = Block(engine, "lane3")
    assert lane.full_name == "filter_engine.lane3"
    assert engine.children == {"lane3": lane}
    assert sim.block("filter_engine.lane3") is lane
    assert lane.out_port("result").full_name == "filter_engine.lane3.result"


def test_ports_after_children_are_rejected():
    sim = Simulation()
    parent = Block(sim, "parent")
    Block(parent, "child")
    with pytest.raises(WiringError, match=r"'parent': port 'late' declared after its children"):
        parent.in_port("late")


def test_children_after_processes_are_rejected():
    sim = Simulation()
    parent = Block(sim, "parent")

    def nothing():
        yield sim.env.timeout(1)

    parent.process(nothing())
    with pytest.raises(WiringError, match="child 'child' built after its processes"):
        Block(parent, "child")


def test_names_must_be_identifiers_and_unique():
    sim = Simulation()
    with pytest.raises(WiringError, match="identifier"):
        Block(sim, "a.b")
    Block(sim, "x")
    with pytest.raises(WiringError, match="two blocks are named 'x'"):
        Block(sim, "x")
    block = Block(sim, "y")
    block.in_port("p")
    with pytest.raises(WiringError, match="two ports named 'p'"):
        block.out_port("p")
