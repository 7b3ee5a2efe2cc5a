"""Ray records across banks (`ray_buffer.record_layout = "across_banks"`) in the whole
machine: fast against detailed as `test_fidelity` compares them, and the layout's cost
where the paper puts it (the simple interconnect's bank copies)."""

from __future__ import annotations

import pytest

from tests.system.test_fidelity import assert_agree, assert_stalls_agree, both, fast_summary, runs

ACROSS = "ray_buffer.record_layout=across_banks"
#: The memory side's activity counts, which both fidelities count alike.
MEMORY_COUNTS = (
    "afu.address_computations",
    "afu.addresses_received",
    "afu.bank_requests",
    "ray_buffer.hits",
    "ray_buffer.misses",
    "ray_buffer.bank_accesses",
    "ray_buffer.bank_copies",
    "ray_buffer.dram_reads",
    "interconnect.mux_transfers",
    "interconnect.operands",
    "interconnect.results",
)


def memory_counts(run) -> dict[str, float]:
    """The run's `MEMORY_COUNTS` (one core: top-level names)."""
    counters = dict(zip(run.counters["name"].astype(str), run.counters["value"], strict=True))
    return {name: counters[name] for name in MEMORY_COUNTS}


#: (scene, N, interconnect, placement, stream assembly)
CASES = [
    ("cornell", 8, "neighbours", "ray_engine", "in_place"),
    ("cornell", 8, "simple", "ray_engine", "in_place"),
    ("cornell", 12, "neighbours", "filter_engine", "in_place"),
    ("cornell", 12, "simple", "filter_engine", "in_place"),
    ("cornell", 12, "neighbours", "filter_engine", "aligned"),
    ("conf", 12, "neighbours", "ray_engine", "aligned"),
    ("conf", 16, "full", "ray_engine", "in_place"),
    ("rtrt", 12, "simple", "ray_engine", "in_place"),
]
QUICK = {CASES[0], CASES[1], CASES[4]}


@pytest.mark.parametrize(
    ("scene", "simd", "interconnect", "placement", "assembly"),
    [case if case in QUICK else pytest.param(*case, marks=pytest.mark.slow) for case in CASES],
)
def test_fast_and_detailed_agree_with_records_across_banks(
    scene: str, simd: int, interconnect: str, placement: str, assembly: str
) -> None:
    options = (
        f"simd_width={simd}",
        f"interconnect={interconnect}",
        f"integer_units={placement}",
        f"afu.stream_assembly={assembly}",
    )
    fast, detailed = both(scene, *options, ACROSS)
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)
    fast_run, detailed_run = runs(scene, *options, ACROSS)
    assert memory_counts(fast_run) == memory_counts(detailed_run)
    one_bank = fast_summary(scene, *options)
    assert fast.op_counts == one_bank.op_counts  # the same kernels' work, moved differently


def test_the_default_layout_is_one_bank_and_moves_nothing() -> None:
    default = fast_summary("cornell", "simd_width=8")
    explicit = fast_summary("cornell", "simd_width=8", "ray_buffer.record_layout=one_bank")
    assert (default.cycles, default.stall_cycles) == (explicit.cycles, explicit.stall_cycles)


def test_records_across_banks_cost_the_simple_interconnect_copies() -> None:
    """Under simple, every block outside the lane's own bank is copied: with records across
    banks an element that reads two blocks needs a copy even when its first block is in its
    own bank, so the buffer makes more copies than with whole records in one bank."""
    counts = {}
    for layout in ("one_bank", "across_banks"):
        run = fast_summary("cornell", "simd_width=8", "interconnect=simple",
                           f"ray_buffer.record_layout={layout}")  # fmt: skip
        counters = run.frames["counters"]
        copies = counters["name"].astype(str).str.endswith("ray_buffer.bank_copies")
        counts[layout] = int(counters.loc[copies, "value"].sum())
    assert counts["across_banks"] > counts["one_bank"]
