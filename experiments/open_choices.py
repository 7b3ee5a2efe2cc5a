"""What the paper leaves open: for each choice the paper does not state, its effect on each
headline figure (Tables 1, 4, 5, 7 and 8), from paired runs.

Each choice is a configuration field and its options, every option a ``--set`` override on
the `paper` preset. At every option the experiment computes the headline figures with the
tables' own functions (`table1_interconnect.relative_performance`,
`table7_address_separation.speedup` and `power_saving_pct`, `table8_frequency.
frequency_speedup`, the estimates' `fps` and `utilization_paper`), at 64x64 streams:

- **T1 simple, T1 full**: relative performance against neighbours at N = 12, mean over the
  scenes (Table 1's ``mean perf model``);
- **T5 trend in N**: fps(N = 12) / fps(N = 8) = steady cycles at N = 8 / at N = 12, paired
  on the same simulated streams (the per-core first fill, negligible in a full frame, left
  out, as in Table 8's speedup), the lowest and highest over the scenes (Table 5's rows; the
  32x32 rows are left out);
- **T4**: the paper's utilisation T / I / S at N = 12 (Table 4's metric), mean over the
  scenes, and its mean absolute error against the paper's cells at N = 12;
- **T7**: address/data separation at N = 12: speedup and per-core power saving, means over
  the scenes (Table 7 also has N = 16);
- **T8**: 750 MHz with the interconnect delay doubled at N = 12: speedup, mean over the
  scenes (Table 8's grid mean covers both stream sizes and three widths).

Every option of a choice simulates the same streams of its scene (the runner's draw order for
the scene and stream size: common random numbers, the same seed), and each ratio is paired on
the streams both its points simulated. The BVH leaf size (``frame.bvh_leaf_size``) is the traced
workload's, not the machine's: each of its options traces a population of its own (its own first
phase and filter steps), on the same streams. The points that coincide with other tables' (every
choice's preset option, the N = 12 interconnect, placement and 750 MHz points) share their
simulations (`Runner`), and so do the options of the cores and the energy figures, which no
simulation reads (`frame_estimate.simulated_config`: each stream simulated once, priced at each
option): those choices cost no simulation. A choice whose field this build's `ArchConfig` lacks
is reported as "not in this build" (checked at run time, `in_this_build`); adding a choice is
one entry of `CHOICES`. A choice marked `Choice.figures` simulates only the figures it can move
and says why the others cannot. ``--quick`` covers the choices with ``quick=True`` only, and the
section names the others.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from experiments.grid import STAGE_LETTERS
from experiments.output import ExperimentResult, experiment_main, paper_lookup, paper_table
from experiments.runner import Point, RatioTerms, Runner, point, steady_cycles
from experiments.table1_interconnect import relative_performance, relative_performance_terms
from experiments.table7_address_separation import power_saving_pct, speedup, speedup_terms
from experiments.table8_frequency import frequency_speedup, frequency_speedup_terms
from streamray_des.machine.config import SHORT_NAMES, ArchConfig, load_config

#: The headline figures, in the table's order (`Choice.figures` names a subset).
FIGURES: tuple[str, ...] = ("T1", "T5", "T4", "T7", "T8")
SIMD = 12  # the paper's optimum: Tables 1 and 7 and the middle of the grid
LOW_SIMD = 8  # Table 5's trend: fps(12) / fps(8)
STREAM = "64x64"


@dataclass(frozen=True)
class Choice:
    """One choice the paper leaves open: a configuration field and its options."""

    name: str
    #: dotted `ArchConfig` field (or a short name) the options set; None: not a machine
    #: parameter (`why` says what it is)
    field: str | None
    options: tuple[str, ...]  # values for ``--set field=value``
    quick: bool = False  # covered by ``--quick``
    figures: tuple[str, ...] = FIGURES  # the figures simulated (the rest cannot move)
    why: str = ""  # why a figure is not simulated, or why the choice is not in this build

    def overrides(self, option: str) -> tuple[str, ...]:
        assert self.field is not None
        return (f"{self.field}={option}",)


#: The choices the paper leaves open (issue 27, item 8). A field this build lacks is reported
#: as "not in this build"; when it lands, its entry here is all it needs.
CHOICES: tuple[Choice, ...] = (
    Choice("assembly", "afu.stream_assembly", ("aligned", "in_place"), quick=True),
    Choice("record layout", "ray_buffer.record_layout", ("one_bank", "across_banks")),
    Choice("step overlap", "kernel_control.step_overlap", ("none", "independent")),
    Choice(
        "cores",
        "core.cores",
        ("16", "4"),
        quick=True,
        figures=("T5",),
        why="every stream is simulated alone on one core (frame_estimate: core.cores = 1) "
        "and the frame's cycles are the streams' over the cores, so the cores scale fps "
        "and move no ratio: T5 (fps) only",
    ),
    Choice(
        "energy: leakage (mW/mm²)",
        "energy.leakage_mw_per_mm2",
        ("10", "1", "30"),
        quick=True,
        figures=("T7",),
        why="the timing reads no energy.* field: T7 (power) only",
    ),
    Choice(
        "energy: 45 → 90 nm scale (×)",
        "energy.scale_45_to_90nm",
        ("4.0", "3.6"),
        quick=True,
        figures=("T7",),
        why="the timing reads no energy.* field: T7 (power) only",
    ),
    Choice("BVH leaf size (triangles)", "frame.bvh_leaf_size", ("4", "2", "8")),
)


def in_this_build(field: str | None) -> bool:
    """Whether `field` (dotted, or a short name) is a field of this build's `ArchConfig`."""
    if field is None:
        return False
    section, _, name = SHORT_NAMES.get(field, field).partition(".")
    part = getattr(ArchConfig(), section, None)
    if part is None or not dataclasses.is_dataclass(part):
        return False
    return name in {f.name for f in dataclasses.fields(part)}


def covered(quick: bool, choices: Sequence[Choice] | None = None) -> list[Choice]:
    """The choices a run covers (``--quick``: those marked `Choice.quick`)."""
    return [c for c in (CHOICES if choices is None else choices) if c.quick or not quick]


def _is_preset(choice: Choice, option: str) -> bool:
    return load_config(overrides=list(choice.overrides(option))) == load_config()


def option_points(choice: Choice, option: str, scene: str) -> dict[str, Point]:
    """{role: point} the figures of `choice` at `option` need on `scene`: ``base`` (N = 12,
    neighbours), ``simple``, ``full``, ``low`` (N = 8), ``filter_engine`` (Table 7's
    baseline) and ``750`` (preset `paper_750mhz`), as far as `Choice.figures` needs them."""
    extra = choice.overrides(option)
    roles = {"base": point(scene, SIMD, STREAM, *extra)}
    if "T1" in choice.figures:
        for variant in ("simple", "full"):
            roles[variant] = point(scene, SIMD, STREAM, f"interconnect={variant}", *extra)
    if "T5" in choice.figures:
        roles["low"] = point(scene, LOW_SIMD, STREAM, *extra)
    if "T7" in choice.figures:
        roles["filter_engine"] = point(scene, SIMD, STREAM, "integer_units=filter_engine", *extra)
    if "T8" in choice.figures:
        roles["750"] = point(scene, SIMD, STREAM, *extra, preset="paper_750mhz")
    return roles


def experiment_points(
    scenes: tuple[str, ...], quick: bool = False, choices: Sequence[Choice] | None = None
) -> dict[tuple[str, str, str, str], Point]:
    """{(choice, option, scene, role): point} of the choices a run covers that this build
    has (`covered`, `in_this_build`)."""
    return {
        (c.name, option, scene, role): p
        for c in covered(quick, choices)
        if in_this_build(c.field)
        for option in c.options
        for scene in scenes
        for role, p in option_points(c, option, scene).items()
    }


#: The roles read only through paired ratios against ``base`` (T1's relative performance, T5's
#: trend, T8's speedup): a full run starts them on fewer streams, which their ratios grow as
#: they need (`Runner.plan`). T7's baseline is also read for its power.
PAIRED_ROLES: tuple[str, ...] = ("simple", "full", "low", "750")


def paired_points(
    scenes: tuple[str, ...], quick: bool = False, choices: Sequence[Choice] | None = None
) -> list[Point]:
    """The points of `experiment_points` in `PAIRED_ROLES`."""
    points = experiment_points(scenes, quick, choices)
    return [p for (_, _, _, role), p in points.items() if role in PAIRED_ROLES]


def trend_terms(roles: dict[str, Point]) -> RatioTerms:
    """T5's trend fps(12) / fps(8) = steady cycles at N = 8 / at N = 12, as `Runner.ratio`
    takes it."""
    return roles["low"], roles["base"], steady_cycles


def ratio_terms(figures: tuple[str, ...], roles: dict[str, Point]) -> list[RatioTerms]:
    """The paired ratios `_scene_figures` reads for `figures` (for `Runner.settle`)."""
    base = roles["base"]
    terms = []
    if "T1" in figures:
        terms += [relative_performance_terms(base, roles[v]) for v in ("simple", "full")]
    if "T5" in figures:
        terms.append(trend_terms(roles))
    if "T7" in figures:
        terms.append(speedup_terms(base, roles["filter_engine"]))
    if "T8" in figures:
        terms.append(frequency_speedup_terms(base, roles["750"]))
    return terms


def _scene_figures(
    runner: Runner,
    figures: tuple[str, ...],
    roles: dict[str, Point],
    estimates: dict[Point, Any],
    scene: str,
) -> dict[str, Any]:
    """One (choice, option, scene)'s figures, with the tables' functions."""
    paper = paper_lookup(paper_table("table4_utilization_secondary"), "scene", "simd", "stream")
    row: dict[str, Any] = {}
    base = roles["base"]
    est = estimates[base]
    # the fewest streams a figure rests on: a paired role's are its ratio's
    streams = [estimates[p].streams_simulated for r, p in roles.items() if r not in PAIRED_ROLES]
    if "T1" in figures:
        for variant in ("simple", "full"):
            rel = relative_performance(runner, base, roles[variant])
            row[f"T1 {variant} (x neighbours)"] = rel.value
            streams.append(runner.paired_streams(base, roles[variant]))
    if "T5" in figures:
        trend = runner.ratio(*trend_terms(roles))  # = fps(12) / fps(8)
        row["T5 fps(12)/fps(8) (x)"] = trend.value
        streams.append(runner.paired_streams(roles["low"], base))
        row["fps N=12 (frames/s)"] = est.fps.value
    if "T4" in figures:
        ref = paper.get((scene, SIMD, STREAM))
        for stage, letter in STAGE_LETTERS.items():
            model = 100 * est.utilization_paper[stage].value
            row[f"T4 {letter} (%)"] = model
            row[f"T4 {letter} paper (%)"] = float(ref[f"{stage}_pct"]) if ref else None
    if "T7" in figures:
        filt = roles["filter_engine"]
        row["T7 speedup (x)"] = speedup(runner, base, filt).value
        row["T7 power saving (%)"] = power_saving_pct(est, estimates[filt])
        row["T7 mW/core"] = est.power_mw_per_core
    if "T8" in figures:
        row["T8 speedup (x)"] = frequency_speedup(runner, base, roles["750"])[0].value
        streams.append(runner.paired_streams(base, roles["750"]))
    row["streams"] = min(streams)
    return row


def _mean(values: Sequence[Any]) -> float:
    known = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    return sum(known) / len(known) if known else math.nan


def _summary(choice: Choice, option: str, detail: pd.DataFrame) -> dict[str, str]:
    """The section's row for one option: each figure over the scenes, as Markdown text."""
    rows = detail[(detail["choice"] == choice.name) & (detail["option"] == option)]

    def col(name: str) -> list[Any]:
        return rows[name].tolist() if name in rows else []

    cells: dict[str, str] = {}
    missing = "not simulated (see covers)"
    if "T1" in choice.figures:
        cells["T1 simple"] = f"{_mean(col('T1 simple (x neighbours)')):.3f}"
        cells["T1 full"] = f"{_mean(col('T1 full (x neighbours)')):.3f}"
    else:
        cells["T1 simple"] = cells["T1 full"] = missing
    if "T5" in choice.figures:
        trend = col("T5 fps(12)/fps(8) (x)")
        low, high = f"{min(trend):.2f}", f"{max(trend):.2f}"
        cells["T5 trend in N"] = low if low == high else f"{low}–{high}"
        cells["fps N=12"] = f"{_mean(col('fps N=12 (frames/s)')):.3f}"
    else:
        cells["T5 trend in N"] = cells["fps N=12"] = missing
    if "T4" in choice.figures:
        tis = "/".join(f"{_mean(col(f'T4 {letter} (%)')):.0f}" for letter in "TIS")
        errors = [
            abs(m - p)
            for letter in "TIS"
            for m, p in zip(col(f"T4 {letter} (%)"), col(f"T4 {letter} paper (%)"), strict=True)
            if p is not None and not math.isnan(p)
        ]
        error = f", error {_mean(errors):.1f} pts" if errors else ""
        cells["T4"] = f"{tis}{error}"
    else:
        cells["T4"] = missing
    if "T7" in choice.figures:
        saving = _mean(col("T7 power saving (%)"))
        cells["T7"] = f"{_mean(col('T7 speedup (x)')):.3f}×, {saving:+.1f}%"
    else:
        cells["T7"] = missing
    cells["T8"] = f"{_mean(col('T8 speedup (x)')):.3f}×" if "T8" in choice.figures else missing
    return cells


#: The section's columns after choice and option (the figures, in FIGURES' order).
COLUMNS: tuple[str, ...] = (
    "T1 simple", "T1 full", "T5 trend in N", "fps N=12", "T4", "T7", "T8"
)  # fmt: skip


def run(runner: Runner, out: Path, choices: Sequence[Choice] | None = None) -> ExperimentResult:
    scenes = runner.settings.scenes
    quick = runner.settings.quick
    chosen = list(CHOICES if choices is None else choices)
    points = experiment_points(scenes, quick, chosen)
    # the figures are ratios, Table 5's fps, Table 4's utilisation and Table 7's power: the
    # target (a full run) applies to the estimates those read
    estimates = runner.run(list(points.values()), figures=())
    # T4 reads the base's utilisation (and T5 its fps)
    bases = [p for (_, _, _, role), p in points.items() if role == "base"]
    estimates.update(runner.run(bases, figures=("cycles", "utilization_paper.*")))
    power = [p for (_, _, _, role), p in points.items() if role in ("base", "filter_engine")]
    estimates.update(runner.run(power, figures=("cycles", "energy_pj")))
    cases: dict[tuple[Choice, str, str], dict[str, Point]] = {}  # (choice, option, scene)
    for (name, option, scene, role), p in points.items():
        choice = next(c for c in chosen if c.name == name)
        cases.setdefault((choice, option, scene), {})[role] = p
    # every ratio's streams grown together, then each read as the tables read theirs
    runner.settle(t for (c, _, _), roles in cases.items() for t in ratio_terms(c.figures, roles))
    detail_rows = []
    for (choice, option, scene), roles in cases.items():
        detail_rows.append({
            "choice": choice.name,
            "option": option,
            "scene": scene,
            **_scene_figures(runner, choice.figures, roles, estimates, scene),
        })  # fmt: skip
    detail = pd.DataFrame(detail_rows)
    rows = []
    for choice in chosen:
        here = in_this_build(choice.field)
        run_now = choice.quick or not quick
        for option in choice.options:
            label = option
            if here and _is_preset(choice, option):
                label = f"{option} (preset)"
            row: dict[str, str] = {
                "choice": choice.name,
                "field": f"`{choice.field}`" if choice.field else "–",
                "option": label,
            }
            if not here:
                row.update(dict.fromkeys(COLUMNS, "not in this build"))
            elif not run_now:
                row.update(dict.fromkeys(COLUMNS, "not in --quick"))
            else:
                row.update(_summary(choice, option, detail))
            row["covers"] = _covers(choice, here, run_now)
            rows.append(row)
    table = pd.DataFrame(rows)
    result = ExperimentResult("open_choices", "What the paper leaves open")
    result.tables[result.name] = table
    if len(detail):
        result.tables["per_scene"] = detail
    skipped = [c.name for c in chosen if not c.quick and in_this_build(c.field)]
    result.notes += [
        "Each row is one option of a choice the paper does not state, every option a --set "
        "override on the paper preset; (preset) marks the preset's own value. Paired runs: "
        "every option simulates the same streams of each scene (a prefix of one draw order "
        f"per scene and stream size, seed {runner.settings.seed}; the first ones "
        "everywhere, more where a full run's target asks for them), and each ratio is paired "
        "on the streams both its points simulated (T1's variants, T5's N = 8 and T8's 750 MHz, "
        "read only in those ratios, simulate as many as their ratios need). The column "
        "streams of the per-scene table: the fewest streams any of the row's figures rests on.",
        f"Figures at {STREAM} streams over {', '.join(scenes)}: T1 = fps(variant) / "
        f"fps(neighbours) at N = {SIMD}, mean over the scenes (Table 1); T5 = fps(N = {SIMD}) "
        f"/ fps(N = {LOW_SIMD}) = steady cycles at N = {LOW_SIMD} / at N = {SIMD}, paired on "
        "the same streams (the per-core first fill, negligible in a full frame, left out), "
        f"lowest–highest over the scenes (Table 5's rows at {STREAM}; paper 1.31–1.75); "
        "T4 = the paper's utilisation T/I/S (%) at N = 12, mean over the scenes, and its "
        "mean absolute error against the paper's cells at N = 12 (points); "
        "T7 = address/data separation at N = 12: speedup (×) and per-core power saving (%), "
        "means over the scenes (paper 1.48–1.67×, +8.4 to +13.3%); T8 = 750 MHz with the "
        "interconnect delay doubled at N = 12: speedup (×), mean over the scenes (paper "
        "about 1.27). Reduced against the tables: one stream size, N = 12 (and 8 for T5) "
        "only. The per-scene table holds every figure.",
    ]
    if quick:
        shown = [c.name for c in chosen if c.quick]
        result.notes.append(
            f"--quick covers {', '.join(shown) or 'none'}; the full run also covers "
            f"{', '.join(skipped) or 'nothing more'}."
        )
    missing = [c.name for c in chosen if not in_this_build(c.field)]
    if missing:
        result.notes.append(
            f"Not in this build: {', '.join(missing)} (their fields are not ArchConfig "
            "fields here; checked at run time, nothing is simulated for them)."
        )
    return result


def _covers(choice: Choice, here: bool, run_now: bool) -> str:
    if not here:
        return choice.why or f"no field {choice.field} in this build's ArchConfig"
    if not run_now:
        return "the full run only"
    if choice.figures == FIGURES:
        return "every figure"
    return choice.why


if __name__ == "__main__":
    raise SystemExit(experiment_main(run))
