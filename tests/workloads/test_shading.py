"""The shading filter stack, and the per-ray BSDF and light samplers it shares with the
whole-array APIs (each row function against its own module's array API)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from scenes.builder import SceneBuilder
from scenes.geometry import quad_triangles
from scenes.model import Camera, Material
from workloads import materials
from workloads.lights import LightSet
from workloads.lights import sample_row as sample_light
from workloads.materials.coupled import sample_row as coupled_sample
from workloads.materials.dielectric import sample_row as dielectric_sample
from workloads.materials.lambert import sample_row as lambert_sample
from workloads.recorder import KERNEL_NAMES, Kernel, RecordBuffer
from workloads.rng import (
    DIM_LIGHT_PICK,
    DIM_LIGHT_POINT_U,
    DIM_LIGHT_POINT_V,
    DIM_LIGHT_TRIANGLE,
    uniform_scalar,
)
from workloads.shading import (
    DIRECT_PROBABILITY,
    P_ALBEDO,
    ShadingScene,
    shade_stream,
)
from workloads.stream import (
    F_CONTRIBUTION,
    F_THROUGHPUT,
    F_TMAX,
    FLAG_COUNT_EMISSION,
    FLAG_SHADOW,
    I_DEPTH,
    I_FLAGS,
    I_PIXEL,
    I_PRIM,
    RayStream,
)


def random_frames(count: int, seed: int):
    rng = np.random.default_rng(seed)
    wo = rng.normal(size=(count, 3))
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    n = rng.normal(size=(count, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return rng, wo, n, rng.random(count), rng.random((count, 2))


def test_lambert_sampler_matches_the_materials_module():
    _, wo, n, u_lobe, u_dir = random_frames(500, 1)
    expected = materials.lambert.sample(wo, n, u_lobe, u_dir, (0.5, 0.5, 0.5))
    got = np.array([lambert_sample(*wo[i], *n[i], *u_dir[i])[:3] for i in range(500)])
    np.testing.assert_allclose(got, expected.wi, rtol=0, atol=1e-13)


def test_dielectric_sampler_matches_the_materials_module():
    _, wo, n, u_lobe, u_dir = random_frames(2000, 2)
    for ior in (1.5, 0.7):
        expected = materials.dielectric.sample(wo, n, u_lobe, u_dir, ior)
        got = np.array(
            [dielectric_sample(*wo[i], *n[i], u_lobe[i], ior) for i in range(2000)]  # type: ignore[call-arg]
        )
        np.testing.assert_allclose(got[:, :3], expected.wi, atol=1e-12)
        np.testing.assert_allclose(got[:, 3], expected.weight[:, 0], rtol=1e-13)


def test_coupled_sampler_matches_the_materials_module():
    _, wo, n, u_lobe, u_dir = random_frames(3000, 3)
    material = Material("m", "coupled", diffuse=(0.5, 0.3, 0.2), specular=(0.2, 0.25, 0.3),
                        exponent=40.0)  # fmt: skip
    diffuse = np.array([material.diffuse])
    specular = np.array([material.specular])
    expected = materials.sample(material, wo, n, u_lobe, u_dir)
    for i in range(3000):
        wx, wy, wz, r, g, b, density, _lobe = coupled_sample(  # type: ignore[call-arg]
            *wo[i], *n[i], u_lobe[i], *u_dir[i], diffuse, specular, 0, material.exponent
        )
        valid = density > 0.0
        assert valid == (expected.pdf[i] > 0.0)
        if valid:
            np.testing.assert_allclose([wx, wy, wz], expected.wi[i], atol=1e-12)
            np.testing.assert_allclose([r, g, b], expected.weight[i], rtol=1e-10, atol=1e-14)


def single_material_scene(material: Material, light: bool = False):
    builder = SceneBuilder("test")
    builder.add_material(material)
    builder.add_shape(quad_triangles((-1, 0, 1), (2, 0, 0), (0, 0, -2)), material.name)
    if light:
        builder.add_material(Material("lamp", "lambert", emission=(4.0, 2.0, 1.0)))
        builder.add_shape(quad_triangles((-0.5, 2, -0.5), (1, 0, 0), (0, 0, 1)), "lamp")  # -y
        builder.add_material(Material("lamp2", "lambert", emission=(1.0, 1.0, 1.0)))
        builder.add_shape(quad_triangles((2, 1, -1), (0, 0, 2), (0, 1, 0)), "lamp2")
    return builder.build(Camera((0, 1, 4), (0, 1, 0)), background=(0.25, 0.5, 1.0))


def test_light_sampler_matches_the_light_set():
    scene = single_material_scene(Material("floor", "lambert", albedo=(0.5, 0.5, 0.5)), True)
    light_set = LightSet(scene)
    shading = ShadingScene.from_scene(scene, light_set)
    rng = np.random.default_rng(4)
    points = rng.uniform(-1, 1, (400, 3))
    u = rng.random((400, 4))
    expected = light_set.sample(points, u[:, 0], u[:, 1], u[:, 2:])
    for i in range(400):
        _q = sample_light(shading.lights, *points[i], *u[i])
        dx, dy, dz, distance, _pdf_area, pdf, light, _local, valid = _q[3:]
        assert valid == expected.valid[i]
        assert light == expected.light[i]
        if valid:
            np.testing.assert_allclose([dx, dy, dz], expected.direction[i], atol=1e-14)
            assert distance == pytest.approx(expected.distance[i], rel=1e-14)
            assert pdf == pytest.approx(expected.pdf[i], rel=1e-12)


def test_an_unknown_material_type_is_bad_input():
    from streamray_des.kernel.errors import BadInputError

    scene = single_material_scene(Material("odd", "lambert", albedo=(0.5, 0.5, 0.5)))
    scene.materials = (replace(scene.materials[0], type="velvet"),)
    with pytest.raises(BadInputError, match="velvet"):
        ShadingScene.from_scene(scene)


def shade(scene, stream, params, width=4, record=True):
    shading = ShadingScene.from_scene(scene)
    out = RayStream.allocate(stream.count)
    radiance = np.zeros((4, 3))
    lanes = np.zeros((3, 2), np.int64)
    buffer = RecordBuffer()
    result = shade_stream(
        stream.floats, stream.ints, stream.count, out.floats, out.ints, radiance,
        (0, 0, 2, 2), shading.geometry, shading.materials, shading.lights, shading.background,
        params, lanes, width, record, 0,
        buffer.steps, buffer.step_total, buffer.ids, buffer.active, buffer.id_total,
    )  # fmt: skip
    buffer.update(*result[1:])
    out.count = int(result[0])
    return radiance, out, buffer.records(), lanes


def test_the_filter_stack_extracts_shadow_miss_light_and_material_rays_in_order():
    scene = single_material_scene(Material("floor", "lambert", albedo=(0.5, 0.5, 0.5)), True)
    stream = RayStream.allocate(6)
    down = np.tile([0.0, -1.0, 0.0], (6, 1))
    stream.set_rays(np.tile([0.0, 3.0, 0.0], (6, 1)), down, 0.0, np.inf)
    ints, floats = stream.ints, stream.floats
    ints[I_PIXEL, :6] = [0, 1, 2, 3, 0, 1]
    # ray 0: floor hit; ray 1: unoccluded shadow ray; ray 2: miss; ray 3: occluded shadow ray;
    # ray 4: hits the lamp from behind (travelling down onto its top side); ray 5: lamp, front.
    ints[I_PRIM, :6] = [0, -1, -1, 1, 2, 2]
    ints[I_FLAGS, :6] = [0, FLAG_SHADOW, 0, FLAG_SHADOW, FLAG_COUNT_EMISSION, FLAG_COUNT_EMISSION]
    floats[F_TMAX, :6] = [3.0, 1.0, np.inf, 0.5, 1.0, 1.0]
    floats[F_CONTRIBUTION : F_CONTRIBUTION + 3, 1] = [0.1, 0.2, 0.3]
    floats[F_CONTRIBUTION : F_CONTRIBUTION + 3, 3] = [9.0, 9.0, 9.0]
    floats[F_THROUGHPUT : F_THROUGHPUT + 3, 2] = [2.0, 2.0, 2.0]
    floats[1:3, 5] = [1.0, 0.0]  # ray 5 travels up into the lamp's emitting side
    floats[3:6, 5] = [0.0, 1.0, 0.0]
    params = (1, 0, 8, 3, DIRECT_PROBABILITY, 1e-6, True)
    radiance, out, records, lanes = shade(scene, stream, params)

    np.testing.assert_allclose(radiance[1], np.add([0.1, 0.2, 0.3], [4.0, 2.0, 1.0]))
    np.testing.assert_allclose(radiance[2], [0.5, 1.0, 2.0])  # throughput 2 × background
    np.testing.assert_allclose(radiance[3], 0.0)  # occluded shadow ray
    assert out.count <= 1  # the floor ray spawns one ray (shadow or continuation) at most
    names = [KERNEL_NAMES[k] for k in records.column("kernel")]
    assert names[:3] == ["shadow", "miss", "light_hit"]
    assert set(names[3:]) <= {"lambert_direct", "lambert_indirect"}
    assert records.conservation_errors() == []
    first_ids, first_mask = records.step_ids(0)
    assert first_ids.tolist() == [0, 1, 2, 3, 4, 5]
    assert first_mask.tolist() == [False, True, False, True, False, False]
    miss_ids, miss_mask = records.step_ids(1)
    assert miss_ids.tolist() == [0, 2, 4, 5] and miss_mask.tolist() == [False, True, False, False]
    light_ids, light_mask = records.step_ids(2)
    assert light_ids.tolist() == [0, 4, 5] and light_mask.tolist() == [False, True, True]
    # Every ray is extracted by exactly one filter.
    extracted = np.concatenate([records.step_ids(s)[0][records.step_ids(s)[1]]
                                for s in range(len(records))])  # fmt: skip
    assert sorted(extracted.tolist()) == list(range(6))
    # Lanes: steps of 6, 4, 3 and then 1 (+ maybe 1) rays at width 4.
    used = sum(int(c) for c in records.column("count"))
    assert lanes[2, 0] == used
    assert lanes[2, 1] == sum(4 * -(-int(c) // 4) for c in records.column("count"))


def test_lambert_direct_light_contribution_is_the_next_event_estimate():
    albedo = 0.6
    scene = single_material_scene(Material("floor", "lambert", albedo=(albedo,) * 3), True)
    stream = RayStream.allocate(1)
    stream.set_rays(np.array([[0.0, 3.0, 0.0]]), np.array([[0.0, -1.0, 0.0]]), 0.0, np.inf)
    stream.ints[I_PRIM, 0] = 0
    stream.floats[F_TMAX, 0] = 3.0
    # max_depth 1: the only interaction must sample a light (p_direct = 1).
    _, out, records, _ = shade(scene, stream, (5, 2, 1, 3, DIRECT_PROBABILITY, 1e-6, True))
    assert KERNEL_NAMES[records.steps[-1, 2]] == "lambert_direct"
    assert out.count == 1 and out.ints[I_FLAGS, 0] == FLAG_SHADOW
    light_set = LightSet(scene)
    dims = (DIM_LIGHT_PICK, DIM_LIGHT_TRIANGLE, DIM_LIGHT_POINT_U, DIM_LIGHT_POINT_V)
    u = [uniform_scalar(5, 0, 2, 0, d) for d in dims]
    sample = light_set.sample(np.zeros((1, 3)), [u[0]], [u[1]], [u[2:]])
    cos_surface = abs(sample.direction[0, 1])
    expected = albedo / math.pi * sample.radiance[0] * cos_surface / sample.pdf[0]
    np.testing.assert_allclose(out.floats[F_CONTRIBUTION : F_CONTRIBUTION + 3, 0], expected,
                               rtol=1e-12)  # fmt: skip
    np.testing.assert_allclose(out.floats[3:6, 0], sample.direction[0], atol=1e-14)
    assert out.floats[F_TMAX, 0] == pytest.approx(sample.distance[0], rel=2e-4)
    assert out.ints[I_DEPTH, 0] == 0


def test_indirect_continuations_carry_albedo_over_the_choice_probability():
    scene = single_material_scene(Material("floor", "lambert", albedo=(0.5, 0.4, 0.3)))
    stream = RayStream.allocate(64)
    stream.set_rays(np.tile([0.0, 3.0, 0.0], (64, 1)), np.tile([0.0, -1.0, 0.0], (64, 1)),
                    0.0, np.inf)  # fmt: skip
    stream.ints[I_PRIM, :64] = 0
    stream.ints[I_PIXEL, :64] = np.arange(64) % 4
    stream.floats[F_TMAX, :64] = 3.0
    # No light in the scene: p_direct = 0, every ray continues with throughput = albedo.
    _, out, records, _ = shade(scene, stream, (0, 0, 8, 3, DIRECT_PROBABILITY, 1e-6, False))
    assert out.count == 64
    assert [KERNEL_NAMES[k] for k in records.column("kernel")][-1] == "lambert_indirect"
    np.testing.assert_allclose(out.floats[F_THROUGHPUT : F_THROUGHPUT + 3, :64].T,
                               np.tile([0.5, 0.4, 0.3], (64, 1)))  # fmt: skip
    assert np.all(out.floats[4, :64] > 0.0)  # cosine samples leave on the lit side (+y)
    assert np.all(out.ints[I_DEPTH, :64] == 1) and np.all(out.ints[I_FLAGS, :64] == 0)
    assert np.all(out.floats[F_TMAX, :64] == np.inf)


def test_kernel_enumeration_matches_the_kernel_catalogue():
    from components.kernel_catalogue import KERNELS

    assert set(KERNEL_NAMES) == set(KERNELS)
    for kernel in Kernel:
        assert KERNELS[KERNEL_NAMES[kernel]].stage in ("traversal", "intersection", "shading")
    from workloads.recorder import KERNEL_STAGES, STAGE_NAMES

    for kernel in Kernel:
        assert STAGE_NAMES[KERNEL_STAGES[kernel]] == KERNELS[KERNEL_NAMES[kernel]].stage
    assert P_ALBEDO == 0
