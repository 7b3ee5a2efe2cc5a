"""The depth-first reference tracer against answers worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.builder import SceneBuilder
from scenes.geometry import quad_triangles, sphere_triangles
from scenes.model import Camera, Material, RenderSettings
from streamray_des.kernel.errors import BadInputError
from workloads.reference_tracer import ReferenceTracer, render_reference
from workloads.render_modes import render


def corner_form_factor(a: float, b: float, h: float) -> float:
    """Form factor from a point to a parallel a × b rectangle at height h with one corner
    straight above the point (Howell's catalogue, configuration B-3)."""
    x, y = a / h, b / h
    return (
        x / math.sqrt(1 + x * x) * math.atan(y / math.sqrt(1 + x * x))
        + y / math.sqrt(1 + y * y) * math.atan(x / math.sqrt(1 + y * y))
    ) / (2.0 * math.pi)


def lamp_over_floor_scene(albedo: float, emission: float):
    """A 2 × 2 lamp at height 1 facing down over a big Lambertian floor; camera looks down."""
    builder = SceneBuilder("lamp")
    builder.add_material(Material("floor", "lambert", albedo=(albedo,) * 3))
    builder.add_material(Material("lamp", "lambert", emission=(emission,) * 3))
    builder.add_shape(quad_triangles((-10, 0, 10), (20, 0, 0), (0, 0, -20)), "floor")
    builder.add_shape(quad_triangles((-1, 1, -1), (2, 0, 0), (0, 0, 2)), "lamp")  # normal -y
    camera = Camera((0, 0.5, 0), (0, 0, 0), up=(0, 0, -1), fov_deg=2.0)
    return builder.build(camera)


def test_direct_light_from_a_square_lamp_matches_the_form_factor():
    albedo, emission = 0.5, 3.0
    scene = lamp_over_floor_scene(albedo, emission)
    expected = albedo * emission * 4.0 * corner_form_factor(1.0, 1.0, 1.0)  # L = ρ L_e F
    # max_depth 1: one interaction, always next-event estimation (p_direct = 1).
    stream = render(scene, RenderSettings(8, 8, 128, 1), seed=1).radiance
    assert stream.mean() == pytest.approx(expected, rel=0.02)
    reference = render_reference(scene, RenderSettings(3, 3, 24, 1), seed=1).radiance
    assert reference.mean() == pytest.approx(expected, rel=0.08)
    small = render(scene, RenderSettings(3, 3, 24, 1), seed=1, stream_size=(2, 2)).radiance
    np.testing.assert_allclose(reference, small, rtol=1e-9)


def test_a_lambertian_sphere_in_a_furnace_reflects_its_albedo():
    builder = SceneBuilder("furnace")
    builder.add_material(Material("grey", "lambert", albedo=(0.3, 0.6, 0.9)))
    builder.add_shape(sphere_triangles((0, 0, 0), 1.0, 2), "grey")
    scene = builder.build(Camera((0, 0, 4), (0, 0, 0), fov_deg=10.0), background=(1.0, 1.0, 1.0))
    tracer = ReferenceTracer(scene, RenderSettings(4, 4, 1, 8), seed=0)
    for sample in range(8):
        np.testing.assert_allclose(tracer.trace_path(1, 2, sample), [0.3, 0.6, 0.9], rtol=1e-12)


def test_a_ray_that_misses_sees_the_background_and_a_light_seen_from_behind_is_black():
    scene = lamp_over_floor_scene(0.5, 3.0)
    scene.background = (0.2, 0.4, 0.6)
    up = Camera((0, 2, 0), (0, 3, 0), up=(0, 0, -1), fov_deg=2.0)  # looks up, away from all
    scene.camera = up
    tracer = ReferenceTracer(scene, RenderSettings(2, 2, 1, 4), seed=0)
    np.testing.assert_allclose(tracer.trace_path(0, 0, 0), [0.2, 0.4, 0.6])
    scene.camera = Camera((0, 2, 0), (0, 0, 0), up=(0, 0, -1), fov_deg=2.0)  # lamp's back
    tracer = ReferenceTracer(scene, RenderSettings(2, 2, 1, 4), seed=0)
    np.testing.assert_allclose(tracer.trace_path(0, 0, 0), 0.0)


def test_bad_settings_are_bad_input():
    scene = lamp_over_floor_scene(0.5, 1.0)
    with pytest.raises(BadInputError, match="width"):
        ReferenceTracer(scene, RenderSettings(0, 4, 1, 4))
    with pytest.raises(BadInputError, match="spp"):
        ReferenceTracer(scene, RenderSettings(4, 4, 0, 4))
