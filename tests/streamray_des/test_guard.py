"""The max-cycle guard: a run fails instead of hanging."""

from __future__ import annotations

import pytest
import simpy

from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.guard import run_until_done
from streamray_des.kernel.model_errors import CycleLimitError, DeadlockError


def ticker(env, period):
    while True:
        yield env.timeout(period)


def test_runs_to_completion_and_returns_last_event_cycle():
    env = simpy.Environment()

    def finite():
        yield env.timeout(7)

    env.process(finite())
    assert run_until_done(env, until_cycles=100) == 7


def test_endless_process_hits_guard():
    env = simpy.Environment()
    env.process(ticker(env, 3))
    with pytest.raises(CycleLimitError, match="max-cycle guard of 50 cycles"):
        run_until_done(env, until_cycles=50)
    assert env.now == 48  # nothing past the guard ran


def test_event_exactly_at_guard_is_allowed():
    env = simpy.Environment()

    def finite():
        yield env.timeout(50)

    env.process(finite())
    assert run_until_done(env, until_cycles=50) == 50


def test_done_event_stops_the_run():
    env = simpy.Environment()
    env.process(ticker(env, 1))
    done = env.timeout(12)
    assert run_until_done(env, until_cycles=100, done=done) == 12


def test_done_event_never_fires_is_a_deadlock():
    env = simpy.Environment()
    with pytest.raises(DeadlockError, match="completion event never fired"):
        run_until_done(env, until_cycles=100, done=env.event())


def test_simulation_guard_names_running_processes():
    sim = Simulation()
    block = Block(sim, "stream_control")
    block.process(ticker(sim.env, 5), name="issue")
    with pytest.raises(CycleLimitError, match=r"still running: stream_control\.issue"):
        sim.run(max_cycles=20)


def test_process_exception_propagates():
    env = simpy.Environment()

    def broken():
        yield env.timeout(1)
        raise ZeroDivisionError("boom")

    env.process(broken())
    with pytest.raises(ZeroDivisionError, match="boom"):
        run_until_done(env, until_cycles=10)
