"""Table 7: address/data separation. Speedup and per-core power saving of the StreamRay
placement (integer units in the AGUs: `ray_engine`) over the traditional one (`filter_engine`)
at N = 12 and 16, 64×64 streams, beside the paper; power per accelerator lane and energy per
frame of both placements."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from experiments.output import (
    ExperimentResult,
    ci_text,
    experiment_main,
    paper_lookup,
    paper_table,
)
from experiments.runner import Point, RatioTerms, Runner, point, steady_cycles
from streamray_des.analysis.frame_estimate import FrameEstimate, Interval

SIMD_WIDTHS: tuple[int, ...] = (12, 16)


def lane_power_mw(estimate: Any, lanes: int) -> float:
    """Power of one filter accelerator lane (mW): the frame's energy of the lane blocks
    (``filter_engine.laneK``: execution units and register files) over the frame's time,
    per lane of every core. The paper's "filter cores" are its N accelerators."""
    energy = sum(e for b, e in estimate.block_energy_pj.items() if ".lane" in b)
    seconds, count = estimate.seconds, estimate.cores * lanes
    return energy * 1e-9 / seconds / count if seconds and count else 0.0


def core_energy_mj(estimate: Any) -> float:
    """The frame's energy of all cores, without the DRAM (mJ): power per core x cores x time,
    the energy behind the power saving."""
    return estimate.power_mw_per_core * estimate.cores * estimate.seconds


def speedup_terms(ray: Point, filt: Point) -> RatioTerms:
    """cycles(filter_engine) / cycles(ray_engine), as `Runner.ratio` takes it."""
    return filt, ray, steady_cycles


def speedup(runner: Runner, ray: Point, filt: Point) -> Interval:
    """cycles(filter_engine) / cycles(ray_engine), paired on the same simulated streams."""
    return runner.ratio(*speedup_terms(ray, filt))


def power_saving_pct(ray: FrameEstimate, filt: FrameEstimate) -> float | None:
    """1 − P(ray_engine) / P(filter_engine) per core (%; negative when separation draws more
    power), None without a baseline power."""
    p_ray, p_filt = ray.power_mw_per_core, filt.power_mw_per_core
    return 100 * (1 - p_ray / p_filt) if p_filt else None


def experiment_points(scenes: tuple[str, ...]) -> dict[tuple[str, int, str], Point]:
    """{(scene, N, integer units): point}: the points the table simulates."""
    return {
        (s, n, units): point(s, n, "64x64", f"integer_units={units}")
        for s in scenes
        for n in SIMD_WIDTHS
        for units in ("ray_engine", "filter_engine")
    }


def run(runner: Runner, out: Path) -> ExperimentResult:
    scenes = runner.settings.scenes
    points = experiment_points(scenes)
    estimates = runner.run(list(points.values()), figures=("cycles", "energy_pj"))
    runner.settle(
        speedup_terms(points[(s, n, "ray_engine")], points[(s, n, "filter_engine")])
        for s in scenes
        for n in SIMD_WIDTHS
    )
    paper = paper_lookup(paper_table("table7_address_separation"), "simd", "scene")
    rows = []
    for scene in scenes:
        for n in SIMD_WIDTHS:
            ray, filt = points[(scene, n, "ray_engine")], points[(scene, n, "filter_engine")]
            speed = speedup(runner, ray, filt)
            p_ray = estimates[ray].power_mw_per_core
            ref = paper.get((n, scene))
            lane_ray = lane_power_mw(estimates[ray], n)
            lane_filt = lane_power_mw(estimates[filt], n)
            core_ray, core_filt = core_energy_mj(estimates[ray]), core_energy_mj(estimates[filt])
            rows.append({
                "scene": scene,
                "N": n,
                "speedup model": speed.value,
                "speedup 95% CI": ci_text(speed.low, speed.high),
                "speedup paper": None if ref is None else float(ref["speedup"]),
                "streams paired": runner.paired_streams(filt, ray),
                "power saving model %": power_saving_pct(estimates[ray], estimates[filt]),
                "power saving paper %": None if ref is None
                else float(ref["power_saving_pct_per_core"]),
                "mW/core model": p_ray,
                "mW/core paper": None if ref is None
                else float(ref["average_power_mw_per_core"]),
                "mW/lane model": lane_ray,
                "mW/lane baseline model": lane_filt,
                "lane power saving model %": 100 * (1 - lane_ray / lane_filt)
                if lane_filt else None,
                "mJ/frame model": estimates[ray].energy_pj.value * 1e-9,
                "mJ/frame baseline model": estimates[filt].energy_pj.value * 1e-9,
                "core mJ/frame baseline / model": core_filt / core_ray if core_ray else None,
            })  # fmt: skip
    table = pd.DataFrame(rows)
    result = ExperimentResult("table7_address_separation", "Table 7: address/data separation")
    result.tables[result.name] = table
    mean_speed = table["speedup model"].mean()
    saving = table["power saving model %"].mean()
    result.notes += [
        "Speedup = cycles(filter_engine) / cycles(ray_engine) on the same simulated streams.",
        "Power saving = 1 − P(ray_engine) / P(filter_engine), P = energy / time per core. "
        "The model's saving is negative: moving the address arithmetic to the AGUs shortens "
        "the run more than it removes energy, so the same work in less time draws more power. "
        "Both placements have the same area, so the same leakage power: the sign is the "
        "dynamic energy's, positive only if the baseline's dynamic energy exceeds the "
        "separated design's by more than the speedup. The paper's 318–387 mW per filter core "
        "lies between the model's power per lane and per core (energy table: "
        "components/energy.py, 45 nm figures scaled to 90 nm).",
        "mW/lane: one filter accelerator lane's own blocks (execution units, register files) "
        "over the frame's time; the paper's Table 7 power is per filter core, its N "
        "accelerators. Baseline = filter_engine. mJ/frame: the whole machine with the DRAM; "
        "core mJ/frame baseline / model: without the DRAM (the energy behind the power "
        "saving). A positive saving needs that ratio above the speedup (the paper's rows "
        "imply 1.6–1.9): components/README.md, 'Table 7's energy ratio', decomposes it.",
    ]
    result.headline += [
        ("address/data separation speedup, mean (Table 7)", f"{mean_speed:.3f}", "1.48–1.67"),
        ("address/data separation power saving, mean (Table 7)", f"{saving:.1f}%", "8.4–13.3%"),
    ]
    return result


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
