"""`streamray reproduce`: run the experiments and write ``report.md`` beside their CSV files
and plots.

The report opens with the headline table (figure | model | paper), then the settings (frame,
sampling, seed), the configuration (every parameter of the paper preset in ``config.json``),
and one section per experiment with its tables, plots and notes. It is rewritten after every
experiment, so an interrupted run keeps what it finished.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path

from experiments.output import ExperimentResult, markdown_table
from experiments.runner import Runner, Settings
from streamray_des.kernel.errors import BadInputError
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
}


def parse_tables(text: str | None) -> list[str]:
    """The experiment keys of ``--tables 1,4,buffer`` (all, in report order, when None)."""
    if text is None:
        return list(EXPERIMENTS)
    keys = [k.strip() for k in text.split(",") if k.strip()]
    unknown = [k for k in keys if k not in EXPERIMENTS]
    if unknown or not keys:
        raise BadInputError(
            "--tables", ",".join(unknown) or text, f"choose from {', '.join(EXPERIMENTS)}"
        )
    return [k for k in EXPERIMENTS if k in keys]


def run_experiment(key: str) -> Callable[[Runner, Path], ExperimentResult]:
    module = importlib.import_module(f"experiments.{EXPERIMENTS[key]}")
    run: Callable[[Runner, Path], ExperimentResult] = module.run
    return run


def reproduce(
    settings: Settings,
    out: Path,
    tables: Sequence[str] | None = None,
    *,
    progress: bool = True,
) -> list[ExperimentResult]:
    """Run the chosen experiments (keys of `EXPERIMENTS`) and write ``out/report.md``."""
    import matplotlib

    matplotlib.use("Agg")
    if out.exists() and not out.is_dir():
        raise BadInputError(out, None, "--out must be a directory")
    out.mkdir(parents=True, exist_ok=True)
    keys = list(tables) if tables is not None else list(EXPERIMENTS)
    (out / "config.json").write_text(json.dumps(load_config().to_dict(), indent=2) + "\n")
    runner = Runner(settings, progress=progress)
    results: list[ExperimentResult] = []
    start = time.perf_counter()
    try:
        for i, key in enumerate(keys, 1):
            if progress:
                name = EXPERIMENTS[key]
                print(f"[{i}/{len(keys)}] {name}", file=sys.stderr, flush=True)
            began = time.perf_counter()
            result = run_experiment(key)(runner, out)
            result.seconds = time.perf_counter() - began
            result.write(out)
            results.append(result)
            write_report(results, settings, out, time.perf_counter() - start, len(keys))
    finally:
        runner.close()
    return results


def write_report(
    results: Sequence[ExperimentResult],
    settings: Settings,
    out: Path,
    seconds: float,
    planned: int,
) -> Path:
    """``out/report.md`` from the finished experiments."""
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
