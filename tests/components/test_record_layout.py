"""Ray records across banks (`ray_buffer.record_layout`): the rule, hand-worked cycles of a
two-block read under each layout on neighbours and simple, the paper's account of the
simple interconnect's penalty with the kernels' own operand bytes, and the fast path against
the SimPy chain."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from components.afu import AfuConfig, AfuRequest
from components.interconnect import CAUSE_NAMES, InterconnectConfig
from components.kernel_catalogue import KERNELS
from components.ray_buffer import (
    ACROSS_BANKS,
    ONE_BANK,
    BankRequest,
    RayBufferConfig,
    bank_of_block,
    bank_of_slot,
    block_bytes,
    record_blocks,
)
from streamray_des.kernel.block import Simulation
from streamray_des.kernel.compiled import python_of
from streamray_des.kernel.testing import Sink, Source
from tests.components.memory_side_rig import build_memory_side
from tests.components.pricer_rig import pricer_side
from tests.components.test_ray_buffer import build
from workloads.ray_layout import KERNEL_RAY_ACCESS, field_bytes

LANES = 4
_bank_of_block = python_of(bank_of_block)
_record_blocks = python_of(record_blocks)
_block_bytes = python_of(block_bytes)


def test_the_rule_of_each_layout() -> None:
    # one_bank: every block of slot s in bank s mod B; across_banks: block j in (s + j) mod B
    assert [_bank_of_block(5, j, 4, ONE_BANK) for j in range(3)] == [1, 1, 1]
    assert [_bank_of_block(5, j, 4, ACROSS_BANKS) for j in range(3)] == [1, 2, 3]
    assert [_bank_of_block(3, j, 4, ACROSS_BANKS) for j in range(3)] == [3, 0, 1]  # wraps
    assert all(_bank_of_block(s, 0, 4, ACROSS_BANKS) == bank_of_slot(s, 4) for s in range(9))
    # blocks of an access: one under one_bank; one per bank width (the last the remainder)
    assert [_record_blocks(b, 32, ONE_BANK) for b in (4, 32, 37, 96)] == [1, 1, 1, 1]
    assert [_record_blocks(b, 32, ACROSS_BANKS) for b in (4, 32, 37, 96)] == [1, 1, 2, 3]
    assert [_block_bytes(37, 32, ACROSS_BANKS, j) for j in range(2)] == [32, 5]
    assert _block_bytes(37, 32, ONE_BANK, 0) == 37
    assert RayBufferConfig().record_layout == "one_bank"
    assert RayBufferConfig(record_layout="across_banks").layout == ACROSS_BANKS


def configs(variant: str, layout: str) -> tuple[AfuConfig, RayBufferConfig, InterconnectConfig]:
    """The memory side's configs at N = B = 4 with that interconnect and record layout;
    `variant` ``"neighbours+aligned"`` names the stream assembly too (in place otherwise)."""
    variant, _, assembly = variant.partition("+")
    afu = AfuConfig(
        simd_width=LANES,
        banks=LANES,
        interconnect=variant,  # type: ignore[arg-type]
        record_layout=layout,  # type: ignore[arg-type]
        stream_assembly=assembly or "in_place",  # type: ignore[arg-type]
    )
    ray_buffer = RayBufferConfig(
        simd_width=LANES,
        banks=LANES,
        record_layout=layout,  # type: ignore[arg-type]
    )
    interconnect = InterconnectConfig(
        simd_width=LANES,
        banks=LANES,
        interconnect=variant,  # type: ignore[arg-type]
        record_layout=layout,  # type: ignore[arg-type]
        stream_assembly=afu.stream_assembly,
    )
    return afu, ray_buffer, interconnect


def detailed_chain(
    variant: str, layout: str, step: list[int], data_bytes: int
) -> tuple[list[list[tuple[int, Any]]], dict[str, Any]]:
    """A step's gathers of `data_bytes` each (groups of N sent at 0) through the SimPy AFU ->
    ray buffer -> interconnect -> lanes: each lane's (cycle, operand) log and the stats."""
    afu_cfg, rb_cfg, ic_cfg = configs(variant, layout)
    groups = [step[g : g + LANES] for g in range(0, len(step), LANES)]
    requests = [
        (0, AfuRequest(g, 0, g, 0, "gather", tuple(s), data_bytes=data_bytes))
        for g, s in enumerate(groups)
    ]
    sim = Simulation()
    source = Source(sim, "source", requests)
    afu, _rb, ic = build_memory_side(sim, afu_cfg, rb_cfg, ic_cfg)
    counts = [sum(1 for s in groups if len(s) > q) for q in range(LANES)]
    sinks = [Sink(sim, f"lane{q}", count=counts[q]) for q in range(LANES)]
    sim.connect(source.out, afu.requests, latency_cycles=1, capacity=64)
    for q in range(LANES):
        sim.connect(ic.lane_out[q], sinks[q].inp, latency_cycles=1, capacity=64)
    sim.run(max_cycles=10_000)
    assert not ic._partial  # every element's blocks all arrived
    return [list(sink.log) for sink in sinks], sim.stats.to_dict()


def fast_chain(
    variant: str, layout: str, step: list[int], data_bytes: int
) -> tuple[list[tuple[int, int, str]], dict[str, int]]:
    """The same step through the production fast path (`GroupPricer`), accepted at 1 (when
    the SimPy AFU gets it): per group (operands, last arrival at a lane, its cause), and the
    pricer's counts by (block, counter)."""
    pricer, compute = pricer_side(*configs(variant, layout))
    pricer.take_gathers(0, np.asarray(step, dtype=np.int64), 0, data_bytes, 1)
    rows = compute.records[0].tolist()
    pricer.merge_counts()
    counts = {
        f"{name}.{key}": value
        for name, logic in (
            ("afu", pricer.afu),
            ("ray_buffer", pricer.ray_buffer),
            ("interconnect", pricer.interconnect),
        )
        for key, value in logic.counts.items()
    }
    records = [(int(n), int(latest), CAUSE_NAMES[int(code)]) for n, latest, _l, code in rows]
    return records, counts


def last_arrivals(logs: list[list[tuple[int, Any]]], groups: int) -> list[tuple[int, int, str]]:
    """Per group: (operands, the cycle the last reached its lane, that operand's cause; the
    lowest lane's of those arriving then)."""
    out = []
    for g in range(groups):
        got = sorted((c, m.lane, m.cause) for log in logs for c, m in log if m.group == g)
        latest = got[-1][0]
        out.append((len(got), latest, next(cause for c, _l, cause in got if c == latest)))
    return out


@pytest.mark.parametrize(
    ("variant", "slot", "one_bank", "across_banks"),
    [
        # Every case: the AFU has the request at 1, the AGU(s) [1,2), the buffer at 3; 64 bytes
        # = two 32-byte blocks, a 2-cycle access each; the interconnect one cycle after the
        # bank, a mux slot, the lane one cycle after the slot.
        # Slot 0 (lane 0's own bank). one_bank: bank 0 holds the port for both blocks [3,7),
        # interconnect 8, mux 0 at 8, lane 10 (either variant). across_banks, neighbours:
        # block 0 in bank 0 [3,5), block 1 in bank 1 [3,5); both at the interconnect at 6:
        # mux 0 at 6 (block 0), at 7 (block 1, lane 0's neighbour): lane 9.
        ("neighbours", 0, 10, 9),
        # across_banks, simple: block 1 is in bank 1, which lane 0 cannot reach: read bank 1
        # [3,5), write bank 0 [5,7), read bank 0 [7,9); interconnect 10, mux 0 at 10, lane 12.
        ("simple", 0, 10, 12),
        # Slot 1 (lane 0's right neighbour's bank). one_bank, neighbours: bank 1 [3,7), mux 0
        # at 8, lane 10. across_banks: block 0 in bank 1 (mux 0 at 6), block 1 in bank 2, two
        # lanes away: mux 1 at 6, mux 0 at 7; lane 9.
        ("neighbours", 1, 10, 9),
        # The same, aligned assembly: one_bank as in place (bank 1 is a neighbour's).
        # across_banks: block 0 direct from bank 1 (mux 0 at 6); block 1 in bank 2, two lanes
        # away, copied through bank 0: read bank 2 [3,5), write bank 0 [5,7), read bank 0
        # [7,9); interconnect 10, mux 0 at 10, lane 12.
        ("neighbours+aligned", 1, 10, 12),
        # simple, one_bank: the whole record copied: bank 1 [3,7), bank 0 [7,11), [11,15);
        # interconnect 16, lane 18. across_banks: both blocks copied into bank 0: block 0
        # bank 1 [3,5), block 1 bank 2 [3,5); bank 0: block 0 in [5,7), block 1 in [7,9),
        # block 0 out [9,11), block 1 out [11,13); mux 0 at 12 and 14; lane 16.
        ("simple", 1, 18, 16),
    ],
)
def test_a_two_block_read_under_each_layout(
    variant: str, slot: int, one_bank: int, across_banks: int
) -> None:
    for layout, expected in (("one_bank", one_bank), ("across_banks", across_banks)):
        logs, stats = detailed_chain(variant, layout, [slot], 64)
        assert [cycle for cycle, _operand in logs[0]] == [expected], layout
        assert logs[0][0][1].size_bytes == 64
        fast, counts = fast_chain(variant, layout, [slot], 64)
        assert fast == last_arrivals(logs, 1), layout
        blocks = 2 if layout == "across_banks" else 1
        assert stats["ray_buffer.hits"] == counts["ray_buffer.hits"] == blocks
        assert stats["afu.address_computations"] == blocks
        assert counts["afu.address_computations"] == blocks
        for name in ("ray_buffer.bank_accesses", "ray_buffer.bank_copies"):
            assert stats[name] == counts[name], (layout, name)
        for name in ("interconnect.mux_transfers", "interconnect.operands"):
            assert stats[name] == counts[name], (layout, name)
        assert stats["interconnect.operands"] == 1


@pytest.mark.parametrize(
    ("layout", "ack", "accesses"), [("one_bank", 20, 2), ("across_banks", 18, 6)]
)
def test_a_fill_writes_the_record_block_by_block(layout: str, ack: int, accesses: int) -> None:
    # A fill of slots 0 and 1 (one group, 96-byte records): the requests arrive at 1, the DRAM
    # reads at 2, the records are back at 13 (`test_ray_buffer`'s rig). one_bank: banks 0 and
    # 1 each write 96 B, 3 x 2 cycles, [13,19); the ack leaves at 19 and arrives at 20.
    # across_banks: slot 0's blocks go to banks 0, 1, 2 [13,15); slot 1's to banks 1, 2 (free
    # at 15: [15,17)) and 3 [13,15); the ack leaves at 17 and arrives at 18.
    config = RayBufferConfig(simd_width=4, banks=4, record_layout=layout)  # type: ignore[arg-type]
    fill: dict[str, Any] = {"kind": "fill", "data_bytes": 96, "group_tag": 7, "group_size": 2}
    requests = [(0, BankRequest(k, 0, 0, k, 0, k, **fill)) for k in range(2)]
    sim, buffer, _data, acks, dram = build(requests, config)
    sim.run(max_cycles=100)
    assert [cycle for cycle, _ack in acks.log] == [ack]
    assert len(dram.log) == 2  # one DRAM read per record under either layout
    assert buffer.counts["bank_accesses"] == accesses


def read_bytes(kernel: str) -> int:
    """Bytes of its ray record a kernel gathers per ray (as `replay.stream_job` computes)."""
    return max(4, field_bytes(KERNEL_RAY_ACCESS[kernel][0]))


def test_the_papers_account_of_the_simple_penalty() -> None:
    """Section 3: under the 1:1 network, traversal keeps its utilisation while "the
    intersection computation necessitates data transfers from adjacent banks and explicit
    bank-to-bank copies". With records across banks, a lane-aligned group (slot k on lane k:
    no copy under one_bank) needs a copy for every element exactly when its kernel reads
    more than one bank width: the box test fits one block, the triangle test and the
    shaders span two adjacent banks; the shading stage's shadow and miss filters fit one."""
    width = RayBufferConfig().bank_width_bytes
    blocks = {name: _record_blocks(read_bytes(name), width, ACROSS_BANKS) for name in KERNELS}
    assert blocks["box_test"] == 1 and KERNELS["box_test"].stage == "traversal"
    assert blocks["triangle_test"] == 2 and KERNELS["triangle_test"].stage == "intersection"
    shading = {name for name, spec in KERNELS.items() if spec.stage == "shading"}
    spanning = {name for name in shading if blocks[name] > 1}
    assert spanning == {"light_hit", "lambert_direct", "lambert_indirect", "dielectric", "coupled"}
    assert shading - spanning == {"shadow", "miss"}
    aligned = list(range(LANES))
    for name in KERNELS:
        data_bytes = read_bytes(name)
        _logs, one_bank = detailed_chain("simple", "one_bank", aligned, data_bytes)
        _logs, across = detailed_chain("simple", "across_banks", aligned, data_bytes)
        assert one_bank["ray_buffer.bank_copies"] == 0, name
        # every block but block 0 lies in an adjacent bank the lane cannot reach
        assert across["ray_buffer.bank_copies"] == LANES * (blocks[name] - 1), name
        assert across["ray_buffer.bank_accesses"] == LANES * (3 * blocks[name] - 2), name


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(0, 31), min_size=1, max_size=3 * LANES, unique=True),
    st.sampled_from(["neighbours", "full", "simple"]),
    st.sampled_from([20, 37, 58, 96]),
)
def test_every_block_answered_once_and_the_fast_path_agrees(
    step: list[int], variant: str, data_bytes: int
) -> None:
    """Records across banks: every element gets exactly one operand of its bytes after all
    its blocks (one bank access each, one request answered per block), and the fast path
    counts the same work and gets each group's last operand to its lane within 2 cycles of
    the SimPy chain (exactly for a one-group step)."""
    logs, stats = detailed_chain(variant, "across_banks", step, data_bytes)
    got = sorted((m.lane, m.ray_id, m.size_bytes) for log in logs for _c, m in log)
    assert got == sorted((k % LANES, slot, data_bytes) for k, slot in enumerate(step))
    blocks = _record_blocks(data_bytes, 32, ACROSS_BANKS)
    assert stats["ray_buffer.hits"] == len(step) * blocks
    assert stats["afu.bank_requests"] == len(step) * blocks
    fast, counts = fast_chain(variant, "across_banks", step, data_bytes)
    for name in (
        "ray_buffer.hits",
        "ray_buffer.bank_accesses",
        "ray_buffer.bank_copies",
        "interconnect.mux_transfers",
        "interconnect.operands",
        "afu.address_computations",
    ):
        assert counts[name] == stats[name], name
    expected = last_arrivals(logs, -(-len(step) // LANES))
    if len(step) <= LANES:
        assert fast == expected
    else:
        assert [n for n, _c, _cause in fast] == [n for n, _c, _cause in expected]
        assert all(abs(f[1] - e[1]) <= 2 for f, e in zip(fast, expected, strict=True))
