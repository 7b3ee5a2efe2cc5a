"""Two fidelities, one model: fast (one event per SIMD group on the compute side, the
blocks' shared logics without SimPy) against detailed (every AGU lane, bank port and mux a
SimPy block, one message per element): total cycles within 2%, identical operation counts."""

from __future__ import annotations

import itertools

import pytest

from streamray_des.config import load_config
from streamray_des.results import summarize
from streamray_des.system import run_machine
from tests.system.conftest import tiny_jobs

SIDE = 8


def both(scene: str, *overrides: str) -> tuple:
    config = load_config(overrides=["cores=1", f"stream_size={SIDE}x{SIDE}", *overrides])
    jobs = tiny_jobs(scene, SIDE)
    return tuple(
        summarize(run_machine(config, jobs, mode), scene=scene, streams_total=len(jobs))
        for mode in ("fast", "detailed")
    )


#: Stall cycles by cause may differ by this fraction of the run's cycles: the fast path books
#: a gather's whole chain when the AFU accepts it, so a mux slot two transfers want goes to the
#: one booked first rather than the one ready first (components.fast_pricing; SYSTEM.md).
STALL_TOLERANCE = 0.01


def assert_agree(fast, detailed) -> None:
    assert abs(fast.cycles - detailed.cycles) <= 0.02 * detailed.cycles
    assert fast.op_counts == detailed.op_counts
    assert fast.busy_cycles == detailed.busy_cycles


def assert_stalls_agree(fast, detailed) -> None:
    assert fast.stall_cycles.keys() == detailed.stall_cycles.keys()
    for cause, cycles in detailed.stall_cycles.items():
        assert abs(fast.stall_cycles[cause] - cycles) <= STALL_TOLERANCE * detailed.cycles, cause


SUITE = list(
    itertools.product(
        ["cornell", "conf", "rtrt"],
        [8, 12, 16],
        ["neighbours", "simple"],
        ["ray_engine", "filter_engine"],
    )
)
#: The suite's entry the quick loop (``-m "not slow"``) keeps.
SMALL = ("cornell", 8, "neighbours", "ray_engine")


@pytest.mark.parametrize(
    ("scene", "simd", "interconnect", "placement"),
    [entry if entry == SMALL else pytest.param(*entry, marks=pytest.mark.slow) for entry in SUITE],
)
def test_fast_and_detailed_agree_on_the_suite(
    scene: str, simd: int, interconnect: str, placement: str
) -> None:
    fast, detailed = both(
        scene, f"simd_width={simd}", f"interconnect={interconnect}", f"integer_units={placement}"
    )
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)
    if interconnect == "simple" and placement == "filter_engine":
        # lane-sent addresses with bank copies: the message path, exactly detailed's order
        assert fast.cycles == detailed.cycles
        assert fast.stall_cycles == detailed.stall_cycles


@pytest.mark.slow
def test_fast_and_detailed_agree_on_a_multicore_machine() -> None:
    """Three cores sharing the DRAM and the work queue: same hand-outs, cycles, op counts."""
    config = load_config(overrides=["cores=3", f"stream_size={SIDE}x{SIDE}"])
    jobs = tiny_jobs("cornell", SIDE, spp=6)
    runs = [run_machine(config, jobs, mode) for mode in ("fast", "detailed")]
    assert runs[0].handed == runs[1].handed
    assert {core for _stream, core, _cycle in runs[0].handed} == {0, 1, 2}
    fast, detailed = (summarize(r, scene="cornell", streams_total=len(jobs)) for r in runs)
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("simd", "buffer_kb", "placement"),
    [(8, 4, "ray_engine"), (12, 4, "filter_engine"), (16, 2, "ray_engine")],
)
def test_fast_and_detailed_agree_with_capacity_misses(
    simd: int, buffer_kb: int, placement: str
) -> None:
    """A buffer far smaller than the stream: most accesses miss to DRAM (the message path)."""
    config = load_config(
        overrides=[
            "cores=1",
            "stream_size=16x16",
            f"simd_width={simd}",
            f"buffer_kb={buffer_kb}",
            f"integer_units={placement}",
        ]
    )
    jobs = tiny_jobs("cornell", 16)
    fast, detailed = (
        summarize(run_machine(config, jobs, mode), scene="cornell", streams_total=len(jobs))
        for mode in ("fast", "detailed")
    )
    assert detailed.buffer_hit_rate < 0.5
    assert fast.buffer_hit_rate == detailed.buffer_hit_rate
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)
