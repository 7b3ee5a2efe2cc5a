"""Whether numba's compiled kernels are cached yet, so that a first run can say it compiles.

numba (``@njit(cache=True)``) writes a module's compiled kernels beside it, as
``__pycache__/<module>.<function>-<line>.py<version>.nbi`` index files. A command whose
entry kernels' modules (`ENTRY_MODULES`) have no index file yet compiles them on first use:
a cold start of a command that traces or simulates spends most of its first minute there.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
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
#: Seconds a command with uncached kernels runs before it says so: bad input is refused
#: before any work, well within this, and keeps its one line on stderr; a compile takes 30 s+.
ANNOUNCE_AFTER_S = 5.0


def uncached(command: str, root: Path | None = None) -> list[str]:
    """The entry modules of `command` with no compiled kernel cached yet."""
    base = root if root is not None else Path(__file__).resolve().parents[2]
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


@contextmanager
def compiling_notice(
    command: str, stream: TextIO | None = None, after_s: float = ANNOUNCE_AFTER_S
) -> Iterator[None]:
    """Around a command's run: when its kernels are not cached yet, say "compiling kernels" once
    it has run `after_s` seconds (a first run compiling), never for a command answered sooner."""
    timer = None
    if uncached(command):
        timer = threading.Timer(after_s, announce_compiling, (command, stream))
        timer.daemon = True
        timer.start()
    try:
        yield
    finally:
        if timer is not None:
            timer.cancel()


__all__ = [
    "ANNOUNCE_AFTER_S",
    "ENTRY_MODULES",
    "announce_compiling",
    "compiling_notice",
    "uncached",
]
