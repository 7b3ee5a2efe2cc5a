"""The ray record layout, its ray-buffer and DRAM addresses, and the addresses a step touches.

The paper gives no ray record format; this one is chosen here (96 bytes). Its fields are the
ones the kernels of `workloads.scalar_kernels` read and write (their op counts come from those
kernels, so the record must hold what they gather); the hardware model's ray buffer takes its
record size from `RAY_RECORD_BYTES`, so both halves of the product agree on it.

=============  ==========  =====  ======  ==================================================
field          type        bytes  offset  why
=============  ==========  =====  ======  ==================================================
origin         3 x f32     12     0       ray origin xyz; the box test reads bytes 0-31 only
t_min          f32         4      12      (origin, t_min, inv_direction, t_max): one aligned
inv_direction  3 x f32     12     16      32-byte half-line; 1/direction, precomputed once
t_max          f32         4      28      closest hit so far (shrinks by conditional scatter)
direction      3 x f32     12     32      ray direction (triangle test, shading)
hit_prim       i32         4      44      hit triangle (-1 none), written with t_max, u, v
u, v           2 x f32     8      48      barycentrics of the hit
pixel          u32         4      56      pixel the path belongs to (radiance accumulation)
throughput     3 x f32     12     60      path throughput RGB
contribution   3 x f32     12     72      a shadow ray's light contribution if unoccluded
depth, flags   2 x u8      2      84      interaction depth; shadow / count-emission bits
(pad)                      10     86      to 96 B, a multiple of the 16-byte region alignment
=============  ==========  =====  ======  ==================================================

Ray buffers: two on-chip buffers of `RayLayout.buffer_bytes` (512 KiB, the paper's best), used
as input and output and swapped every generation, so generation g's rays are read from buffer
``g % 2``; ray id r (its slot in the generation's buffer) is at byte ``96 r`` of it, in bank
``r % banks`` (records interleave across banks so N consecutive ids hit N banks; the hardware
model's default ``one_bank`` layout, `components.ray_buffer.bank_of_block`, whose
``across_banks`` option spreads a record's 32-byte blocks over adjacent banks from there).
In DRAM the two buffers are backed by region ``rays`` (two halves of ``stream_capacity``
records each).
Materials are region ``materials`` (`MATERIAL_RECORD_BYTES` each); nodes and triangles come from
`workloads.memory_layout`.

`step_addresses` is the one function that turns a recorded filter step into the addresses the
hardware touches: the ray records of the ids that went in and the node / triangle / material
record the step applied to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workloads.bvh import BVH
from workloads.memory_layout import MemoryLayout, Region
from workloads.recorder import KERNEL_NAMES, Kernel
from workloads.workload_format import StreamSteps


@dataclass(frozen=True)
class RayField:
    """One field of the ray record: name, bytes, byte offset in the record."""

    name: str
    bytes: int
    offset: int


#: The ray record, field by field (see the module docstring).
RAY_FIELDS: tuple[RayField, ...] = (
    RayField("origin", 12, 0),
    RayField("t_min", 4, 12),
    RayField("inv_direction", 12, 16),
    RayField("t_max", 4, 28),
    RayField("direction", 12, 32),
    RayField("hit_prim", 4, 44),
    RayField("u", 4, 48),
    RayField("v", 4, 52),
    RayField("pixel", 4, 56),
    RayField("throughput", 12, 60),
    RayField("contribution", 12, 72),
    RayField("depth", 1, 84),
    RayField("flags", 1, 85),
)
#: Bytes of one ray record (86 bytes of fields padded to a multiple of 16).
RAY_RECORD_BYTES = 96
#: Bytes of one material record: type (4), three RGB triples (36: albedo / diffuse, specular,
#: emission), exponent, ior (8), padded to 64 so a material is one line.
MATERIAL_RECORD_BYTES = 64

_FIELDS = {f.name: f for f in RAY_FIELDS}
_BOX_READS = ("origin", "t_min", "inv_direction", "t_max")
_TRIANGLE_READS = ("origin", "t_min", "direction", "t_max")
_SHADE_READS = ("origin", "direction", "t_max", "throughput", "hit_prim", "u", "v", "pixel",
                "depth", "flags")  # fmt: skip
#: Ray-record fields each kernel reads and writes, per ray that goes in. Box test: the ray's
#: interval; triangle test: the interval and the hit so far (tie-break), writing the new hit by
#: conditional scatter; shading sub-stages: the filter test reads the hit and flags, the shader
#: the whole path state (a spawned ray is written to the *output* buffer, not counted here).
KERNEL_RAY_ACCESS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "box_test": (_BOX_READS, ()),
    "triangle_test": ((*_TRIANGLE_READS, "hit_prim", "flags"), ("t_max", "hit_prim", "u", "v")),
    "shadow": (("flags", "hit_prim", "contribution", "pixel"), ()),
    "miss": (("flags", "hit_prim", "throughput", "pixel"), ()),
    "light_hit": (("flags", "hit_prim", "direction", "throughput", "pixel"), ()),
    "lambert_direct": (_SHADE_READS, ()),
    "lambert_indirect": (_SHADE_READS, ()),
    "dielectric": (_SHADE_READS, ()),
    "coupled": (_SHADE_READS, ()),
}


def field_bytes(names: tuple[str, ...]) -> int:
    """Bytes of the named ray-record fields."""
    return sum(_FIELDS[name].bytes for name in names)


@dataclass(frozen=True)
class RayLayout:
    """Ray records in the two on-chip ray buffers.

    ``buffer_bytes``: capacity of each of the two buffers (paper: 256, 512, 1024 KB; 512 best).
    ``banks``: banks per buffer (paper: 8-64; N by default in the hardware model).
    """

    buffer_bytes: int = 512 * 1024
    banks: int = 16
    record_bytes: int = RAY_RECORD_BYTES

    def __post_init__(self) -> None:
        if self.record_bytes < RAY_FIELDS[-1].offset + RAY_FIELDS[-1].bytes:
            raise ValueError(f"record_bytes {self.record_bytes} is smaller than the fields")
        if self.buffer_bytes < self.record_bytes:
            raise ValueError(f"buffer_bytes {self.buffer_bytes} holds no {self.record_bytes}-byte "
                             "record")  # fmt: skip
        if self.banks < 1:
            raise ValueError(f"banks must be >= 1, got {self.banks}")

    @property
    def buffer_rays(self) -> int:
        """Ray records one buffer holds (whole records; the remainder is unused)."""
        return self.buffer_bytes // self.record_bytes

    def buffer_of(self, generation: int) -> int:
        """Which buffer (0 or 1) holds generation ``generation``'s input rays."""
        return int(generation) % 2

    def buffer_offsets(self, ray_ids: np.ndarray) -> np.ndarray:
        """Byte offsets of ray records inside their buffer (int64)."""
        ids = np.asarray(ray_ids, np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.buffer_rays):
            raise ValueError(f"ray id outside the buffer's {self.buffer_rays} records")
        return ids * self.record_bytes

    def banks_of(self, ray_ids: np.ndarray) -> np.ndarray:
        """Bank of each ray record (int64): ids interleave across banks."""
        return np.asarray(ray_ids, np.int64) % self.banks


@dataclass(frozen=True)
class AddressMap:
    """The whole address map: DRAM regions (nodes, triangles, materials, rays) and ray buffers."""

    memory: MemoryLayout
    rays: RayLayout
    stream_capacity: int  # ray records per generation buffer backed in DRAM

    @classmethod
    def build(
        cls, bvh: BVH, material_count: int, stream_capacity: int, rays: RayLayout | None = None
    ) -> AddressMap:
        """Nodes and triangles as `MemoryLayout.for_bvh`, then materials, then the rays."""
        rays = rays if rays is not None else RayLayout()
        if stream_capacity < 1:
            raise ValueError("stream_capacity must be >= 1")
        memory = MemoryLayout.for_bvh(bvh)
        memory = memory.with_region(
            Region("materials", memory.next_free_base(), MATERIAL_RECORD_BYTES,
                   max(1, int(material_count)))
        )  # fmt: skip
        memory = memory.with_region(
            Region("rays", memory.next_free_base(), rays.record_bytes, 2 * int(stream_capacity))
        )
        return cls(memory, rays, int(stream_capacity))

    def ray_dram_addresses(self, generation: int, ray_ids: np.ndarray) -> np.ndarray:
        """DRAM byte addresses of ray records: half ``generation % 2`` of region ``rays``."""
        ids = np.asarray(ray_ids, np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.stream_capacity):
            raise ValueError(f"ray id outside the stream capacity {self.stream_capacity}")
        address, _ = self.memory.region("rays").addresses(
            ids + self.rays.buffer_of(generation) * self.stream_capacity
        )
        return address


@dataclass(frozen=True)
class StepAddresses:
    """What one filter step touches.

    Rays: buffer ``ray_buffer`` at byte offsets ``ray_offsets`` (one per id in, stream order),
    banks ``ray_banks``, DRAM home ``ray_dram``; per ray, ``ray_read_bytes`` read and
    ``ray_write_bytes`` written (by an active ray only, for the triangle test's scatter).
    Object: the node / triangle / material record (``object_region`` None and address -1 for
    shadow, miss and light-hit steps, which apply to no object).
    """

    kernel: str
    ray_buffer: int
    ray_offsets: np.ndarray
    ray_banks: np.ndarray
    ray_dram: np.ndarray
    ray_read_bytes: int
    ray_write_bytes: int
    object_region: str | None
    object_address: int
    object_bytes: int


_OBJECT_REGION: dict[int, str] = {
    int(Kernel.BOX_TEST): "nodes",
    int(Kernel.TRIANGLE_TEST): "triangles",
    int(Kernel.LAMBERT_DIRECT): "materials",
    int(Kernel.LAMBERT_INDIRECT): "materials",
    int(Kernel.DIELECTRIC): "materials",
    int(Kernel.COUPLED): "materials",
}


def step_addresses(steps: StreamSteps, index: int, address_map: AddressMap) -> StepAddresses:
    """The addresses step ``index`` of a stream's records touches (see `StepAddresses`)."""
    ids, _ = steps.step(index)
    kernel = int(steps.kernel[index])
    generation = int(steps.generation[index])
    name = KERNEL_NAMES[kernel]
    reads, writes = KERNEL_RAY_ACCESS[name]
    region_name = _OBJECT_REGION.get(kernel)
    if region_name is None:
        object_address, object_bytes = -1, 0
    else:
        address, size = address_map.memory.region(region_name).addresses(
            np.asarray([steps.object_id[index]])
        )
        object_address, object_bytes = int(address[0]), int(size[0])
    return StepAddresses(
        kernel=name,
        ray_buffer=address_map.rays.buffer_of(generation),
        ray_offsets=address_map.rays.buffer_offsets(ids),
        ray_banks=address_map.rays.banks_of(ids),
        ray_dram=address_map.ray_dram_addresses(generation, ids),
        ray_read_bytes=field_bytes(reads),
        ray_write_bytes=field_bytes(writes),
        object_region=region_name,
        object_address=object_address,
        object_bytes=object_bytes,
    )


def stream_capacity_for(stream_size: tuple[int, int]) -> int:
    """Ray records a generation buffer needs for a stream of ``stream_size`` pixels: one ray
    per pixel, since every ray spawns at most one."""
    return int(stream_size[0]) * int(stream_size[1])


__all__ = [
    "KERNEL_RAY_ACCESS",
    "MATERIAL_RECORD_BYTES",
    "RAY_FIELDS",
    "RAY_RECORD_BYTES",
    "AddressMap",
    "RayField",
    "RayLayout",
    "StepAddresses",
    "field_bytes",
    "step_addresses",
    "stream_capacity_for",
]
