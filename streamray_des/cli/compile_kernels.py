"""Compile and cache the numba kernels the README's quick start uses (`make setup` runs this).

python -m streamray_des.cli.compile_kernels
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from streamray_des.cli import main


def compile_kernels() -> None:
    """Compile (and cache) the kernels the quick start uses, on tiny inputs: a render, a full
    simulation and a sampled one (`make setup` runs this once)."""
    tiny = ["--width", "8", "--height", "8", "--set", "stream_size=8x8", "--set", "cores=1"]
    with tempfile.TemporaryDirectory() as directory:
        image = str(Path(directory) / "tiny.png")
        runs = [
            ["render", "cornell", "--width", "8", "--height", "8", "--spp", "1", "--out", image],
            ["simulate", "cornell", *tiny, "--json", str(Path(directory) / "a.json")],
            ["simulate", "cornell", *tiny, "--spp", "2", "--streams", "2", "--first-phase", "2",
             "--json", str(Path(directory) / "b.json")],
        ]  # fmt: skip
        for argv in runs:
            print(f"compiling kernels: streamray {' '.join(argv[:2])} ...", flush=True)
            if main(argv) != 0:
                raise SystemExit(f"streamray {' '.join(argv)} failed")


if __name__ == "__main__":
    compile_kernels()
