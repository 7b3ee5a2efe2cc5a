"""Two fidelities, one model: fast (one event per SIMD group on the compute side, the
blocks' shared logics without SimPy) against detailed (every AGU lane, bank port and mux a
SimPy block, one message per element): total cycles within 2%, identical operation counts."""

from __future__ import annotations

import functools
import itertools
from typing import Any

import pytest

from streamray_des.analysis.results import summarize
from streamray_des.machine.config import ArchConfig, load_config
from streamray_des.machine.system import MachineRun, run_machine
from tests.system.conftest import tiny_jobs

SIDE = 8
MODES = ("fast", "detailed")


@functools.cache
def _run(scene: str, config: ArchConfig, mode: str) -> MachineRun:
    """One fidelity's run of `scene`'s tiny stream, kept by the resolved configuration: every
    check that asks for the same machine, however its overrides are spelt, shares it."""
    return run_machine(config, tiny_jobs(scene, SIDE), mode)


def runs(
    scene: str, *overrides: str, preset: str = "paper", modes: tuple[str, ...] = MODES
) -> tuple[MachineRun, ...]:
    """The runs of `scene`'s tiny stream in `modes` (fast, then detailed, by default)."""
    config = load_config(
        preset_name=preset, overrides=["cores=1", f"stream_size={SIDE}x{SIDE}", *overrides]
    )
    return tuple(_run(scene, config, mode) for mode in modes)


def both(scene: str, *overrides: str, modes: tuple[str, ...] = MODES) -> tuple:
    """The runs' summaries (`runs`)."""
    jobs = tiny_jobs(scene, SIDE)
    return tuple(
        summarize(run, scene=scene, streams_total=len(jobs))
        for run in runs(scene, *overrides, modes=modes)
    )


def fast_summary(scene: str, *overrides: str) -> Any:
    """The fast run's summary alone, for a baseline whose detailed run no check reads."""
    return both(scene, *overrides, modes=("fast",))[0]


#: Stall cycles by cause may differ by this fraction of the run's cycles: the fast path books
#: a result's route when its lane sends it, so a mux slot a result and a later-booked operand
#: want goes to the one booked first rather than the one ready first, and a group's lane-sent
#: addresses and their reads are booked when the group issues (components.fast_pricing).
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


#: Aligned stream assembly (`afu.stream_assembly`): bank copies on neighbours, one hop at most.
ALIGNED = list(itertools.product(["cornell", "conf", "rtrt"], [8, 12, 16], ["ray_engine"]))
ALIGNED += [("cornell", 12, "filter_engine"), ("conf", 16, "filter_engine")]


@pytest.mark.parametrize(
    ("scene", "simd", "placement"),
    [
        entry
        if entry == ("cornell", 8, "ray_engine")
        else pytest.param(*entry, marks=pytest.mark.slow)
        for entry in ALIGNED
    ],
)
def test_fast_and_detailed_agree_under_aligned_stream_assembly(
    scene: str, simd: int, placement: str
) -> None:
    options = (f"simd_width={simd}", f"integer_units={placement}")
    fast, detailed = both(scene, *options, "afu.stream_assembly=aligned")
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)
    in_place = fast_summary(scene, *options)
    assert fast.op_counts == in_place.op_counts  # the same work, only moved differently


@pytest.mark.parametrize(
    ("simd", "buffer_kb"), [(8, 4), pytest.param(12, 512, marks=pytest.mark.slow)]
)
def test_aligned_fast_mode_is_monotonic_in_the_interconnect_delay(
    simd: int, buffer_kb: int
) -> None:
    """Under aligned stream assembly a longer hop delay makes results reach the AFU after the
    next step's gathers. The fast AFU once booked those results only after the step's whole
    gather chain, so bank copies never waited for them: N = 8, 4 KB, fast ran 48,722 cycles
    at delay 1 and 48,473 at delay 2 (detailed 48,563 and 49,377). Now each pending result is
    booked in time order with the gathers (`price_gathers_in_order`): 48,744 and 49,665."""
    options = (
        f"simd_width={simd}", f"buffer_kb={buffer_kb}", "interconnect=neighbours",
        "afu.stream_assembly=aligned",
    )  # fmt: skip
    one = both("cornell", *options, "interconnect_delay_cycles=1")
    two = both("cornell", *options, "interconnect_delay_cycles=2")
    for fast, detailed in (one, two):
        assert_agree(fast, detailed)
        assert_stalls_agree(fast, detailed)
    (fast_one, detailed_one), (fast_two, detailed_two) = one, two
    assert detailed_two.cycles > detailed_one.cycles
    assert fast_two.cycles > fast_one.cycles
    assert fast_two.cycles - fast_one.cycles == pytest.approx(
        detailed_two.cycles - detailed_one.cycles, rel=0.25
    )


#: Every link of `LinkConfig` longer than its default, each by a different amount.
LONG_LINKS = (
    "links.control_to_afu=2",
    "links.control_to_kernel=3",
    "links.kernel_to_control=2",
    "links.acks_to_control=4",
    "links.control_to_scratchpad=2",
    "links.scratchpad_to_interconnect=3",
    "links.afu_to_buffer=2",
    "links.bank_to_interconnect=3",
    "links.interconnect_to_afu=2",
    "links.interconnect_to_lane=4",
    "links.lane_to_interconnect=3",
    "links.to_dram=2",
    "links.from_dram=3",
)


#: Each interconnect with each placement; all but the default machine's pair are slow.
VARIANTS_AND_PLACEMENTS = [
    ("neighbours", "ray_engine"),
    pytest.param("neighbours", "filter_engine", marks=pytest.mark.slow),
    pytest.param("simple", "ray_engine", marks=pytest.mark.slow),
    pytest.param("simple", "filter_engine", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("interconnect", "placement"), VARIANTS_AND_PLACEMENTS)
def test_fast_and_detailed_agree_with_every_link_longer(interconnect: str, placement: str) -> None:
    """Both fidelities read every link latency from the config's `links` section (the fast
    path's compiled pricing included): longer links move both, and they still agree."""
    options = (f"interconnect={interconnect}", f"integer_units={placement}")
    fast, detailed = both("cornell", *options, *LONG_LINKS)
    assert_agree(fast, detailed)
    assert_stalls_agree(fast, detailed)
    base_fast, base_detailed = both("cornell", *options)
    assert detailed.cycles > base_detailed.cycles
    assert fast.cycles - base_fast.cycles == pytest.approx(
        detailed.cycles - base_detailed.cycles, rel=0.1
    )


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


#: Register files of 4 records (1 KB of 256-byte records): a step of the 8x8 stream puts
#: up to 8 elements on each of 8 lanes, so most steps spill (458 records on cornell).
SPILLS = ("simd_width=8", "filter_accelerator.register_file_kb=1",
          "filter_accelerator.record_bytes=256")  # fmt: skip


@pytest.mark.parametrize(("interconnect", "placement"), VARIANTS_AND_PLACEMENTS)
def test_fast_and_detailed_agree_when_register_files_spill(
    interconnect: str, placement: str
) -> None:
    """Spill passes booking the lanes' bank ports among the scatters and gathers
    (`filter_accelerator.book_spill_pass`), in both fidelities."""
    options = (*SPILLS, f"interconnect={interconnect}", f"integer_units={placement}")
    for run in runs("cornell", *options):
        spilled = sum(v for n, v in run.counter_values().items() if n.endswith("spill_records"))
        assert spilled == 458, run.mode
    fast, detailed = both("cornell", *options)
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


# =============================================================================== ratios
def steady_cycles(run: MachineRun) -> int:
    """A one-stream run's cycles after its first fill (the figure experiments take ratios of)."""
    (core,) = run.cores
    return run.cycles - core.log.first_fill_wait


#: The ratios the experiments report, each as (configurations, function of their steady
#: cycles): Table 1's full and simple interconnects over neighbours (cycles), Table 7's
#: filter-engine over ray-engine AGUs, Table 8's 750 MHz speedup (delay doubled).
RATIOS = {
    "full/neighbours": (("interconnect=full",), lambda base, other: other / base),
    "simple/neighbours": (("interconnect=simple",), lambda base, other: other / base),
    "table7 filter_engine/ray_engine": (
        ("integer_units=filter_engine",),
        lambda base, other: other / base,
    ),
    "table8 speedup": ((), lambda base, other: 1.5 * base / other),
}


def ratio_cases() -> list:
    """Every ratio on cornell at N = 8, 12, 16 (a stream of the larger scenes costs minutes
    in detailed mode). Fast over detailed, measured (`benchmarks/fidelity_ratios.py`):
    full/neighbours, simple/neighbours and
    Table 8's speedup within 0.01% at each N, Table 7's filter-engine/ray-engine -0.16%,
    -0.16%, -0.07% (lane-sent addresses reach a bank in lane order in fast mode)."""
    return [
        pytest.param("cornell", simd, name, marks=pytest.mark.slow, id=f"cornell-{simd}-{name}")
        for simd, name in itertools.product([8, 12, 16], RATIOS)
    ]


@pytest.mark.parametrize(("scene", "simd", "ratio"), ratio_cases())
def test_fast_and_detailed_agree_on_the_ratios_the_experiments_report(
    scene: str, simd: int, ratio: str
) -> None:
    """Fast mode's cycles may be 2% off detailed's; the experiments' effects are 4-7%, so
    their ratios must agree far closer: within 0.5%."""
    overrides, of = RATIOS[ratio]
    base = runs(scene, f"simd_width={simd}")
    if ratio == "table8 speedup":
        other = runs(scene, f"simd_width={simd}", preset="paper_750mhz")
    else:
        other = runs(scene, f"simd_width={simd}", *overrides)
    fast, detailed = (
        of(steady_cycles(b), steady_cycles(o)) for b, o in zip(base, other, strict=True)
    )
    assert fast == pytest.approx(detailed, rel=0.005)
