"""Ray-buffer size: 256 / 512 / 1024 KB per buffer at N = 12, 64×64 streams: hit rate and
fps, beside the paper's statement (512 KB best; 256 KB loses about 30% hit rate)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from experiments.output import ExperimentResult, ci_text, experiment_main
from experiments.runner import Point, RatioTerms, Runner, point, steady_cycles

SIZES_KB: tuple[int, ...] = (256, 512, 1024)
BASE_KB = 512


def experiment_points(scenes: tuple[str, ...]) -> dict[tuple[str, int], Point]:
    """{(scene, buffer KB): point}: the points the experiment simulates."""
    return {(s, kb): point(s, 12, "64x64", f"buffer_kb={kb}") for s in scenes for kb in SIZES_KB}


def fps_ratio_terms(points: dict[tuple[str, int], Point], scene: str, kb: int) -> RatioTerms:
    """fps at `kb` / fps at `BASE_KB` = cycles at the base / at `kb`, as `Runner.ratio` takes
    it."""
    return points[(scene, BASE_KB)], points[(scene, kb)], steady_cycles


def run(runner: Runner, out: Path) -> ExperimentResult:
    scenes = runner.settings.scenes
    points = experiment_points(scenes)
    estimates = runner.run(list(points.values()), figures=("cycles",))
    runner.settle(fps_ratio_terms(points, s, kb) for s in scenes for kb in SIZES_KB)
    rows = []
    for scene in scenes:
        base = estimates[points[(scene, BASE_KB)]]
        for kb in SIZES_KB:
            est = estimates[points[(scene, kb)]]
            terms = fps_ratio_terms(points, scene, kb)
            rel = runner.ratio(*terms)
            rows.append({
                "scene": scene,
                "buffer KB": kb,
                "hit rate": est.buffer_hit_rate,
                "hit rate vs 512 KB": est.buffer_hit_rate / base.buffer_hit_rate - 1
                if base.buffer_hit_rate else None,
                "fps": est.fps.value,
                "fps vs 512 KB": rel.value,
                "95% CI": ci_text(rel.low, rel.high),
                "streams": est.streams_simulated,
                "streams paired": runner.paired_streams(*terms[:2]),
            })  # fmt: skip
    table = pd.DataFrame(rows)
    result = ExperimentResult("buffer_size", "Ray-buffer size (Section 3)")
    result.tables[result.name] = table
    result.notes += [
        "Paper: 512 KB is best for 64x64 streams; 256 KB loses about 30% of the hit rate.",
        "Residency is a capacity rule (components/ray_buffer.py): slots below the buffer's "
        "record capacity hit, the rest miss to DRAM. A 64x64 stream's working set (4096 "
        "records of 96 B plus secondaries) fits in 512 KB, so the hit rate changes only "
        "where the working set exceeds the buffer.",
    ]
    small = table[table["buffer KB"] == 256]["hit rate vs 512 KB"].mean()
    result.headline.append(
        ("256 KB vs 512 KB hit rate (Section 3)", f"{100 * small:+.1f}%", "≈ −30%")
    )
    return result


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
