"""Clock conversions, exact and rounded up to the next edge."""

from __future__ import annotations

import pytest

from streamray_des.kernel.clock import Clock


def test_core_clock_conversions():
    core = Clock(500)
    assert core.period_ns == 2.0
    assert core.cycles_to_ns(7) == 14.0
    assert core.cycles_to_seconds(500_000_000) == 1.0
    assert core.ns_to_cycles(13.75) == 7  # rounds up
    assert core.ns_to_cycles(14) == 7  # exact stays exact


def test_dram_domain_rounds_up_to_next_core_cycle():
    core = Clock(500)
    ddr3 = Clock.from_period_ns(1.25)
    assert ddr3.freq_mhz == 800
    assert core.from_other_domain(11, ddr3) == 7  # 13.75 ns -> 7 cycles of 2 ns
    assert core.from_other_domain(8, ddr3) == 5  # 10 ns exactly
    assert core.from_other_domain(0, ddr3) == 0
    assert ddr3.from_other_domain(7, core) == 12  # 14 ns -> 11.2 -> 12 tCK


def test_750_mhz_has_no_float_drift():
    fast = Clock(750)
    assert fast.ns_to_cycles(4) == 3  # 4 ns * 0.75 = exactly 3 cycles
    assert fast.cycles_to_ns(3) == pytest.approx(4.0)
    assert fast.from_other_domain(3, Clock(750)) == 3


@pytest.mark.parametrize("bad", [0, -5, float("inf"), float("nan")])
def test_bad_frequency(bad):
    with pytest.raises(ValueError):
        Clock(bad)


def test_frequency_must_be_number():
    with pytest.raises(TypeError):
        Clock("500")  # type: ignore[arg-type]
