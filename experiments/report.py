"""`streamray reproduce`: run the experiments and write ``report.md`` beside their CSV files
and plots.

The report opens with the headline table (figure | model | paper), then the settings (frame,
sampling, seed), the configuration (every parameter of the paper preset in ``config.json``),
and one section per experiment with its tables, plots and notes. ``headline.json`` holds the
headline figures for scripts (`headline_json`, shaped as DESIGN.md's "Machine-readable
output"), read from the same tables. Both are rewritten after every experiment, so an
interrupted run keeps what it finished.

Every experiment asks its points of one `Runner`, which simulates each (point, stream) once
for all of them; before the first experiment, `Runner.plan` measures the first streams of
every chosen experiment's points (`experiment_points`) in one batch.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from experiments.output import ExperimentResult, markdown_table
from experiments.runner import Point, Runner, Settings
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.outputs import dumps_strict
from streamray_des.machine.config import load_config

#: `--tables` keys -> experiment modules, in the order the report shows them.
EXPERIMENTS: dict[str, str] = {
    "1": "table1_interconnect",
    "4": "table4_utilization",
    "5": "table5_fps",
    "6": "table6_op_mix",
    "7": "table7_address_separation",
    "8": "table8_frequency",
    "buffer": "buffer_size",
    "simd": "simd_sweep",
    "open": "open_choices",
}

#: Experiments whose ``--quick`` run covers fewer points (their `experiment_points` take
#: ``quick``): the section says which.
QUICK_SUBSETS: frozenset[str] = frozenset({"open"})
#: The keys a run without ``--tables`` covers, in report order: every experiment.
DEFAULT_TABLES: tuple[str, ...] = tuple(EXPERIMENTS)


def parse_tables(text: str | None) -> list[str]:
    """The experiment keys of ``--tables 1,4,buffer`` (`DEFAULT_TABLES` when None or
    ``all``), in report order."""
    if text is None:
        return list(DEFAULT_TABLES)
    if text.strip() == "all":
        return list(EXPERIMENTS)
    keys = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in keys if k not in EXPERIMENTS]
    if unknown or not keys:
        raise BadInputError(
            "--tables",
            ",".join(unknown) or text,
            f"choose from {', '.join(EXPERIMENTS)} (or all)",
        )
    return [k for k in EXPERIMENTS if k in keys]


def run_experiment(key: str) -> Callable[[Runner, Path], ExperimentResult]:
    module = importlib.import_module(f"experiments.{EXPERIMENTS[key]}")
    run: Callable[[Runner, Path], ExperimentResult] = module.run
    return run


def experiment_points(key: str, scenes: tuple[str, ...], quick: bool = False) -> list[Point]:
    """The points experiment `key` simulates (its module's `experiment_points`; `quick`: of a
    ``--quick`` run, fewer for `QUICK_SUBSETS`)."""
    module = importlib.import_module(f"experiments.{EXPERIMENTS[key]}")
    if key in QUICK_SUBSETS:
        return list(module.experiment_points(scenes, quick).values())
    return list(module.experiment_points(scenes).values())


def paired_points(key: str, scenes: tuple[str, ...], quick: bool = False) -> list[Point]:
    """Those of experiment `key`'s points it reads only through paired ratios (its module's
    `paired_points`, if it has one; `Runner.plan` may start them on fewer streams)."""
    module = importlib.import_module(f"experiments.{EXPERIMENTS[key]}")
    if not hasattr(module, "paired_points"):
        return []
    return list(module.paired_points(scenes, quick))


def paired_only(keys: Sequence[str], scenes: tuple[str, ...], quick: bool) -> list[Point]:
    """The points of experiments `keys` that every experiment asking for them reads only
    through paired ratios (`paired_points`)."""
    paired = {key: paired_points(key, scenes, quick) for key in keys}
    read = {
        p.identity()
        for key in keys
        for p in set(experiment_points(key, scenes, quick)) - set(paired[key])
    }
    return [p for points in paired.values() for p in points if p.identity() not in read]


@dataclass(frozen=True)
class SharedPlan:
    """What `Runner.plan` measured before the experiments: `distinct` points of the
    `asked` the experiments list, `simulated` configurations of them as the simulation
    reads them (`Point.simulation`), their first `streams` streams each (`paired` of them,
    read only in paired ratios, their first `ratio_streams`), in `seconds`."""

    asked: int
    distinct: int
    simulated: int
    streams: int
    seconds: float
    paired: int = 0
    ratio_streams: int = 0

    def describe(self) -> str:
        first = f"the first {self.streams} streams of each"
        if self.paired:
            first += (
                f" ({self.ratio_streams} of the {self.paired} read only in paired ratios, "
                "which grow them as they need)"
            )
        return (
            f"Shared simulations: the experiments ask for {self.asked} points, "
            f"{self.distinct} of them distinct (scene and full configuration), "
            f"{self.simulated} as the simulation reads them (the cores and the energy figures "
            f"are priced after it); {first} were simulated once, up front, in "
            f"{self.seconds:.0f} s, and every experiment reads the same measurements (an "
            "experiment's time is what it added)"
        )


def reproduce(
    settings: Settings,
    out: Path,
    tables: Sequence[str] | None = None,
    *,
    progress: bool = True,
    executor: Executor | None = None,
    share: bool = True,
) -> list[ExperimentResult]:
    """Run the chosen experiments (keys of `EXPERIMENTS`; None: `DEFAULT_TABLES`) and write
    ``out/report.md`` and
    ``out/headline.json``; `executor`: where the simulations run (`Runner`; None: local
    processes). `share`: one `Runner` for all, planned up front (False: a fresh `Runner`
    per experiment, each simulating its points as if run alone; the same figures, for
    comparison)."""
    import matplotlib

    matplotlib.use("Agg")
    if out.exists() and not out.is_dir():
        raise BadInputError(out, None, "--out must be a directory")
    out.mkdir(parents=True, exist_ok=True)
    keys = list(tables) if tables is not None else list(DEFAULT_TABLES)
    (out / "config.json").write_text(json.dumps(load_config().to_dict(), indent=2) + "\n")
    runner = Runner(settings, progress=progress, executor=executor)
    results: list[ExperimentResult] = []
    plan: SharedPlan | None = None
    start = time.perf_counter()
    try:
        if share:
            asked = [
                p for key in keys for p in experiment_points(key, settings.scenes, settings.quick)
            ]
            if progress:
                print(f"[plan] the first streams of {len(asked)} points", file=sys.stderr)
            distinct = runner.plan(asked, paired_only(keys, settings.scenes, settings.quick))
            simulated = len({p.simulation() for p in asked})
            seconds = time.perf_counter() - start
            plan = SharedPlan(
                len(asked), distinct, simulated, settings.streams, seconds,
                len(runner.paired_only), settings.ratio_streams,
            )  # fmt: skip
        for i, key in enumerate(keys, 1):
            if progress:
                name = EXPERIMENTS[key]
                print(f"[{i}/{len(keys)}] {name}", file=sys.stderr, flush=True)
            if not share:
                runner.close()
                runner = Runner(settings, progress=progress, executor=executor)
            began = time.perf_counter()
            result = run_experiment(key)(runner, out)
            result.seconds = time.perf_counter() - began
            result.write(out)
            results.append(result)
            seconds = time.perf_counter() - start
            write_report(results, settings, out, seconds, len(keys), plan)
            write_headline(results, settings, out)
    finally:
        runner.close()
    return results


def write_report(
    results: Sequence[ExperimentResult],
    settings: Settings,
    out: Path,
    seconds: float,
    planned: int,
    plan: SharedPlan | None = None,
) -> Path:
    """``out/report.md`` from the finished experiments (`plan`: what was simulated for all of
    them up front)."""
    from streamray_des.analysis.provenance import code_version

    version = code_version()
    arch = load_config()
    lines = [
        "# StreamRay model against the paper",
        "",
        f"Generated {datetime.now(UTC):%Y-%m-%d %H:%M} UTC by `streamray reproduce"
        f"{' --quick' if settings.quick else ''}` (streamray-des {version['version']}, "
        f"source {version['source_sha256'][:12]}), {len(results)} of {planned} experiments, "
        f"{seconds / 60:.1f} min.",
        "",
    ]
    if settings.quick:
        lines += [
            "> **Quick run**: a small frame and few sampled streams; the intervals are wide "
            "and some may be missing. Run `streamray reproduce` for the full report.",
            "",
        ]
    headline = [row for r in results for row in r.headline]
    if headline:
        import pandas as pd

        table = pd.DataFrame(headline, columns=["figure", "model", "paper"])
        lines += ["## Headline", "", markdown_table(table), ""]
    lines += [
        "## Settings",
        "",
        f"- {settings.describe()}.",
        f"- Machine: the `paper` preset (every parameter in `config.json`): "
        f"{arch.core.cores} cores (assumed: the paper does not say), "
        f"{arch.core.clock_mhz:.0f} MHz, SIMD width {arch.core.simd_width} unless the table "
        f"varies it, {arch.ray_buffer.buffer_kb} KB ray buffers, {arch.core.stream_size} "
        f"streams unless varied, `{arch.interconnect.interconnect}` interconnect, "
        f"integer units in the `{arch.core.integer_units}`.",
        *([f"- {plan.describe()}."] if plan is not None else []),
        "- Intervals are 95% (two-phase sampling: many streams traced, a few of them "
        "simulated, each total a ratio estimate on a figure known from the trace; "
        "streamray_des/analysis/frame_estimate.py, experiments/README.md). Ratios between "
        "configurations are paired on the same simulated streams.",
        "- Nothing is tuned to the paper: where the model disagrees, the section says so and "
        "gives the likely cause.",
        "",
    ]
    for result in results:
        lines.append(result.markdown(out))
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


#: Table 4's stages, as `headline_json` names them (the table's column letters).
_STAGE_COLUMNS: dict[str, str] = {"traversal": "T", "intersection": "I", "shading": "S"}


def headline_json(results: Sequence[ExperimentResult], settings: Settings) -> dict[str, Any]:
    """The headline figures of the finished experiments, read from their tables (DESIGN.md's
    shape): ``quick``, then for each experiment the run covered, one entry per cell: Table 1's
    mean relative performance per interconnect; Table 4's utilisation in the paper's terms
    (``traversal``, ``intersection``, ``shading``) with ``stall_adjusted_*`` and ``oracle_*``
    beside it; Table 5's fps; Table 7's speedup and power saving (1 − P(ray_engine) /
    P(filter_engine): negative when separation draws more power); Table 8's mean speedup;
    the buffer sizes' hit rates. Utilisations and hit rates are fractions in [0, 1]."""
    tables = {r.name: r.tables[r.name] for r in results if r.name in r.tables}
    out: dict[str, Any] = {"quick": settings.quick}
    if (one := tables.get("table1_interconnect")) is not None:
        out["table1"] = {
            str(row["interconnect"]): float(row["mean perf model"])
            for row in one.to_dict("records")
        }
    if (four := tables.get("table4_utilization")) is not None:
        rows = []
        for row in four.to_dict("records"):
            entry: dict[str, Any] = {
                "scene": str(row["scene"]),
                "simd": int(row["N"]),
                "stream": str(row["stream"]),
            }
            for stage, letter in _STAGE_COLUMNS.items():
                entry[stage] = float(row[f"{letter} model %"]) / 100
            for stage, letter in _STAGE_COLUMNS.items():
                entry[f"stall_adjusted_{stage}"] = float(row[f"{letter} stall-adjusted %"]) / 100
            for stage, letter in _STAGE_COLUMNS.items():
                entry[f"oracle_{stage}"] = float(row[f"{letter} oracle %"]) / 100
            for stage, letter in _STAGE_COLUMNS.items():
                entry[f"no_stall_{stage}"] = float(row[f"{letter} no-stall %"]) / 100
            rows.append(entry)
        out["table4"] = rows
    if (five := tables.get("table5_fps")) is not None:
        out["table5"] = [
            {
                "scene": str(row["scene"]),
                "simd": int(row["N"]),
                "stream": str(row["stream"]),
                "fps": float(row["fps model"]),
            }
            for row in five.to_dict("records")
        ]
    if (seven := tables.get("table7_address_separation")) is not None:
        out["table7"] = [
            {
                "scene": str(row["scene"]),
                "simd": int(row["N"]),
                "speedup": float(row["speedup model"]),
                "power_saving": _fraction(row["power saving model %"]),
            }
            for row in seven.to_dict("records")
        ]
    if (eight := tables.get("table8_frequency")) is not None:
        out["table8"] = {"speedup_mean": float(eight["speedup model"].mean())}
    if (buffer := tables.get("buffer_size")) is not None:
        out["buffer"] = [
            {
                "scene": str(row["scene"]),
                "buffer_kb": int(row["buffer KB"]),
                "hit_rate": float(row["hit rate"]),
            }
            for row in buffer.to_dict("records")
        ]
    return out


def _fraction(percent: Any) -> float | None:
    return None if percent is None or percent != percent else float(percent) / 100


def write_headline(results: Sequence[ExperimentResult], settings: Settings, out: Path) -> Path:
    """``out/headline.json`` (`headline_json`; strict JSON, a missing figure as null)."""
    path = out / "headline.json"
    path.write_text(dumps_strict(headline_json(results, settings), indent=2) + "\n")
    return path
