"""The memory side's wiring: AFU -> ray buffer -> interconnect -> AFU, in the SimPy machine.

Each of the three links is `MEMORY_SIDE_LINK_CYCLES` (`streamray_des.machine.topology`); the
fast path's routes between the same logics (`system._fast_core`) use the same figure.
"""

from __future__ import annotations

from components.afu import AddressFetchUnit, AfuConfig
from components.interconnect import Interconnect, InterconnectConfig
from components.ray_buffer import RayBuffer, RayBufferConfig
from streamray_des.kernel.block import Simulation
from streamray_des.machine.topology import MEMORY_SIDE_LINK_CYCLES


def wire_memory_side(
    sim: Simulation, afu: AddressFetchUnit, ray_buffer: RayBuffer, interconnect: Interconnect
) -> None:
    """Join AFU -> ray buffer -> interconnect -> AFU, each link `MEMORY_SIDE_LINK_CYCLES`.

    Capacities let N messages a cycle stream without blocking (the blocks drain every cycle).
    """
    latency = MEMORY_SIDE_LINK_CYCLES
    burst = 2 * afu.config.simd_width * (latency + 1)
    sim.connect(afu.to_buffer, ray_buffer.requests, latency_cycles=latency, capacity=burst)
    for port in ray_buffer.bank_out:
        sim.connect(port, interconnect.bank_in, latency_cycles=latency, capacity=4)
    sim.connect(interconnect.to_afu, afu.from_interconnect, latency_cycles=latency, capacity=burst)


def build_memory_side(
    sim: Simulation,
    afu: AfuConfig,
    ray_buffer: RayBufferConfig,
    interconnect: InterconnectConfig,
) -> tuple[AddressFetchUnit, RayBuffer, Interconnect]:
    """Make the AFU (``afu``), ray buffer (``ray_buffer``) and interconnect (``interconnect``)
    blocks under `sim` and wire them (`wire_memory_side`); lanes, DRAM and stream control are
    the caller's to connect."""
    blocks = (
        AddressFetchUnit(sim, "afu", afu),
        RayBuffer(sim, "ray_buffer", ray_buffer),
        Interconnect(sim, "interconnect", interconnect),
    )
    wire_memory_side(sim, *blocks)
    return blocks


__all__ = ["build_memory_side", "wire_memory_side"]
