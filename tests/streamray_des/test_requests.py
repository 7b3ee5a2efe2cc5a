"""Request/response tracking: every request answered exactly once, whatever the order."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.link import Message, RequestTracker, message
from streamray_des.kernel.model_errors import DoubleAnswerError, UnansweredRequestError


@message
class Read(Message):
    tag: int
    address: int

    def __str__(self) -> str:
        return f"rd#{self.tag}@{self.address:#x}"


@message
class Data(Message):
    tag: int


def test_unanswered_request_names_block_and_message():
    tracker = RequestTracker("dram.channel0")
    tracker.register(Read(1, 0x40))
    tracker.register(Read(2, 0x80))
    assert tracker.answer(1) == Read(1, 0x40)
    with pytest.raises(UnansweredRequestError, match=r"block 'dram\.channel0'.*rd#2@0x80"):
        tracker.check_all_answered()


def test_double_answer_raises():
    tracker = RequestTracker("bank0")
    tracker.register(Read(5, 0))
    tracker.answer(5)
    with pytest.raises(DoubleAnswerError, match=r"block 'bank0'.*tag 5"):
        tracker.answer(5)


def test_duplicate_outstanding_tag_raises_and_tag_reuse_after_answer_is_fine():
    tracker = RequestTracker("afu")
    tracker.register(Read(1, 0))
    with pytest.raises(DoubleAnswerError, match="reuses tag 1"):
        tracker.register(Read(1, 8))
    tracker.answer(1)
    tracker.register(Read(1, 8))
    assert len(tracker) == 1 and tracker.registered == 2 and tracker.answered == 1


def test_explicit_tag():
    tracker = RequestTracker("x")
    assert tracker.register(Data(3), tag=("lane", 3)) == ("lane", 3)
    assert tracker.answer(("lane", 3)) == Data(3)  # answered by its explicit tag


class Client(Block):
    """Issues reads at given cycles, tracks them, and answers each response."""

    def __init__(self, parent, name, issue_cycles):
        super().__init__(parent, name)
        self.issue_cycles = issue_cycles
        self.req = self.out_port("req", Read)
        self.resp = self.in_port("resp", Data)
        self.pending = self.tracker("reads")
        self.completed: list[int] = []
        self.process(self.issue())
        self.process(self.collect())

    def issue(self):
        for tag, cycle in enumerate(self.issue_cycles):
            if cycle > self.env.now:
                yield self.env.timeout(cycle - self.env.now)
            self.pending.register(Read(tag, 64 * tag))
            yield self.req.send(Read(tag, 64 * tag))

    def collect(self):
        for _ in self.issue_cycles:
            data = yield self.resp.recv()
            self.pending.answer(data.tag)
            self.completed.append(data.tag)


class Server(Block):
    """Answers each read after its own service time, so responses come back out of order."""

    def __init__(self, parent, name, service_cycles, drop_tag=None):
        super().__init__(parent, name)
        self.service_cycles = service_cycles
        self.drop_tag = drop_tag
        self.req = self.in_port("req", Read)
        self.resp = self.out_port("resp", Data)
        self.process(self.serve())

    def serve(self):
        for _ in self.service_cycles:
            read = yield self.req.recv()
            self.env.process(self.answer(read))

    def answer(self, read):
        yield self.env.timeout(self.service_cycles[read.tag])
        if read.tag != self.drop_tag:
            yield self.resp.send(Data(read.tag))


def build(issue_cycles, service_cycles, drop_tag=None):
    sim = Simulation()
    client = Client(sim, "client", issue_cycles)
    server = Server(sim, "server", service_cycles, drop_tag)
    sim.connect(client.req, server.req, latency_cycles=1, capacity=2)
    sim.connect(server.resp, client.resp, latency_cycles=1, capacity=2)
    return sim, client


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    st.lists(st.tuples(st.integers(0, 30), st.integers(0, 20)), min_size=1, max_size=25),
)
def test_every_request_gets_exactly_one_response(timing):
    issue_cycles = sorted(cycle for cycle, _service in timing)
    service_cycles = [service for _cycle, service in timing]
    sim, client = build(issue_cycles, service_cycles)
    sim.run(max_cycles=10_000)  # also checks every tracked request was answered
    assert sorted(client.completed) == list(range(len(timing)))
    assert client.pending.registered == client.pending.answered == len(timing)


def test_dropped_response_is_reported_at_end():
    rng = random.Random(7)
    service = [rng.randrange(10) for _ in range(6)]
    sim, client = build([0, 1, 2, 3, 4, 5], service, drop_tag=4)
    # the client's collector waits forever for the sixth response: the run drains, then
    # the end-of-simulation check names the block and the lost request
    with pytest.raises(UnansweredRequestError, match=r"block 'client' \(reads\).*rd#4@0x100"):
        sim.run(max_cycles=1000)
    assert sorted(client.completed) == [0, 1, 2, 3, 5]
