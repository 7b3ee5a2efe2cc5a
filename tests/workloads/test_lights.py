"""Area-light sampling: points on the triangles, uniform by area, pdfs that integrate to one,
front-side emission only, and irradiance from a square light against two closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.model import Camera, Light, Material, Scene
from streamray_des.kernel.errors import BadInputError
from workloads import rng
from workloads.lights import NO_LIGHT, LightSet

SQUARE_SIDE = 1.0
SQUARE_HEIGHT = 0.7
SQUARE_RADIANCE = (2.0, 1.0, 0.5)


def _quad(corner, edge_u, edge_v) -> np.ndarray:
    """Two triangles whose normal is cross(edge_u, edge_v), as `scenes` fan-triangulates."""
    c, u, v = (np.asarray(x, dtype=np.float64) for x in (corner, edge_u, edge_v))
    return np.array([[c, c + u, c + u + v], [c, c + u + v, c + v]])


def _scene(lights_spec: list[tuple[np.ndarray, tuple[float, float, float]]]) -> Scene:
    floor = _quad((-5, -5, 0), (10, 0, 0), (0, 10, 0))
    triangles = [floor]
    lights = []
    first = 2
    for tris, emission in lights_spec:
        area = float(
            0.5
            * np.linalg.norm(
                np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1
            ).sum()
        )
        lights.append(Light(first, tris.shape[0], emission, area))
        triangles.append(tris)
        first += tris.shape[0]
    all_triangles = np.concatenate(triangles)
    return Scene(
        name="test",
        triangles=all_triangles,
        material_ids=np.zeros(all_triangles.shape[0], dtype=np.int32),
        materials=(Material("white", "lambert", albedo=(0.5, 0.5, 0.5)),),
        lights=tuple(lights),
        camera=Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0)),
    )


def _square_light() -> np.ndarray:
    half = SQUARE_SIDE / 2
    # Facing down (-z): cross(edge_u, edge_v) = cross(+y, +x) = -z.
    return _quad((-half, -half, SQUARE_HEIGHT), (0, SQUARE_SIDE, 0), (SQUARE_SIDE, 0, 0))


def _two_light_scene() -> Scene:
    slanted = np.array([[[2.0, 0.0, 1.0], [2.0, 1.0, 2.0], [3.0, 0.5, 1.5]]])  # faces the origin
    return _scene([(_square_light(), SQUARE_RADIANCE), (slanted, (5.0, 5.0, 5.0))])


def _uniforms(count: int, seed: int = 1):
    pixel = np.arange(count)
    dims = [
        rng.DIM_LIGHT_PICK,
        rng.DIM_LIGHT_TRIANGLE,
        rng.DIM_LIGHT_POINT_U,
        rng.DIM_LIGHT_POINT_V,
    ]
    u = rng.uniform_dims(seed, pixel, 0, 1, dims)
    return u[:, 0], u[:, 1], u[:, 2:4]


def _barycentrics(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    e1 = corners[:, 1] - corners[:, 0]
    e2 = corners[:, 2] - corners[:, 0]
    d = points - corners[:, 0]
    gram = np.stack(
        [
            np.stack([(e1 * e1).sum(1), (e1 * e2).sum(1)], 1),
            np.stack([(e1 * e2).sum(1), (e2 * e2).sum(1)], 1),
        ],
        1,
    )
    rhs = np.stack([(d * e1).sum(1), (d * e2).sum(1)], 1)
    return np.linalg.solve(gram, rhs[..., None])[..., 0]


def test_sampled_points_lie_on_their_light_triangles() -> None:
    scene = _two_light_scene()
    lights = LightSet(scene)
    count = 20_000
    shading = np.tile([[0.2, 0.1, 0.0]], (count, 1))
    sample = lights.sample(shading, *_uniforms(count))
    corners = scene.triangles[sample.triangle]
    assert np.all(sample.triangle >= 2)
    np.testing.assert_array_equal(lights.triangle_light[sample.triangle], sample.light)
    bary = _barycentrics(sample.position, corners)
    assert np.all(bary >= -1e-12) and np.all(bary.sum(axis=1) <= 1.0 + 1e-12)
    reconstructed = (
        corners[:, 0]
        + bary[:, :1] * (corners[:, 1] - corners[:, 0])
        + bary[:, 1:] * (corners[:, 2] - corners[:, 0])
    )
    np.testing.assert_allclose(reconstructed, sample.position, atol=1e-12)
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    np.testing.assert_allclose(
        sample.normal, normals / np.linalg.norm(normals, axis=1, keepdims=True)
    )
    np.testing.assert_allclose(np.linalg.norm(sample.direction, axis=1), 1.0)
    np.testing.assert_allclose(
        shading + sample.distance[:, None] * sample.direction, sample.position, atol=1e-12
    )


def test_points_are_uniform_over_the_square_and_lights_picked_by_power() -> None:
    lights = LightSet(_two_light_scene())
    count = 200_000
    sample = lights.sample(np.zeros((count, 3)), *_uniforms(count, seed=2))
    power = np.array([np.mean(SQUARE_RADIANCE) * 1.0, 5.0 * lights.light_area[1]])
    np.testing.assert_allclose(lights.pick_probability, power / power.sum())
    on_square = sample.light == 0
    share = lights.pick_probability[0]
    assert on_square.mean() == pytest.approx(share, abs=5 * math.sqrt(share * (1 - share) / count))
    xy = sample.position[on_square, :2] + SQUARE_SIDE / 2
    counts = np.histogram2d(xy[:, 0], xy[:, 1], bins=10, range=[[0, 1], [0, 1]])[0]
    expected = on_square.sum() / 100
    chi2 = float(((counts - expected) ** 2 / expected).sum())
    assert chi2 < 99 + 5 * math.sqrt(2 * 99)  # 99 dof; mean 99, sd 14


def test_area_pdf_integrates_to_one() -> None:
    """Σ over light triangles of ∫ pdf_area dA = 1, with pdf_area recovered from `pdf`."""
    scene = _two_light_scene()
    lights = LightSet(scene)
    generator = np.random.default_rng(3)
    shading_point = np.array([0.1, -0.2, 0.0])
    total = 0.0
    for triangle in range(2, scene.triangle_count):
        v0, v1, v2 = scene.triangles[triangle]
        u = generator.random((1000, 2))
        root = np.sqrt(u[:, :1])
        points = v0 + root * (1 - u[:, 1:]) * (v1 - v0) + root * u[:, 1:] * (v2 - v0)
        origin = np.tile(shading_point, (1000, 1))
        solid = lights.pdf(origin, np.full(1000, triangle), points)
        to_light = points - origin
        distance_sq = (to_light**2).sum(1)
        normal = np.cross(v1 - v0, v2 - v0)
        cos_light = np.abs(to_light @ normal) / np.linalg.norm(normal) / np.sqrt(distance_sq)
        area_pdf = solid * cos_light / distance_sq
        total += float(area_pdf.mean()) * 0.5 * float(np.linalg.norm(normal))
    assert total == pytest.approx(1.0, rel=1e-12)


def test_sample_pdf_agrees_with_pdf_lookup() -> None:
    lights = LightSet(_two_light_scene())
    count = 5000
    shading = np.random.default_rng(4).uniform(-1, 1, (count, 3)) * [1, 1, 0.1]
    sample = lights.sample(shading, *_uniforms(count, seed=4))
    assert sample.valid.mean() > 0.5
    looked_up = lights.pdf(shading, sample.triangle, sample.position)
    np.testing.assert_allclose(looked_up, sample.pdf, rtol=1e-10)
    np.testing.assert_array_equal(sample.radiance[~sample.valid], 0.0)


def _corner_form_factor(a: float, b: float, h: float) -> float:
    """Point-to-rectangle form factor: receiver under a corner of an a × b rectangle at height h
    (parallel planes), the classic closed form."""
    x, y = a / h, b / h
    sx, sy = math.sqrt(1 + x * x), math.sqrt(1 + y * y)
    return (x / sx * math.atan(y / sx) + y / sy * math.atan(x / sy)) / (2 * math.pi)


def _polygon_irradiance_factor(point: np.ndarray, normal: np.ndarray, corners: np.ndarray) -> float:
    """Lambert's formula: (1/2) Σ Θ_i (n · γ_i) over the polygon's edges, = π × form factor."""
    total = 0.0
    for i in range(len(corners)):
        a = corners[i] - point
        b = corners[(i + 1) % len(corners)] - point
        angle = math.acos(float(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b)))
        gamma = np.cross(a, b)
        total += angle * float(np.dot(normal, gamma / np.linalg.norm(gamma)))
    return abs(total) / 2.0


def test_irradiance_under_a_square_light_matches_closed_forms() -> None:
    half = SQUARE_SIDE / 2
    closed_form = math.pi * 4 * _corner_form_factor(half, half, SQUARE_HEIGHT)
    corners = np.array(
        [
            [-half, -half, SQUARE_HEIGHT],
            [half, -half, SQUARE_HEIGHT],
            [half, half, SQUARE_HEIGHT],
            [-half, half, SQUARE_HEIGHT],
        ]
    )
    lambert_formula = _polygon_irradiance_factor(np.zeros(3), np.array([0.0, 0.0, 1.0]), corners)
    assert lambert_formula == pytest.approx(closed_form, rel=1e-12)

    lights = LightSet(_scene([(_square_light(), SQUARE_RADIANCE)]))
    count = 400_000
    sample = lights.sample(np.zeros((count, 3)), *_uniforms(count, seed=5))
    assert sample.valid.all()
    cos_receiver = sample.direction[:, 2]
    contribution = sample.radiance * (cos_receiver / sample.pdf)[:, None]
    estimate = contribution.mean(axis=0)
    error = contribution.std(axis=0) / math.sqrt(count)
    expected = np.asarray(SQUARE_RADIANCE) * closed_form
    np.testing.assert_array_less(np.abs(estimate - expected), 4 * error + 1e-12)
    assert error[0] / expected[0] < 0.01  # the test has power


def test_back_side_emits_nothing() -> None:
    lights = LightSet(_scene([(_square_light(), SQUARE_RADIANCE)]))
    above = np.tile([[0.0, 0.0, 2.0]], (100, 1))
    sample = lights.sample(above, *_uniforms(100))
    assert not sample.valid.any()
    np.testing.assert_array_equal(sample.pdf, 0.0)
    np.testing.assert_array_equal(sample.radiance, 0.0)
    np.testing.assert_array_equal(lights.pdf(above, sample.triangle, sample.position), 0.0)


def test_emission_seen_only_on_front_hits() -> None:
    lights = LightSet(_two_light_scene())
    triangles = np.array([2, 3, 2, 0, -1, 4])
    down, up = [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]
    directions = np.array([up, up, down, down, up, [0.0, -0.6, 0.8]])
    seen = lights.emission_seen(triangles, directions)
    np.testing.assert_array_equal(seen[0], SQUARE_RADIANCE)  # from below, against the -z normal
    np.testing.assert_array_equal(seen[1], SQUARE_RADIANCE)
    np.testing.assert_array_equal(seen[2], 0.0)  # from above: the back
    np.testing.assert_array_equal(seen[3], 0.0)  # not a light
    np.testing.assert_array_equal(seen[4], 0.0)  # a miss
    np.testing.assert_array_equal(seen[5], 5.0)  # against the slanted normal (0, 1, -1)/√2
    assert lights.triangle_light[0] == NO_LIGHT


def test_scene_without_lights_and_zero_power_light() -> None:
    empty = LightSet(_scene([]))
    assert not empty.has_lights
    sample = empty.sample(np.zeros((3, 3)), *_uniforms(3))
    assert not sample.valid.any() and np.all(sample.light == NO_LIGHT)
    np.testing.assert_array_equal(empty.emission_seen([0, -1], np.zeros((2, 3))), 0.0)
    np.testing.assert_array_equal(empty.pdf(np.zeros((2, 3)), [0, 1], np.ones((2, 3))), 0.0)
    dark = LightSet(
        _scene(
            [(_square_light(), (0.0, 0.0, 0.0)), (_square_light() - [0, 0, 0.1], SQUARE_RADIANCE)]
        )
    )
    picks = dark.sample(np.zeros((1000, 3)), *_uniforms(1000)).light
    assert np.all(picks == 1)


def test_keyed_light_samples_use_the_documented_dims() -> None:
    lights = LightSet(_two_light_scene())
    count = 300
    points = np.zeros((count, 3))
    keyed = lights.sample_keyed(points, seed=1, pixel=np.arange(count), sample=0, bounce=1)
    explicit = lights.sample(points, *_uniforms(count, seed=1))
    for got, want in zip(keyed, explicit, strict=True):
        np.testing.assert_array_equal(got, want)


def test_uniform_selection_by_count() -> None:
    lights = LightSet(_two_light_scene(), selection="uniform")
    np.testing.assert_allclose(lights.pick_probability, [0.5, 0.5])
    count = 100_000
    sample = lights.sample(np.zeros((count, 3)), *_uniforms(count, seed=6))
    assert (sample.light == 0).mean() == pytest.approx(0.5, abs=5 * math.sqrt(0.25 / count))
    np.testing.assert_allclose(
        lights.pdf(np.zeros((count, 3)), sample.triangle, sample.position), sample.pdf
    )
    with pytest.raises(BadInputError):
        LightSet(_two_light_scene(), selection="brightest")
