"""The ray record layout and the addresses a recorded step touches (hand-worked values)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from workloads.bvh import build_bvh
from workloads.memory_layout import NODE_RECORD_BYTES, TRIANGLE_RECORD_BYTES, MemoryLayout
from workloads.ray_layout import (
    KERNEL_RAY_ACCESS,
    RAY_FIELDS,
    RAY_RECORD_BYTES,
    AddressMap,
    RayLayout,
    field_bytes,
    step_addresses,
    stream_capacity_for,
)
from workloads.recorder import KERNEL_NAMES, Kernel
from workloads.workload_format import StreamSteps


def test_fields_tile_the_record_without_overlap() -> None:
    end = 0
    for field in RAY_FIELDS:
        assert field.offset == end, field.name
        end = field.offset + field.bytes
    assert end <= RAY_RECORD_BYTES == 96
    # The intersection tests read one aligned 32-byte half-line.
    assert field_bytes(KERNEL_RAY_ACCESS["box_test"][0]) == 32
    assert set(KERNEL_RAY_ACCESS) == set(KERNEL_NAMES)


def test_ray_buffer_addresses_and_banks() -> None:
    layout = RayLayout(buffer_bytes=512 * 1024, banks=8)
    assert layout.buffer_rays == 512 * 1024 // 96 == 5461
    assert layout.buffer_of(0) == 0 and layout.buffer_of(3) == 1
    assert layout.buffer_offsets(np.array([0, 1, 9])).tolist() == [0, 96, 864]
    assert layout.banks_of(np.array([0, 7, 8, 9])).tolist() == [0, 7, 0, 1]
    with pytest.raises(ValueError, match="outside the buffer"):
        layout.buffer_offsets(np.array([5461]))
    with pytest.raises(ValueError, match="holds no 96-byte record"):
        RayLayout(buffer_bytes=95)


def _two_triangle_bvh():  # type: ignore[no-untyped-def]
    triangles = np.array(
        [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[5, 0, 0], [6, 0, 0], [5, 1, 0]]], np.float64
    )
    return build_bvh(triangles, max_leaf_size=1)


def test_step_addresses_hand_worked() -> None:
    bvh = _two_triangle_bvh()
    amap = AddressMap.build(bvh, material_count=3, stream_capacity=stream_capacity_for((2, 2)))
    nodes = MemoryLayout.for_bvh(bvh).region("nodes")
    assert amap.memory.region("nodes") == nodes
    materials = amap.memory.region("materials")
    rays = amap.memory.region("rays")
    assert rays.record_count == 8 and rays.base % 4096 == 0 and materials.base % 4096 == 0
    steps = StreamSteps(
        5,
        generation=[0, 0, 1, 1],
        stage=[0, 1, 2, 2],
        kernel=[int(Kernel.BOX_TEST), int(Kernel.TRIANGLE_TEST), int(Kernel.MISS),
                int(Kernel.LAMBERT_DIRECT)],
        object_id=[2, 1, -1, 2],
        ray_offsets=[0, 3, 5, 6, 8],
        ray_ids=[0, 2, 3, 2, 3, 1, 0, 3],
        active=[True, False, True, True, False, True, True, False],
    )  # fmt: skip
    box = step_addresses(steps, 0, amap)
    assert box.kernel == "box_test" and box.ray_buffer == 0
    assert box.ray_offsets.tolist() == [0, 192, 288]  # ids 0, 2, 3 at 96 B each
    assert box.ray_banks.tolist() == [0, 2, 3]
    assert box.ray_dram.tolist() == [rays.base, rays.base + 192, rays.base + 288]
    # node 2 is at base + 32 (2 + 1): slot 0 of the region is padding
    assert box.object_region == "nodes" and box.object_address == nodes.base + 32 * 3
    assert box.object_bytes == NODE_RECORD_BYTES and box.ray_read_bytes == 32
    assert box.ray_write_bytes == 0
    tri = step_addresses(steps, 1, amap)
    assert tri.object_address == amap.memory.region("triangles").base + TRIANGLE_RECORD_BYTES
    assert tri.object_bytes == TRIANGLE_RECORD_BYTES and tri.ray_write_bytes == 16
    miss = step_addresses(steps, 2, amap)
    assert miss.object_region is None and miss.object_address == -1 and miss.object_bytes == 0
    assert miss.ray_buffer == 1 and miss.ray_dram.tolist() == [rays.base + 96 * (4 + 1)]
    shade = step_addresses(steps, 3, amap)
    assert shade.object_address == materials.base + 64 * 2
    assert shade.ray_dram.tolist() == [rays.base + 96 * 4, rays.base + 96 * 7]


def test_regions_do_not_overlap_and_ids_are_checked() -> None:
    amap = AddressMap.build(_two_triangle_bvh(), material_count=1, stream_capacity=4)
    spans = sorted((r.base, r.end) for r in amap.memory.regions)
    assert all(a_end <= b_base for (_, a_end), (b_base, _) in itertools.pairwise(spans))
    with pytest.raises(ValueError, match="stream capacity"):
        amap.ray_dram_addresses(0, np.array([4]))


def test_kernel_names_match_the_catalogue() -> None:
    from components.kernel_catalogue import KERNELS

    assert list(KERNEL_NAMES) == list(KERNELS)
