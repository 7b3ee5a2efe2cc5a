"""Table 8: frames per second at 750 MHz with the interconnect delay doubled (preset
`paper_750mhz`), and its speedup over 500 MHz, beside the paper."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from experiments.cycle_account import change_text, mean_change
from experiments.grid import fps_rows, grid_points, plot_fps, sort_grid
from experiments.output import ExperimentResult, ci_text, experiment_main
from experiments.runner import Point, RatioTerms, Runner, steady_cycles
from streamray_des.analysis.frame_estimate import Interval


def experiment_points(scenes: tuple[str, ...]) -> dict[tuple[str, str, int, str], Point]:
    """{(preset, scene, N, stream): point}: the grid at 500 MHz (`paper`) and at 750 MHz
    (`paper_750mhz`)."""
    return {
        (preset, *key): p
        for preset in ("paper", "paper_750mhz")
        for key, p in grid_points(scenes, preset).items()
    }


def frequency_speedup_terms(p500: Point, p750: Point) -> RatioTerms:
    """Steady cycles at 500 MHz / at 750 MHz, as `Runner.ratio` takes it."""
    return p500, p750, steady_cycles


def frequency_speedup(runner: Runner, p500: Point, p750: Point) -> tuple[Interval, float]:
    """((750 / 500) x steady cycles at 500 MHz / steady cycles at 750 MHz, paired on the same
    simulated streams; cycles at 750 / cycles at 500)."""
    clock = p750.arch().core.clock_mhz / p500.arch().core.clock_mhz
    cycles = runner.ratio(*frequency_speedup_terms(p500, p750))
    scaled = Interval(clock * cycles.value, clock * cycles.low, clock * cycles.high)
    return scaled, 1 / cycles.value


def run(runner: Runner, out: Path) -> ExperimentResult:
    slow, slow_grid = fps_rows(runner, "table5_fps_500mhz")
    fast, fast_grid = fps_rows(runner, "table8_fps_750mhz", preset="paper_750mhz")
    paper_500 = slow.set_index(["scene", "N", "stream"])["fps paper"].to_dict()
    paper_750 = fast.set_index(["scene", "N", "stream"])["fps paper"].to_dict()
    runner.settle(frequency_speedup_terms(slow_grid[k][0], p) for k, (p, _) in fast_grid.items())
    rows = []
    for key, (p750, e750) in fast_grid.items():
        p500, _ = slow_grid[key]
        speed, cycles_ratio = frequency_speedup(runner, p500, p750)
        paper_fast, paper_slow = paper_750.get(key), paper_500.get(key)
        rows.append({
            "scene": key[0],
            "N": key[1],
            "stream": key[2],
            "fps 750 model": e750.fps.value,
            "fps 750 paper": paper_fast,
            "speedup model": speed.value,
            "speedup 95% CI": ci_text(speed.low, speed.high, 3),
            "speedup paper": paper_fast / paper_slow if paper_fast and paper_slow else None,
            "cycles 750 / 500": cycles_ratio,
            "streams 750": e750.streams_simulated,
            "streams paired": runner.paired_streams(p500, p750),
        })  # fmt: skip
    table = sort_grid(pd.DataFrame(rows))
    result = ExperimentResult("table8_frequency", "Table 8: 750 MHz, interconnect delay doubled")
    result.tables[result.name] = table
    result.figures.append(plot_fps(fast, out, "table8_fps_750mhz", "750 MHz, delay doubled"))
    model, paper = table["speedup model"].mean(), table["speedup paper"].dropna().mean()
    result.notes += [
        f"Mean speedup over the grid: model {model:.3f}, paper {paper:.3f} (text: about 27%).",
        "Speedup = (750 / 500) × steady cycles at 500 MHz / steady cycles at 750 MHz, paired "
        "on the same simulated streams (the interval is the ratio's, far tighter "
        "than either fps interval; the per-core first fill, negligible in a full frame, is "
        "left out).",
        "The speedup falls short of the clock ratio (1.5) by the cycles the doubled delay adds "
        "and by DRAM, whose latency in ns does not scale with the core clock.",
    ]
    mean = mean_change([(slow_grid[key][1], e750) for key, (_, e750) in fast_grid.items()])
    first = next(iter(fast_grid))
    clock = fast_grid[first][0].arch().core.clock_mhz / slow_grid[first][0].arch().core.clock_mhz
    result.notes.append(
        f"Why the model's speedup differs from the paper's: "
        f"the paper's {paper:.3f} means the faster clock takes {clock / paper:.3f}x the "
        f"cycles of the slower; the model's mean is {table['cycles 750 / 500'].mean():.3f}x, "
        f"by group (mean over the grid, fractions of the slower clock's core-cycles): "
        f"{change_text(mean)}."
        if paper == paper
        else f"Cycles at the faster clock over the slower, by group (mean over the grid, "
        f"fractions of the slower clock's core-cycles): {change_text(mean)}."
    )
    result.headline.append(("750 MHz speedup, grid mean (Table 8)", f"{model:.3f}", f"{paper:.3f}"))
    return result


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
