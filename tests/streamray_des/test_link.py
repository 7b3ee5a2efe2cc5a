"""Links: exact arrival cycles for latency, serialisation and back-pressure; wiring errors."""

from __future__ import annotations

import copy
import dataclasses
import inspect
import pickle
from dataclasses import dataclass

import pytest

from components.messages import KernelRequest, MaskedKernelRequest
from streamray_des.kernel.block import Block, Simulation
from streamray_des.kernel.link import Link, Message, message
from streamray_des.kernel.model_errors import MessageTypeError, UnconnectedPortError, WiringError
from streamray_des.kernel.testing import Line, Sink, Source, Word


def run_pair(messages, *, latency, width=None, capacity=None, count=None, gap=0):
    sim = Simulation()
    source = Source(sim, "source", messages)
    sink = Sink(sim, "sink", len(messages) if count is None else count, gap)
    sim.connect(
        source.out, sink.inp, latency_cycles=latency, width_bytes_per_cycle=width, capacity=capacity
    )
    end = sim.run(max_cycles=1000)
    return source, sink, end, sim


def cycles(log):
    return [cycle for cycle, _msg in log]


def test_latency_only_link_delivers_after_latency():
    _source, sink, end, _ = run_pair([(0, Word(0)), (5, Word(1))], latency=3, capacity=4)
    assert sink.log == [(3, Word(0)), (8, Word(1))]
    assert end == 8


def test_ideal_wire_delivers_same_cycle_sends_together():
    _source, sink, _end, _ = run_pair([(0, Word(i)) for i in range(3)], latency=3, capacity=4)
    assert cycles(sink.log) == [3, 3, 3]


def test_serialisation_by_width():
    # 8-byte words on a 4-byte/cycle link take 2 cycles each to enter, then 1 cycle of latency:
    # enter [0,2) [2,4) [4,6) -> arrive 3, 5, 7.
    _source, sink, _end, sim = run_pair(
        [(0, Word(i)) for i in range(3)], latency=1, width=4, capacity=8
    )
    assert cycles(sink.log) == [3, 5, 7]
    assert [msg.seq for _c, msg in sink.log] == [0, 1, 2]
    assert sim.stats.value("link.source.out->sink.inp.busy_cycles") == 6
    assert sim.stats.value("link.source.out->sink.inp.bytes") == 24


def test_message_smaller_than_width_takes_one_cycle():
    # 64-byte lines on a 128-byte link: ceil(64/128) = 1 cycle each.
    _s, sink, _e, _ = run_pair([(0, Line(i)) for i in range(3)], latency=2, width=128, capacity=8)
    assert cycles(sink.log) == [3, 4, 5]


def test_line_size_from_class_attribute():
    _s, sink, _e, _ = run_pair([(0, Line(0)), (0, Line(1))], latency=0, width=16, capacity=8)
    assert cycles(sink.log) == [4, 8]  # 64 bytes / 16 bytes per cycle = 4 cycles each


def test_back_pressure_on_full_link():
    # capacity 1: the second send waits until the sink takes the first (cycle 3).
    # m0: accepted 0, enters [0,1), arrives 3; m1 accepted 3, arrives 6; m2 accepted 6, arrives 9.
    source, sink, _end, sim = run_pair(
        [(0, Word(i)) for i in range(3)], latency=2, width=8, capacity=1
    )
    assert cycles(source.log) == [0, 3, 6]
    assert cycles(sink.log) == [3, 6, 9]
    assert sim.stats.value("link.source.out->sink.inp.blocked_sends") == 2


def test_back_pressure_from_slow_sink():
    # capacity 2, 1 cycle to enter, latency 1; the sink waits 10 cycles after each receive.
    # m0 enters [0,1) arrives 2 (taken 2); m1 enters [1,2) arrives 3; m2 blocked until 2,
    # enters [2,3) arrives 4; m3 blocked until the sink takes m1 at 12, arrives 14.
    source, sink, _end, _ = run_pair(
        [(0, Word(i)) for i in range(4)], latency=1, width=8, capacity=2, gap=10
    )
    assert cycles(source.log) == [0, 0, 2, 12]
    assert cycles(sink.log) == [2, 12, 22, 32]
    assert [msg.seq for _c, msg in sink.log] == [0, 1, 2, 3]


def test_default_capacity_streams_one_message_per_cycle():
    # capacity None -> latency + 1 = 3 slots: enough for a message every cycle.
    source, sink, _end, _ = run_pair([(0, Word(i)) for i in range(5)], latency=2, width=8)
    assert cycles(sink.log) == [3, 4, 5, 6, 7]
    assert cycles(source.log) == [0, 0, 0, 3, 4]


def test_two_links_into_one_in_port_arrive_in_order():
    sim = Simulation()
    a = Source(sim, "a", [(0, Word(1))])
    b = Source(sim, "b", [(0, Word(2))])
    sink = Sink(sim, "sink", 2)
    sim.connect(a.out, sink.inp, latency_cycles=4)
    sim.connect(b.out, sink.inp, latency_cycles=1)
    sim.run(max_cycles=100)
    assert sink.log == [(1, Word(2)), (4, Word(1))]


def test_try_recv_and_pending():
    sim = Simulation()
    source = Source(sim, "source", [(0, Word(0)), (0, Word(1))])
    holder = Block(sim, "holder")
    inp = holder.in_port("inp")
    sim.connect(source.out, inp, latency_cycles=1, capacity=2)
    assert inp.try_recv() is None
    sim.run(max_cycles=10)
    assert inp.pending == 2
    assert inp.peek() == [Word(0), Word(1)]
    assert inp.try_recv() == Word(0)
    assert inp.pending == 1


def test_send_on_unconnected_port_names_block_and_port():
    sim = Simulation()
    Source(sim, "lonely", [(0, Word(7))])
    with pytest.raises(UnconnectedPortError, match=r"block 'lonely'.*out-port 'out'"):
        sim.run(max_cycles=10)


def test_recv_on_unconnected_port_names_block_and_port():
    sim = Simulation()
    Sink(sim, "deaf", 1)
    with pytest.raises(UnconnectedPortError, match=r"block 'deaf'.*in-port 'inp'"):
        sim.run(max_cycles=10)


def test_typed_port_rejects_other_messages():
    sim = Simulation()
    block = Block(sim, "typed")
    out = block.out_port("out", Line)
    with pytest.raises(MessageTypeError, match=r"block 'typed'.*Word.*carries Line"):
        Link(sim.env, 1).connect(out, Block(sim, "other").in_port("inp"))
        out.send(Word(0))


def test_wiring_rejects_mismatched_types_and_double_connection():
    sim = Simulation()
    src = Block(sim, "src").out_port("out", Word)
    dst = Block(sim, "dst").in_port("inp", Line)
    with pytest.raises(WiringError, match=r"sends Word but in-port 'dst\.inp' takes Line"):
        Link(sim.env, 1).connect(src, dst)
    dst2 = Block(sim, "dst2").in_port("inp")
    Link(sim.env, 1).connect(src, dst2)
    with pytest.raises(WiringError, match="already connected"):
        Link(sim.env, 1).connect(src, dst2)


@pytest.mark.parametrize(
    ("latency", "width", "capacity"), [(-1, None, 1), (1.5, None, 1), (1, 0, 1), (1, None, 0)]
)
def test_bad_link_parameters(latency, width, capacity):
    sim = Simulation()
    with pytest.raises(WiringError):
        Link(sim.env, latency, width, capacity)


def test_message_str_is_short_and_messages_are_frozen():
    @message
    class Read(Message):
        size_bytes = 4
        tag: int
        address: int

        def __str__(self) -> str:
            return f"rd#{self.tag}@{self.address:#x}"

    read = Read(3, 0x40)
    assert str(read) == "rd#3@0x40"
    assert str(Word(5)) == "Word(5)"
    with pytest.raises(AttributeError):
        read.tag = 4  # type: ignore[misc]


def test_a_message_made_by_its_slot_setting_init_is_the_dataclass_one():
    """`message` gives a faster `__init__`: same signature, defaults, errors, class, equality
    and hash as the frozen dataclass's, and it copies and `dataclasses.replace`s; a message
    with a `__post_init__` keeps the dataclass's."""

    def fields() -> type:
        class Fields(Message):
            tag: int
            lane: int = 0
            kind: str = "read"

        return Fields

    fast, plain = message(fields()), dataclass(frozen=True, slots=True)(fields())
    assert fast.__init__ is not plain.__init__
    assert str(inspect.signature(fast)) == str(inspect.signature(plain))
    for args, kwargs in (((1,), {}), ((1, 2), {}), ((1,), {"kind": "write"}), ((), {"tag": 3})):
        made, reference = fast(*args, **kwargs), plain(*args, **kwargs)
        assert type(made) is fast and repr(made) == repr(reference)
        assert made == fast(*args, **kwargs) and hash(made) == hash(fast(*args, **kwargs))
        for again in (copy.copy(made), copy.deepcopy(made)):
            assert type(again) is fast and again == made
        assert dataclasses.replace(made, lane=7) == fast(made.tag, 7, made.kind)
    with pytest.raises(TypeError, match="missing 1 required positional argument: 'tag'"):
        fast()
    with pytest.raises(TypeError, match="unexpected keyword argument 'bank'"):
        fast(1, bank=2)
    with pytest.raises(AttributeError):
        fast(1).lane = 2  # type: ignore[misc]

    @message
    class Checked(Message):
        tag: int

        def __post_init__(self) -> None:
            if self.tag < 0:
                raise ValueError("negative tag")

    with pytest.raises(ValueError, match="negative tag"):
        Checked(-1)


def test_message_decorator_requires_message_base():
    with pytest.raises(TypeError, match="must subclass"):

        @message
        class Loose:
            x: int


def test_arrival_waits_on_two_ports_without_losing_messages():
    sim = Simulation()
    a = Source(sim, "a", [(2, Word(1)), (9, Word(3))])
    b = Source(sim, "b", [(5, Word(2))])
    merger = Block(sim, "merger")
    left, right = merger.in_port("left"), merger.in_port("right")
    log: list[tuple[int, int]] = []

    def merge():
        while len(log) < 3:
            yield sim.env.any_of([left.arrival(), right.arrival()])
            for port in (left, right):
                msg = port.try_recv()
                if msg is not None:
                    log.append((merger.now, msg.seq))

    merger.process(merge())
    sim.connect(a.out, left, latency_cycles=1)
    sim.connect(b.out, right, latency_cycles=1)
    sim.run(max_cycles=100)
    assert log == [(3, 1), (6, 2), (10, 3)]


def test_space_fires_when_the_link_frees():
    sim = Simulation()
    sender = Block(sim, "sender")
    out = sender.out_port("out")
    sink = Sink(sim, "sink", 2, gap_cycles=5)
    sim.connect(out, sink.inp, latency_cycles=0, width_bytes_per_cycle=8, capacity=1)
    ready: list[int] = []

    def run():
        yield out.space()  # free at once
        ready.append(sender.now)
        yield out.send(Word(0))  # enters [0,1), arrives 1, taken 1
        assert not out.can_send()
        yield out.space()
        ready.append(sender.now)
        yield out.send(Word(1))

    sender.process(run())
    sim.run(max_cycles=100)
    assert ready == [0, 1]
    # Word(1) is sent at 1 and arrives at 2, but the sink only looks again at 1 + 5 = 6
    assert cycles(sink.log) == [1, 6]


def test_traced_links_record_their_queue_depth():
    # capacity 2, latency 2: three words sent at 0 (the third waits), the sink takes one on
    # arrival at 2 (the waiting word then enters: still 2 held), the next after its 3-cycle
    # gap at 5, the last at 8.
    sim = Simulation(trace=True)
    source = Source(sim, "source", [(0, Word(i)) for i in range(3)])
    sink = Sink(sim, "sink", 3, 3)
    sim.connect(source.out, sink.inp, latency_cycles=2, capacity=2)
    sim.run(max_cycles=100)
    assert cycles(sink.log) == [2, 5, 8]
    levels = sim.levels_frame()
    assert set(levels["signal"]) == {"link.source.out->sink.inp.depth"}
    assert list(zip(levels["cycle"], levels["value"], strict=True)) == [
        (0, 3),
        (2, 2),
        (5, 1),
        (8, 0),
    ]


def test_untraced_links_record_nothing():
    _source, _sink, _end, sim = run_pair([(0, Word(0))], latency=1, capacity=2)
    assert sim.links[0].depth_history is None
    assert sim.levels_frame().empty


def test_a_message_and_its_subclass_pickle_as_themselves():
    """A message, and one of a message's subclass, round-trip through pickle; both stay
    frozen."""
    plain = KernelRequest(4, "box_test", 16, 9)
    masked = MaskedKernelRequest(5, "box_test", 3, 2, (True, False, True))
    for made in (plain, masked):
        again = pickle.loads(pickle.dumps(made))
        assert type(again) is type(made) and again == made and hash(again) == hash(made)
        with pytest.raises(AttributeError):
            made.step = 0  # type: ignore[misc]
    assert masked.active_mask == (True, False, True) and masked.n_active == 2
