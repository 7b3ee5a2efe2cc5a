"""Per-stream BVH traversal with leaf intersection by conditional scatter (paper section 2.2).

One traversal stack per *stream*, not per ray. The stack holds (node, begin, end): the node to
test and the sub-stream ``order[begin:end]`` that reached its parent, where ``order`` is an
index array over the stream's rays that the filters partition in place. A step pops an entry
and filters its sub-stream with the node's box test (`ray_box_entry`, the same conservative
slab test as `workloads.ray_queries`, against each ray's *current* tmax, so that hits found so
far cull later boxes); the active rays move to the front of the range. Then:

- no active ray: pop the next entry;
- a leaf: each of its triangles is tested (`watertight_hit`) against the active rays; a ray
  that hits closer than its closest hit so far gets t, prim, u, v written by conditional
  scatter (its tmax shrinks). Equal t goes to the smaller scene triangle index, as in
  `closest_hit`, so the hits do not depend on the traversal order;
- an interior node: both children are pushed with the active range, the far child first.
  *Front to back* is decided per stream by the sign of the sum of the active rays' direction
  components along the node's split axis: the left child holds the smaller centroids, so it is
  the near child when the rays mostly travel towards +axis. (Both children see the same ray
  set; the first child's filters reorder the range, which is harmless.)

Shadow rays (flag `FLAG_SHADOW`) ride in the same stream with any-hit semantics: once one has a
hit it is occluded and fails every later box and triangle test, so it stops costing anything
but its (inactive) lane. Path rays find their closest hit.

Everything runs in one compiled call per stream (`traverse_stream`, numba, no Python per ray or
per node). Lanes used / offered are added to ``lanes[stage]``; with ``record`` true each filter
step is appended to the record arrays (`workloads.recorder`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from workloads.bvh import BVH, NODE_COUNT_WORD, NODE_OFFSET_WORD
from workloads.ray_queries import (
    ray_box_entry,
    ray_inverse_direction,
    watertight_hit,
    watertight_setup,
)
from workloads.recorder import Kernel, RecordBuffer, Stage, reserve_records, write_row
from workloads.stream import (
    F_DIRECTION,
    F_ORIGIN,
    F_TMAX,
    F_TMIN,
    F_U,
    F_V,
    FLAG_SHADOW,
    I_FLAGS,
    I_PRIM,
    RayStream,
    lanes_offered,
    stable_partition,
)

_STAGE_TRAVERSAL = int(Stage.TRAVERSAL)
_STAGE_INTERSECTION = int(Stage.INTERSECTION)
_KERNEL_BOX = int(Kernel.BOX_TEST)
_KERNEL_TRIANGLE = int(Kernel.TRIANGLE_TEST)


@njit(cache=True, nogil=True, error_model="numpy")
def traverse_stream(
    nodes: np.ndarray,
    node_words: np.ndarray,
    node_axis: np.ndarray,
    triangles: np.ndarray,
    prim_order: np.ndarray,
    stack_size: int,
    floats: np.ndarray,
    ints: np.ndarray,
    count: int,
    lanes: np.ndarray,
    simd_width: int,
    record: bool,
    generation: int,
    steps: np.ndarray,
    step_total: int,
    ids: np.ndarray,
    active: np.ndarray,
    id_total: int,
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, int]:
    """Closest hits (any hit for shadow rays) of the first ``count`` rays of a stream.

    ``floats``/``ints`` are `RayStream` arrays; on return rows F_TMAX, F_U, F_V and I_PRIM hold
    each ray's hit (prim -1 and tmax unchanged on a miss). ``lanes`` (3, 2) int64 accumulates
    (used, offered) per `Stage`. Returns the record arrays and totals (see `record_step`).
    """
    if count == 0 or nodes.shape[0] == 0:  # nothing to hit: every ray misses
        return steps, step_total, ids, active, id_total
    # Per-ray working copies, one record per ray (the hardware's ray buffer entry): the box
    # test reads ray[r, 0:8] = origin, 1/direction, tmin, tmax; the triangle test reads
    # shear[r] = origin along kx, ky, kz and the shear, and axes[r] = kx, ky, kz.
    ray = np.empty((count, 8))
    axes = np.empty((count, 3), np.int64)
    shear = np.empty((count, 6))
    shadow = np.empty(count, np.bool_)
    prim = np.empty(count, np.int64)
    for r in range(count):
        dx, dy, dz = floats[F_DIRECTION, r], floats[F_DIRECTION + 1, r], floats[F_DIRECTION + 2, r]
        ray[r, 0] = floats[F_ORIGIN, r]
        ray[r, 1] = floats[F_ORIGIN + 1, r]
        ray[r, 2] = floats[F_ORIGIN + 2, r]
        ray[r, 3], ray[r, 4], ray[r, 5] = ray_inverse_direction(dx, dy, dz)
        ray[r, 6] = floats[F_TMIN, r]
        ray[r, 7] = floats[F_TMAX, r]
        kx, ky, kz, sx, sy, sz = watertight_setup(dx, dy, dz)
        axes[r, 0], axes[r, 1], axes[r, 2] = kx, ky, kz
        shear[r, 0] = floats[F_ORIGIN + kx, r]
        shear[r, 1] = floats[F_ORIGIN + ky, r]
        shear[r, 2] = floats[F_ORIGIN + kz, r]
        shear[r, 3], shear[r, 4], shear[r, 5] = sx, sy, sz
        shadow[r] = (ints[I_FLAGS, r] & FLAG_SHADOW) != 0
        prim[r] = ints[I_PRIM, r]

    order = np.arange(count).astype(np.int32)
    scratch = np.empty(count, np.int32)
    mask = np.empty(count, np.bool_)
    stack_node = np.empty(stack_size, np.int64)
    stack_begin = np.empty(stack_size, np.int64)
    stack_end = np.empty(stack_size, np.int64)
    stack_node[0] = 0
    stack_begin[0] = 0
    stack_end[0] = count
    sp = 1
    while True:
        sp, step_total, id_total, more_steps, more_ids = _traverse_core(
            nodes, node_words, node_axis, triangles, prim_order, floats, ray, axes, shear,
            shadow, prim, order, scratch, mask, stack_node, stack_begin, stack_end, sp, lanes,
            simd_width, record, generation, steps, step_total, ids, active, id_total,
        )  # fmt: skip
        if sp == 0:
            break
        steps, ids, active = reserve_records(
            steps, step_total, ids, active, id_total, more_steps, more_ids
        )
    for r in range(count):
        floats[F_TMAX, r] = ray[r, 7]
        ints[I_PRIM, r] = prim[r]
    return steps, step_total, ids, active, id_total


@njit(cache=True, nogil=True, error_model="numpy")
def _traverse_core(
    nodes: np.ndarray, node_words: np.ndarray, node_axis: np.ndarray, triangles: np.ndarray,
    prim_order: np.ndarray, floats: np.ndarray, ray: np.ndarray, axes: np.ndarray,
    shear: np.ndarray, shadow: np.ndarray, prim: np.ndarray, order: np.ndarray,
    scratch: np.ndarray, mask: np.ndarray, stack_node: np.ndarray, stack_begin: np.ndarray,
    stack_end: np.ndarray, sp: int, lanes: np.ndarray, simd_width: int, record: bool,
    generation: int, steps: np.ndarray, step_total: int, ids: np.ndarray, active: np.ndarray,
    id_total: int,
) -> tuple[int, int, int, int, int]:  # fmt: skip
    """Run the traversal loop from stack depth ``sp`` until the stack is empty, or until the
    next node's steps would not fit the record arrays; returns (sp, step total, id total,
    steps and ids that node needs). ``sp`` 0: done; else grow the arrays and call again.

    The record arrays are never reassigned in here (growing happens in the caller): a
    reassignable array in the loop costs numba reference-count updates on every step.
    """
    while sp > 0:
        sp -= 1
        node = stack_node[sp]
        begin = stack_begin[sp]
        end = stack_end[sp]
        leaf_count = node_words[node, NODE_COUNT_WORD]
        if record:  # room for the box test and, at a leaf, every triangle test
            more_steps = 1 + leaf_count
            more_ids = (end - begin) * (1 + leaf_count)
            if step_total + more_steps > steps.shape[0] or id_total + more_ids > ids.shape[0]:
                return sp + 1, step_total, id_total, more_steps, more_ids

        # filter<box_test>(sub-stream); recording writes each ray's id and outcome as it goes
        base = id_total - begin
        for k in range(begin, end):
            r = order[k]
            hit = False
            if not (shadow[r] and prim[r] >= 0):
                entry = ray_box_entry(
                    nodes, node, ray[r, 0], ray[r, 1], ray[r, 2], ray[r, 3], ray[r, 4],
                    ray[r, 5], ray[r, 6], ray[r, 7],
                )  # fmt: skip
                hit = entry != math.inf
            mask[k] = hit
            if record:
                ids[base + k] = r
                active[base + k] = hit
        lanes[_STAGE_TRAVERSAL, 0] += end - begin
        lanes[_STAGE_TRAVERSAL, 1] += lanes_offered(end - begin, simd_width)
        survivors = stable_partition(order, mask, begin, end, scratch)
        if record:
            write_row(steps, step_total, id_total, generation, _STAGE_TRAVERSAL, _KERNEL_BOX,
                      node, end - begin, survivors)  # fmt: skip
            step_total += 1
            id_total += end - begin
        if survivors == 0:
            continue
        last = begin + survivors

        if leaf_count > 0:
            first = node_words[node, NODE_OFFSET_WORD]
            for slot in range(first, first + leaf_count):
                scene_prim = prim_order[slot]
                base = id_total - begin
                hits = 0
                for k in range(begin, last):
                    r = order[k]
                    written = False
                    current = prim[r]
                    if not (shadow[r] and current >= 0):
                        t, u, v = watertight_hit(
                            triangles, slot, shear[r, 0], shear[r, 1], shear[r, 2],
                            axes[r, 0], axes[r, 1], axes[r, 2], shear[r, 3], shear[r, 4],
                            shear[r, 5], ray[r, 6], ray[r, 7],
                        )  # fmt: skip
                        if t != math.inf and (t < ray[r, 7] or current < 0 or scene_prim < current):
                            ray[r, 7] = t  # conditional scatter of the hit
                            floats[F_U, r] = u
                            floats[F_V, r] = v
                            prim[r] = scene_prim
                            written = True
                    mask[k] = written
                    if record:
                        ids[base + k] = r
                        active[base + k] = written
                        hits += written
                lanes[_STAGE_INTERSECTION, 0] += survivors
                lanes[_STAGE_INTERSECTION, 1] += lanes_offered(survivors, simd_width)
                if record:
                    write_row(steps, step_total, id_total, generation, _STAGE_INTERSECTION,
                              _KERNEL_TRIANGLE, slot, survivors, hits)  # fmt: skip
                    step_total += 1
                    id_total += survivors
            continue

        left = node_words[node, NODE_OFFSET_WORD]
        axis = node_axis[node]
        heading = 0.0
        for k in range(begin, last):
            heading += floats[F_DIRECTION + axis, order[k]]
        near = left if heading >= 0.0 else left + 1
        far = left + 1 if heading >= 0.0 else left
        stack_node[sp] = far
        stack_begin[sp] = begin
        stack_end[sp] = last
        stack_node[sp + 1] = near
        stack_begin[sp + 1] = begin
        stack_end[sp + 1] = last
        sp += 2
    return 0, step_total, id_total, 0, 0


def stack_size(bvh: BVH) -> int:
    """Entries the per-stream stack needs: one per level plus the far siblings pushed."""
    return 2 * bvh.stack_depth + 2


def traverse(
    bvh: BVH,
    stream: RayStream,
    simd_width: int = 12,
    lanes: np.ndarray | None = None,
    recorder: RecordBuffer | None = None,
    generation: int = 0,
) -> None:
    """Traverse a whole `RayStream` in place (hits written into it); see `traverse_stream`."""
    lane_totals = np.zeros((3, 2), np.int64) if lanes is None else lanes
    buffer = recorder if recorder is not None else _NO_RECORDS
    result = traverse_stream(
        bvh.nodes, bvh.node_words, bvh.node_axis, bvh.triangles, bvh.prim_order,
        stack_size(bvh), stream.floats, stream.ints, stream.count, lane_totals,
        int(simd_width), recorder is not None, int(generation),
        buffer.steps, buffer.step_total, buffer.ids, buffer.active, buffer.id_total,
    )  # fmt: skip
    if recorder is not None:
        recorder.update(*result)


_NO_RECORDS = RecordBuffer()

__all__ = ["stack_size", "traverse", "traverse_stream"]
