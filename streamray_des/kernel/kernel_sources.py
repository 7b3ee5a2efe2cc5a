"""numba's on-disk kernel cache, kept true to the sources it was compiled from.

numba's cache (``@njit(cache=True)``, files ``__pycache__/*.nbi``/``*.nbc`` beside each module)
checks only the source file of the function it caches. A kernel that inlines or calls a kernel
of another module, or reads another module's constants, would go on running the old code after
that module changed: the fast path's pricing inlines `components.ray_buffer.book_bank_port`, the
compiled kernel loop `phase_barrier` and `group_span`, the fast DRAM the DRAM engine's rules. A
what-if that edits one of those rules would then silently not take effect in fast mode.

`refresh()` compares a digest of every source file of the packages that hold kernels
(`PACKAGES`) with the digest the cached kernels were compiled from, and when they differ drops
every cached kernel of those packages (the next call of each compiles it afresh, as on a clean
checkout). The packages' ``__init__`` modules call it, so it runs before any kernel is loaded.

Hashing every source costs a warm process about 10 ms, so `current_digest` hashes only when the
sources' stat records (path, size, mtime, ctime, inode) differ from those it last hashed, kept
beside the stamp (``<stamp>.stat``). A file modified within `RACY_S` seconds of the hash is not
trusted to its stat (two same-size writes within one tick of the filesystem's clock look alike):
no record is kept then, and the next process hashes again.
"""

from __future__ import annotations

import os
import time
from functools import cache
from pathlib import Path

#: Packages (paths from the project root) whose modules hold numba kernels or what they use.
PACKAGES: tuple[str, ...] = (
    "components",
    "workloads",
    "scenes",
    "streamray_des/kernel",
    "streamray_des/machine",
)
#: The digest of the sources the cached kernels were compiled from.
STAMP = Path(__file__).resolve().parent / "__pycache__" / "kernel_sources.stamp"
ROOT = Path(__file__).resolve().parents[2]
#: Seconds within which a file's stat is too recent to stand for its bytes (see above).
RACY_S = 2.0
_refreshed = False


def _sources(root: Path) -> list[Path]:
    return sorted(
        path
        for package in PACKAGES
        for path in (root / package).rglob("*.py")
        if "__pycache__" not in path.parts
    )


def sources_digest(root: Path = ROOT) -> str:
    """SHA-256 over the path and bytes of every source file of `PACKAGES` under `root`."""
    import hashlib  # here: a process whose sources' stat records are unchanged needs no hash

    digest = hashlib.sha256()
    for path in _sources(root):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def _stat_record(root: Path) -> tuple[str, int]:
    """The stat records of every source of `PACKAGES` under `root`, one a line, and the newest
    of their modification and change times (ns)."""
    lines = []
    newest = 0
    for path in _sources(root):
        info = path.stat()
        newest = max(newest, info.st_mtime_ns, info.st_ctime_ns)
        lines.append(
            f"{path.relative_to(root).as_posix()}\0{info.st_size} {info.st_mtime_ns} "
            f"{info.st_ctime_ns} {info.st_ino}"
        )
    return "\n".join(lines), newest


def current_digest(root: Path = ROOT, stamp: Path = STAMP) -> str:
    """`sources_digest(root)`, hashed only when the sources' stat records changed since the last
    hash recorded beside `stamp` (a record it cannot read or write only costs a hash)."""
    record_file = stamp.with_name(f"{stamp.name}.stat")
    try:
        record, newest = _stat_record(root)
    except OSError:
        return sources_digest(root)
    try:
        recorded_digest, recorded = record_file.read_text(encoding="utf-8").split("\n", 1)
        if recorded == record:
            return recorded_digest
    except (OSError, ValueError, UnicodeDecodeError):
        pass
    digest = sources_digest(root)  # after the stats: an edit in between changes them again
    if newest < time.time_ns() - RACY_S * 1e9:
        try:
            record_file.parent.mkdir(parents=True, exist_ok=True)
            partial = record_file.with_name(f"{record_file.name}.{os.getpid()}")
            partial.write_text(f"{digest}\n{record}", encoding="utf-8")
            os.replace(partial, record_file)
        except OSError:
            pass
    return digest


@cache
def project_digest() -> str:
    """`sources_digest` of the project itself, read once per process (also the micro-code
    store's key, `streamray_des.machine.microcode_cache`), through `current_digest`."""
    return current_digest(ROOT, STAMP)


def cached_kernel_files(root: Path = ROOT) -> list[Path]:
    """Every numba cache file (index and data) of `PACKAGES` under `root`."""
    return [
        path
        for package in PACKAGES
        for cache in (root / package).rglob("__pycache__")
        for pattern in ("*.nbi", "*.nbc")
        for path in cache.glob(pattern)
    ]


def refresh(root: Path = ROOT, stamp: Path = STAMP) -> bool:
    """Drop the cached kernels of `root`'s packages if their sources changed since they were
    compiled (or no digest is on record); True if it dropped any. Once per process for the
    project itself; a cache it cannot read or write is left to numba."""
    global _refreshed
    if root == ROOT and stamp == STAMP:
        if _refreshed:
            return False
        _refreshed = True
    digest = project_digest() if root == ROOT and stamp == STAMP else current_digest(root, stamp)
    try:
        if stamp.read_text(encoding="ascii") == digest:
            return False
    except OSError:
        pass
    dropped = False
    for path in cached_kernel_files(root):
        try:
            path.unlink()
            dropped = True
        except OSError:
            pass
    try:
        stamp.parent.mkdir(parents=True, exist_ok=True)
        partial = stamp.with_name(f"{stamp.name}.{os.getpid()}")
        partial.write_text(digest, encoding="ascii")
        os.replace(partial, stamp)
    except OSError:
        pass
    return dropped


__all__ = [
    "PACKAGES",
    "cached_kernel_files",
    "current_digest",
    "project_digest",
    "refresh",
    "sources_digest",
]
