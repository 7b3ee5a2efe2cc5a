"""Per-stream traversal finds exactly the hits of the per-ray queries, and records its steps."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from workloads.bvh import build_bvh
from workloads.ray_queries import any_hit, closest_hit
from workloads.recorder import Kernel, RecordBuffer, Stage
from workloads.stream import FLAG_SHADOW, I_FLAGS, RayStream
from workloads.traversal import traverse


def random_scene_and_rays(seed: int, triangle_count: int, ray_count: int):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1.0, 1.0, (triangle_count, 1, 3))
    triangles = centres + rng.normal(scale=0.3, size=(triangle_count, 3, 3))
    origins = rng.uniform(-1.5, 1.5, (ray_count, 3))
    directions = rng.normal(size=(ray_count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    return rng, triangles, origins, directions


def as_rays(origins, directions, t_min, t_max):
    count = origins.shape[0]
    return np.concatenate(
        [
            origins,
            directions,
            np.full((count, 1), t_min),
            np.broadcast_to(t_max, (count,))[:, None],
        ],
        axis=1,
    )


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    triangle_count=st.integers(1, 80),
    ray_count=st.integers(1, 300),
    leaf_size=st.integers(1, 6),
    width=st.sampled_from([1, 8, 12, 16]),
)
def test_closest_hits_equal_the_per_ray_query(seed, triangle_count, ray_count, leaf_size, width):
    _, triangles, origins, directions = random_scene_and_rays(seed, triangle_count, ray_count)
    bvh = build_bvh(triangles, max_leaf_size=leaf_size)
    stream = RayStream.allocate(ray_count)
    stream.set_rays(origins, directions, 1e-9, np.inf)
    traverse(bvh, stream, simd_width=width)
    expected = closest_hit(bvh, as_rays(origins, directions, 1e-9, np.inf))
    assert np.array_equal(stream.prim, expected.prim)
    hit = expected.prim >= 0
    assert np.array_equal(stream.t_max[hit], expected.t[hit])
    assert np.all(stream.t_max[~hit] == np.inf)
    assert np.array_equal(stream.floats[8, :ray_count][hit], expected.u[hit])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), triangle_count=st.integers(1, 60), ray_count=st.integers(1, 200))
def test_shadow_rays_find_whether_anything_occludes(seed, triangle_count, ray_count):
    rng, triangles, origins, directions = random_scene_and_rays(seed, triangle_count, ray_count)
    t_max = rng.uniform(0.1, 3.0, ray_count)
    shadow = rng.random(ray_count) < 0.5
    bvh = build_bvh(triangles)
    stream = RayStream.allocate(ray_count)
    stream.set_rays(origins, directions, 1e-9, t_max)
    stream.ints[I_FLAGS, :ray_count] = np.where(shadow, FLAG_SHADOW, 0)
    traverse(bvh, stream)
    rays = as_rays(origins, directions, 1e-9, t_max)
    occluded = any_hit(bvh, rays)
    assert np.array_equal(stream.prim[shadow] >= 0, occluded[shadow])
    closest = closest_hit(bvh, rays)
    assert np.array_equal(stream.prim[~shadow], closest.prim[~shadow])


def test_recorded_steps_conserve_rays_and_match_the_lane_counts():
    _, triangles, origins, directions = random_scene_and_rays(7, 200, 500)
    bvh = build_bvh(triangles)
    stream = RayStream.allocate(500)
    stream.set_rays(origins, directions, 1e-9, np.inf)
    lanes = np.zeros((3, 2), np.int64)
    recorder = RecordBuffer()
    traverse(bvh, stream, simd_width=8, lanes=lanes, recorder=recorder, generation=3)
    records = recorder.records()
    assert records.conservation_errors() == []
    assert np.all(records.column("generation") == 3)
    # The first step is the root's box test over the whole stream, in stream order.
    ids, _ = records.step_ids(0)
    assert records.steps[0, 2] == Kernel.BOX_TEST and records.steps[0, 3] == 0
    assert np.array_equal(ids, np.arange(500))
    totals = records.lane_totals(8)
    assert totals["traversal"] == (lanes[Stage.TRAVERSAL, 0], lanes[Stage.TRAVERSAL, 1])
    assert totals["intersection"] == (lanes[Stage.INTERSECTION, 0], lanes[Stage.INTERSECTION, 1])
    kernels = records.column("kernel")
    stages = records.column("stage")
    assert np.all((kernels == Kernel.BOX_TEST) == (stages == Stage.TRAVERSAL))
    # A triangle test runs over exactly the rays its leaf's box test let through.
    for step in np.flatnonzero(kernels == Kernel.TRIANGLE_TEST)[:50].tolist():
        previous = step - 1
        while kernels[previous] != Kernel.BOX_TEST:
            previous -= 1
        box_ids, box_mask = records.step_ids(previous)
        tri_ids, _ = records.step_ids(step)
        assert set(tri_ids.tolist()) == set(box_ids[box_mask].tolist())
        slot = records.steps[step, 3]
        node = records.steps[previous, 3]
        first, count = bvh.node_offset[node], bvh.node_count[node]
        assert first <= slot < first + count
    # Every hit found was written by some triangle step that marked the ray active.
    hit_rays = np.flatnonzero(stream.prim >= 0)
    written = set()
    for step in np.flatnonzero(kernels == Kernel.TRIANGLE_TEST):
        ids, mask = records.step_ids(step)
        written.update(ids[mask].tolist())
    assert written == set(hit_rays.tolist())


def test_an_empty_scene_or_stream_traverses_to_misses():
    bvh = build_bvh(np.zeros((0, 3, 3)))
    stream = RayStream.allocate(3)
    stream.set_rays(np.zeros((3, 3)), np.eye(3), 0.0, np.inf)
    traverse(bvh, stream)
    assert np.all(stream.prim == -1)
    empty = RayStream.allocate(0)
    traverse(build_bvh(np.eye(3)[None]), empty)


def test_records_do_not_depend_on_the_buffer_growing():
    """Record arrays of one entry grow while traversing (the traversal stops, the arrays
    grow, it resumes): the same steps, ids, masks and hits as with room to spare, appended
    after what the buffer already held."""
    _, triangles, origins, directions = random_scene_and_rays(11, 150, 300)
    bvh = build_bvh(triangles)
    results = []
    for capacity in (None, 1):
        stream = RayStream.allocate(300)
        stream.set_rays(origins, directions, 1e-9, np.inf)
        recorder = RecordBuffer()
        if capacity is not None:
            recorder.steps = np.full((capacity, recorder.steps.shape[1]), 7, np.int64)
            recorder.ids = np.full(capacity, 5, np.int32)
            recorder.active = np.ones(capacity, np.bool_)
        traverse(bvh, stream, simd_width=8, recorder=recorder)
        traverse(bvh, stream, simd_width=8, recorder=recorder, generation=1)
        results.append((recorder.records(), stream.prim.copy(), stream.t_max.copy()))
    (big, prim_big, t_big), (small, prim_small, t_small) = results
    assert small.steps.shape[0] > 1 and small.conservation_errors() == []
    assert np.array_equal(big.steps, small.steps)
    assert np.array_equal(big.ray_ids, small.ray_ids)
    assert np.array_equal(big.active, small.active)
    assert np.array_equal(prim_big, prim_small) and np.array_equal(t_big, t_small)
