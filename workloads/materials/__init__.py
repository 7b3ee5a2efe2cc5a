"""Materials (BSDFs): one module per `Material.type`, each with vectorised sample / eval / pdf.

Conventions for every function here and in the modules: world-space unit vectors on arrays of
shape (M, 3); ``wo`` points from the surface towards the previous path vertex (the viewer),
``wi`` towards the next one; ``n`` is the surface normal (the outward geometric normal for a
dielectric, which tells entering from leaving; lambert and coupled are two-sided). Uniform
numbers ``u_lobe`` (M,) and ``u_dir`` (M, 2) come from `workloads.rng` (dims ``DIM_LOBE``,
``DIM_DIRECTION_U``, ``DIM_DIRECTION_V``). A shader works on a sub-stream of one material, so
the dispatchers below take one `Material` and whole arrays of rays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from scenes.model import Material
from streamray_des.kernel.errors import BadInputError
from workloads.materials import coupled, dielectric, lambert
from workloads.materials.bsdf_sample import (
    LOBE_DELTA,
    LOBE_DIFFUSE,
    LOBE_GLOSSY,
    LOBE_NONE,
    LOBE_REFLECTION,
    LOBE_TRANSMISSION,
    BsdfSample,
    invalid_samples,
)

FloatArray = NDArray[np.float64]

MATERIAL_TYPES = ("lambert", "dielectric", "coupled")

__all__ = [
    "LOBE_DELTA",
    "LOBE_DIFFUSE",
    "LOBE_GLOSSY",
    "LOBE_NONE",
    "LOBE_REFLECTION",
    "LOBE_TRANSMISSION",
    "MATERIAL_TYPES",
    "BsdfSample",
    "eval",
    "invalid_samples",
    "is_delta",
    "pdf",
    "sample",
]


def _unknown(material: Material) -> BadInputError:
    return BadInputError(
        None,
        f"material {material.name!r} type",
        f"unknown material type {material.type!r} (expected one of {', '.join(MATERIAL_TYPES)})",
    )


def is_delta(material: Material) -> bool:
    """True when every lobe is a Dirac delta (eval/pdf always 0; no light sampling helps)."""
    if material.type not in MATERIAL_TYPES:
        raise _unknown(material)
    return material.type == "dielectric"


def sample(
    material: Material, wo: FloatArray, n: FloatArray, u_lobe: FloatArray, u_dir: FloatArray
) -> BsdfSample:
    """Sample wi for each row; see `BsdfSample` for what comes back."""
    if material.type == "lambert":
        return lambert.sample(wo, n, u_lobe, u_dir, material.albedo)
    if material.type == "dielectric":
        return dielectric.sample(wo, n, u_lobe, u_dir, material.ior)
    if material.type == "coupled":
        return coupled.sample(
            wo, n, u_lobe, u_dir, material.diffuse, material.specular, material.exponent
        )
    raise _unknown(material)


def eval(material: Material, wo: FloatArray, wi: FloatArray, n: FloatArray) -> FloatArray:
    """BSDF value f(wo, wi) (M, 3) in 1/sr, without the cosine; 0 for delta lobes."""
    if material.type == "lambert":
        return lambert.eval(wo, wi, n, material.albedo)
    if material.type == "dielectric":
        return dielectric.eval(wo, wi, n, material.ior)
    if material.type == "coupled":
        return coupled.eval(wo, wi, n, material.diffuse, material.specular, material.exponent)
    raise _unknown(material)


def pdf(material: Material, wo: FloatArray, wi: FloatArray, n: FloatArray) -> FloatArray:
    """Solid-angle density (M,) in 1/sr with which `sample` returns wi; 0 for delta lobes."""
    if material.type == "lambert":
        return lambert.pdf(wo, wi, n)
    if material.type == "dielectric":
        return dielectric.pdf(wo, wi, n, material.ior)
    if material.type == "coupled":
        return coupled.pdf(wo, wi, n, material.diffuse, material.specular, material.exponent)
    raise _unknown(material)
