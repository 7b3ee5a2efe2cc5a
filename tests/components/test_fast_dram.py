"""The fast path's DRAM block (`FastDram`, its compiled front over any engine: one or several
detailed channels, or the fixed-latency model) against hand-worked cycles and against the
detailed SimPy block (`components.dram.Dram`) on closed-loop random request streams: the same
answers at the same cycles, each request answered once."""

from __future__ import annotations

import random
from collections import defaultdict
from typing import Any

import pytest

from components.dram import Dram, DramRequest, DramResponse, dram_config
from components.fast_dram import FastDram
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.kernel.model_errors import ModelError

#: A few rows and columns, so that row hits, conflicts, merges and write-buffer hits occur.
SMALL = {"rows": 16, "columns": 64}
#: Cycles from an answer to the requests a `Requester` sends on it (one picked at random).
DELAYS = (1, 1, 2, 5, 40)
#: DRAM configurations (with SMALL), by name.
CONFIGS: dict[str, dict[str, Any]] = {
    "default": {},
    "small-queues": {"trans_queue_size": 4, "write_drain_threshold": 4, "cmd_queue_size": 2},
    "no-refresh": {"refresh": False, "ranks": 1},
    "frequent-refresh": {"tREFI": 1000},
    "two-channels": {"channels": 2},
    # the channel in the lowest bits: a request's bursts alternate channels, and a full
    # channel holds back the bursts behind it in the other
    "four-channels-tiny": {
        "channels": 4, "address_mapping": "rorabgbacoch", "trans_queue_size": 1,
        "write_drain_threshold": 0, "cmd_queue_size": 1,
    },
    "fixed-latency": {"mode": "fixed_latency"},
}  # fmt: skip


class Requester:
    """Sends requests to the DRAM and answers some answers with more (a closed loop, so that
    the DRAM is driven both inline and by its drive events); records every answer."""

    def __init__(self, dram: Any, seed: int, count: int) -> None:
        self.dram = dram
        self.rng = random.Random(seed)
        self.left = count
        self.tag = 0
        self.answers: list[tuple[int, Any, int, int]] = []
        self.delays = DELAYS

    now_cycle: Any  # FastEngine hook
    lookahead = 0  # cycles from its batches to the requests they send, at least
    delays: tuple[int, ...]

    def key_of(self, msg: Any) -> Any:
        return (msg.tag,)

    def send(self, cycle: int) -> None:
        if not self.left:
            return
        self.left -= 1
        self.tag += 1
        rng = self.rng
        address = rng.randrange(0, 1 << 17, 32)
        length = rng.choice((32, 64, 96, 128))
        self.dram.submit(cycle, DramRequest(address, rng.random() < 0.3, length, self.tag), self)

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        now = self.now_cycle()
        for _key, response in batch:
            assert isinstance(response, DramResponse)
            self.answers.append((now, response.tag, response.done_cycle, response.latency_cycles))
            for _ in range(self.rng.choice((0, 1, 1, 2))):
                self.send(now + self.rng.choice(self.delays))


def _start(requester: Requester, seed: int) -> None:
    rng = random.Random(seed + 1)
    for _ in range(40):  # a burst at the start, then the loop
        requester.send(rng.randrange(1, 200))


def run_fast(
    config: Any, seed: int, count: int = 400, lookahead: int = 0, delays: tuple[int, ...] = DELAYS
) -> tuple[Any, ...]:
    """The closed loop on `FastDram`: (answers, its counts, the block, the requests sent)."""
    engine = FastEngine()
    dram = FastDram(config, 500.0, 1)
    engine.add(dram, "dram")
    dram.fast_engine = engine
    requester = Requester(dram, seed, count)
    requester.lookahead = lookahead  # its requests follow its batches by >= min(delays)
    requester.delays = delays
    engine.add(requester, "requester")
    _start(requester, seed)
    engine.run()
    return requester.answers, dict(dram.counts), dram, requester.tag


class _Schedule:
    """A requester's door to the SimPy block: the requests by arrival cycle, in sending order
    (the fast engine's order of same-cycle arrivals from one logic)."""

    def __init__(self) -> None:
        self.due: defaultdict[int, list[DramRequest]] = defaultdict(list)

    def submit(self, cycle: int, request: DramRequest, reply: Any) -> None:
        self.due[cycle].append(request)


def run_simpy(
    config: Any, seed: int, count: int = 400, delays: tuple[int, ...] = DELAYS
) -> tuple[Any, ...]:
    """`run_fast`'s closed loop on the detailed SimPy block: each cycle, the answers done the
    cycle before are delivered (1 cycle, as `run_fast`'s answer latency), in tag order, then
    the requests due are submitted."""
    sim = Simulation()
    dram = Dram(sim, "dram", config)
    schedule = _Schedule()
    requester = Requester(schedule, seed, count)
    requester.delays = delays
    _start(requester, seed)
    delivered: defaultdict[int, list[DramResponse]] = defaultdict(list)
    now = [0]
    requester.now_cycle = lambda: now[0]

    def answered(event: Any) -> None:
        delivered[event.value.done_cycle + 1].append(event.value)

    def drive() -> Any:
        while schedule.due or delivered or dram.outstanding.value:
            batch = sorted(delivered.pop(now[0], []), key=lambda r: r.tag)
            if batch:
                requester.handle([(None, response) for response in batch])
            for request in schedule.due.pop(now[0], []):
                dram.submit_request(request).callbacks.append(answered)
            yield sim.env.timeout(1)
            now[0] += 1

    sim.env.process(drive())
    sim.run(1_000_000)
    counts = {
        name: int(getattr(dram, attr).value)
        for name, attr in (
            ("reads", "reads"), ("writes", "writes"), ("bursts", "bursts"),
            ("read_latency_cycles", "read_latency"),
        )
    }  # fmt: skip
    return requester.answers, counts, dram, requester.tag


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("seed", [1, 2])
def test_answers_as_the_detailed_block(name: str, seed: int) -> None:
    """The same answers at the same cycles as the SimPy block, and when driven ahead to the
    requester's true lookahead (1 cycle); the same counts; every request answered once."""
    config = dram_config(**SMALL, **CONFIGS[name])
    answers, counts, fast, sent = run_fast(config, seed)
    simpy_answers, simpy_counts, block, simpy_sent = run_simpy(config, seed)
    assert (answers, counts, sent) == (simpy_answers, simpy_counts, simpy_sent)
    end = answers[-1][0] + 100  # the engines' commands and refreshes up to one cycle
    assert fast.result(end) == block.engine.result(block.clocks.dram_cycle_at(end))
    assert run_fast(config, seed, lookahead=1)[:2] == (answers, counts)
    tags = [tag for _, tag, _, _ in answers]
    assert sorted(tags) == list(range(1, sent + 1))  # every request answered exactly once
    assert counts["reads"] + counts["writes"] == sent
    for delivered, _, done, latency in answers:
        assert delivered == done + 1 and latency >= 1


def _answers_of(config: Any, requests: list[tuple[int, DramRequest]]) -> list[tuple[int, int]]:
    """(tag, done cycle) of each request (arrival cycle, request), in answer order."""
    engine = FastEngine()
    dram = FastDram(config, 500.0, 1)
    engine.add(dram, "dram")
    dram.fast_engine = engine
    requester = Requester(dram, 0, 0)
    engine.add(requester, "requester")
    for cycle, request in requests:
        dram.submit(cycle, request, requester)
    engine.run()
    return [(tag, done) for _, tag, done, _ in requester.answers]


def test_hand_worked_fixed_latency() -> None:
    """500 MHz core, tCK 1.25 ns: a core cycle is 1.6 DRAM cycles. A request at core cycle
    10 reaches the DRAM at its cycle ceil(16) = 16 and is done 27 later, at 43, seen at core
    cycle ceil(43 / 1.6) = 27, whatever its bursts or channel; one at 11 (DRAM 18): 45 -> 29."""
    for channels in (1, 2):
        config = dram_config(mode="fixed_latency", channels=channels)
        requests = [
            (10, DramRequest(0, False, 64, "a")),
            (10, DramRequest(32, True, 128, "b")),  # two bursts
            (11, DramRequest(1 << 20, False, 64, "c")),
        ]
        assert _answers_of(config, requests) == [("a", 27), ("b", 27), ("c", 29)]


def test_hand_worked_detailed_reads() -> None:
    """An idle DRAM, reads at core cycle 10 (DRAM cycle 16): each reaches a command queue at
    16, is activated at 17 and read tRCD = 11 later, at 28; its data is done CL + BL/2 = 15
    later, at 43 (core cycle 27). A second bank of the channel is activated tRRD = 5 after
    the first (22), so read at 33 and done at 48 (core 30); a second row hit is read tCCD = 4
    after the first (32), done at 47 (core 30). On another channel it is the first: 27."""
    config = dram_config(channels=2)
    mapping = config.mapping()

    def read(channel: int, bank: int, column: int, tag: str) -> tuple[int, DramRequest]:
        return 10, DramRequest(mapping.encode(channel, 0, bank, 5, column), False, 64, tag)

    assert _answers_of(config, [read(0, 0, 0, "a"), read(1, 0, 0, "b")]) == [("a", 27), ("b", 27)]
    assert _answers_of(config, [read(0, 0, 0, "a"), read(0, 1, 0, "b")]) == [("a", 27), ("b", 30)]
    assert _answers_of(config, [read(0, 0, 0, "a"), read(0, 0, 8, "b")]) == [("a", 27), ("b", 30)]


@pytest.mark.parametrize("name", ["small-queues", "four-channels-tiny"])
def test_the_backlog_and_the_tables_grow_past_their_first_sizes(name: str) -> None:
    """Hundreds of requests at one cycle: more bursts than the backlog's first 256 entries,
    more outstanding requests than the first 256 rows, all answered as by the SimPy block."""
    config = dram_config(**SMALL, **CONFIGS[name])
    requests = [
        (3, DramRequest(tag * 64 % (1 << 16), tag % 5 == 0, 128, tag)) for tag in range(600)
    ]
    fast = _answers_of(config, requests)
    sim = Simulation()
    dram = Dram(sim, "dram", config)
    events: list[Any] = []

    def submit() -> Any:
        yield sim.env.timeout(3)
        events.extend(dram.submit_request(request) for _, request in requests)

    sim.env.process(submit())
    sim.run(1_000_000)
    simpy = sorted((event.value.done_cycle, event.value.tag) for event in events)
    assert sorted((done, tag) for tag, done in fast) == simpy
    assert sorted(tag for tag, _ in fast) == list(range(600))


def test_a_lookahead_longer_than_the_requesters_paths_is_an_error() -> None:
    """A requester claiming 40 cycles of lookahead but answering after 1: the DRAM, driven
    ahead, is asked to take a request in its past, which is reported, not absorbed."""
    with pytest.raises(ModelError, match=r"already driven to cycle .* lookahead is longer"):
        run_fast(dram_config(**SMALL), 1, lookahead=40)


@pytest.mark.parametrize("name", ["default", "two-channels"])
def test_a_request_for_the_cycle_the_dram_just_handled_is_taken(name: str) -> None:
    """A requester answering in the same cycle (a 0-cycle path, lookahead 0): its requests
    reach the DRAM at the cycle of the batch it has just handled, which is no error, and
    every one is answered as by the SimPy block."""
    config = dram_config(**SMALL, **CONFIGS[name])
    answers, counts, _, sent = run_fast(config, 4, delays=(0, 0, 1))
    assert sorted(tag for _, tag, _, _ in answers) == list(range(1, sent + 1))
    assert (answers, counts) == run_simpy(config, 4, delays=(0, 0, 1))[:2]


class _Sender:
    """A logic that, handling the address `address`, submits a 64-byte read of it to the
    DRAM for the next cycle (its answers are kept)."""

    def __init__(self, dram: FastDram) -> None:
        self.dram = dram
        self.answers: list[Any] = []

    fast_engine: Any

    def key_of(self, msg: Any) -> Any:
        return 0

    def handle(self, batch: list[tuple[Any, Any]]) -> None:
        for _key, msg in batch:
            if isinstance(msg, DramResponse):
                self.answers.append(msg.tag)
            else:
                request = DramRequest(msg, False, 64, msg)
                self.dram.submit(self.fast_engine.now + 1, request, self)


def test_same_cycle_requests_are_taken_in_the_order_their_batches_ran() -> None:
    """Two reads reach the DRAM at cycle 6, sent by batches of cycle 5: low's (rank 1) and
    high's (rank 2), high's by an eager route from a batch of cycle 4, so sent first. The
    DRAM takes low's first, as the batches' order has it, whoever sent first."""
    engine = FastEngine()
    dram = FastDram(dram_config(**SMALL), 500.0, 1)
    engine.add(dram, "dram")
    dram.fast_engine = engine
    low, high, control = (engine.add(_Sender(dram), name) for name in ("low", "high", "c"))
    for logic in (low, high, control):
        logic.fast_engine = engine
    engine.route("c", "stage", high, 1, eager=True)
    control.handle = lambda batch: control.emit("stage", engine.now, 1 << 12)
    taken: list[int] = []
    handle = dram.handle

    def noted(batch: list[tuple[Any, Any]]) -> None:
        taken.extend(item[1].address for _key, item in batch if item[0] == "request")
        handle(batch)

    dram.handle = noted  # type: ignore[method-assign]
    engine.push(4, control, "go")
    engine.push(5, low, 2 << 12)
    engine.run()
    assert taken == [2 << 12, 1 << 12]
    assert low.answers == [2 << 12] and high.answers == [1 << 12]
