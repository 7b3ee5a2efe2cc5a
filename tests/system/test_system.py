"""The assembled machine end to end: determinism, accounting identities, energy sums."""

from __future__ import annotations

import itertools
import math

import pytest

from components.energy import energy_inputs
from streamray_des.analysis.results import summarize
from streamray_des.machine.config import load_config
from streamray_des.machine.system import run_machine
from tests.system.conftest import (
    assert_idle_is_the_logs_gaps,
    idle_from_the_log,
    tiny_jobs,
    tiny_tally,
)

SIDE = 8  # 8x8-pixel frames in 8x8 streams: small enough for the default suite


def arch(*overrides: str):
    return load_config(overrides=["cores=1", f"stream_size={SIDE}x{SIDE}", *overrides])


@pytest.mark.parametrize(
    "scene",
    ["cornell", pytest.param("conf", marks=pytest.mark.slow)],  # conf: BVH of 282k prims
)
def test_end_to_end_positive_deterministic_and_accounted(scene: str) -> None:
    jobs = tiny_jobs(scene, SIDE)
    config = arch()
    run = run_machine(config, jobs, "fast")
    first = summarize(run, scene=scene, streams_total=len(jobs), oracle=tiny_tally(scene, SIDE))
    again = summarize(
        run_machine(config, tiny_jobs(scene, SIDE), "fast"),
        scene=scene,
        streams_total=len(jobs),
        oracle=tiny_tally(scene, SIDE),
    )
    assert first.cycles > 0 and first.cycles == again.cycles
    assert first.to_dict() == again.to_dict()
    # every core-cycle is busy or one stall cause; idle is what the log shows
    assert first.busy_cycles > 0
    assert sum(first.stall_cycles.values()) == first.cycles * config.core.cores - first.busy_cycles
    assert all(v >= 0 for v in first.stall_cycles.values())
    assert_idle_is_the_logs_gaps(run, first)
    # utilisation: within (0, 1], never above the oracle (stalls only lower it)
    for stage, value in first.utilization.items():
        assert 0 < value <= first.oracle_utilization[stage] + 1e-12, stage
    assert math.isclose(sum(first.op_mix.values()), 1.0)
    assert 0 < first.buffer_hit_rate <= 1
    # throughput by hand: one core, so the machine's time is the run's; the frame is
    # frame.width_px x height_px x samples_per_pixel camera rays at the simulated rate
    (core,) = run.cores
    seconds = run.cycles / (config.core.clock_mhz * 1e6)
    assert core.log.finish == run.cycles and first.seconds == pytest.approx(seconds)
    assert core.log.primary_rays == SIDE * SIDE  # one stream of the 8x8 frame at 1 spp
    assert core.log.rays == sum(job.traced_rays for job in jobs) > core.log.primary_rays
    assert first.rays_per_second == pytest.approx(core.log.rays / seconds, rel=1e-12)
    frame = config.frame
    frame_rays = frame.width_px * frame.height_px * frame.samples_per_pixel
    assert first.fps == pytest.approx(SIDE * SIDE / (seconds * frame_rays), rel=1e-12)


#: The energy event of each counter a fast run's core and DRAM report (written out here,
#: not taken from `components.energy.COUNTER_EVENTS`); the DRAM's commands are covered by
#: its own ``dram.energy_pj``.
EVENT_OF = {
    "afu.address_computations": "agu_address",
    "ray_buffer.bank_accesses": "bank_access",
    "interconnect.mux_transfers": "mux_transfer",
    "scratchpad.scratchpad_accesses": "scratchpad_access",
    "kernel_control.microcode_reads": "microcode_read",
    **{
        f"filter_engine.lane{lane}.{counter}": event
        for lane in range(12)
        for counter, event in (
            ("ops_add_sub", "fp_add"),
            ("ops_mul", "fp_mul"),
            ("ops_reciprocal", "fp_reciprocal"),
            ("ops_sqrt", "fp_sqrt"),
            ("ops_bitmask", "bitmask"),
            ("ops_compare", "compare"),
            ("ops_address_mul", "int_mul"),
            ("ops_address_add", "int_add"),
            ("rf_reads", "rf_read"),
            ("rf_writes", "rf_write"),
            ("spill_bank_accesses", "bank_access"),
        )
    },
}


def test_energy_is_counters_times_the_table_plus_leakage_and_the_drams_own() -> None:
    jobs = tiny_jobs("cornell", SIDE)
    config = arch()
    run = run_machine(config, jobs, "fast")
    result = summarize(run, scene="cornell", streams_total=len(jobs))
    counts = run.counter_values()
    inputs = energy_inputs(config)
    # two table entries by hand: Horowitz's 45 nm FP add 0.9 pJ and mult 3.7 pJ, x (90/45)^2
    assert inputs.table["fp_add"] == pytest.approx(0.9 * 4)
    assert inputs.table["fp_mul"] == pytest.approx(3.7 * 4)
    dynamic = sum(counts[name] * inputs.table[event] for name, event in EVENT_OF.items())
    assert counts["kernel_control.microcode_reads"] > 0 and counts["dram.energy_pj"] > 0
    seconds = run.cycles / (config.core.clock_mhz * 1e6)
    leakage_mw = sum(inputs.areas.values()) * inputs.config.leakage_mw_per_mm2
    expected = dynamic + counts["dram.energy_pj"] + leakage_mw * 1e-3 * seconds * 1e12
    assert result.energy_pj == pytest.approx(expected, rel=1e-9)
    # per core, power is its energy over the run's time (the DRAM's left out)
    core_pj = expected - counts["dram.energy_pj"]
    assert result.power_mw_per_core == pytest.approx(core_pj * 1e-12 / seconds * 1e3, rel=1e-9)


def test_every_recorded_step_runs_once_and_op_counts_follow_the_records() -> None:
    jobs = tiny_jobs("cornell", SIDE)
    run = run_machine(arch(), jobs, "fast")
    ran = [step.step for step, _sent, _done in run.cores[0].log.steps]
    assert ran == [step.step for job in jobs for step in job.steps]
    result = summarize(run, scene="cornell", streams_total=len(jobs))
    # one partition op per element of every partitioned step (kernels with a partition phase)
    assert result.op_counts["partition"] > 0
    times = [(sent, done) for _s, sent, done in run.cores[0].log.steps]
    assert all(a < b for a, b in times) and all(
        b1 <= a2 for (_, b1), (a2, _) in itertools.pairwise(times)
    )


def test_multicore_shares_the_work_queue_and_is_not_slower() -> None:
    jobs = tiny_jobs("cornell", SIDE, spp=4)
    one = run_machine(arch(), jobs, "fast")
    four = run_machine(arch("cores=4"), jobs, "fast")
    handed = sorted(stream for stream, _core, _cycle in four.handed)
    assert handed == sorted(job.stream_id for job in jobs)  # each stream to exactly one core
    assert {core for _s, core, _c in four.handed} == {0, 1, 2, 3}
    assert four.cycles < one.cycles
    result = summarize(four, scene="cornell", streams_total=len(jobs))
    assert sum(result.stall_cycles.values()) == 4 * four.cycles - result.busy_cycles
    assert_idle_is_the_logs_gaps(four, result)
    # the cores that ran out of streams first idle the longest: to the last core's finish
    idle = idle_from_the_log(four)
    for core in four.cores:
        assert idle[core.core] >= four.cycles - core.log.finish


def test_slower_parts_make_the_default_machine_slower() -> None:
    """The monotonicity properties (test_monotonic.py, slow) on the default machine."""
    jobs = tiny_jobs("cornell", SIDE)

    def cycles(*extra: str) -> int:
        return run_machine(arch(*extra), jobs).cycles

    base = cycles()
    assert cycles("dram.tck_ns=2.5") > base
    assert cycles("interconnect_delay_cycles=2") > base
    assert cycles("banks=12", "simd_width=12") >= cycles("banks=24", "simd_width=12")


def test_a_warm_plan_cache_and_a_shared_one_change_no_count() -> None:
    """Kernel control's compiled plans are shared by every run and core of the process
    (`fast_compute._PLAN_CACHES`): a run on a cold cache, on a cache another workload warmed, and
    on one a second core shares give the same cycles and counts for the same streams."""
    from components import fast_compute

    jobs = tiny_jobs("cornell", SIDE, spp=2)
    others = tiny_jobs("cornell", SIDE, spp=1, seed=5)

    fast_compute._PLAN_CACHES.clear()
    cold = run_machine(arch(), jobs, "fast")
    run_machine(arch(), others, "fast")
    warm = run_machine(arch(), jobs, "fast")
    assert cold.cycles == warm.cycles and cold.counter_values() == warm.counter_values()
    assert cold.cores[0].kernel_causes == warm.cores[0].kernel_causes
    # two cores on one cache: each counts its own requests' groups, which add up to one core's
    two = run_machine(arch("cores=2"), jobs, "fast").counter_values()
    one = cold.counter_values()
    for name in ("groups_issued", "microcode_reads", "requests"):
        assert two[f"core0.kernel_control.{name}"] > 0
        total = two[f"core0.kernel_control.{name}"] + two[f"core1.kernel_control.{name}"]
        assert total == one[f"kernel_control.{name}"], name


def test_driving_the_dram_ahead_to_the_horizon_changes_no_count(monkeypatch) -> None:
    """The fast DRAM is driven ahead of the other logics up to `FastEngine.horizon`, by the
    lookaheads the system builder gives them. With every lookahead 0 it is driven only up to
    the next pending batch (an event per activity beyond): same cycles and counts, on one
    core and on two sharing the DRAM, and with two DRAM channels."""
    from streamray_des.kernel.fast_engine import FastEngine

    jobs = tiny_jobs("cornell", SIDE, spp=2)
    add = FastEngine.add

    def runs(*extra: str) -> list[tuple[int, dict[str, float]]]:
        out = []
        for lookahead in (True, False):
            if not lookahead:

                def no_lookahead(engine, logic, name):
                    logic.lookahead = 0
                    return add(engine, logic, name)

                monkeypatch.setattr(FastEngine, "add", no_lookahead)
            run = run_machine(arch(*extra), jobs, "fast")
            out.append((run.cycles, run.counter_values()))
            monkeypatch.setattr(FastEngine, "add", add)
        return out

    for extra in ((), ("cores=2",), ("dram.channels=2",)):
        ahead, step_by_step = runs(*extra)
        assert ahead == step_by_step, extra


def test_staging_the_scene_record_at_once_changes_no_count(monkeypatch) -> None:
    """Stream control's stages reach the fast scratchpad by an eager route (handled at once,
    as of their delivery cycle, as stream control's last act; `FastEngine.route`) and the
    DRAM orders same-cycle requests by their sending batch: the same cycles and counts as a
    batch of the scratchpad's own (whose last stage may still hand its read on), on one core,
    on two sharing the DRAM, and with misses to DRAM."""
    from streamray_des.kernel.fast_engine import FastEngine

    jobs = tiny_jobs("cornell", SIDE, spp=2)
    route = FastEngine.route

    def batched(engine, src, port, dst, latency_cycles=1, eager=False, last=False):
        route(engine, src, port, dst, latency_cycles)

    for extra in ((), ("cores=2",), ("buffer_kb=2", "simd_width=16")):
        eager = run_machine(arch(*extra), jobs, "fast")
        monkeypatch.setattr(FastEngine, "route", batched)
        plain = run_machine(arch(*extra), jobs, "fast")
        monkeypatch.setattr(FastEngine, "route", route)
        assert (eager.cycles, eager.counter_values()) == (plain.cycles, plain.counter_values())


def test_handing_batches_on_at_once_changes_no_count(monkeypatch) -> None:
    """Batches taken straight from the batch before them when they would run next
    (`FastEngine.claim_next`): a step's gathers and kernel request from stream control
    (`FastStreamControl._hand_on`), its stage's DRAM read from the scratchpad
    (`DramDoor.take`), the read's answer and then its broadcast from the DRAM's batch
    (`FastScratchpad.take_answer`). The same cycles and counts as with every message through
    the engine, on one core, on two sharing the DRAM, with misses to DRAM and with the filter
    engine's addresses (in place and aligned); and each hand-off is taken."""
    from streamray_des.kernel.fast_engine import FastEngine

    jobs = tiny_jobs("cornell", SIDE, spp=2)
    claim = FastEngine.claim_next
    taken: set[str] = set()

    def noted(engine, cycle, logic):
        claimed = claim(engine, cycle, logic)
        if claimed:
            taken.add(logic.fast_name.rsplit(".", 1)[-1])
        return claimed

    every = {"afu", "kernel_control", "scratchpad", "interconnect", "dram"}
    extras = (
        ((), every),
        (("cores=2",), every),
        (("buffer_kb=2", "simd_width=16"), every),
        (("integer_units=filter_engine", "afu.stream_assembly=in_place"), every),
        (("integer_units=filter_engine",), every),
    )
    for extra, expected in extras:
        monkeypatch.setattr(FastEngine, "claim_next", noted)
        direct = run_machine(arch(*extra), jobs, "fast")
        monkeypatch.setattr(FastEngine, "claim_next", lambda engine, cycle, logic: False)
        plain = run_machine(arch(*extra), jobs, "fast")
        monkeypatch.setattr(FastEngine, "claim_next", claim)
        assert (direct.cycles, direct.counter_values()) == (plain.cycles, plain.counter_values())
        assert [list(c.kernel_causes.items()) for c in direct.cores] == [
            list(c.kernel_causes.items()) for c in plain.cores
        ], extra
        assert taken == expected, extra
        taken.clear()
