"""Oracle SIMD utilisation: hand-worked values, what holds by construction, and the claim that
one recording serves every SIMD width."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
from workload_strategies import stream_steps

from scenes import load_scene
from scenes.model import RenderSettings
from workloads.recorder import STAGE_NAMES
from workloads.tracer import StreamTracer, Tile
from workloads.utilization import (
    PAPER_TABLE3,
    PAPER_TABLE4,
    LaneTally,
    lanes_offered,
    paper_table4,
    step_utilization,
)
from workloads.workload_format import StreamSteps, steps_from_pass

PAPER_CSV = Path(__file__).parents[2] / "experiments" / "paper" / "table4_utilization_secondary.csv"


def test_hand_worked_single_step() -> None:
    # one step of 12 rays: 8 lanes x 2 groups, 12 x 1, 16 x 1
    assert step_utilization(np.array([12]), 8) == 0.75
    assert step_utilization(np.array([12]), 12) == 1.0
    assert step_utilization(np.array([12]), 16) == 0.75
    assert lanes_offered(np.array([1, 8, 9, 16, 17]), 8).tolist() == [8, 8, 16, 16, 24]
    assert step_utilization(np.array([3, 5]), 4) == 8 / 12


def test_tally_hand_worked() -> None:
    tally = LaneTally((8, 16))
    # generation 0: traversal 20 rays; generation 1: traversal 4, shading 9
    tally.add_counts(np.array([0, 0, 2]), np.array([0, 1, 1]), np.array([20, 4, 9]))
    assert tally.utilization(8, "all") == {"traversal": 24 / 32, "intersection": 1.0,
                                           "shading": 9 / 16}  # fmt: skip
    assert tally.utilization(16, "secondary") == {"traversal": 4 / 16, "intersection": 1.0,
                                                  "shading": 9 / 16}  # fmt: skip
    assert tally.groups[0, 0].tolist() == [4, 3]


@settings(max_examples=40, deadline=None)
@given(stream_steps, st.integers(1, 8), st.integers(1, 4))
def test_properties_by_construction(steps: StreamSteps, base: int, multiple: int) -> None:
    widths = (1, base, base * multiple)
    tally = LaneTally(widths)
    tally.add(steps)
    for rays in ("all", "secondary"):
        assert all(u == 1.0 for u in tally.utilization(1, rays).values())
        small, large = tally.utilization(base, rays), tally.utilization(base * multiple, rays)
        for stage in STAGE_NAMES:
            assert 0.0 < large[stage] <= small[stage] <= 1.0  # N | M => U_N >= U_M
    # the tally agrees with the step-by-step definition
    secondary = steps.generation >= 1
    for s, stage in enumerate(STAGE_NAMES):
        chosen = (steps.stage == s) & secondary
        assert tally.utilization(base, "secondary")[stage] == step_utilization(
            steps.n_in[chosen], base
        )


def test_twelve_is_not_ordered_against_eight_or_sixteen() -> None:
    """Why only divisibility is asserted: U_12 can beat U_8 and lose to U_16."""
    assert step_utilization(np.array([12]), 12) > step_utilization(np.array([12]), 8)
    assert step_utilization(np.array([16]), 12) < step_utilization(np.array([16]), 16)


@pytest.fixture(scope="module")
def cornell_tracers() -> dict[int, StreamTracer]:
    scene = load_scene("cornell")
    render = RenderSettings(64, 64, 2, 6)
    first = StreamTracer(scene, render, seed=3, simd_width=8, stream_size=(32, 32))
    return {
        8: first,
        16: StreamTracer(scene, render, 3, simd_width=16, stream_size=(32, 32), bvh=first.bvh),
    }


def test_one_recording_serves_every_width(cornell_tracers: dict[int, StreamTracer]) -> None:
    """The filter sequence does not depend on N: recording at 8 and at 16 gives the same
    steps, and the tracer's own lane counts at each N equal those recomputed from n_in."""
    tile = Tile(16, 16, 32, 32)
    results = {n: tracer.trace_pass(tile, 1, record=True) for n, tracer in
               cornell_tracers.items()}  # fmt: skip
    recorded = {n: steps_from_pass(0, r, 0) for n, r in results.items()}
    assert recorded[8].equals(recorded[16])
    tally = LaneTally((8, 16))
    tally.add(recorded[8])
    for w, n in enumerate((8, 16)):
        assert tally.used[0].tolist() == results[n].lanes[:, 0].tolist()
        assert tally.offered[0, :, w].tolist() == results[n].lanes[:, 1].tolist()


def test_widths_and_stream_sizes_on_a_small_scene(
    cornell_tracers: dict[int, StreamTracer],
) -> None:
    """Per stage, utilisation falls as the SIMD width grows (U_8 > U_12 > U_16: U_8 >= U_16
    holds by construction, the strict order and U_12's place do not) and rises with the
    stream size (32x32 streams fill more groups than 16x16 ones). Measured on cornell
    64x64 at 2 spp, secondary T/I/S: 16x16 U_8 .575/.351/.861, U_16 .377/.193/.727; 32x32
    U_8 .658/.444/.960, U_16 .463/.264/.918."""
    tracer = cornell_tracers[8]
    tallies = {}
    for size in (16, 32):
        tally = LaneTally((8, 12, 16))
        for y0 in range(0, 64, size):
            for x0 in range(0, 64, size):
                for sample in range(2):
                    result = tracer.trace_pass(Tile(x0, y0, size, size), sample, record=True)
                    assert result.recorder is not None
                    tally.add_recorded(result.recorder.records())
        tallies[size] = tally
    for rays in ("all", "secondary"):
        for size, tally in tallies.items():
            u8, u12, u16 = (tally.utilization(n, rays) for n in (8, 12, 16))
            for stage in STAGE_NAMES:
                assert 0 < u16[stage] < u12[stage] < u8[stage] <= 1, (size, rays, stage)
        for n in (8, 12, 16):
            small, large = (tallies[size].utilization(n, rays) for size in (16, 32))
            for stage in STAGE_NAMES:
                assert small[stage] < large[stage], (n, rays, stage)


def test_paper_figures_match_the_shared_csv() -> None:
    assert len(PAPER_TABLE4) == 18 and set(PAPER_TABLE3) == {"rtrt", "conf", "kala"}
    assert paper_table4("rtrt", 8, "64x64") == {"traversal": 0.77, "intersection": 0.55,
                                                "shading": 0.93}  # fmt: skip
    assert paper_table4("cornell", 8, "64x64") is None
    import pandas as pd

    for row in pd.read_csv(PAPER_CSV).itertuples():
        assert PAPER_TABLE4[(row.scene, row.simd, row.stream)] == (
            row.traversal_pct,
            row.intersection_pct,
            row.shading_pct,
        )


def test_disk_and_memory_paths_agree(tmp_path: Path) -> None:
    """Utilisation tallied from a written workload equals the in-memory study's."""
    from workloads.utilization import measure_utilization, tally_streams
    from workloads.workload_format import record_workload
    from workloads.workload_reader import WorkloadReader

    scene = load_scene("cornell")
    render = RenderSettings(64, 64, 1, 4)
    study = measure_utilization(scene, render, (8, 12), [(32, 32)], None, seed=1, threads=2)
    record_workload(scene, render, 12, (32, 32), None, 1, tmp_path / "w", threads=2)
    from_disk = tally_streams(WorkloadReader(tmp_path / "w"), (8, 12))
    in_memory = study.tallies["32x32"]
    assert np.array_equal(from_disk.used, in_memory.used)
    assert np.array_equal(from_disk.offered, in_memory.offered)
    rays = study.per_frame("32x32")["rays"]
    assert rays.exact and rays.value == sum(WorkloadReader(tmp_path / "w").summary["rays"])
