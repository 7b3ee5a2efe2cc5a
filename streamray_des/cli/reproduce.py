"""`streamray reproduce [--quick] [--tables 1,4,5,6,7,8,buffer,simd,open] [--scheduler ADDRESS]
--out report/`: regenerate the paper's tables from the model and write ``report/report.md``
with every table (model | paper | difference), what the paper leaves open, the plots, the
configuration used and the confidence intervals, and ``report/headline.json`` with the headline
figures (`experiments/report.py`). The simulations run on local processes (``--workers``), or
on an existing Dask cluster (``--scheduler``, as `streamray sweep`), with the same figures."""

from __future__ import annotations

import argparse
from pathlib import Path

from streamray_des.kernel.errors import BadInputError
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
        help="comma-separated subset of 1,4,5,6,7,8,buffer,simd,open (default: all)",
    )
    parser.add_argument("--out", type=Path, default=Path("report"), help="report directory")
    parser.add_argument("--workers", type=int, default=None, help="measuring processes (default 2)")
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the simulations on this Dask scheduler (tcp://host:8786) instead",
    )
    parser.add_argument("--seed", type=seed_argument, default=0, help="sampling and tracing seed")


def run(args: argparse.Namespace) -> int:
    from experiments.report import parse_tables, reproduce
    from experiments.runner import settings_for
    from streamray_des.kernel.outputs import check_output_dir

    check_count(args.workers, "--workers", 1, MAX_PARALLEL, PARALLEL_WHY)
    if args.scheduler is not None and args.workers is not None:
        raise BadInputError(None, "--workers", "local workers do not apply with --scheduler")
    tables = parse_tables(args.tables)
    check_output_dir(args.out, "--out")
    settings = settings_for(args.quick, args.workers or 2, args.seed)
    if args.scheduler is None:
        results = reproduce(settings, args.out, tables)
    else:
        from streamray_des.cli.sweep_engine import connect_scheduler

        client = connect_scheduler(args.scheduler)  # before any work: a bad address is exit 2
        try:
            executor = client.get_executor(pure=False)
            results = reproduce(settings, args.out, tables, executor=executor)
        finally:
            client.close()
    print(f"{len(results)} experiments written to {args.out / 'report.md'}")
    for result in results:
        for figure, model, paper in result.headline:
            print(f"  {figure:<58} model {model:<24} paper {paper}")
    return 0
