"""Two-phase sampling: many units' auxiliary figures, a few units' simulated figures; the
estimators on synthetic populations with known totals."""

from __future__ import annotations

import numpy as np
import pytest

from streamray_des.analysis.frame_estimate import (
    StratifiedSampler,
    interval,
    stratified_total,
    two_phase_ratio,
    two_phase_total,
)

STRATA, UNITS = 2, 500


def _population(seed: int = 1) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """(x, y) per stratum: skewed sizes x and y = 1.3 x (1 + 5% noise)."""
    rng = np.random.default_rng(seed)
    x = [rng.gamma(3.0, scale, UNITS) for scale in (1.0, 2.5)]
    y = [1.3 * v * (1 + 0.05 * rng.standard_normal(UNITS)) for v in x]
    return x, y


def _two_phase(
    first: int, second: int, seed: int
) -> tuple[list[list[int]], list[list[int]], list[int]]:
    """First-phase units per stratum, the second phase's (a prefix of each), and sizes."""
    sampler = StratifiedSampler.for_units([list(range(UNITS))] * STRATA, seed)
    one: list[list[int]] = [[] for _ in range(STRATA)]
    for h, unit in sampler.draw(first):
        one[h].append(unit)
    inner = StratifiedSampler(one, [0] * STRATA)
    two: list[list[int]] = [[] for _ in range(STRATA)]
    for h, unit in inner.draw(second):
        two[h].append(unit)
    return one, two, sampler.sizes


def _columns(values: list[np.ndarray], units: list[list[int]]) -> list[list[float]]:
    return [[float(v[u]) for u in group] for v, group in zip(values, units, strict=True)]


def test_without_a_larger_first_phase_it_is_the_stratified_estimator() -> None:
    x, y = _population()
    _, two, sizes = _two_phase(12, 12, seed=4)
    ys = _columns(y, two)
    total, variance, df, _ = two_phase_total(ys, _columns(x, two), _columns(x, two), sizes)
    direct = stratified_total(ys, sizes)
    # the ratio estimate over the same units is the direct one scaled by X̂/X̂: identical
    assert total == pytest.approx(direct[0], rel=1e-12)
    assert (variance, df) == pytest.approx(direct[1:], rel=1e-12)


def test_an_exact_auxiliary_over_a_census_gives_the_exact_total() -> None:
    x, _ = _population()
    y = [2.0 * v for v in x]  # y exactly proportional to x
    one, two, sizes = _two_phase(STRATA * UNITS, 10, seed=5)
    total, variance, _, ratio = two_phase_total(
        _columns(y, two), _columns(x, two), _columns(x, one), sizes
    )
    assert ratio == pytest.approx(2.0)
    assert total == pytest.approx(sum(float(v.sum()) for v in y), rel=1e-12)
    assert variance == pytest.approx(0.0, abs=1e-6 * total)


def test_two_phase_interval_covers_the_total_and_is_narrower() -> None:
    x, y = _population()
    truth = sum(float(v.sum()) for v in y)
    covered = narrower = 0
    draws = 600
    for seed in range(draws):
        one, two, sizes = _two_phase(400, 12, seed)
        ys, xs = _columns(y, two), _columns(x, two)
        est = interval(*two_phase_total(ys, xs, _columns(x, one), sizes)[:3])
        direct = interval(*stratified_total(ys, sizes))
        covered += est.low <= truth <= est.high
        narrower += est.high - est.low < direct.high - direct.low
    assert 0.91 <= covered / draws <= 0.985
    assert narrower / draws > 0.95


def test_two_phase_ratio_covers_the_known_utilisation() -> None:
    """useful is known on every first-phase unit (its own auxiliary: no second-phase
    error); offered has a close auxiliary."""
    rng = np.random.default_rng(9)
    issue = [rng.gamma(3.0, s, UNITS) for s in (1.0, 2.0)]
    useful = [v * rng.uniform(0.2, 0.6, UNITS) for v in issue]
    offered = [v * (1.5 + 0.08 * rng.standard_normal(UNITS)) for v in issue]
    truth = sum(float(u.sum()) for u in useful) / sum(float(o.sum()) for o in offered)
    covered = 0
    widths = []
    draws = 600
    for seed in range(draws):
        one, two, sizes = _two_phase(600, 10, seed)
        top = (_columns(useful, two), _columns(useful, two), _columns(useful, one))
        bottom = (_columns(offered, two), _columns(issue, two), _columns(issue, one))
        est = two_phase_ratio(top, bottom, sizes)
        covered += est.low <= truth <= est.high
        widths.append(est.relative_halfwidth)
    assert 0.91 <= covered / draws <= 0.985
    assert float(np.median(widths)) < 0.1  # per-unit utilisation varies ±30%: far wider alone


def test_first_phase_term_takes_the_predicted_spread_from_every_first_phase_unit() -> None:
    """offered = 2 x exactly: no second-phase residual, so the whole variance is the first
    phase's, N²(1/n1 − 1/N) s²(z) with z = u − θ·offered over all n1 first-phase units (not
    the 3 simulated), at n1 − 1 degrees of freedom."""
    x = [3.0, 5.0, 4.0, 8.0, 6.0, 2.0]  # first phase: 6 of N = 10
    u = [1.0, 4.0, 1.5, 2.0, 5.0, 0.5]  # useful, known on every first-phase unit
    simulated = [0, 1, 3]
    size = 10
    top = ([[u[i] for i in simulated]], [[u[i] for i in simulated]], [u])
    bottom = ([[2 * x[i] for i in simulated]], [[x[i] for i in simulated]], [x])
    est = two_phase_ratio(top, bottom, [size])
    total_u, total_o = size * np.mean(u), size * 2 * np.mean(x)
    theta = total_u / total_o
    z = np.array(u) - theta * 2 * np.array(x)
    variance = size**2 * (1 / 6 - 1 / size) * z.var(ddof=1)
    t_975_df5 = 2.570582
    assert est.value == pytest.approx(theta, rel=1e-12)
    assert est.high - est.value == pytest.approx(t_975_df5 * variance**0.5 / total_o, rel=1e-5)
