"""A test rig: a core's memory side alone (AFU -> ray buffer -> interconnect -> AFU) in the
SimPy machine: its wires are those of `CORE_NETLIST` between these three blocks
(`streamray_des.machine.wiring.connect_blocks`).
"""

from __future__ import annotations

from components.afu import AddressFetchUnit, AfuConfig
from components.interconnect import Interconnect, InterconnectConfig
from components.ray_buffer import RayBuffer, RayBufferConfig
from streamray_des.kernel.block import Simulation
from streamray_des.machine.topology import LinkConfig
from streamray_des.machine.wiring import connect_blocks


def build_memory_side(
    sim: Simulation,
    afu: AfuConfig,
    ray_buffer: RayBufferConfig,
    interconnect: InterconnectConfig,
    links: LinkConfig | None = None,
) -> tuple[AddressFetchUnit, RayBuffer, Interconnect]:
    """Make the AFU (``afu``), ray buffer (``ray_buffer``) and interconnect (``interconnect``)
    blocks under `sim` and lay the netlist's wires between them (default `links` unless
    given); lanes, DRAM and stream control are the caller's to connect."""
    blocks = (
        AddressFetchUnit(sim, "afu", afu),
        RayBuffer(sim, "ray_buffer", ray_buffer),
        Interconnect(sim, "interconnect", interconnect),
    )
    connect_blocks(
        sim,
        dict(zip(("afu", "ray_buffer", "interconnect"), blocks, strict=True)),
        links or LinkConfig(),
        banks=ray_buffer.banks,
        lanes=afu.simd_width,
        partial=True,
    )
    return blocks
