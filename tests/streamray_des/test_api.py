"""`streamray_des.api`: its docstring's example runs as written; a workload recorded with another
stream size or BVH leaf size is refused, as the command line refuses it; `result.config` is the
`ArchConfig`."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from streamray_des import api
from streamray_des.kernel.errors import BadInputError
from streamray_des.machine.config import ArchConfig


def test_the_docstring_example_runs(capsys) -> None:
    lines = (api.__doc__ or "").split("::\n", 1)[1].splitlines()
    block = []
    for line in lines[1:]:  # the indented block after "::" (blank lines inside it kept)
        if line and not line.startswith("    "):
            break
        block.append(line)
    example = textwrap.dedent("\n".join(block))
    assert "api.simulate" in example and "api.compare" in example
    exec(compile(example, "streamray_des/api.py (docstring)", "exec"), {})
    printed = capsys.readouterr().out
    assert "N=16 / N=12" in printed


def test_a_mismatched_workload_is_refused_and_config_is_the_object(tmp_path: Path) -> None:
    small = api.load_config(overrides=["cores=1", "stream_size=8x8"])
    work = api.record("cornell", small, tmp_path / "w", width=8, height=8, spp=1)
    result = api.simulate(work, small)
    assert isinstance(result.config, ArchConfig) and result.config == small
    other = api.load_config(overrides=["cores=1", "stream_size=16x16"])
    with pytest.raises(BadInputError, match="recorded with 8x8 streams"):
        api.simulate(api.load_workload(tmp_path / "w"), other)


def test_a_workload_is_traced_on_the_configured_bvh_leaf_size(tmp_path: Path) -> None:
    """``frame.bvh_leaf_size`` is the traced workload's: recorded and traced on the fly alike,
    it changes the filter steps (and so the cycles), and a workload traced on another tree
    is refused, naming the field to set."""
    one = api.load_config(overrides=["cores=1", "stream_size=8x8", "frame.bvh_leaf_size=1"])
    four = api.load_config(overrides=["cores=1", "stream_size=8x8"])
    frame = {"width": 8, "height": 8, "spp": 1}
    recorded = api.record("cornell", one, tmp_path / "w", **frame)
    assert recorded.open().settings["bvh"]["max_leaf_size"] == 1
    on_the_fly = api.simulate(api.trace("cornell", one, **frame), one)
    assert api.simulate(recorded, one).cycles == on_the_fly.cycles
    assert api.simulate(api.trace("cornell", four, **frame), four).cycles != on_the_fly.cycles
    with pytest.raises(BadInputError, match=r"use --set frame\.bvh_leaf_size=1"):
        api.simulate(recorded, four)
