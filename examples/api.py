"""The Python API (`streamray_des.api`) end to end on a small frame: load a configuration,
trace and record a workload, simulate it, compare two configurations side by side.

    .venv/bin/python examples/api.py [OUT_DIR]

About 20 s once the kernels are compiled (the first run compiles them: up to a minute).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from streamray_des import api

HERE = Path(__file__).resolve().parent


def main(out: Path) -> None:
    # 1. a configuration: the paper machine, one core, small streams
    arch = api.load_config(overrides=["cores=1", "stream_size=16x16"])
    print(f"config: N = {arch.core.simd_width}, {arch.core.cores} core, {arch.core.stream_size}")

    # 2. a workload: traced on the fly, or recorded to a directory and read back
    work = api.trace("cornell", arch, width=32, height=32, spp=1)
    recorded = api.record("cornell", arch, out / "cornell-32", width=32, height=32, spp=1)

    # 3. simulate: every stream of the 32x32 frame
    result = api.simulate(work, arch)
    again = api.simulate(recorded, arch)
    assert result.cycles == again.cycles  # the recorded streams are the traced ones
    assert result.config.core.simd_width == arch.core.simd_width  # the ArchConfig itself
    print(f"{result.simulated}: {result.cycles:,} cycles, {result.fps:.3f} fps for frame.*")
    result.write(out / "tables")  # every table as CSV, and result.json

    # 4. compare two configurations side by side (each traced at its own SIMD width)
    wide = api.load_config(overrides=["cores=1", "stream_size=16x16", "simd_width=16"])
    examples_arch = api.load_config(HERE / "arch.toml", overrides=["stream_size=16x16"])
    print(
        api.compare(
            lambda a: api.trace(HERE / "scene.toml", a, width=32, height=32, spp=1),
            {"paper": arch, "N=16": wide, "arch.toml": examples_arch},
        )
    )


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as directory:
            main(Path(directory))
