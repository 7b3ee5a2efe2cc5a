"""Sweep workers that never outlive their submitter, and a lock so each config runs once.

`watch_submitter` runs in every local worker process (the pool's initializer): a daemon
thread checks once a second that the submitting process is still alive, and ends the worker
when it is not (killed with SIGKILL, say), so no orphan keeps computing points. `claim` takes
an exclusive lock on one config of a results directory (``flock`` on ``.locks/<hash>.lock``):
two sweeps writing into the same directory compute each config once, the second waiting for
the first and then reading its stored record. The kernel drops the lock when its holder dies.
"""

from __future__ import annotations

import fcntl
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: How often a worker checks that its submitter is alive (seconds).
WATCH_INTERVAL_S = 1.0
#: The directory of lock files inside a results directory.
LOCKS_DIR = ".locks"


def process_identity(pid: int) -> tuple[int, str | None]:
    """(pid, start time) of a process: the start time tells a reused pid apart (Linux
    ``/proc``; None elsewhere)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return pid, None
    fields = stat.rpartition(")")[2].split()
    return pid, fields[19] if len(fields) > 19 else None


def is_alive(identity: tuple[int, str | None]) -> bool:
    """Whether the process `identity` names still runs (a zombie counts as dead)."""
    pid, started = identity
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return started is None  # no /proc: trust os.kill
    fields = stat.rpartition(")")[2].split()
    if fields and fields[0] in ("Z", "X"):
        return False
    return started is None or (len(fields) > 19 and fields[19] == started)


def watch_submitter(identity: tuple[int, str | None]) -> None:
    """Start a daemon thread that ends this process as soon as `identity` is gone."""

    def watch() -> None:
        while is_alive(identity):
            time.sleep(WATCH_INTERVAL_S)
        os._exit(1)  # the point in progress is lost; its lock is released with the process

    threading.Thread(target=watch, name="watch-submitter", daemon=True).start()


@contextmanager
def claim(directory: str | Path, digest: str) -> Iterator[None]:
    """Hold the lock of config `digest` in the results `directory` (waits while another
    process holds it)."""
    locks = Path(directory) / LOCKS_DIR
    locks.mkdir(parents=True, exist_ok=True)
    with open(locks / f"{digest}.lock", "a") as handle:
        fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle.fileno(), fcntl.LOCK_UN)
