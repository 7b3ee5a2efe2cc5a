"""`streamray reproduce [--quick] [--tables 1,4,5,6,7,8,buffer,simd] --out report/`: regenerate
the paper's tables from the model and write ``report/report.md`` with every table (model |
paper | difference), the plots, the configuration used and the confidence intervals
(`experiments/report.py`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from streamray_des.kernel.limits import MAX_PARALLEL, PARALLEL_WHY, check_count, seed_argument

NAME = "reproduce"
HELP = "regenerate the paper's tables from the model and write report/report.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a small frame and few sampled streams (minutes, wide intervals)",
    )
    parser.add_argument(
        "--tables",
        default=None,
        metavar="KEYS",
        help="comma-separated subset of 1,4,5,6,7,8,buffer,simd (default: all)",
    )
    parser.add_argument("--out", type=Path, default=Path("report"), help="report directory")
    parser.add_argument("--workers", type=int, default=2, help="measuring processes (default 2)")
    parser.add_argument("--seed", type=seed_argument, default=0, help="sampling and tracing seed")


def run(args: argparse.Namespace) -> int:
    from experiments.report import parse_tables, reproduce
    from experiments.runner import settings_for
    from streamray_des.kernel.outputs import check_output_dir

    check_count(args.workers, "--workers", 1, MAX_PARALLEL, PARALLEL_WHY)
    tables = parse_tables(args.tables)
    check_output_dir(args.out, "--out")
    settings = settings_for(args.quick, args.workers, args.seed)
    results = reproduce(settings, args.out, tables)
    print(f"{len(results)} experiments written to {args.out / 'report.md'}")
    for result in results:
        for figure, model, paper in result.headline:
            print(f"  {figure:<58} model {model:<24} paper {paper}")
    return 0
