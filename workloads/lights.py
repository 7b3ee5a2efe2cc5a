"""Area-light sampling for next-event estimation, on whole arrays of shading points.

A light is a contiguous range of the scene's triangles (`scenes.model.Light`) with one radiance,
emitted from the front side of each triangle only: the side its geometric normal
``cross(v1 - v0, v2 - v0)`` points to.

Sampling a light point for a shading point x takes three choices, each divided out in the pdf:

1. a light, by default with probability proportional to its power ``mean(emission) · area``
   (so the 72 lights of `conf` get samples where the light is; a light of zero power is never
   chosen), or with ``selection="uniform"`` uniformly by count among lights of positive power;
2. one of its triangles, with probability area_t / area_light (a CDF over areas);
3. a point uniform on that triangle (uniform barycentrics by the square-root map).

The area density of the point is P(light) / area_light; converted to solid angle at x it is
``pdf_area · distance² / cos θ_light``. A point whose front side does not face x (cos θ_light
<= 0) carries no radiance and is reported invalid (pdf 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from scenes.model import Scene
from streamray_des.kernel.errors import BadInputError
from workloads import rng
from workloads.materials.frame import dot

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

LIGHT_SELECTIONS = ("power", "uniform")  # how `LightSet` picks a light
NO_LIGHT = -1  # `LightSet.triangle_light` value of a triangle that belongs to no light


class LightSample(NamedTuple):
    """M sampled light points as seen from M shading points.

    position (M, 3) point on the light; normal (M, 3) unit front normal there; radiance (M, 3)
    emitted towards the shading point (0 when invalid); direction (M, 3) unit vector from the
    shading point to the light point; distance (M,) between them; pdf (M,) solid-angle density
    at the shading point in 1/sr (0 when invalid); pdf_area (M,) area density in 1/units²;
    light (M,) index into `Scene.lights`; triangle (M,) scene triangle index; valid (M,) True
    where the light's front faces the shading point at a non-zero distance.
    """

    position: FloatArray
    normal: FloatArray
    radiance: FloatArray
    direction: FloatArray
    distance: FloatArray
    pdf: FloatArray
    pdf_area: FloatArray
    light: IntArray
    triangle: IntArray
    valid: BoolArray


#: What `sample_row` returns: (point x, y, z, direction x, y, z, distance, pdf_area, pdf,
#: light, local light-triangle index, valid).
LightRow = tuple[float, float, float, float, float, float, float, float, float, int, int, bool]
#: Positions in `LightSet.arrays`, the flat arrays the compiled samplers read.
(A_PICK_CDF, A_OFFSET, A_SHIFTED_CDF, A_PICK_PROBABILITY, A_LIGHT_AREA, A_EMISSION, A_V0,
 A_EDGE1, A_EDGE2, A_UNIT_NORMAL, A_LIGHT_OF_LOCAL) = range(11)  # fmt: skip


@numba.njit(cache=True, nogil=True, inline="always")
def search_right(cdf: FloatArray, value: float, lo: int, hi: int) -> int:
    """First index in [lo, hi) with cdf[index] > value (hi if none): searchsorted 'right'."""
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] <= value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@numba.njit(cache=True, nogil=True, inline="always")
def sample_row(
    arrays: tuple, px: float, py: float, pz: float, u_pick: float, u_triangle: float,
    u0: float, u1: float,
) -> LightRow:  # fmt: skip
    """One row of `LightSet.sample` from `LightSet.arrays`, for shading point p: (light point,
    unit direction to it, distance, pdf_area, solid-angle pdf, light, local light-triangle
    index, valid). Needs a light of positive power. Shared with `workloads.shading`."""
    (pick_cdf, offset, shifted_cdf, pick_probability, light_area, _emission,
     v0, edge1, edge2, normal, _light_of_local) = arrays  # fmt: skip
    light_total = pick_cdf.shape[0]
    light = min(search_right(pick_cdf, u_pick, 0, light_total), light_total - 1)
    start = offset[light]
    stop = offset[light + 1]
    local = search_right(shifted_cdf, light + u_triangle, 0, shifted_cdf.shape[0])
    local = min(max(local, start), stop - 1)
    root = math.sqrt(u0)
    weight1 = root * (1.0 - u1)  # barycentric weight of v1
    weight2 = root * u1  # barycentric weight of v2
    qx = v0[local, 0] + weight1 * edge1[local, 0] + weight2 * edge2[local, 0]
    qy = v0[local, 1] + weight1 * edge1[local, 1] + weight2 * edge2[local, 1]
    qz = v0[local, 2] + weight1 * edge1[local, 2] + weight2 * edge2[local, 2]
    tx, ty, tz = qx - px, qy - py, qz - pz
    distance = math.sqrt(tx * tx + ty * ty + tz * tz)
    safe_distance = distance if distance > 0.0 else 1.0
    dx, dy, dz = tx / safe_distance, ty / safe_distance, tz / safe_distance
    cos_light = -(dx * normal[local, 0] + dy * normal[local, 1] + dz * normal[local, 2])
    valid = cos_light > 0.0 and distance > 0.0
    pdf_area = pick_probability[light] / light_area[light]
    pdf = pdf_area * distance**2 / cos_light if valid else 0.0
    return qx, qy, qz, dx, dy, dz, distance, pdf_area, pdf, light, local, valid


@numba.njit(cache=True)
def _sample_kernel(arrays, points, u, position, direction, distance, pdf, pdf_area, light,
                   local, valid):  # fmt: skip
    """`sample_row` over a stream; u (M, 4) = (pick, triangle, point u, point v)."""
    for i in range(points.shape[0]):
        (position[i, 0], position[i, 1], position[i, 2], direction[i, 0], direction[i, 1],
         direction[i, 2], distance[i], pdf_area[i], pdf[i], light[i], local[i],
         valid[i]) = sample_row(
            arrays, points[i, 0], points[i, 1], points[i, 2], u[i, 0], u[i, 1], u[i, 2], u[i, 3]
        )  # fmt: skip


class LightSet:
    """The scene's lights, prepared for sampling (immutable after construction)."""

    def __init__(self, scene: Scene, selection: str = "power") -> None:
        if selection not in LIGHT_SELECTIONS:
            raise BadInputError(
                None,
                "light selection",
                f"{selection!r} is not one of {', '.join(LIGHT_SELECTIONS)}",
            )
        self.selection = selection
        triangles = np.asarray(scene.triangles, dtype=np.float64)
        self.light_count = len(scene.lights)
        self.triangle_light = np.full(triangles.shape[0], NO_LIGHT, dtype=np.int64)
        firsts, counts, emissions = [], [], []
        for index, light in enumerate(scene.lights):
            self.triangle_light[
                light.first_triangle : light.first_triangle + light.triangle_count
            ] = index
            firsts.append(light.first_triangle)
            counts.append(light.triangle_count)
            emissions.append(light.emission)
        self.first_triangle = np.asarray(firsts, dtype=np.int64)
        self.triangle_count = np.asarray(counts, dtype=np.int64)
        self.emission = np.asarray(emissions, dtype=np.float64).reshape(-1, 3)

        # Light triangles, concatenated light after light.
        light_triangle_ids = (
            np.concatenate([np.arange(f, f + c) for f, c in zip(firsts, counts, strict=True)])
            if firsts
            else np.zeros(0, dtype=np.int64)
        )
        self.light_triangle_ids = light_triangle_ids.astype(np.int64)
        #: Position of each scene triangle in the concatenated light-triangle arrays, or -1.
        self.triangle_local = np.full(triangles.shape[0], NO_LIGHT, dtype=np.int64)
        self.triangle_local[self.light_triangle_ids] = np.arange(self.light_triangle_ids.size)
        corners = triangles[self.light_triangle_ids]
        self.v0 = corners[:, 0]
        self.edge1 = corners[:, 1] - corners[:, 0]
        self.edge2 = corners[:, 2] - corners[:, 0]
        normal = np.cross(self.edge1, self.edge2)
        double_area = np.linalg.norm(normal, axis=1)
        self.triangle_area = 0.5 * double_area
        self.unit_normal = normal / np.where(double_area > 0.0, double_area, 1.0)[:, None]

        # Per-light area and the per-light triangle CDFs, stored in one concatenated array.
        self.offset = np.concatenate([[0], np.cumsum(self.triangle_count)]).astype(np.int64)
        area_prefix = np.concatenate([[0.0], np.cumsum(self.triangle_area)])
        self.light_area = area_prefix[self.offset[1:]] - area_prefix[self.offset[:-1]]
        self.triangle_cdf = np.zeros_like(self.triangle_area)
        for index in range(self.light_count):
            start, stop = self.offset[index], self.offset[index + 1]
            cumulative = np.cumsum(self.triangle_area[start:stop])
            total = cumulative[-1] if cumulative.size else 0.0
            self.triangle_cdf[start:stop] = cumulative / total if total > 0.0 else 1.0

        power = np.mean(self.emission, axis=1) * self.light_area if firsts else np.zeros(0)
        power = np.maximum(power, 0.0)
        if selection == "uniform":
            power = (power > 0.0).astype(np.float64)
        total_power = float(power.sum())
        self.pick_probability = power / total_power if total_power > 0.0 else np.zeros_like(power)
        self.pick_cdf = np.cumsum(self.pick_probability)
        positive = np.flatnonzero(self.pick_probability > 0.0)
        if positive.size:  # no u < 1 may land on a zero-probability light after the last one
            self.pick_cdf[positive[-1] :] = 1.0
        # All lights' triangle CDFs in one non-decreasing array: light l's entries lie in
        # (l, l + 1], so searching l + u finds a triangle of light l for every u in [0, 1).
        shifted_cdf = self.triangle_cdf + np.repeat(
            np.arange(self.light_count, dtype=np.float64), self.triangle_count
        )
        light_of_local = np.repeat(np.arange(self.light_count), self.triangle_count)
        #: The flat, contiguous arrays `sample_row` reads (positions `A_*`).
        self.arrays: tuple[np.ndarray, ...] = (
            np.ascontiguousarray(self.pick_cdf, dtype=np.float64),
            np.ascontiguousarray(self.offset, dtype=np.int64),
            np.ascontiguousarray(shifted_cdf, dtype=np.float64),
            np.ascontiguousarray(self.pick_probability, dtype=np.float64),
            np.ascontiguousarray(self.light_area, dtype=np.float64),
            np.ascontiguousarray(self.emission, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(self.v0, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(self.edge1, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(self.edge2, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(self.unit_normal, dtype=np.float64).reshape(-1, 3),
            np.ascontiguousarray(light_of_local, dtype=np.int64),
        )

    @property
    def has_lights(self) -> bool:
        """True when at least one light has positive power (else `sample` is always invalid)."""
        return bool(np.any(self.pick_probability > 0.0))

    def sample(
        self,
        points: FloatArray,
        u_pick: ArrayLike,
        u_triangle: ArrayLike,
        u_point: ArrayLike,
    ) -> LightSample:
        """One light point per shading point `points` (M, 3) from uniforms in [0, 1).

        `u_pick` (M,) chooses the light, `u_triangle` (M,) its triangle, `u_point` (M, 2) the
        barycentrics (rng dims DIM_LIGHT_PICK, DIM_LIGHT_TRIANGLE, DIM_LIGHT_POINT_U/V).
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        count = points.shape[0]
        if not self.has_lights:
            return LightSample(
                position=np.zeros((count, 3)),
                normal=np.zeros((count, 3)),
                radiance=np.zeros((count, 3)),
                direction=np.zeros((count, 3)),
                distance=np.zeros(count),
                pdf=np.zeros(count),
                pdf_area=np.zeros(count),
                light=np.full(count, NO_LIGHT, dtype=np.int64),
                triangle=np.full(count, NO_LIGHT, dtype=np.int64),
                valid=np.zeros(count, dtype=bool),
            )
        u = np.empty((count, 4))
        u[:, 0] = np.asarray(u_pick, dtype=np.float64).reshape(-1)
        u[:, 1] = np.asarray(u_triangle, dtype=np.float64).reshape(-1)
        u[:, 2:4] = np.asarray(u_point, dtype=np.float64).reshape(-1, 2)
        position = np.empty((count, 3))
        direction = np.empty((count, 3))
        distance = np.empty(count)
        pdf = np.empty(count)
        pdf_area = np.empty(count)
        light = np.empty(count, dtype=np.int64)
        local = np.empty(count, dtype=np.int64)
        valid = np.empty(count, dtype=np.bool_)
        _sample_kernel(
            self.arrays, np.ascontiguousarray(points), u, position, direction, distance, pdf,
            pdf_area, light, local, valid,
        )  # fmt: skip
        radiance = np.where(valid[:, None], self.emission[light], 0.0)
        return LightSample(
            position=position,
            normal=self.unit_normal[local],
            radiance=radiance,
            direction=direction,
            distance=distance,
            pdf=pdf,
            pdf_area=pdf_area,
            light=light,
            triangle=self.light_triangle_ids[local],
            valid=valid,
        )

    def _lookup(self, triangles: ArrayLike) -> tuple[IntArray, IntArray, BoolArray]:
        """(light, local light-triangle index, is_light) for scene triangle ids (< 0: a miss)."""
        triangle = np.asarray(triangles, dtype=np.int64).reshape(-1)
        hit = triangle >= 0
        safe_triangle = np.where(hit, triangle, 0)
        local = np.where(hit, self.triangle_local[safe_triangle], NO_LIGHT)
        is_light = local != NO_LIGHT
        light = np.where(is_light, self.triangle_light[safe_triangle], NO_LIGHT)
        return light, np.maximum(local, 0), is_light

    def sample_keyed(
        self, points: FloatArray, seed: int, pixel: ArrayLike, sample: ArrayLike, bounce: ArrayLike
    ) -> LightSample:
        """`sample` with its numbers drawn from `workloads.rng` (dims DIM_LIGHT_PICK,
        DIM_LIGHT_TRIANGLE, DIM_LIGHT_POINT_U/V) for rays keyed by (pixel, sample, bounce)."""
        dims = [
            rng.DIM_LIGHT_PICK,
            rng.DIM_LIGHT_TRIANGLE,
            rng.DIM_LIGHT_POINT_U,
            rng.DIM_LIGHT_POINT_V,
        ]
        u = rng.uniform_dims(seed, pixel, sample, bounce, dims).reshape(-1, 4)
        return self.sample(points, u[:, 0], u[:, 1], u[:, 2:4])

    def pdf(self, points: FloatArray, triangles: ArrayLike, hit_points: FloatArray) -> FloatArray:
        """Solid-angle density (M,) with which `sample`, called at `points` (M, 3), returns
        `hit_points` (M, 3) on scene triangles `triangles` (M,) — e.g. for a BSDF ray that hit
        a light, to weight it by multiple importance sampling.

        Zero for triangles of no light (or < 0) and for points seen from behind.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if self.light_triangle_ids.size == 0:
            return np.zeros(points.shape[0])
        hit_points = np.asarray(hit_points, dtype=np.float64).reshape(-1, 3)
        light, local, is_light = self._lookup(triangles)
        to_light = hit_points - points
        distance_sq = np.sum(to_light * to_light, axis=1)
        distance = np.sqrt(distance_sq)
        cos_light = -dot(to_light, self.unit_normal[local]) / np.where(
            distance > 0.0, distance, 1.0
        )
        safe_light = np.maximum(light, 0)
        pick = self.pick_probability[safe_light]
        valid = is_light & (cos_light > 0.0) & (distance > 0.0) & (pick > 0.0)
        area = np.where(valid, self.light_area[safe_light], 1.0)
        return np.where(valid, pick / area * distance_sq / np.where(valid, cos_light, 1.0), 0.0)

    def emission_seen(self, triangles: ArrayLike, directions: FloatArray) -> FloatArray:
        """Radiance (M, 3) seen by rays travelling along `directions` (M, 3) that hit scene
        triangles `triangles` (M,): the light's emission on a front hit (the ray travels
        against the normal), zero from behind, zero for a triangle of no light or a miss (< 0).
        """
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        if self.light_triangle_ids.size == 0:
            return np.zeros((directions.shape[0], 3))
        light, local, is_light = self._lookup(triangles)
        seen = is_light & (dot(directions, self.unit_normal[local]) < 0.0)
        return np.where(seen[:, None], self.emission[np.maximum(light, 0)], 0.0)
