"""Test harness blocks: a timed `Source` and a logging `Sink` (PyMTL3's TestSource/TestSink).

Block tests wire ``Source -> block under test -> Sink`` and assert on the sink's log of
``(cycle, message)`` pairs. `Word` and `Line` are ready-made payload messages.
"""

from __future__ import annotations

from collections.abc import Generator, Sequence
from typing import Any

from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.link import Message, message


@message
class Word(Message):
    """A numbered 8-byte payload."""

    seq: int


@message
class Line(Message):
    """A numbered 64-byte cache line."""

    size_bytes = 64
    seq: int


class Source(Block):
    """Sends `messages`, each not before its cycle; logs (cycle the send completed, msg)."""

    def __init__(
        self, parent: Block | Simulation, name: str, messages: Sequence[tuple[int, Any]]
    ) -> None:
        super().__init__(parent, name)
        self.messages = list(messages)
        self.out = self.out_port("out")
        self.log: list[tuple[int, Any]] = []
        self.process(self.run())

    def run(self) -> Generator[Any, Any, None]:
        for cycle, msg in self.messages:
            if cycle > self.env.now:
                yield self.env.timeout(cycle - self.env.now)
            yield self.out.send(msg)
            self.log.append((self.now, msg))


class Sink(Block):
    """Receives `count` messages, waiting `gap_cycles` after each; logs (arrival cycle, msg)."""

    def __init__(
        self, parent: Block | Simulation, name: str, count: int, gap_cycles: int = 0
    ) -> None:
        super().__init__(parent, name)
        self.count = count
        self.gap_cycles = gap_cycles
        self.inp = self.in_port("inp")
        self.log: list[tuple[int, Any]] = []
        self.process(self.run())

    def run(self) -> Generator[Any, Any, None]:
        for _ in range(self.count):
            msg = yield self.inp.recv()
            self.log.append((self.now, msg))
            if self.gap_cycles:
                yield self.env.timeout(self.gap_cycles)
