"""The fast path's kernel control as production runs it: `FastCompute` on a `FastEngine` beside
the memory side's `GroupPricer` (its compiled loop), fed kernel requests and operands at given
cycles."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from components.afu import AfuConfig, FastAfu
from components.fast_compute import FastCompute
from components.fast_pricing import GroupPricer
from components.filter_accelerator import SpillPorts
from components.interconnect import FastInterconnect, InterconnectConfig
from components.kernel_control import ComputeParams, MicroCodeStore
from components.messages import KernelDone, KernelRequest, TimedLaneOperand
from components.ray_buffer import FastRayBuffer, RayBufferConfig
from streamray_des.kernel.fast_engine import FastEngine
from streamray_des.machine.replay import LANE_RESULT_BYTES
from streamray_des.machine.topology import LinkConfig

#: The default links' latencies (the builder passes the config's `links`).
LINKS = LinkConfig()
#: An operand record [arrived, latest arrival, its lowest lane, cause code] of no operands.
NO_RECORD = (0, -1, 0, 0)


def operands_at(step: int, arrivals: Sequence[int], lanes: int) -> list[tuple[int, Any]]:
    """(cycle, operand): element e of `step` (group e // N, lane e % N) arrives at arrivals[e]."""
    return [
        (cycle, TimedLaneOperand(step, e // lanes, e % lanes, 100 + e))
        for e, cycle in enumerate(arrivals)
    ]


def run_fast(
    params: ComputeParams,
    microcode: MicroCodeStore,
    requests: Sequence[tuple[int, KernelRequest]],
    *,
    operands: Sequence[tuple[int, TimedLaneOperand]] | None = None,
    booked: Sequence[tuple[int, int, int, int]] = (),
    spill_on_memory_side: bool = False,
) -> tuple[list[tuple[int, KernelDone]], FastCompute]:
    """Run `requests` ((arrival cycle, request)) through the fast path's kernel control, each
    when it has arrived and the one before is done; returns its `KernelDone`s (cycle sent,
    message) and the settled `FastCompute`.

    `operands` (cycle, operand) reach the lanes as the message path's do; None: every
    element's operand is there at cycle 0, and lane-sent addresses bring none (as the
    detailed rig whose lanes' operand and address ports are left unconnected).
    The spill pass books ports of its own, as the detailed rig's filter engine (which has no
    memory side), unless `spill_on_memory_side`: then the rig's ray buffer's, which its
    results' writes book too. `booked` (buffer, bank, ready, data bytes): accesses booked on
    the spill pass's ports before the run (other traffic, `BankSchedule.reserve`)."""
    lanes = params.simd_width
    engine = FastEngine()
    afu = FastAfu(AfuConfig(simd_width=lanes, banks=lanes, integer_units=params.integer_units))
    ray_buffer = FastRayBuffer(RayBufferConfig(simd_width=lanes, banks=lanes))
    interconnect = FastInterconnect(InterconnectConfig(simd_width=lanes, banks=lanes))
    compute = FastCompute(params, microcode)
    for logic, name in ((afu, "afu"), (ray_buffer, "ray_buffer"),
                        (interconnect, "interconnect"), (compute, "kernel_control")):  # fmt: skip
        engine.add(logic, name)
        logic.fast_engine = engine  # type: ignore[attr-defined]
    pricer = GroupPricer(
        afu,
        ray_buffer,
        interconnect,
        compute,
        LANE_RESULT_BYTES,
        links=LINKS,
    )
    pricer.fast_engine = engine
    if not spill_on_memory_side:
        compute.spill_ports = SpillPorts.private(
            lanes, params.buffer_access_cycles, params.port_recovery_cycles
        )
    for buffer, bank, ready, data_bytes in booked:
        compute.spill_ports.schedule.reserve(buffer, bank, ready, data_bytes)
    engine.route("kernel_control", "lane_out", interconnect, 1)
    engine.route("afu", "to_buffer", ray_buffer, 1)
    if operands is None:
        pricer.addresses = lambda *_args: list(NO_RECORD)  # type: ignore[method-assign]
        operands = [
            pair
            for _cycle, request in requests
            for pair in operands_at(request.step, [0] * request.n_elements, lanes)
        ]
    for cycle, operand in operands:
        compute.operand(cycle, operand)
    done = engine.outputs.setdefault(("kernel_control", "done"), [])
    free = 0
    for cycle, request in requests:
        # one request at a time, as stream control sends them (a request that reached the
        # SimPy block while it was busy waits in its queue: it starts when the last is done)
        engine.push(max(cycle, free), compute, request)
        engine.run(10**7)
        if done:
            free = done[-1][0]
    compute.settle()
    return list(done), compute
