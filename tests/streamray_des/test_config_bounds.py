"""Every numeric config key, driven with non-finite, negative, zero and huge values (from
``--set``, a ``--config`` file and a sweep axis): either a one-line `ConfigError` naming the
key and the reason, or a config whose every number is finite and within its bounds, whose
derived clocks work and whose JSON is strict."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from components.dram import DramClocks
from streamray_des.cli import main
from streamray_des.kernel.params import (
    CYCLES_CEILING,
    PARAMETER_CEILING,
    TCK_CEILING,
    ConfigError,
    describe,
)
from streamray_des.machine.config import MIRRORS, SHORT_NAMES, ArchConfig, load_config
from streamray_des.machine.system import block_configs

_MIRRORED = {f"{section}.{name}" for section, name in MIRRORS}
#: Every numeric leaf parameter a user may set (repeats of another section's field excluded).
NUMERIC_KEYS = sorted(
    doc.name
    for doc in describe(ArchConfig())
    if isinstance(doc.value, int | float)
    and not isinstance(doc.value, bool)
    and doc.name not in _MIRRORED
)
_SHORT = {dotted: short for short, dotted in SHORT_NAMES.items()}

EXTREMES = st.sampled_from(
    [math.nan, math.inf, -math.inf, -1, -1e300, 0, 0.0, 1e300, 10**30, 2**63, 2**64 + 1]
)
VALUES = EXTREMES | st.integers() | st.floats()


def _toml_value(value: float | int) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return repr(value)


def _check_refusal(error: ConfigError, source: str, names: set[str]) -> None:
    """One line from `source` naming the key (as its field, or, for a rule across fields
    found in a file, in the reason)."""
    line = str(error)
    assert "\n" not in line and error.reason
    assert error.source == source
    leaf = next(iter(names)).split(".")[-1]
    assert error.field in names or (source != "--set" and leaf in error.reason), line


def _check_valid(arch: ArchConfig) -> None:
    for name, value in ((d.name, d.value) for d in describe(arch)):
        if isinstance(value, float):
            assert math.isfinite(value), name
        if isinstance(value, int | float) and not isinstance(value, bool):
            assert value <= max(PARAMETER_CEILING, TCK_CEILING, CYCLES_CEILING), name
    json.dumps(arch.to_dict(), allow_nan=False)
    block_configs(arch)
    assert arch.clock().period_ns > 0
    ratio = DramClocks(arch.core.clock_mhz, arch.dram.tck_ns).core_to_dram
    assert ratio.numerator < 2**31 and ratio.denominator < 2**31


@given(key=st.sampled_from(NUMERIC_KEYS), value=VALUES)
@settings(max_examples=400, deadline=None)
def test_set_refuses_cleanly_or_gives_a_valid_config(key: str, value: float | int) -> None:
    name = _SHORT.get(key, key)
    try:
        arch = load_config(overrides=[f"{name}={_toml_value(value)}"])
    except ConfigError as error:
        _check_refusal(error, "--set", {name, key})
        return
    _check_valid(arch)


@given(key=st.sampled_from(NUMERIC_KEYS), value=EXTREMES)
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
def test_config_file_refuses_cleanly_or_gives_a_valid_config(
    tmp_path: Path, key: str, value: float | int
) -> None:
    section, leaf = key.split(".")
    path = tmp_path / "arch.toml"
    path.write_text(f"[{section}]\n{leaf} = {_toml_value(value)}\n")
    try:
        arch = load_config(path)
    except ConfigError as error:
        _check_refusal(error, str(path), {key})
        return
    _check_valid(arch)


@pytest.mark.parametrize(
    ("assignment", "reason"),
    [
        ("clock_mhz=nan", "must be a finite number of MHz, got nan"),
        ("dram.tck_ns=nan", "must be a finite number of ns, got nan"),
        ("clock_mhz=1e300", "must be <= 10,000 MHz (10 GHz, past any CMOS logic clock)"),
        ("cores=100000000", "must be <= 256 cores (16x the paper's 16"),
        ("energy.fp_add_pj_45nm=inf", "must be a finite number of pJ, got inf"),
        ("dram.CL=2000000", "must be <= 1,000,000 tCK (1.25 ms at DDR3-1600"),
        ("ray_buffer.buffer_access_cycles=5000", "must be <= 1,000 cycles (100x the slowest"),
        ("frame.width_px=100000", "must be <= 16,384 pixels"),
    ],
)
def test_simulate_refuses_out_of_range_numbers_before_any_work(
    assignment: str, reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "cornell", "--set", assignment]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and reason in err[0], err


def test_clock_ratio_terms_stay_within_64_bit_conversions() -> None:
    with pytest.raises(ConfigError, match="terms past 10,000,000"):
        load_config(overrides=["clock_mhz=123.456789"])
    load_config(overrides=["clock_mhz=333.333"])  # three decimals are fine


def test_sweep_axis_with_nan_fails_the_up_front_check(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('job = "simulate"\nscene = "cornell"\n[axes]\nclock_mhz = [500, nan]\n')
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "must be a finite number of MHz" in err[0], err


@pytest.mark.slow
@pytest.mark.parametrize(
    "assignment",
    [
        "clock_mhz=10000",
        "execution_units.sqrt_latency_cycles=1000",
        "dram.tREFI=1000000",
        "energy.dram_burst_pj=1000000000",
        "frame.samples_per_pixel=65536",
    ],
)
def test_a_config_at_a_ceiling_simulates_to_strict_json(assignment: str, tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    argv = ["simulate", "cornell", "--width", "8", "--height", "8", "--set", assignment]
    assert main([*argv, "--json", str(out)]) == 0
    json.loads(out.read_text(), parse_constant=lambda token: pytest.fail(f"{token} in JSON"))
