"""Thin-lens camera: jittered primary rays for arrays of pixels (a pinhole when the radius is 0).

Image conventions: pixel (x, y) is column x (0 at the left) and row y (0 at the top) as seen
through the camera; its film square spans [x, x+1) × [y, y+1) in pixel units. The vertical field
of view `fov_deg` spans the image height; the horizontal one follows from width / height.

Model: with forward w = normalize(look_at - position), right r = normalize(w × up) and
u = r × w (right-handed world), a film offset (sx, sy) in units of the focal distance gives the
pinhole direction d = normalize(w + sx r + sy u). The focus plane is perpendicular to w at
`focus_distance`; the point there is p = position + d · focus_distance / (d · w). A lens
sample on the disk of radius `aperture_radius` (in the plane of r and u) moves the origin to
o = position + a (lx r + ly u), and the ray aims at p. Every lens sample of one film point meets
the same p, so the focus plane is sharp.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenes.model import Camera
from streamray_des.kernel.errors import BadInputError
from workloads import rng
from workloads.materials.frame import normalize, uniform_disk

FloatArray = NDArray[np.float64]


def camera_basis(camera: Camera) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(right, up, forward) unit vectors of the camera, a right-handed orthonormal frame.

    Raises BadInputError when position equals look_at or `up` is parallel to the view.
    """
    position = np.asarray(camera.position, dtype=np.float64)
    view = np.asarray(camera.look_at, dtype=np.float64) - position
    view_length = float(np.linalg.norm(view))
    if not view_length > 0.0:
        raise BadInputError(None, "camera.look_at", "must differ from camera.position")
    forward = view / view_length
    side = np.cross(forward, np.asarray(camera.up, dtype=np.float64))
    side_length = float(np.linalg.norm(side))
    if not side_length > 1e-12:
        raise BadInputError(None, "camera.up", "must not be parallel to the viewing direction")
    right = side / side_length
    up = np.cross(right, forward)
    return right, up, forward


def _check(camera: Camera, width: int, height: int) -> None:
    if width <= 0 or height <= 0:
        raise BadInputError(
            None, "width/height", f"image size must be positive, got {width}x{height}"
        )
    if not 0.0 < camera.fov_deg < 180.0:
        raise BadInputError(None, "camera.fov_deg", f"must be in (0, 180), got {camera.fov_deg}")
    if camera.aperture_radius < 0.0:
        raise BadInputError(None, "camera.aperture_radius", "must be >= 0")
    if camera.aperture_radius > 0.0 and not camera.focus_distance > 0.0:
        raise BadInputError(None, "camera.focus_distance", "must be > 0")


def generate_rays(
    camera: Camera,
    width: int,
    height: int,
    pixels_xy: ArrayLike,
    u_pixel: ArrayLike,
    u_lens: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """Primary rays for M pixel samples: (origins (M, 3), unit directions (M, 3)).

    `pixels_xy` (M, 2) integer (column, row); `u_pixel` (M, 2) jitter in [0, 1) within the
    pixel (0.5, 0.5 is the pixel centre); `u_lens` (M, 2) in [0, 1) for the lens disk (ignored
    by a pinhole). Rays start on the lens (tmin 0 is safe: the lens is not geometry).
    """
    _check(camera, width, height)
    pixels = np.asarray(pixels_xy, dtype=np.float64).reshape(-1, 2)
    jitter = np.asarray(u_pixel, dtype=np.float64).reshape(-1, 2)
    right, up, forward = camera_basis(camera)
    position = np.asarray(camera.position, dtype=np.float64)

    tan_half = np.tan(np.radians(camera.fov_deg) * 0.5)
    aspect = width / height
    film_x = (pixels[:, 0] + jitter[:, 0]) / width  # 0 at the left edge, 1 at the right
    film_y = (pixels[:, 1] + jitter[:, 1]) / height  # 0 at the top edge, 1 at the bottom
    screen_x = (2.0 * film_x - 1.0) * tan_half * aspect
    screen_y = (1.0 - 2.0 * film_y) * tan_half
    pinhole = normalize(forward + screen_x[:, None] * right + screen_y[:, None] * up)
    count = pinhole.shape[0]
    if camera.aperture_radius == 0.0:
        return np.broadcast_to(position, (count, 3)).copy(), pinhole

    lens = uniform_disk(np.asarray(u_lens, dtype=np.float64).reshape(-1, 2))
    lens *= camera.aperture_radius
    origins = position + lens[:, 0:1] * right + lens[:, 1:2] * up
    focus_points = position + pinhole * (camera.focus_distance / (pinhole @ forward))[:, None]
    return origins, normalize(focus_points - origins)


def sample_primary_rays(
    camera: Camera,
    width: int,
    height: int,
    pixels_xy: ArrayLike,
    seed: int,
    sample: ArrayLike,
) -> tuple[FloatArray, FloatArray]:
    """`generate_rays` with its numbers drawn from `workloads.rng` by the documented dims.

    Pixel jitter uses DIM_PIXEL_X/Y and the lens DIM_LENS_U/V, at bounce CAMERA_BOUNCE, keyed
    by ``pixel = row * width + column`` and the sample index (scalar or (M,)).
    """
    pixel = rng.pixel_key(pixels_xy, width)
    u_pixel = rng.uniform_dims(
        seed, pixel, sample, rng.CAMERA_BOUNCE, [rng.DIM_PIXEL_X, rng.DIM_PIXEL_Y]
    )
    u_lens = rng.uniform_dims(
        seed, pixel, sample, rng.CAMERA_BOUNCE, [rng.DIM_LENS_U, rng.DIM_LENS_V]
    )
    return generate_rays(camera, width, height, pixels_xy, u_pixel, u_lens)
