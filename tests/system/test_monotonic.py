"""Monotonicity that must hold by construction, as property tests over configurations on a
tiny workload: a slower DRAM, a longer interconnect delay or fewer banks never make a run
faster.

"By construction" holds for the figure as a whole, not cycle for cycle: the blocks arbitrate
greedily (FIFO bank ports, first-free mux slots, FR-FCFS DRAM), and a greedy schedule has
Graham-style anomalies, where making one request later reorders a queue so that a later one
finishes earlier. Such reorderings move a run by a few cycles (5 in 68,000 in the worst case
seen), so each property allows `ANOMALY` of the total; a real inversion (a slower part
winning by a margin) fails.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from streamray_des.machine.config import load_config
from streamray_des.machine.system import run_machine
from tests.system.conftest import tiny_jobs

SIDE = 8
ANOMALY = 0.001  # fraction of the total cycles a greedy-arbitration reordering may move it
SETTINGS = settings(
    max_examples=6,
    deadline=None,
    derandomize=True,
    phases=[Phase.explicit, Phase.generate, Phase.target],
    suppress_health_check=[HealthCheck.too_slow],
)
pytestmark = pytest.mark.slow

bases = st.fixed_dictionaries(
    {
        "simd_width": st.sampled_from([8, 12]),
        "interconnect": st.sampled_from(["neighbours", "full", "simple"]),
        "integer_units": st.sampled_from(["ray_engine", "filter_engine"]),
        "interconnect_delay_cycles": st.integers(1, 2),
        "buffer_kb": st.sampled_from([4, 512]),  # 4 KB: misses to DRAM (42 records resident)
    }
)


def cycles(base: dict, *extra: str) -> int:
    overrides = ["cores=1", f"stream_size={SIDE}x{SIDE}", *(f"{k}={v}" for k, v in base.items())]
    config = load_config(overrides=[*overrides, *extra])
    return run_machine(config, tiny_jobs("cornell", SIDE)).cycles


def not_faster(slower: int, faster: int) -> bool:
    """`slower` is not below `faster` by more than a greedy-arbitration anomaly."""
    return slower >= faster * (1 - ANOMALY)


@SETTINGS
@given(bases, st.sampled_from([1.5, 2.0, 4.0]))
def test_slower_dram_is_never_faster(base: dict, factor: float) -> None:
    assert not_faster(cycles(base, f"dram.tck_ns={1.25 * factor}"), cycles(base))


@SETTINGS
@given(bases, st.integers(1, 20))
def test_longer_dram_timings_are_never_faster(base: dict, extra: int) -> None:
    slower = [f"dram.CL={11 + extra}", f"dram.tRCD={11 + extra}", f"dram.tRP={11 + extra}"]
    assert not_faster(cycles(base, *slower), cycles(base))


@SETTINGS
@given(bases, st.integers(1, 2))
def test_longer_interconnect_delay_is_never_faster(base: dict, more: int) -> None:
    delay = base["interconnect_delay_cycles"]
    assert not_faster(cycles(base, f"interconnect_delay_cycles={delay + more}"), cycles(base))


@SETTINGS
@given(bases, st.sampled_from([(1, 2), (1, 4), (2, 4), (2, 5)]))
def test_fewer_banks_is_never_faster(base: dict, multiples: tuple[int, int]) -> None:
    """Banks B = k N (k = 1, 2, 4, ...; B <= 64). With B a multiple of N, slot i's AGU is
    lane i mod N whatever B, so more banks only remove bank conflicts. (B = 16 at N = 12
    is not covered on purpose: banks 12-15 share AGUs 0-3, which then compute twice the
    addresses, a real cost of a bank count that is not a multiple of N.)"""
    lanes = base["simd_width"]
    fewer, more = (min(64 // lanes, k) * lanes for k in multiples)
    assert not_faster(cycles(base, f"banks={fewer}"), cycles(base, f"banks={more}"))
