"""Whether numba's compiled kernels are cached yet, so that a first run can say it compiles.

numba (``@njit(cache=True)``) writes a module's compiled kernels beside it, as
``__pycache__/<module>.<function>-<line>.py<version>.nbi`` index files. A command whose
entry kernels' modules (`ENTRY_MODULES`) have no index file yet compiles them on first use:
a cold start of a command that traces or simulates spends most of its first minute there.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TextIO

#: Per command, the modules (package/stem) whose kernels its every run compiles first.
_TRACE = ("workloads/bvh", "workloads/tracer", "workloads/traversal")
_SIMULATE = (*_TRACE, "workloads/recorder", "components/fast_pricing", "components/fast_dram")
ENTRY_MODULES: dict[str, tuple[str, ...]] = {
    "dram": ("components/dram_engine",),
    "raycast": ("workloads/bvh", "workloads/ray_queries"),
    "render": _TRACE,
    "workload": (*_TRACE, "workloads/recorder"),
    "utilization": (*_TRACE, "workloads/recorder"),
    "simulate": _SIMULATE,
    "timeline": _SIMULATE,
    "sweep": _SIMULATE,
    "reproduce": _SIMULATE,
}
#: What the message says a cold start costs (measured on a 2-core machine: 30–60 s).
COLD_START = "up to a minute"


def uncached(command: str, root: Path | None = None) -> list[str]:
    """The entry modules of `command` with no compiled kernel cached yet."""
    base = root if root is not None else Path(__file__).resolve().parent.parent
    cold = []
    for module in ENTRY_MODULES.get(command, ()):
        path = base / f"{module}.py"
        if not any((path.parent / "__pycache__").glob(f"{path.stem}.*.nbi")):
            cold.append(module)
    return cold


def announce_compiling(command: str, stream: TextIO | None = None) -> bool:
    """Print "compiling kernels ..." on stderr when `command`'s kernels are not cached yet;
    True if it printed."""
    if not uncached(command):
        return False
    print(
        f"compiling kernels (first run only, {COLD_START})",
        file=stream if stream is not None else sys.stderr,
        flush=True,
    )
    return True


def compile_kernels() -> None:
    """Compile (and cache) the kernels the quick start uses, on tiny inputs: a render, a full
    simulation and a sampled one (`make setup` runs this once)."""
    import tempfile

    from streamray_des.cli import main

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


__all__ = ["ENTRY_MODULES", "announce_compiling", "compile_kernels", "uncached"]


if __name__ == "__main__":
    compile_kernels()
