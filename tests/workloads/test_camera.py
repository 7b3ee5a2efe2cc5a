"""Thin-lens camera: centre ray, image orientation, field-of-view edges and the focus plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from scenes.model import Camera
from streamray_des.kernel.errors import BadInputError
from workloads import rng
from workloads.camera import camera_basis, generate_rays, sample_primary_rays

PINHOLE = Camera(
    position=(0.0, 1.0, 3.5), look_at=(0.0, 1.0, 0.0), up=(0.0, 1.0, 0.0), fov_deg=40.0
)


def _one(
    camera: Camera, width: int, height: int, x: int, y: int, jitter=(0.5, 0.5), lens=(0.0, 0.0)
):
    origins, directions = generate_rays(camera, width, height, [[x, y]], [jitter], [lens])
    return origins[0], directions[0]


def test_basis_is_right_handed_orthonormal() -> None:
    right, up, forward = camera_basis(PINHOLE)
    np.testing.assert_allclose(right, [1.0, 0.0, 0.0], atol=1e-15)  # looking down -z, up +y
    np.testing.assert_allclose(up, [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(forward, [0.0, 0.0, -1.0], atol=1e-15)
    np.testing.assert_allclose(np.cross(right, up), -forward, atol=1e-15)


def test_centre_ray_points_at_look_at() -> None:
    camera = Camera(position=(1.0, 2.0, 3.0), look_at=(-2.0, 0.5, -1.0), up=(0.0, 1.0, 0.0))
    origin, direction = _one(camera, 101, 51, 50, 25)
    expected = np.subtract(camera.look_at, camera.position)
    np.testing.assert_allclose(direction, expected / np.linalg.norm(expected), atol=1e-12)
    np.testing.assert_allclose(origin, camera.position)


def test_row_zero_is_top_and_column_zero_is_left() -> None:
    _, top_left = _one(PINHOLE, 64, 48, 0, 0)
    _, bottom_right = _one(PINHOLE, 64, 48, 63, 47)
    assert top_left[1] > 0.0 and top_left[0] < 0.0  # up is +y, right is +x
    assert bottom_right[1] < 0.0 and bottom_right[0] > 0.0


def test_field_of_view_edges() -> None:
    width, height = 81, 41
    _, top_edge = _one(PINHOLE, width, height, 40, 0, jitter=(0.5, 0.0))
    vertical_angle = math.degrees(math.atan2(top_edge[1], -top_edge[2]))
    assert vertical_angle == pytest.approx(PINHOLE.fov_deg / 2, abs=1e-10)
    _, bottom_edge = _one(PINHOLE, width, height, 40, height - 1, jitter=(0.5, 1.0))
    assert math.degrees(math.atan2(bottom_edge[1], -bottom_edge[2])) == pytest.approx(-20.0)
    _, right_edge = _one(PINHOLE, width, height, width - 1, 20, jitter=(1.0, 0.5))
    horizontal_tan = right_edge[0] / -right_edge[2]
    expected = width / height * math.tan(math.radians(PINHOLE.fov_deg / 2))
    assert horizontal_tan == pytest.approx(expected, rel=1e-12)


def test_directions_are_unit_and_pinhole_origins_coincide() -> None:
    rng = np.random.default_rng(0)
    pixels = np.stack([rng.integers(0, 32, 500), rng.integers(0, 16, 500)], axis=1)
    origins, directions = generate_rays(
        PINHOLE, 32, 16, pixels, rng.random((500, 2)), rng.random((500, 2))
    )
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_array_equal(origins, np.broadcast_to(PINHOLE.position, (500, 3)))


def test_thin_lens_samples_of_one_pixel_meet_on_the_focus_plane() -> None:
    camera = Camera(
        position=(0.5, 1.0, 4.0), look_at=(0.0, 0.8, 0.0), up=(0.0, 1.0, 0.0), fov_deg=35.0,
        aperture_radius=0.2, focus_distance=3.0,
    )  # fmt: skip
    count = 256
    lens = np.random.default_rng(1).random((count, 2))
    pixels = np.tile([[13, 7]], (count, 1))
    jitter = np.tile([[0.3, 0.8]], (count, 1))
    origins, directions = generate_rays(camera, 40, 30, pixels, jitter, lens)
    right, up, forward = camera_basis(camera)
    position = np.asarray(camera.position)
    # The lens is a disk of the aperture radius in the plane through the camera position.
    offsets = origins - position
    np.testing.assert_allclose(offsets @ forward, 0.0, atol=1e-14)
    assert np.all(np.linalg.norm(offsets, axis=1) <= camera.aperture_radius + 1e-12)
    assert np.ptp(offsets @ right) > camera.aperture_radius  # the samples really spread
    # Where each ray crosses the focus plane: one point for all lens samples ...
    t = (camera.focus_distance - offsets @ forward) / (directions @ forward)
    focus_points = origins + t[:, None] * directions
    np.testing.assert_allclose(
        focus_points, np.broadcast_to(focus_points[0], focus_points.shape), atol=1e-12
    )
    # ... the point the pinhole ray of the same film position reaches.
    pinhole = Camera(camera.position, camera.look_at, camera.up, camera.fov_deg, 0.0, 3.0)
    _, pinhole_direction = _one(pinhole, 40, 30, 13, 7, jitter=(0.3, 0.8))
    expected = position + pinhole_direction * camera.focus_distance / (pinhole_direction @ forward)
    np.testing.assert_allclose(focus_points[0], expected, atol=1e-12)
    # Away from the focus plane the lens samples spread out (depth of field).
    near = origins + (1.0 / (directions @ forward))[:, None] * directions
    assert np.ptp(near @ up) > 0.05


@pytest.mark.parametrize(
    ("camera", "width", "height", "field"),
    [
        (PINHOLE, 0, 16, "width/height"),
        (PINHOLE, 16, -1, "width/height"),
        (Camera((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), up=(0.0, 2.0, 0.0)), 8, 8, "camera.up"),
        (Camera((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), 8, 8, "camera.look_at"),
        (Camera((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), fov_deg=180.0), 8, 8, "camera.fov_deg"),
    ],
)
def test_bad_camera_or_size_is_bad_input(
    camera: Camera, width: int, height: int, field: str
) -> None:
    with pytest.raises(BadInputError) as raised:
        generate_rays(camera, width, height, [[0, 0]], [[0.5, 0.5]], [[0.5, 0.5]])
    assert raised.value.field == field


def test_keyed_primary_rays_use_the_documented_dims_and_ignore_order() -> None:
    camera = Camera((0.0, 1.0, 3.5), (0.0, 1.0, 0.0), aperture_radius=0.05, focus_distance=3.5)
    width, height = 16, 8
    pixels = np.stack(np.meshgrid(np.arange(width), np.arange(height)), axis=-1).reshape(-1, 2)
    origins, directions = sample_primary_rays(camera, width, height, pixels, seed=7, sample=3)
    key = pixels[:, 1] * width + pixels[:, 0]
    u_pixel = rng.uniform_dims(7, key, 3, rng.CAMERA_BOUNCE, [rng.DIM_PIXEL_X, rng.DIM_PIXEL_Y])
    u_lens = rng.uniform_dims(7, key, 3, rng.CAMERA_BOUNCE, [rng.DIM_LENS_U, rng.DIM_LENS_V])
    expected = generate_rays(camera, width, height, pixels, u_pixel, u_lens)
    np.testing.assert_array_equal(origins, expected[0])
    np.testing.assert_array_equal(directions, expected[1])
    order = np.random.default_rng(5).permutation(pixels.shape[0])
    shuffled = sample_primary_rays(camera, width, height, pixels[order], seed=7, sample=3)
    np.testing.assert_array_equal(shuffled[1], directions[order])
    other_sample = sample_primary_rays(camera, width, height, pixels, seed=7, sample=4)[1]
    assert not np.array_equal(other_sample, directions)
