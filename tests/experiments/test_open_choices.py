"""`experiments.open_choices` ("What the paper leaves open") on a tiny cornell frame."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments import open_choices
from experiments.open_choices import CHOICES, COLUMNS, Choice, experiment_points, in_this_build
from experiments.report import EXPERIMENTS
from experiments.report import experiment_points as report_points
from experiments.runner import Runner, steady_cycles
from tests.experiments.test_experiments import TINY

#: A choice whose field no build has: it must be reported, never simulated.
MISSING = Choice("made up", "afu.no_such_field", ("a", "b"), quick=True)


def test_fields_are_checked_against_this_builds_arch_config() -> None:
    assert in_this_build("afu.stream_assembly")
    assert in_this_build("cores")  # a short name
    assert in_this_build("energy.leakage_mw_per_mm2")
    assert in_this_build("frame.bvh_leaf_size")  # the traced workload's
    assert not in_this_build("afu.no_such_field")
    assert not in_this_build("no_section.field")
    assert not in_this_build(None)
    assert not experiment_points(("cornell",), choices=[MISSING])


def test_quick_covers_the_quick_choices_only() -> None:
    assert EXPERIMENTS["open"] == "open_choices"
    scenes = ("cornell",)
    quick = {key[0] for key in experiment_points(scenes, quick=True)}
    full = {key[0] for key in experiment_points(scenes)}
    here = {c.name for c in CHOICES if in_this_build(c.field)}
    assert quick == {c.name for c in CHOICES if c.quick} & here
    assert full == here and quick < full
    assert len(report_points("open", scenes, quick=True)) < len(report_points("open", scenes))


def test_every_option_simulates_the_same_streams() -> None:
    """Paired options: each option's points of a scene draw the same streams (the
    population's draw order, one seed, whatever tree the workload is traced on), before
    anything is simulated."""
    runner = Runner(TINY, progress=False)
    points = experiment_points(("cornell",), choices=CHOICES)
    units = {key: runner._units(p) for key, p in points.items()}
    assert len({tuple(u) for u in units.values()}) == 1
    # the BVH leaf sizes trace a population each, on the same streams (checked above)
    leaf = next(c for c in CHOICES if c.field == "frame.bvh_leaf_size")
    trees = {runner._key(p) for (name, *_), p in points.items() if name == leaf.name}
    assert len(trees) == len(leaf.options)
    runner.close()


@pytest.mark.slow
def test_the_section_on_a_tiny_frame(tmp_path: Path) -> None:
    assembly = next(c for c in CHOICES if c.name == "assembly")
    leakage = Choice(
        "leakage", "energy.leakage_mw_per_mm2", ("10", "30"), quick=True, figures=("T7",)
    )
    runner = Runner(TINY, progress=False)
    try:
        result = open_choices.run(runner, tmp_path, choices=[assembly, leakage, MISSING])
        roles = open_choices.option_points(assembly, "in_place", "cornell")
        # T5's trend: steady cycles at N = 8 / at N = 12, paired on the same streams
        trend = runner.ratio(roles["low"], roles["base"], steady_cycles).value
    finally:
        runner.close()
    table = result.tables["open_choices"]
    for choice in (assembly, leakage, MISSING):
        rows = table[table["choice"] == choice.name]
        assert [o.split(" ")[0] for o in rows["option"]] == list(choice.options)
    assert (table[table["choice"] == "made up"][list(COLUMNS)] == "not in this build").all().all()
    shown = table[table["choice"] == "assembly"]
    assert not shown[list(COLUMNS)].isin(["not in this build", "not in --quick"]).any().any()
    assert "(preset)" in shown["option"].iloc[0]
    detail = result.tables["per_scene"]
    assert set(detail["choice"]) == {"assembly", "leakage"}  # nothing simulated for MISSING
    for column in ("T1 simple (x neighbours)", "T5 fps(12)/fps(8) (x)", "T8 speedup (x)"):
        assert (detail[detail["choice"] == "assembly"][column] > 0).all()
    in_place = detail[(detail["choice"] == "assembly") & (detail["option"] == "in_place")]
    assert in_place["T5 fps(12)/fps(8) (x)"].tolist() == [trend]
    # leakage moves the power, not the cycles: the same speedup to the last digit
    power = detail[detail["choice"] == "leakage"].set_index("option")
    assert power.loc["10", "T7 speedup (x)"] == power.loc["30", "T7 speedup (x)"]
    assert power.loc["30", "T7 mW/core"] > power.loc["10", "T7 mW/core"]
    assert "not in this build: made up" in " ".join(result.notes).lower()
