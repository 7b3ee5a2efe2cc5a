"""Compile and cache numba kernels ahead of their first use.

python -m streamray_des.cli.compile_kernels          # the README's quick start (`make setup`)
python -m streamray_des.cli.compile_kernels --all    # every command's kernels (`make test`)

numba compiles a kernel in the process that first calls it and caches it on disk. Two test
workers that reach the same kernel at once both compile it, so a clean checkout's suite
compiled most kernels twice. ``--all`` compiles them once, in two processes that take
disjoint commands, before the workers start: they then load every kernel from the cache.
"""

from __future__ import annotations

import argparse
import multiprocessing
import tempfile
from pathlib import Path

import numpy as np

from streamray_des.cli import main

#: A tiny frame: one 8x8 stream on one core.
TINY = ["--width", "8", "--height", "8", "--set", "stream_size=8x8", "--set", "cores=1"]


def quick_start_runs(directory: Path) -> list[list[str]]:
    """The quick start's kernels: a render, a full simulation and a sampled one."""
    return [
        ["render", "cornell", "--width", "8", "--height", "8", "--spp", "1",
         "--out", str(directory / "tiny.png")],
        ["simulate", "cornell", *TINY, "--json", str(directory / "a.json")],
        ["simulate", "cornell", *TINY, "--spp", "2", "--streams", "2", "--first-phase", "2",
         "--json", str(directory / "b.json")],
    ]  # fmt: skip


def other_runs(directory: Path) -> list[list[str]]:
    """Every other command's kernels: the reference tracer, detailed mode, the filter-engine
    placement's message path, ray queries, a recorded workload and a DRAM trace."""
    rays = np.zeros((64, 8))
    rays[:, :3] = (0.0, 1.0, 3.0)
    rays[:, 3:6] = np.random.default_rng(0).normal(size=(64, 3))
    rays[:, 7] = np.inf
    np.save(directory / "rays.npy", rays)
    (directory / "trace.txt").write_text("0x0 READ 0\n0x40 WRITE 4\n0x100000 READ 8\n")
    workload = str(directory / "workload")
    return [
        ["render", "cornell", "--width", "4", "--height", "4", "--spp", "1", "--mode",
         "reference", "--radiance", str(directory / "r.npy")],
        ["simulate", "cornell", *TINY, "--mode", "detailed", "--json", str(directory / "d.json")],
        ["simulate", "cornell", *TINY, "--set", "integer_units=filter_engine",
         "--json", str(directory / "f.json")],
        ["raycast", "cornell", "--rays", str(directory / "rays.npy"),
         "--out", str(directory / "hits.npz")],
        ["workload", "cornell", "--simd", "8", "--stream", "8x8", "--width", "8", "--height",
         "8", "--spp", "1", "--out", workload],
        ["simulate", "cornell", "--workload", workload, "--set", "cores=1",
         "--json", str(directory / "w.json")],
        ["dram", str(directory / "trace.txt")],
    ]  # fmt: skip


def run_all(group: str) -> None:
    """Run one group of commands (`quick_start_runs` or `other_runs`) in a scratch directory."""
    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        runs = quick_start_runs(directory) if group == "quick" else other_runs(directory)
        for argv in runs:
            print(f"compiling kernels: streamray {' '.join(argv[:2])} ...", flush=True)
            if main(argv) != 0:
                raise SystemExit(f"streamray {' '.join(argv)} failed")


def compile_kernels(every_command: bool = False) -> None:
    """Compile (and cache) the quick start's kernels; with `every_command`, every command's,
    the two groups in two processes at once."""
    if not every_command:
        run_all("quick")
        return
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(run_all, ["quick", "other"])


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--all", action="store_true", help="every command's kernels")
    compile_kernels(parser.parse_args().all)
