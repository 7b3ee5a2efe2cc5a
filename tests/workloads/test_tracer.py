"""The stream tracer end to end: furnace tests, agreement with the reference, noise, records."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from scenes import load_scene
from scenes.builder import SceneBuilder
from scenes.geometry import box_triangles, quad_triangles, sphere_triangles
from scenes.model import Camera, Material, RenderSettings
from workloads.recorder import KERNEL_NAMES, Stage
from workloads.render_modes import render
from workloads.tracer import StreamTracer, Tile, image_tiles


def furnace_scene(material: Material, subdivisions: int = 2):
    """A unit sphere of ``material`` at the origin under uniform background radiance 1."""
    builder = SceneBuilder("furnace")
    builder.add_material(material)
    builder.add_shape(sphere_triangles((0, 0, 0), 1.0, subdivisions), material.name)
    camera = Camera((0, 0, 4), (0, 0, 0), fov_deg=40.0)
    return builder.build(camera, background=(1.0, 1.0, 1.0))


def all_materials_scene():
    """Lambertian room corner, a coupled box, a glass sphere, two area lights; thin lens."""
    builder = SceneBuilder("all")
    builder.add_material(Material("white", "lambert", albedo=(0.7, 0.7, 0.7)))
    builder.add_material(Material("glossy", "coupled", diffuse=(0.5, 0.2, 0.1),
                                  specular=(0.2, 0.2, 0.2), exponent=30.0))  # fmt: skip
    builder.add_material(Material("glass", "dielectric", ior=1.5))
    builder.add_material(Material("lamp", "lambert", emission=(8.0, 8.0, 6.0)))
    builder.add_shape(quad_triangles((-2, 0, 2), (4, 0, 0), (0, 0, -4)), "white")
    builder.add_shape(quad_triangles((-2, 0, -2), (4, 0, 0), (0, 3, 0)), "white")
    builder.add_shape(box_triangles((-1.2, 0.0, -0.8), (-0.2, 0.9, 0.2)), "glossy")
    builder.add_shape(sphere_triangles((0.7, 0.5, 0.2), 0.5, 2), "glass")
    builder.add_shape(quad_triangles((-0.5, 2.5, -0.5), (1, 0, 0), (0, 0, 1)), "lamp")
    builder.add_material(Material("dim lamp", "lambert", emission=(1.0, 2.0, 4.0)))
    builder.add_shape(quad_triangles((1.5, 0.5, -1.0), (0, 0, 1), (0, 1, 0)), "dim lamp")  # -x
    camera = Camera((0.3, 1.2, 4.0), (0, 0.8, 0), fov_deg=45.0, aperture_radius=0.05,
                    focus_distance=4.0)  # fmt: skip
    return builder.build(camera, background=(0.05, 0.05, 0.1))


def test_lambertian_furnace_renders_the_albedo_where_the_sphere_covers_the_pixel():
    albedo = (0.8, 0.5, 0.25)
    scene = furnace_scene(Material("grey", "lambert", albedo=albedo))
    image = render(scene, RenderSettings(24, 24, 4, 8), seed=2, stream_size=(8, 8)).radiance
    # The sphere (radius 1 at distance 4, 40° fov) covers the central 10×10 pixels fully.
    centre = image[7:17, 7:17].reshape(-1, 3)
    np.testing.assert_allclose(centre, np.tile(albedo, (centre.shape[0], 1)), rtol=1e-12)
    np.testing.assert_allclose(image[0, 0], 1.0)  # a corner sees only the background


def test_dielectric_furnace_conserves_energy():
    scene = furnace_scene(Material("glass", "dielectric", ior=1.5), subdivisions=3)
    image = render(scene, RenderSettings(16, 16, 64, 32), seed=5, stream_size=(16, 16)).radiance
    centre = image[5:11, 5:11, 0].ravel()
    standard_error = centre.std(ddof=1) / np.sqrt(centre.size)
    assert abs(centre.mean() - 1.0) < 4.0 * standard_error + 2e-3
    np.testing.assert_allclose(image[..., 0], image[..., 1])  # grey in, grey out


@pytest.mark.parametrize("scene_name", ["cornell", "all"])
def test_stream_mode_equals_reference_mode(scene_name):
    scene = load_scene("cornell") if scene_name == "cornell" else all_materials_scene()
    settings = RenderSettings(10, 8, 2, 6)
    stream = render(scene, settings, "stream", seed=11, stream_size=(4, 4)).radiance
    reference = render(scene, settings, "reference", seed=11).radiance
    assert stream.max() > 0.0
    np.testing.assert_allclose(stream, reference, rtol=1e-9, atol=1e-12)


def test_the_image_does_not_depend_on_stream_size_or_simd_width():
    scene = all_materials_scene()
    settings = RenderSettings(20, 12, 3, 8)
    a = render(scene, settings, seed=4, stream_size=(64, 64), simd_width=16).radiance
    b = render(scene, settings, seed=4, stream_size=(3, 5), simd_width=8, threads=1).radiance
    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14)
    c = render(scene, settings, seed=5, stream_size=(64, 64)).radiance
    assert not np.allclose(a, c)  # another seed, other numbers


def test_tiles_cover_the_image_once():
    tiles = image_tiles(70, 33, (32, 16))
    cover = np.zeros((33, 70), int)
    for tile in tiles:
        cover[tile.y0 : tile.y0 + tile.height, tile.x0 : tile.x0 + tile.width] += 1
    assert np.all(cover == 1)
    assert tiles[0] == Tile(0, 0, 32, 16) and tiles[-1] == Tile(64, 32, 6, 1)


def test_recorded_pass_conserves_rays_at_every_step():
    scene = all_materials_scene()
    tracer = StreamTracer(scene, RenderSettings(16, 16, 1, 8), seed=3, simd_width=8,
                          stream_size=(16, 16))  # fmt: skip
    tile = tracer.tiles[0]
    result = tracer.trace_pass(tile, 0, record=True)
    assert result.recorder is not None
    records = result.recorder.records()
    assert records.conservation_errors() == []
    generation = records.column("generation")
    stage = records.column("stage")
    assert generation.max() + 1 == len(result.generation_rays)
    for g, rays in enumerate(result.generation_rays):
        this = generation == g
        box = np.flatnonzero(this & (stage == Stage.TRAVERSAL))
        ids, _ = records.step_ids(int(box[0]))
        assert np.array_equal(ids, np.arange(rays))  # the root test sees the whole stream
        shading = np.flatnonzero(this & (stage == Stage.SHADING))
        extracted = np.concatenate([records.step_ids(s)[0][records.step_ids(s)[1]]
                                    for s in shading])  # fmt: skip
        assert np.array_equal(np.sort(extracted), np.arange(rays))  # each ray shaded once
        first_ids, _ = records.step_ids(shading[0])
        assert KERNEL_NAMES[records.steps[shading[0], 2]] == "shadow"
        assert np.array_equal(first_ids, np.arange(rays))
    totals = records.lane_totals(8)
    for s, name in enumerate(("traversal", "intersection", "shading")):
        assert totals[name] == (result.lanes[s, 0], result.lanes[s, 1])
    # Recording changes nothing about the image.
    plain = tracer.trace_pass(tile, 0, record=False)
    np.testing.assert_array_equal(plain.radiance, result.radiance)
    assert plain.generation_rays == result.generation_rays


def rmse(image, truth):
    return float(np.sqrt(np.mean((image - truth) ** 2)))


@pytest.mark.slow
def test_cornell_noise_falls_as_one_over_root_spp():
    scene = load_scene("cornell")
    truth = render(scene, RenderSettings(32, 32, 2048, 8), seed=1000).radiance
    errors = [rmse(render(scene, RenderSettings(32, 32, spp, 8), seed=spp).radiance, truth)
              for spp in (4, 16, 64)]  # fmt: skip
    for coarse, fine in itertools.pairwise(errors):
        assert 1.6 < coarse / fine < 2.5  # 4× the samples: half the noise


def test_camera_numbers_are_the_rng_module_numbers():
    from workloads.rng import (
        CAMERA_BOUNCE,
        DIM_LENS_U,
        DIM_LENS_V,
        DIM_PIXEL_X,
        DIM_PIXEL_Y,
        uniform_dims,
    )
    from workloads.tracer import camera_numbers

    pixel = np.array([0, 5, 77, 4095, 10**6])
    jitter, lens = camera_numbers(9, pixel, 3)
    np.testing.assert_array_equal(
        jitter, uniform_dims(9, pixel, 3, CAMERA_BOUNCE, [DIM_PIXEL_X, DIM_PIXEL_Y])
    )
    np.testing.assert_array_equal(
        lens, uniform_dims(9, pixel, 3, CAMERA_BOUNCE, [DIM_LENS_U, DIM_LENS_V])
    )


def test_recorded_generations_and_triangle_steps_replay_to_the_hits():
    from workloads.ray_queries import any_hit, closest_hit
    from workloads.recorder import Kernel
    from workloads.stream import FLAG_SHADOW

    scene = all_materials_scene()
    tracer = StreamTracer(scene, RenderSettings(16, 16, 1, 8), seed=8, stream_size=(16, 16))
    result = tracer.trace_pass(tracer.tiles[0], 0, record=True, keep_rays=True)
    assert result.generations is not None and result.recorder is not None
    records = result.recorder.records()
    for g, rays in enumerate(result.generations):
        packed = np.concatenate(
            [rays.origin, rays.direction, rays.t_min[:, None], rays.t_max[:, None]], axis=1
        )
        shadow = (rays.flags & FLAG_SHADOW) != 0
        closest = closest_hit(tracer.bvh, packed)
        assert np.array_equal(rays.hit_prim[~shadow], closest.prim[~shadow])
        assert np.array_equal(rays.hit_prim[shadow] >= 0, any_hit(tracer.bvh, packed)[shadow])
        # Replay: the last triangle step that marked a ray active names its hit triangle.
        replayed = np.full(rays.hit_prim.shape, -1)
        this = (records.column("generation") == g) & (
            records.column("kernel") == Kernel.TRIANGLE_TEST
        )
        for step in np.flatnonzero(this):
            ids, mask = records.step_ids(step)
            replayed[ids[mask]] = tracer.bvh.prim_order[records.steps[step, 3]]
        assert np.array_equal(replayed, rays.hit_prim)


def test_row_zero_is_the_top_of_the_image():
    # The Cornell light hangs under the ceiling, centred: seen directly by rows 4-5 of 32.
    image = render(load_scene("cornell"), RenderSettings(32, 32, 4, 2), seed=0).radiance
    light_rows = image[4:6, 14:18, 0]
    assert light_rows.min() > 2.0  # the light's red emission is 17
    assert image[26:28, 13:19, 0].max() < 2.0  # the floor, mirrored about the centre
