"""Run a simulation to completion, failing instead of hanging (the max-cycle guard)."""

from __future__ import annotations

from collections.abc import Callable

import simpy
from simpy.events import Event

from streamray_des.kernel.model_errors import CycleLimitError, DeadlockError

_INFINITY = float("inf")


def run_until_done(
    env: simpy.Environment,
    until_cycles: int,
    done: Event | None = None,
    describe: Callable[[], str] | None = None,
) -> int:
    """Run `env` until no events are left (or until `done` is processed); return the end cycle.

    until_cycles: the max-cycle guard. Events at cycles <= until_cycles are processed; if the
        next event is due later, `CycleLimitError` is raised (no event past the guard runs).
    done: if given, stop as soon as it has been processed; if the event queue runs dry first,
        raise `DeadlockError` (every process waits on something that will never happen).
    describe: optional callable whose text (e.g. the blocks still running) ends the errors.
    Returns the cycle of the last event processed (the cycle `done` fired at, if given).
    An exception raised inside a process propagates unchanged.
    """
    if not isinstance(until_cycles, int) or until_cycles < 0:
        raise ValueError(f"until_cycles must be a whole number >= 0, got {until_cycles!r}")

    def detail() -> str:
        return f"; {describe()}" if describe is not None else ""

    step = env.step
    peek = env.peek
    if done is None:
        while True:
            next_time = peek()
            if next_time > until_cycles:
                if next_time == _INFINITY:
                    return int(env.now)
                raise CycleLimitError(
                    f"simulation still busy at the max-cycle guard of {until_cycles} cycles "
                    f"(next event at cycle {next_time}){detail()}"
                )
            step()
    while done.callbacks is not None:  # not yet processed
        next_time = peek()
        if next_time > until_cycles:
            if next_time == _INFINITY:
                raise DeadlockError(
                    f"no events left at cycle {env.now} but the completion event never fired"
                    f"{detail()}"
                )
            raise CycleLimitError(
                f"simulation did not finish within the max-cycle guard of {until_cycles} cycles "
                f"(next event at cycle {next_time}){detail()}"
            )
        step()
    return int(env.now)
