"""Message rate of the kernel's links against raw SimPy Store put/get, in messages per second.

Run: .venv/bin/python benchmarks/kernel.py [--messages N]
Prints one line per case: messages moved, wall seconds, messages per wall second. Two shapes:
ping-pong (request, then response, one outstanding) and streaming (a producer sending as
fast as the channel accepts, a consumer taking each at once).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Generator
from typing import Any

import simpy

from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.link import Message, message


@message
class Token(Message):
    seq: int


def store_ping_pong(count: int) -> int:
    env = simpy.Environment()
    there, back = simpy.Store(env, capacity=1), simpy.Store(env, capacity=1)

    def ping() -> Generator[Any, Any, None]:
        for i in range(count):
            yield there.put(Token(i))
            yield back.get()

    def pong() -> Generator[Any, Any, None]:
        for _ in range(count):
            token = yield there.get()
            yield back.put(token)

    env.process(ping())
    env.process(pong())
    env.run()
    return 2 * count


def store_stream(count: int) -> int:
    env = simpy.Environment()
    store = simpy.Store(env, capacity=2)

    def producer() -> Generator[Any, Any, None]:
        for i in range(count):
            yield store.put(Token(i))

    def consumer() -> Generator[Any, Any, None]:
        for _ in range(count):
            yield store.get()

    env.process(producer())
    env.process(consumer())
    env.run()
    return count


def _pair(latency: int, width: int | None) -> tuple[Simulation, Block, Block]:
    sim = Simulation()
    a, b = Block(sim, "a"), Block(sim, "b")
    a.out_port("out"), a.in_port("inp"), b.in_port("inp"), b.out_port("out")
    sim.connect(
        a.out_ports["out"], b.in_ports["inp"], latency_cycles=latency, width_bytes_per_cycle=width
    )
    sim.connect(
        b.out_ports["out"], a.in_ports["inp"], latency_cycles=latency, width_bytes_per_cycle=width
    )
    return sim, a, b


def link_ping_pong(count: int, latency: int = 1, width: int | None = 8) -> int:
    sim, a, b = _pair(latency, width)
    a_out, a_in, b_in, b_out = (
        a.out_ports["out"],
        a.in_ports["inp"],
        b.in_ports["inp"],
        b.out_ports["out"],
    )

    def ping() -> Generator[Any, Any, None]:
        for i in range(count):
            yield a_out.send(Token(i))
            yield a_in.recv()

    def pong() -> Generator[Any, Any, None]:
        for _ in range(count):
            token = yield b_in.recv()
            yield b_out.send(token)

    a.process(ping())
    b.process(pong())
    sim.run(max_cycles=10 * count + 10)
    return 2 * count


def link_stream(count: int, latency: int = 1, width: int | None = 8) -> int:
    sim, a, b = _pair(latency, width)
    out, inp = a.out_ports["out"], b.in_ports["inp"]

    def producer() -> Generator[Any, Any, None]:
        for i in range(count):
            yield out.send(Token(i))

    def consumer() -> Generator[Any, Any, None]:
        for _ in range(count):
            yield inp.recv()

    a.process(producer())
    b.process(consumer())
    sim.run(max_cycles=10 * count + 10)
    return count


def measure(name: str, case: Callable[[int], int], count: int) -> None:
    case(min(count, 1000))  # warm up
    start = time.perf_counter()
    moved = case(count)
    seconds = time.perf_counter() - start
    print(f"{name:<44} {moved:>9} msgs {seconds:8.3f} s {moved / seconds:>12,.0f} msgs/s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=200_000, help="messages per case")
    count = parser.parse_args().messages
    measure("simpy.Store ping-pong (no latency)", store_ping_pong, count // 2)
    measure("Link ping-pong (latency 1, 8 B/cycle)", link_ping_pong, count // 2)
    measure(
        "Link ping-pong (latency 0, ideal wire)", lambda n: link_ping_pong(n, 0, None), count // 2
    )
    measure("simpy.Store stream (capacity 2, no latency)", store_stream, count)
    measure("Link stream (latency 1, 8 B/cycle)", link_stream, count)
    measure("Link stream (latency 0, ideal wire)", lambda n: link_stream(n, 0, None), count)


if __name__ == "__main__":
    main()
