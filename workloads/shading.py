"""Shading as a filter stack over a traced stream (paper section 2.2), compiled with numba.

After traversal every ray of a generation's stream has its hit (or none). `shade_stream`
applies these filters in order, each to what the previous ones left (stable partitions, so
every sub-stream keeps stream order), and writes the rays it spawns into the output stream:

1. ``shadow``: extract shadow rays; an unoccluded one adds its contribution to its pixel.
2. ``miss``: extract rays that hit nothing; add throughput × background radiance.
3. ``light_hit``: extract rays that hit a light's triangle; add throughput × emission when the
   hit is on the emitting (front) side and the ray's `FLAG_COUNT_EMISSION` is set. A light
   ends the path (lights are pure emitters here; they reflect nothing).
4. One filter per material (index order, materials of non-light triangles only), test
   "hit triangle has material m":

   - Lambertian (two steps, the paper's extra filters): ``lambert_direct`` extracts the rays
     whose strategy number ``u_s < p_d`` and sends a shadow ray towards a sampled light
     point; ``lambert_indirect`` extracts the rest (``u_s >= p_d``) and continues each with a
     cosine-sampled direction;
   - ``dielectric``: reflect with probability F (Fresnel), else refract;
   - ``coupled``: Ashikhmin–Shirley, specular or diffuse lobe chosen at random.

Continuations then face Russian roulette from interaction depth `ROULETTE_START_DEPTH` on
(survive with q = min(1, max RGB throughput), throughput /= q) and are not spawned at all when
they would exceed ``max_depth`` interactions.

The estimator (unbiased; x_d is the path's interaction at depth d, β its throughput):

    L(x_d) = Σ_lights direct(x_d) + ∫ f L_bg cos + ∫ f L_reflected(x_{d+1}) cos

Lambertian vertex: with probability p_d ("direct") the path ends and adds
``β f L_e cos θ_x cos θ_y / (p_area(y) |x - y|² p_d)`` if the shadow ray to the light point y
(chosen by `workloads.lights`' power / area / uniform-point rule, area density p_area) is
unoccluded; with probability ``p_i = 1 - p_d`` it continues with β ← β · albedo / p_i (cosine
sampling makes f cos / pdf = albedo) and the next hit's emission is *not* counted, because the
direct branch already estimates it — counting it too would double the direct light. What the
direct branch does not sample (the background, and light reaching x_d via other surfaces) the
continuation does estimate: a miss always adds β · background. Each branch's expectation is
its term divided by its probability times that probability, so the sum is L(x_d).
``p_d = DIRECT_PROBABILITY`` (0.5), except 0 when the scene has no light (the direct term
is 0) and 1 at the last allowed interaction (no continuation may follow).
Dielectric and coupled vertices sample no light: their continuation counts the emission of the
light it hits (`FLAG_COUNT_EMISSION`), as do camera rays. Delta and glossy paths therefore
see lights directly, Lambertian paths through next-event estimation only: no light path is
counted twice and none is missed. Russian roulette divides by its survival probability.

Random numbers: `workloads.rng` keyed by (seed, pixel, sample, depth d, DIM_*), so a ray's
numbers do not depend on where a filter put it. `workloads.reference_tracer` uses the same keys
and rules one path at a time with the whole-array `workloads.materials` and `workloads.lights`
APIs; the shaders here call the per-ray numba functions those APIs are built on
(``lambert.sample_row``, ``dielectric.sample_row``, ``coupled.sample_row``,
``lights.sample_row``), so both tracers run one implementation of each sampler.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from scenes.model import Scene
from streamray_des.kernel.errors import BadInputError
from workloads import lights as light_sampling
from workloads.lights import A_EMISSION, A_LIGHT_OF_LOCAL, A_UNIT_NORMAL, LightSet
from workloads.materials import coupled, dielectric, lambert
from workloads.recorder import Kernel, Stage, record_step
from workloads.rng import (
    DIM_DIRECTION_U,
    DIM_DIRECTION_V,
    DIM_LIGHT_PICK,
    DIM_LIGHT_POINT_U,
    DIM_LIGHT_POINT_V,
    DIM_LIGHT_TRIANGLE,
    DIM_LOBE,
    DIM_ROULETTE,
    DIM_STRATEGY,
    uniform_scalar,
)
from workloads.stream import (
    F_CONTRIBUTION,
    F_DIRECTION,
    F_ORIGIN,
    F_THROUGHPUT,
    F_TMAX,
    F_TMIN,
    FLAG_COUNT_EMISSION,
    FLAG_SHADOW,
    I_DEPTH,
    I_FLAGS,
    I_PIXEL,
    I_PRIM,
    lanes_offered,
    stable_partition,
)

#: Probability that a Lambertian interaction samples a light (direct) rather than continuing.
DIRECT_PROBABILITY = 0.5
#: First interaction depth (0 = the camera ray's hit) whose continuation faces Russian roulette:
#: the first three bounces carry most of the image and always continue.
ROULETTE_START_DEPTH = 3
#: tmin of spawned rays, relative to the scene's bounding-box diagonal: keeps a ray off the
#: surface it leaves (float64 hit points are ~1e-15 relative off the surface).
RAY_EPSILON_RELATIVE = 1e-6
#: A shadow ray ends this fraction short of the light point, so the light itself never
#: occludes it.
SHADOW_SHORTEN = 1.0 - 1e-4

MATERIAL_LAMBERT = 0
MATERIAL_DIELECTRIC = 1
MATERIAL_COUPLED = 2
_MATERIAL_CODES = {"lambert": MATERIAL_LAMBERT, "dielectric": MATERIAL_DIELECTRIC,
                   "coupled": MATERIAL_COUPLED}  # fmt: skip
# Columns of the material parameter table.
P_ALBEDO, P_DIFFUSE, P_SPECULAR, P_IOR, P_EXPONENT = 0, 3, 6, 9, 10
MATERIAL_PARAMS = 11

_STAGE_SHADING = int(Stage.SHADING)
_K_SHADOW = int(Kernel.SHADOW)
_K_MISS = int(Kernel.MISS)
_K_LIGHT_HIT = int(Kernel.LIGHT_HIT)
_K_LAMBERT_DIRECT = int(Kernel.LAMBERT_DIRECT)
_K_LAMBERT_INDIRECT = int(Kernel.LAMBERT_INDIRECT)
_K_DIELECTRIC = int(Kernel.DIELECTRIC)
_K_COUPLED = int(Kernel.COUPLED)
_INV_PI = 1.0 / math.pi


def geometric_normals(triangles: np.ndarray) -> np.ndarray:
    """Unit geometric normals (T, 3) ``normalize(cross(v1 - v0, v2 - v0))`` (0 if degenerate)."""
    normal = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    length = np.sqrt(np.sum(normal * normal, axis=1))
    return normal / np.where(length > 0.0, length, 1.0)[:, None]


@dataclass(frozen=True)
class ShadingScene:
    """A scene's materials, normals and lights as flat arrays for the compiled shaders."""

    geometry: tuple[np.ndarray, ...]  # prim_material, prim_normal, prim_light_local
    materials: tuple[np.ndarray, ...]  # mat_type, mat_params, shaded_materials
    lights: tuple[np.ndarray, ...]  # see `from_scene`
    background: np.ndarray  # (3,) radiance of a miss
    has_lights: bool
    ray_epsilon: float  # tmin of spawned rays, scene units

    @classmethod
    def from_scene(cls, scene: Scene, light_set: LightSet | None = None) -> ShadingScene:
        """Prepare ``scene``; an unknown material type is a `BadInputError`."""
        lights = light_set if light_set is not None else LightSet(scene)
        mat_type = np.empty(len(scene.materials), np.int64)
        mat_params = np.zeros((len(scene.materials), MATERIAL_PARAMS))
        for index, material in enumerate(scene.materials):
            if material.type not in _MATERIAL_CODES:
                raise BadInputError(
                    scene.source or None,
                    f"material {material.name!r} type",
                    f"unknown material type {material.type!r} "
                    "(expected lambert, dielectric or coupled)",
                )
            mat_type[index] = _MATERIAL_CODES[material.type]
            mat_params[index, P_ALBEDO : P_ALBEDO + 3] = material.albedo
            mat_params[index, P_DIFFUSE : P_DIFFUSE + 3] = material.diffuse
            mat_params[index, P_SPECULAR : P_SPECULAR + 3] = material.specular
            mat_params[index, P_IOR] = material.ior
            mat_params[index, P_EXPONENT] = material.exponent
        prim_material = np.ascontiguousarray(scene.material_ids, dtype=np.int64)
        prim_light_local = np.ascontiguousarray(lights.triangle_local, dtype=np.int64)
        surface = prim_light_local < 0
        shaded = np.unique(prim_material[surface]).astype(np.int64)
        triangles = np.asarray(scene.triangles, dtype=np.float64)
        lo, hi = scene.bounds() if triangles.shape[0] else (np.zeros(3), np.ones(3))
        diagonal = float(np.linalg.norm(np.asarray(hi) - np.asarray(lo)))
        return cls(
            geometry=(prim_material, np.ascontiguousarray(geometric_normals(triangles)),
                      prim_light_local),
            materials=(mat_type, mat_params, shaded),
            lights=lights.arrays,
            background=np.asarray(scene.background, dtype=np.float64).reshape(3),
            has_lights=lights.has_lights,
            ray_epsilon=RAY_EPSILON_RELATIVE * max(diagonal, 1.0),
        )  # fmt: skip


# ------------------------------------------------------------------ the filter stack


@njit(cache=True, nogil=True, inline="always")
def _accumulate(radiance: np.ndarray, pixel: int, tile: tuple, r: float, g: float,
                b: float) -> None:  # fmt: skip
    x0, y0, tile_width, image_width = tile
    row = pixel // image_width
    column = pixel - row * image_width
    slot = (row - y0) * tile_width + (column - x0)
    radiance[slot, 0] += r
    radiance[slot, 1] += g
    radiance[slot, 2] += b


@njit(cache=True, nogil=True, inline="always")
def _emit(
    out_floats: np.ndarray, out_ints: np.ndarray, slot: int,
    px: float, py: float, pz: float, dx: float, dy: float, dz: float, t_min: float,
    t_max: float, tr: float, tg: float, tb: float, cr: float, cg: float, cb: float,
    pixel: int, depth: int, flags: int,
) -> None:  # fmt: skip
    """Write one fresh ray (no hit yet) into slot ``slot`` of the output stream."""
    out_floats[F_ORIGIN, slot] = px
    out_floats[F_ORIGIN + 1, slot] = py
    out_floats[F_ORIGIN + 2, slot] = pz
    out_floats[F_DIRECTION, slot] = dx
    out_floats[F_DIRECTION + 1, slot] = dy
    out_floats[F_DIRECTION + 2, slot] = dz
    out_floats[F_TMIN, slot] = t_min
    out_floats[F_TMAX, slot] = t_max
    out_floats[F_TMAX + 1, slot] = 0.0
    out_floats[F_TMAX + 2, slot] = 0.0
    out_floats[F_THROUGHPUT, slot] = tr
    out_floats[F_THROUGHPUT + 1, slot] = tg
    out_floats[F_THROUGHPUT + 2, slot] = tb
    out_floats[F_CONTRIBUTION, slot] = cr
    out_floats[F_CONTRIBUTION + 1, slot] = cg
    out_floats[F_CONTRIBUTION + 2, slot] = cb
    out_ints[I_PRIM, slot] = -1
    out_ints[I_PIXEL, slot] = pixel
    out_ints[I_DEPTH, slot] = depth
    out_ints[I_FLAGS, slot] = flags


@njit(cache=True, nogil=True)
def _direct_probability(depth: int, params: tuple) -> float:
    """p_d of a Lambertian interaction at ``depth`` (see the module docstring)."""
    _seed, _sample, max_depth, _roulette, p_direct, _eps, has_lights = params
    if not has_lights:
        return 0.0
    if depth + 1 >= max_depth:
        return 1.0
    return p_direct


@njit(cache=True, nogil=True)
def _survival(depth: int, pixel: int, params: tuple, tr: float, tg: float,
              tb: float) -> float:  # fmt: skip
    """Russian roulette and max_depth for a continuation leaving interaction ``depth``:
    the factor to divide the throughput by, or 0 to end the path."""
    seed, sample, max_depth, roulette_start, _p, _eps, _lights = params
    if depth + 1 >= max_depth:
        return 0.0
    if depth < roulette_start:
        return 1.0
    q = min(1.0, max(tr, max(tg, tb)))
    if not q > 0.0:
        return 0.0
    if uniform_scalar(seed, pixel, sample, depth, DIM_ROULETTE) >= q:
        return 0.0
    return q


@njit(cache=True, nogil=True)
def _filter_step(
    order: np.ndarray, mask: np.ndarray, begin: int, end: int, scratch: np.ndarray,
    lanes: np.ndarray, simd_width: int, kernel: int, obj: int, record: bool, generation: int,
    steps: np.ndarray, step_total: int, ids: np.ndarray, active: np.ndarray, id_total: int,
) -> tuple[int, np.ndarray, int, np.ndarray, np.ndarray, int]:  # fmt: skip
    """Account, record and partition one shading filter step over ``order[begin:end]``."""
    lanes[_STAGE_SHADING, 0] += end - begin
    lanes[_STAGE_SHADING, 1] += lanes_offered(end - begin, simd_width)
    if record:
        steps, ids, active = record_step(
            steps, step_total, ids, active, id_total, generation, _STAGE_SHADING, kernel, obj,
            order, mask, begin, end,
        )  # fmt: skip
        step_total += 1
        id_total += end - begin
    selected = stable_partition(order, mask, begin, end, scratch)
    return selected, steps, step_total, ids, active, id_total


@njit(cache=True, nogil=True, error_model="numpy")
def shade_stream(
    floats: np.ndarray, ints: np.ndarray, count: int,
    out_floats: np.ndarray, out_ints: np.ndarray,
    radiance: np.ndarray, tile: tuple,
    geometry: tuple, materials: tuple, lights: tuple, background: np.ndarray, params: tuple,
    lanes: np.ndarray, simd_width: int,
    record: bool, generation: int,
    steps: np.ndarray, step_total: int, ids: np.ndarray, active: np.ndarray, id_total: int,
) -> tuple[int, np.ndarray, int, np.ndarray, np.ndarray, int]:  # fmt: skip
    """Run the shading filter stack over a traced stream (see the module docstring).

    Adds radiance to ``radiance`` (tile pixels, row-major; ``tile`` = (x0, y0, tile width,
    image width)), writes spawned rays to ``out_*`` (room for ``count`` rays) and returns
    (rays spawned, record arrays and totals). ``params`` = (seed, sample, max_depth,
    roulette_start_depth, direct_probability, ray_epsilon, has_lights).
    """
    prim_material, prim_normal, prim_light_local = geometry
    mat_type, mat_params, shaded_materials = materials
    light_emission = lights[A_EMISSION]
    light_normal = lights[A_UNIT_NORMAL]
    light_of_local = lights[A_LIGHT_OF_LOCAL]
    diffuse = mat_params[:, P_DIFFUSE : P_DIFFUSE + 3]
    specular = mat_params[:, P_SPECULAR : P_SPECULAR + 3]
    seed, sample, _max_depth, _roulette, _p, ray_epsilon, _has = params

    order = np.arange(count).astype(np.int32)
    scratch = np.empty(count, np.int32)
    mask = np.empty(count, np.bool_)
    begin = 0
    end = count
    spawned = 0

    # 1. filter<shadow>: unoccluded shadow rays add their contribution.
    if begin < end:
        for k in range(begin, end):
            mask[k] = (ints[I_FLAGS, order[k]] & FLAG_SHADOW) != 0
        n, steps, step_total, ids, active, id_total = _filter_step(
            order, mask, begin, end, scratch, lanes, simd_width, _K_SHADOW, -1, record,
            generation, steps, step_total, ids, active, id_total)  # fmt: skip
        for k in range(begin, begin + n):
            r = order[k]
            if ints[I_PRIM, r] < 0:
                _accumulate(
                    radiance,
                    ints[I_PIXEL, r],
                    tile,
                    floats[F_CONTRIBUTION, r],
                    floats[F_CONTRIBUTION + 1, r],
                    floats[F_CONTRIBUTION + 2, r],
                )
        begin += n

    # 2. filter<miss>: the background.
    if begin < end:
        for k in range(begin, end):
            mask[k] = ints[I_PRIM, order[k]] < 0
        n, steps, step_total, ids, active, id_total = _filter_step(
            order, mask, begin, end, scratch, lanes, simd_width, _K_MISS, -1, record,
            generation, steps, step_total, ids, active, id_total)  # fmt: skip
        for k in range(begin, begin + n):
            r = order[k]
            _accumulate(radiance, ints[I_PIXEL, r], tile,
                        floats[F_THROUGHPUT, r] * background[0],
                        floats[F_THROUGHPUT + 1, r] * background[1],
                        floats[F_THROUGHPUT + 2, r] * background[2])  # fmt: skip
        begin += n

    # 3. filter<light_hit>: emission, front side only, when the ray counts it.
    if begin < end:
        for k in range(begin, end):
            mask[k] = prim_light_local[ints[I_PRIM, order[k]]] >= 0
        n, steps, step_total, ids, active, id_total = _filter_step(
            order, mask, begin, end, scratch, lanes, simd_width, _K_LIGHT_HIT, -1, record,
            generation, steps, step_total, ids, active, id_total)  # fmt: skip
        for k in range(begin, begin + n):
            r = order[k]
            if (ints[I_FLAGS, r] & FLAG_COUNT_EMISSION) == 0:
                continue
            local = prim_light_local[ints[I_PRIM, r]]
            facing = (floats[F_DIRECTION, r] * light_normal[local, 0]
                      + floats[F_DIRECTION + 1, r] * light_normal[local, 1]
                      + floats[F_DIRECTION + 2, r] * light_normal[local, 2])  # fmt: skip
            if facing < 0.0:
                light = light_of_local[local]
                _accumulate(radiance, ints[I_PIXEL, r], tile,
                            floats[F_THROUGHPUT, r] * light_emission[light, 0],
                            floats[F_THROUGHPUT + 1, r] * light_emission[light, 1],
                            floats[F_THROUGHPUT + 2, r] * light_emission[light, 2])  # fmt: skip
        begin += n

    # 4. The material shaders, one filter (two for Lambertian) per material.
    for m in shaded_materials:
        if begin >= end:
            break
        kind = mat_type[m]
        for phase in range(2 if kind == MATERIAL_LAMBERT else 1):
            if begin >= end:
                break
            if kind == MATERIAL_LAMBERT:
                kernel = _K_LAMBERT_DIRECT if phase == 0 else _K_LAMBERT_INDIRECT
                for k in range(begin, end):
                    r = order[k]
                    chosen = False
                    if prim_material[ints[I_PRIM, r]] == m:
                        depth = ints[I_DEPTH, r]
                        u_strategy = uniform_scalar(
                            seed, ints[I_PIXEL, r], sample, depth, DIM_STRATEGY
                        )
                        direct = u_strategy < _direct_probability(depth, params)
                        chosen = direct if phase == 0 else not direct
                    mask[k] = chosen
            else:
                kernel = _K_DIELECTRIC if kind == MATERIAL_DIELECTRIC else _K_COUPLED
                for k in range(begin, end):
                    mask[k] = prim_material[ints[I_PRIM, order[k]]] == m
            n, steps, step_total, ids, active, id_total = _filter_step(
                order, mask, begin, end, scratch, lanes, simd_width, kernel, m, record,
                generation, steps, step_total, ids, active, id_total)  # fmt: skip
            for k in range(begin, begin + n):
                spawned = _shade_one(
                    order[k], kernel, m, floats, ints, out_floats, out_ints, spawned,
                    prim_normal, mat_params, diffuse, specular, lights, params,
                    ray_epsilon)  # fmt: skip
            begin += n
    return spawned, steps, step_total, ids, active, id_total


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _shade_one(
    r: int, kernel: int, m: int, floats: np.ndarray, ints: np.ndarray,
    out_floats: np.ndarray, out_ints: np.ndarray, spawned: int,
    prim_normal: np.ndarray, mat_params: np.ndarray, diffuse: np.ndarray, specular: np.ndarray,
    lights: tuple, params: tuple, ray_epsilon: float,
) -> int:  # fmt: skip
    """Shade ray ``r`` of an extracted material sub-stream; returns the new spawned count."""
    seed, sample, _max_depth, _roulette, _p, _eps, _has = params
    pixel = ints[I_PIXEL, r]
    depth = ints[I_DEPTH, r]
    prim = ints[I_PRIM, r]
    dx, dy, dz = floats[F_DIRECTION, r], floats[F_DIRECTION + 1, r], floats[F_DIRECTION + 2, r]
    t = floats[F_TMAX, r]
    px = floats[F_ORIGIN, r] + t * dx
    py = floats[F_ORIGIN + 1, r] + t * dy
    pz = floats[F_ORIGIN + 2, r] + t * dz
    wox, woy, woz = -dx, -dy, -dz
    nx, ny, nz = prim_normal[prim, 0], prim_normal[prim, 1], prim_normal[prim, 2]
    tr, tg, tb = floats[F_THROUGHPUT, r], floats[F_THROUGHPUT + 1, r], floats[F_THROUGHPUT + 2, r]

    if kernel == _K_LAMBERT_DIRECT:
        p_direct = _direct_probability(depth, params)
        (_qx, _qy, _qz, wix, wiy, wiz, distance, _pdf_area, pdf, light, _local,
         valid) = light_sampling.sample_row(
            lights, px, py, pz,
            uniform_scalar(seed, pixel, sample, depth, DIM_LIGHT_PICK),
            uniform_scalar(seed, pixel, sample, depth, DIM_LIGHT_TRIANGLE),
            uniform_scalar(seed, pixel, sample, depth, DIM_LIGHT_POINT_U),
            uniform_scalar(seed, pixel, sample, depth, DIM_LIGHT_POINT_V),
        )  # fmt: skip
        if not valid:
            return spawned
        cos_o = wox * nx + woy * ny + woz * nz
        cos_i = wix * nx + wiy * ny + wiz * nz
        if not cos_o * cos_i > 0.0:
            return spawned
        emission = lights[A_EMISSION]
        scale = abs(cos_i) / (pdf * p_direct)
        cr = tr * (mat_params[m, P_ALBEDO] * _INV_PI) * emission[light, 0] * scale
        cg = tg * (mat_params[m, P_ALBEDO + 1] * _INV_PI) * emission[light, 1] * scale
        cb = tb * (mat_params[m, P_ALBEDO + 2] * _INV_PI) * emission[light, 2] * scale
        _emit(out_floats, out_ints, spawned, px, py, pz, wix, wiy, wiz, ray_epsilon,
              distance * SHADOW_SHORTEN, 0.0, 0.0, 0.0, cr, cg, cb, pixel, depth,
              FLAG_SHADOW)  # fmt: skip
        return spawned + 1

    u_lobe = uniform_scalar(seed, pixel, sample, depth, DIM_LOBE)
    u0 = uniform_scalar(seed, pixel, sample, depth, DIM_DIRECTION_U)
    u1 = uniform_scalar(seed, pixel, sample, depth, DIM_DIRECTION_V)
    flags = FLAG_COUNT_EMISSION
    if kernel == _K_LAMBERT_INDIRECT:
        p_indirect = 1.0 - _direct_probability(depth, params)
        wix, wiy, wiz, _pdf = lambert.sample_row(wox, woy, woz, nx, ny, nz, u0, u1)
        tr = tr * mat_params[m, P_ALBEDO] / p_indirect
        tg = tg * mat_params[m, P_ALBEDO + 1] / p_indirect
        tb = tb * mat_params[m, P_ALBEDO + 2] / p_indirect
        flags = 0
    elif kernel == _K_DIELECTRIC:
        wix, wiy, wiz, weight, _probability, _lobe = dielectric.sample_row(
            wox, woy, woz, nx, ny, nz, u_lobe, mat_params[m, P_IOR]
        )
        tr, tg, tb = tr * weight, tg * weight, tb * weight
    else:
        wix, wiy, wiz, wr, wg, wb, density, _lobe = coupled.sample_row(
            wox, woy, woz, nx, ny, nz, u_lobe, u0, u1, diffuse, specular, m,
            mat_params[m, P_EXPONENT],
        )  # fmt: skip
        if not density > 0.0:
            return spawned
        tr, tg, tb = tr * wr, tg * wg, tb * wb
    q = _survival(depth, pixel, params, tr, tg, tb)
    if q == 0.0:
        return spawned
    if q != 1.0:
        tr, tg, tb = tr / q, tg / q, tb / q
    _emit(out_floats, out_ints, spawned, px, py, pz, wix, wiy, wiz, ray_epsilon, math.inf,
          tr, tg, tb, 0.0, 0.0, 0.0, pixel, depth + 1, flags)  # fmt: skip
    return spawned + 1


__all__ = [
    "DIRECT_PROBABILITY",
    "RAY_EPSILON_RELATIVE",
    "ROULETTE_START_DEPTH",
    "SHADOW_SHORTEN",
    "ShadingScene",
    "geometric_normals",
    "shade_stream",
]
