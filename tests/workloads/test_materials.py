"""Materials: chi-square fit of each sampler to its pdf, reciprocity and energy of the coupled
BRDF, Lambert's albedo, and the dielectric's Fresnel, Snell and total-internal-reflection cases."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from scenes.model import Material
from streamray_des.kernel.errors import BadInputError
from workloads import materials
from workloads.materials import coupled, dielectric, lambert
from workloads.materials.chi2 import (
    chi2_survival,
    chi2_test,
    integrate_on_sphere_grid,
    sphere_histogram,
)
from workloads.materials.frame import (
    dot,
    normalize,
    orthonormal_basis,
    to_local,
    to_world,
)

FloatArray = np.ndarray
ArrayLike = FloatArray | list[float] | tuple[float, ...]
TILTED_NORMAL = normalize(np.array([0.3, -0.5, 0.8]))
ALMOST_ONE = 1.0 - 2.0**-53  # the largest uniform number the RNG returns
CHI2_P_MIN = 1e-3  # a fixed-seed sampler that matches its pdf passes with p far above this


def _rows(vector: ArrayLike, count: int) -> FloatArray:
    return np.tile(np.asarray(vector, dtype=np.float64), (count, 1))


def _direction(cos_theta: float, phi: float = 0.4) -> FloatArray:
    """A local direction about +z."""
    sin_theta = math.sqrt(1.0 - cos_theta * cos_theta)
    return np.array([sin_theta * math.cos(phi), sin_theta * math.sin(phi), cos_theta])


def _uniform_sphere(count: int, seed: int) -> FloatArray:
    return normalize(np.random.default_rng(seed).normal(size=(count, 3)))


SampleFn = Callable[[FloatArray, FloatArray, FloatArray, FloatArray], materials.BsdfSample]
PdfFn = Callable[[FloatArray, FloatArray, FloatArray], FloatArray]


def _chi2_fit(
    sample_fn: SampleFn,
    pdf_fn: PdfFn,
    wo_local: FloatArray,
    *,
    count: int = 200_000,
    cos_bins: int = 20,
    phi_bins: int = 40,
    order: int = 10,
    seed: int = 7,
) -> float:
    """Mitsuba-style test03_chi2 in the frame of TILTED_NORMAL; returns the p-value.

    Also checks that every returned pdf equals pdf_fn at the sampled direction.
    """
    rng = np.random.default_rng(seed)
    n = _rows(TILTED_NORMAL, count)
    t, b = orthonormal_basis(n[:1])
    wo = _rows(to_world(wo_local[None, :], t, b, n[:1])[0], count)
    result = sample_fn(wo, n, rng.random(count), rng.random((count, 2)))
    valid = result.pdf > 0.0
    np.testing.assert_allclose(
        pdf_fn(wo[valid], result.wi[valid], n[valid]), result.pdf[valid], rtol=1e-9
    )
    local = to_local(
        result.wi[valid], _rows(t[0], int(valid.sum())), _rows(b[0], int(valid.sum())), n[valid]
    )
    observed = sphere_histogram(local, cos_bins, phi_bins)

    def density(directions_local: FloatArray) -> FloatArray:
        k = directions_local.shape[0]
        world = to_world(directions_local, _rows(t[0], k), _rows(b[0], k), _rows(TILTED_NORMAL, k))
        return pdf_fn(_rows(wo[0], k), world, _rows(TILTED_NORMAL, k))

    expected = count * integrate_on_sphere_grid(density, cos_bins, phi_bins, order)
    # The pdf's integral is the fraction of valid samples (a sample below the surface is lost).
    assert expected.sum() / count == pytest.approx(valid.mean(), abs=5.0 * math.sqrt(0.25 / count))
    return chi2_test(observed, expected).p_value


# ---------------------------------------------------------------- shared helpers


def test_orthonormal_basis_is_right_handed_for_every_normal() -> None:
    normals = np.vstack([_uniform_sphere(1000, 1), [[0, 0, 1.0], [0, 0, -1.0], [1.0, 0, 0]]])
    t, b = orthonormal_basis(normals)
    for u, v in ((t, b), (t, normals), (b, normals)):
        np.testing.assert_allclose(dot(u, v), 0.0, atol=1e-14)
    for u in (t, b):
        np.testing.assert_allclose(np.linalg.norm(u, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.cross(t, b), normals, atol=1e-14)
    local = np.random.default_rng(2).normal(size=(normals.shape[0], 3))
    np.testing.assert_allclose(
        to_local(to_world(local, t, b, normals), t, b, normals), local, atol=1e-13
    )


def test_chi2_survival_matches_tables() -> None:
    assert chi2_survival(3.841458820694124, 1) == pytest.approx(0.05, rel=1e-9)
    assert chi2_survival(18.307038053275146, 10) == pytest.approx(0.05, rel=1e-9)
    assert chi2_survival(124.34211340400407, 100) == pytest.approx(0.05, rel=1e-9)
    for x in (0.1, 1.0, 7.0, 40.0):  # two degrees of freedom: exp(-x/2) exactly
        assert chi2_survival(x, 2) == pytest.approx(math.exp(-x / 2), rel=1e-12)


def test_chi2_rejects_a_wrong_pdf() -> None:
    """The harness has power: cosine samples judged against a uniform-hemisphere pdf fail."""

    def uniform_pdf(wo: FloatArray, wi: FloatArray, n: FloatArray) -> FloatArray:
        return np.where(dot(wi, n) * dot(wo, n) > 0.0, 1.0 / (2.0 * np.pi), 0.0)

    def sample(
        wo: FloatArray, n: FloatArray, u1: FloatArray, u2: FloatArray
    ) -> materials.BsdfSample:
        result = lambert.sample(wo, n, u1, u2, (0.5, 0.5, 0.5))
        return result._replace(pdf=uniform_pdf(wo, result.wi, n))

    assert _chi2_fit(sample, uniform_pdf, _direction(0.7), count=50_000) < 1e-6


# ---------------------------------------------------------------- Lambert

ALBEDO = np.array([0.8, 0.5, 0.2])


def test_lambert_sampling_matches_pdf() -> None:
    def sample(wo, n, u1, u2):
        return lambert.sample(wo, n, u1, u2, ALBEDO)

    assert _chi2_fit(sample, lambert.pdf, _direction(0.6)) > CHI2_P_MIN
    assert _chi2_fit(sample, lambert.pdf, -_direction(0.3)) > CHI2_P_MIN  # two-sided


def test_lambert_integrates_to_albedo() -> None:
    count = 1000
    wo = _rows(_direction(0.35), count)
    n = _rows([0.0, 0.0, 1.0], count)
    rng = np.random.default_rng(3)
    result = lambert.sample(wo, n, rng.random(count), rng.random((count, 2)), ALBEDO)
    np.testing.assert_allclose(result.weight, _rows(ALBEDO, count), rtol=1e-15)
    np.testing.assert_allclose(
        lambert.eval(wo, result.wi, n, ALBEDO) * dot(result.wi, n)[:, None] / result.pdf[:, None],
        result.weight, rtol=1e-12,
    )  # fmt: skip

    def reflected(directions: FloatArray) -> FloatArray:
        k = directions.shape[0]
        f = lambert.eval(_rows(wo[0], k), directions, _rows([0, 0, 1.0], k), ALBEDO)
        return f[:, 1] * np.maximum(directions[:, 2], 0.0)

    integral = integrate_on_sphere_grid(reflected, 8, 8, 8).sum()
    assert integral == pytest.approx(ALBEDO[1], rel=1e-12)


def test_lambert_is_zero_across_the_surface() -> None:
    n = _rows([0.0, 0.0, 1.0], 2)
    wo = np.array([_direction(0.5), _direction(0.5)])
    wi = np.array([-_direction(0.4), _direction(0.9)])
    f = lambert.eval(wo, wi, n, ALBEDO)
    np.testing.assert_array_equal(f[0], 0.0)
    np.testing.assert_allclose(f[1], ALBEDO / np.pi)
    np.testing.assert_allclose(lambert.pdf(wo, wi, n), [0.0, 0.9 / np.pi])


# ---------------------------------------------------------------- coupled (Ashikhmin–Shirley)

COUPLED_CASES = [
    # diffuse, specular, exponent, cos θo
    ((0.6, 0.6, 0.6), (0.05, 0.05, 0.05), 10.0, 0.8),
    ((0.6, 0.3, 0.1), (0.2, 0.3, 0.4), 100.0, 0.5),
    ((0.2, 0.2, 0.2), (0.9, 0.9, 0.9), 1000.0, 0.9),
    ((1.0, 1.0, 1.0), (0.05, 0.05, 0.05), 1.0, 0.1),  # grazing, many specular samples lost
    ((0.5, 0.5, 0.5), (0.5, 0.5, 0.5), 0.0, 0.3),
]


@pytest.mark.parametrize(("diffuse", "specular", "exponent", "cos_o"), COUPLED_CASES)
def test_coupled_sampling_matches_pdf(diffuse, specular, exponent, cos_o) -> None:
    def sample(wo, n, u1, u2):
        return coupled.sample(wo, n, u1, u2, diffuse, specular, exponent)

    def pdf(wo, wi, n):
        return coupled.pdf(wo, wi, n, diffuse, specular, exponent)

    order = 16 if exponent >= 1000 else 10
    assert _chi2_fit(sample, pdf, _direction(cos_o), order=order) > CHI2_P_MIN


@pytest.mark.parametrize(("diffuse", "specular", "exponent", "cos_o"), COUPLED_CASES)
def test_coupled_weight_is_f_cos_over_pdf(diffuse, specular, exponent, cos_o) -> None:
    count = 5000
    rng = np.random.default_rng(4)
    n = _rows(TILTED_NORMAL, count)
    t, b = orthonormal_basis(n)
    wo = to_world(_rows(_direction(cos_o), count), t, b, n)
    result = coupled.sample(
        wo, n, rng.random(count), rng.random((count, 2)), diffuse, specular, exponent
    )
    valid = result.lobe != materials.LOBE_NONE
    assert valid.mean() > 0.5
    assert np.all(result.pdf[~valid] == 0.0) and np.all(result.weight[~valid] == 0.0)
    f = coupled.eval(wo[valid], result.wi[valid], n[valid], diffuse, specular, exponent)
    cos_i = dot(result.wi[valid], n[valid])
    assert np.all(cos_i > 0.0)
    np.testing.assert_allclose(
        result.weight[valid], f * (cos_i / result.pdf[valid])[:, None], rtol=1e-10
    )
    lobes = result.lobe[valid]
    assert set(np.unique(lobes)) <= {
        materials.LOBE_REFLECTION | materials.LOBE_GLOSSY,
        materials.LOBE_REFLECTION | materials.LOBE_DIFFUSE,
    }


def test_coupled_is_reciprocal() -> None:
    count = 20_000
    n = _rows(TILTED_NORMAL, count)
    wo, wi = _uniform_sphere(count, 5), _uniform_sphere(count, 6)
    same_side = np.sign(dot(wo, n)) == np.sign(dot(wi, n))
    for exponent in (1.0, 30.0, 500.0):
        forward = coupled.eval(wo, wi, n, (0.7, 0.4, 0.2), (0.1, 0.3, 0.6), exponent)
        backward = coupled.eval(wi, wo, n, (0.7, 0.4, 0.2), (0.1, 0.3, 0.6), exponent)
        np.testing.assert_allclose(forward, backward, rtol=1e-12, atol=0.0)
        assert np.all(forward[same_side] > 0.0) and np.all(forward[~same_side] == 0.0)


def test_coupled_diffuse_albedo_has_the_closed_form() -> None:
    """∫ρd cosθi dω = Rd (1 - Rs) (1 - (1 - c1/2)^5): the 28/23 normalisation, by hand."""
    rd, rs = np.array([0.9, 0.5, 0.1]), np.array([0.2, 0.0, 0.5])
    for cos_o in (1.0, 0.6, 0.2):
        wo_local = _direction(cos_o)

        def reflected(directions: FloatArray, wo_local: FloatArray = wo_local) -> FloatArray:
            k = directions.shape[0]
            rho = coupled.eval_diffuse(
                _rows(wo_local, k), directions, _rows([0, 0, 1.0], k), rd, rs
            )
            return rho * np.maximum(directions[:, 2:3], 0.0)

        for channel in range(3):
            integral = integrate_on_sphere_grid(
                lambda d, c=channel: reflected(d)[:, c], 16, 4, 10
            ).sum()
            expected = rd[channel] * (1 - rs[channel]) * (1 - (1 - cos_o / 2) ** 5)
            assert integral == pytest.approx(expected, rel=1e-12, abs=1e-15)


def _ashikhmin_shirley_reference(wo, wi, n, rd, rs, e):  # type: ignore[no-untyped-def]
    """The paper's formulas restated row by row in plain Python (n on wo's side)."""
    out = np.zeros((wo.shape[0], 3))
    for row in range(wo.shape[0]):
        k1, k2, normal = wo[row], wi[row], n[row]
        if k1 @ normal < 0:
            normal = -normal
        c1, c2 = k1 @ normal, k2 @ normal
        if c1 <= 0 or c2 <= 0:
            continue
        h = (k1 + k2) / np.linalg.norm(k1 + k2)
        fresnel = rs + (1 - rs) * (1 - h @ k2) ** 5
        rho_s = math.sqrt((e + 1) * (e + 1)) / (8 * math.pi) * (h @ normal) ** e
        rho_s = rho_s / ((h @ k2) * max(c1, c2)) * fresnel
        rho_d = (
            28 * rd / (23 * math.pi) * (1 - rs) * (1 - (1 - c1 / 2) ** 5) * (1 - (1 - c2 / 2) ** 5)
        )
        out[row] = rho_s + rho_d
    return out


def test_coupled_eval_matches_the_paper_formulas() -> None:
    count = 400
    n = _rows(TILTED_NORMAL, count)
    wo, wi = _uniform_sphere(count, 20), _uniform_sphere(count, 21)
    rd, rs = np.array([0.7, 0.4, 0.2]), np.array([0.1, 0.3, 0.6])
    for exponent in (0.0, 7.0, 200.0):
        expected = _ashikhmin_shirley_reference(wo, wi, n, rd, rs, exponent)
        np.testing.assert_allclose(
            coupled.eval(wo, wi, n, rd, rs, exponent), expected, rtol=1e-12, atol=1e-300
        )
    # Per-ray parameters give the same as one constant.
    per_ray = coupled.eval(wo, wi, n, _rows(rd, count), rs, 7.0)
    np.testing.assert_array_equal(per_ray, coupled.eval(wo, wi, n, rd, rs, 7.0))


@pytest.mark.parametrize("exponent", [0.0, 1.0, 10.0, 100.0])
@pytest.mark.parametrize("specular", [0.0, 0.05, 0.5, 1.0])
def test_coupled_white_furnace_albedo_at_most_one(exponent: float, specular: float) -> None:
    """Directional albedo over many wo, by the sampler (Monte Carlo) and by quadrature of
    f·cos over the sphere (uniform in solid angle); both <= 1 and they agree."""
    count = 40_000
    rng = np.random.default_rng(8)
    diffuse, spec = (1.0, 1.0, 1.0), (specular,) * 3
    for cos_o in (0.05, 0.3, 0.7, 1.0):
        wo_local = _direction(cos_o)
        wo = _rows(wo_local, count)
        n = _rows([0.0, 0.0, 1.0], count)
        result = coupled.sample(
            wo, n, rng.random(count), rng.random((count, 2)), diffuse, spec, exponent
        )
        mc = result.weight[:, 0].mean()
        mc_error = result.weight[:, 0].std() / math.sqrt(count)

        def reflected(directions: FloatArray, wo_local: FloatArray = wo_local) -> FloatArray:
            k = directions.shape[0]
            f = coupled.eval(
                _rows(wo_local, k), directions, _rows([0, 0, 1.0], k), diffuse, spec, exponent
            )
            return f[:, 0] * np.maximum(directions[:, 2], 0.0)

        quadrature = integrate_on_sphere_grid(reflected, 64, 64, 8).sum()
        assert quadrature <= 1.0 + 1e-6
        assert mc <= 1.0 + 4.0 * mc_error
        assert mc == pytest.approx(quadrature, abs=5.0 * mc_error + 2e-3)


def test_coupled_sharp_lobes_keep_energy_below_one() -> None:
    count = 100_000
    rng = np.random.default_rng(9)
    for exponent in (1000.0, 10_000.0):
        for cos_o in (0.1, 0.5, 1.0):
            wo = _rows(_direction(cos_o), count)
            n = _rows([0.0, 0.0, 1.0], count)
            result = coupled.sample(
                wo, n, rng.random(count), rng.random((count, 2)), (1, 1, 1), (1, 1, 1), exponent
            )
            mean = result.weight[:, 0].mean()
            assert mean <= 1.0 + 4.0 * result.weight[:, 0].std() / math.sqrt(count)


# ---------------------------------------------------------------- dielectric


def test_fresnel_hand_worked_values() -> None:
    assert dielectric.fresnel_dielectric(np.array([1.0]), 1.5)[0] == pytest.approx(0.04)
    brewster_cos = 1.0 / math.sqrt(1.0 + 1.5**2)  # r_p = 0 at tan θ = η
    assert dielectric.fresnel_dielectric(np.array([brewster_cos]), 1.5)[0] == pytest.approx(
        0.5 * (1.25 / 3.25) ** 2, rel=1e-12
    )
    assert dielectric.fresnel_dielectric(np.array([0.0]), 1.5)[0] == pytest.approx(1.0)
    critical_cos = math.sqrt(1.0 - (1.0 / 1.5) ** 2)
    inside = dielectric.fresnel_dielectric(
        np.array([critical_cos - 1e-9, critical_cos + 1e-6]), 1 / 1.5
    )
    assert inside[0] == 1.0 and inside[1] < 1.0
    # The same interface seen from either side reflects the same fraction.
    cos_i = np.linspace(0.05, 1.0, 20)
    cos_t = np.sqrt(1.0 - (1.0 - cos_i**2) / 1.5**2)
    np.testing.assert_allclose(
        dielectric.fresnel_dielectric(cos_i, 1.5),
        dielectric.fresnel_dielectric(cos_t, 1 / 1.5),
        rtol=1e-12,
    )


@pytest.mark.parametrize("entering", [True, False])
def test_dielectric_reflect_and_refract_probabilities_sum_to_one(entering: bool) -> None:
    count = 200_000
    ior = 1.5
    n = _rows(TILTED_NORMAL, count)
    t, b = orthonormal_basis(n)
    cos_o = 0.3 if entering else 0.9  # inside: below the critical angle, refraction possible
    wo = to_world(_rows(_direction(cos_o), count), t, b, n) * (1.0 if entering else -1.0)
    rng = np.random.default_rng(10)
    result = dielectric.sample(wo, n, rng.random(count), rng.random((count, 2)), ior)
    reflectance = dielectric.reflect_probability(wo[:1], n[:1], ior)[0]
    reflected = (result.lobe & materials.LOBE_REFLECTION) != 0
    refracted = (result.lobe & materials.LOBE_TRANSMISSION) != 0
    assert np.all(reflected ^ refracted) and np.all(result.lobe & materials.LOBE_DELTA)
    np.testing.assert_allclose(result.pdf[reflected], reflectance)
    np.testing.assert_allclose(result.pdf[refracted], 1.0 - reflectance)
    sigma = math.sqrt(reflectance * (1 - reflectance) / count)
    assert reflected.mean() == pytest.approx(reflectance, abs=5 * sigma)
    eta = ior if entering else 1.0 / ior
    np.testing.assert_allclose(result.weight[reflected], 1.0)
    np.testing.assert_allclose(result.weight[refracted], 1.0 / eta**2)


@pytest.mark.parametrize("entering", [True, False])
def test_snell_law_and_mirror_reflection(entering: bool) -> None:
    count = 2000
    ior = 1.5
    rng = np.random.default_rng(11)
    n = normalize(rng.normal(size=(count, 3)))
    wo = _uniform_sphere(count, 12)
    wo = np.where((dot(wo, n) > 0.0)[:, None] == entering, wo, -wo)
    incident_normal = n if entering else -n
    n1, n2 = (1.0, ior) if entering else (ior, 1.0)
    refract_all = dielectric.sample(wo, n, np.full(count, ALMOST_ONE), np.zeros((count, 2)), ior)
    reflect_all = dielectric.sample(wo, n, np.zeros(count), np.zeros((count, 2)), ior)
    cos_i = dot(wo, incident_normal)
    # Reflection: the mirror direction, same side, same angle.
    np.testing.assert_allclose(dot(reflect_all.wi, incident_normal), cos_i, atol=1e-12)
    np.testing.assert_allclose(
        reflect_all.wi + wo, 2.0 * cos_i[:, None] * incident_normal, atol=1e-12
    )
    refracted = (refract_all.lobe & materials.LOBE_TRANSMISSION) != 0
    if entering:
        assert refracted.all()
    wt = refract_all.wi[refracted]
    sin_i = np.sqrt(1.0 - cos_i[refracted] ** 2)
    cos_t = -dot(wt, incident_normal[refracted])
    assert np.all(cos_t > 0.0)  # the far side
    np.testing.assert_allclose(np.linalg.norm(wt, axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(n1 * sin_i, n2 * np.sqrt(1.0 - cos_t**2), atol=1e-12)
    plane_normal = np.cross(wo[refracted], incident_normal[refracted])
    np.testing.assert_allclose(dot(wt, plane_normal), 0.0, atol=1e-12)  # coplanar
    # Refracting back along the reversed ray recovers the original direction.
    back = dielectric.sample(
        wt, n[refracted], np.full(wt.shape[0], ALMOST_ONE), np.zeros((wt.shape[0], 2)), ior
    )
    np.testing.assert_allclose(back.wi, wo[refracted], atol=1e-10)
    np.testing.assert_allclose(back.weight * refract_all.weight[refracted], 1.0, rtol=1e-12)


def test_total_internal_reflection() -> None:
    count = 1000
    n = _rows([0.0, 0.0, 1.0], count)
    critical = math.sqrt(1.0 - (1.0 / 1.5) ** 2)  # cos of the critical angle inside glass
    cos_inside = np.linspace(0.01, critical - 1e-6, count)
    wo = -np.stack([np.sqrt(1 - cos_inside**2), np.zeros(count), cos_inside], axis=1)
    rng = np.random.default_rng(13)
    result = dielectric.sample(wo, n, rng.random(count), rng.random((count, 2)), 1.5)
    assert np.all(result.lobe == materials.LOBE_REFLECTION | materials.LOBE_DELTA)
    np.testing.assert_allclose(result.pdf, 1.0)
    np.testing.assert_allclose(result.weight, 1.0)
    np.testing.assert_allclose(result.wi[:, 2], -cos_inside, atol=1e-12)  # stays inside
    np.testing.assert_allclose(dielectric.reflect_probability(wo, n, 1.5), 1.0)


def test_dielectric_eval_and_pdf_are_zero() -> None:
    wo, wi = _uniform_sphere(100, 14), _uniform_sphere(100, 15)
    n = _rows([0.0, 0.0, 1.0], 100)
    assert np.all(dielectric.eval(wo, wi, n, 1.5) == 0.0)
    assert np.all(dielectric.pdf(wo, wi, n, 1.5) == 0.0)


# ---------------------------------------------------------------- dispatch


def test_dispatch_by_material_type() -> None:
    count = 64
    rng = np.random.default_rng(16)
    wo = _rows(_direction(0.7), count)
    n = _rows([0.0, 0.0, 1.0], count)
    u1, u2 = rng.random(count), rng.random((count, 2))
    glossy = Material(
        "g", "coupled", diffuse=(0.5, 0.4, 0.3), specular=(0.1, 0.1, 0.1), exponent=40.0
    )
    expected = coupled.sample(wo, n, u1, u2, glossy.diffuse, glossy.specular, glossy.exponent)
    for got, want in zip(materials.sample(glossy, wo, n, u1, u2), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    white = Material("w", "lambert", albedo=(0.7, 0.7, 0.7))
    wi = materials.sample(white, wo, n, u1, u2).wi
    np.testing.assert_allclose(materials.eval(white, wo, wi, n), 0.7 / np.pi)
    np.testing.assert_allclose(materials.pdf(white, wo, wi, n), wi[:, 2] / np.pi)
    assert materials.is_delta(Material("glass", "dielectric")) and not materials.is_delta(white)


def test_unknown_material_type_is_bad_input() -> None:
    odd = Material("odd", "plastic")  # type: ignore[arg-type]
    wo = _rows(_direction(0.7), 2)
    with pytest.raises(BadInputError, match="plastic"):
        materials.sample(odd, wo, _rows([0, 0, 1.0], 2), np.zeros(2), np.zeros((2, 2)))
    with pytest.raises(BadInputError):
        materials.is_delta(odd)


def test_coupled_grazing_underflow_is_an_invalid_sample_not_an_error() -> None:
    """A normal ~1e-285 from the tangent plane of wo once raised ZeroDivisionError."""
    n = np.array([[0.0, 1.0, 5e-285]])
    wo = np.array([[0.0, 0.0, 1.0]])
    rgb = np.array([[0.5, 0.5, 0.5]])
    for u_lobe in (0.0, 0.999):
        got = coupled.sample(wo, n, np.array([u_lobe]), np.zeros((1, 2)), rgb, rgb * 0.08, 100.0)
        assert np.all(np.isfinite(got.weight)) and np.all(np.isfinite(got.pdf))
        f = coupled.eval(wo, wo[:, [1, 0, 2]] * [1, -1, 1], n, rgb, rgb * 0.08, 100.0)
        assert np.all(np.isfinite(f))
