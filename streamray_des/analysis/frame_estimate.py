"""SMARTS-style frame estimates: sample a frame's streams, simulate them, and estimate the
frame's cycles, fps, utilisation and energy with 95% confidence intervals.

**Population.** A frame is the set of its streams: every stream tile (`workloads.tracer.
image_tiles` with the core's stream size) at every sample index, N = tiles × spp units
(stream id = tile × spp + sample, `workloads.workload_format.stream_id_of`).

**Design.** Stratified random sampling without replacement. The tiles are cut, in row-major
order, into H contiguous groups (H = min(tiles, first batch // 2), so every stratum starts with
two units); stratum h holds the N_h (tile, sample) units of its tiles. Units are drawn from a
seeded random permutation of each stratum; the first 2H draws go round-robin (two per
stratum), each later draw goes to the stratum with the smallest n_h / N_h (proportional
allocation that only ever grows, so batches extend the sample).

**Measurement.** Each sampled stream is simulated alone on one core (`core.cores = 1`, the same
machine otherwise). Its *steady* cycles y = cycles − its first, unoverlapped fill (in a frame
the fill of a stream overlaps the previous stream's steps: double buffering); its steady
energy is the energy over those y cycles (dynamic + leakage/background over y); the fill's
cycles and energy are kept apart.

**Second stage (optional).** A drawn stream may itself be sampled: `WindowPlan` cuts it into
windows of equal work, draws some with probability proportional to work and measures each as
the marginal cost of simulating it after a short warm-up (`measure_windows`, used through
`windowed_population` and by `experiments/`). The stream's figures are then Hansen–Hurwitz
estimates, and the frame's intervals drop the finite-population correction (the
with-replacement formula over estimated stream totals carries the second stage's variance).

**Estimators.** A frame total (steady core-cycles, energy, busy and stall cycles, op counts,
...) is the stratified estimator Ŷ = Σ_h N_h ȳ_h with variance
V = Σ_h N_h² (1 − n_h/N_h) s_h² / n_h (finite-population correction), and its 95% interval is
Ŷ ± t·√V with Student's t at the Satterthwaite degrees of freedom. Utilisation per stage
(T/I/S, secondary rays) is the combined ratio estimator R = Û / Ô of useful over offered
lane-cycles, with the linearised variance (the same formula on residuals u − R·o, over Ô²).
With every unit sampled, V = 0 and the figures are the exact totals.

**Two phases (optional, `FirstPhase`; used by `experiments/`).** Tracing a stream costs
about 1/300 of simulating it, so many streams (the first phase, a stratified sample) are
traced and reduced to auxiliary figures known without simulation (`streamray_des.
auxiliary`: work, issue cycles, exact useful lane-cycles, ...), and a subsample of them (an
SRS of each stratum's first-phase units) is simulated. Each total is then a regression
estimate Ŷ = Ŷ₂ + B·(X̂₁ − X̂₂) on its auxiliary (`AUXILIARY_OF`; with one auxiliary it is
the ratio estimator (Σ y / Σ x) · X̂₁), with Cochran's two-phase variance
V = Σ_h N_h² [(1/n1_h − 1/N_h) s²_y + (1/n2_h − 1/n1_h) g² s²_e] on the residuals
e = y − B·x (`two_phase_total`; g = X̂₁/X̂₂, the g-weight). A stream's steady cycles are
within about 2–3% of proportional to its work (its y/x varies that little where y varies
20–30%), so the frame's interval shrinks about tenfold at the same simulation cost. A
stage's offered lane-cycles are regressed on two figures (its work and its useful
lane-cycles), since a step's held cycles are not proportional to its issue cycles. The
first phase's s²_y is estimated with the predicted part's spread taken from every
first-phase unit (`_linearised_variance`). The
steady energy is estimated in two parts (`_steady_energy`): the time-driven part follows the
cycles' auxiliary, the dynamic part the issue cycles. Utilisation is the ratio of two such
totals; its numerator (useful lane-cycles) is exact on every first-phase stream.

**Cores and fps.** The frame's streams are shared by `core.cores` = C identical cores, each
taking the next stream when it starts a fill. Frame cycles = f̄ + Ŷ / C, where f̄ is the mean
first-fill time (one unoverlapped fill per core). This assumes the work queue balances the
cores (the tail, at most one stream, is ignored) and the cores do not slow each other through
the shared DRAM (each sampled stream had the DRAM to itself). fps = clock / frame cycles for
the sampled frame; when the sampled frame is not `ArchConfig.frame`, the time is scaled by the
ratio of camera rays, as `streamray_des.analysis.results` does. The fps interval maps the cycles
interval through that decreasing function. Energy = Ê_steady + C · (mean fill energy).

**Domains.** The t interval is symmetric and ignores its figure's domain; with few streams
(two: t = 12.7 at one degree of freedom) it crosses it. Each end is then moved to the
domain's (`Interval.within`, marked ``bounded``): a total is at least what the simulated
streams themselves hold (when simulated whole), a utilisation lies in [0, 1]. A stratum
with one simulated stream gives no variance: the interval is NaN (``null`` in the JSON).
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from components.energy import block_rows, energy_inputs
from components.fast_compute import request_phases
from components.kernel_control import ComputeParams, useful_lane_cycles
from components.messages import MaskedKernelRequest
from streamray_des.analysis.results import COMPUTE_KINDS, stage_cycles
from streamray_des.kernel.errors import BadInputError
from streamray_des.kernel.limits import DEFAULT_LEAF_SIZE
from streamray_des.kernel.outputs import Staging, check_output_dir, dumps_strict
from streamray_des.kernel.params import apply_overrides
from streamray_des.kernel.trace import Cause
from streamray_des.machine.replay import (
    StepJob,
    StreamJob,
    recording_tracer,
    stream_job,
)
from streamray_des.machine.system import MachineRun, microcode_for, run_machine
from workloads.recorder import STAGE_NAMES as STAGES
from workloads.workload_format import FIRST_SECONDARY_GENERATION

#: Units simulated before the first look at the interval (and per later batch).
DEFAULT_BATCH = 16


# =============================================================================== statistics
def _t_central_mass(t: float, df: float) -> float:
    """P(|T| <= t) for Student's t with `df` degrees of freedom (Simpson's rule on the
    density; 2000 panels, far below the bisection's tolerance)."""
    log_norm = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    panels = 2000
    x = np.linspace(0.0, t, panels + 1)
    weights = np.where(np.arange(panels + 1) % 2 == 1, 4.0, 2.0)
    weights[0] = weights[-1] = 1.0
    density = np.exp(log_norm - (df + 1) / 2 * np.log1p(x * x / df))
    return float(2 * (weights @ density) * (t / panels) / 3)


def _t_quantile_975(df: float) -> float:
    """Two-sided 95% Student t quantile: bisection on the central mass for df < 100 (any real
    df, as Satterthwaite's gives), the Cornish–Fisher expansion (A&S 26.7.5) beyond."""
    z = 1.959963984540054
    if not math.isfinite(df):
        return z
    if df < 100:
        low, high = z, 20.0 if df >= 1 else 1e4
        while high - low > 1e-7 and _t_central_mass(high, df) < 0.95:
            high *= 2
        for _ in range(60):
            middle = (low + high) / 2
            if _t_central_mass(middle, df) < 0.95:
                low = middle
            else:
                high = middle
        return (low + high) / 2
    g1 = (z**3 + z) / 4
    g2 = (5 * z**5 + 16 * z**3 + 3 * z) / 96
    g3 = (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / 384
    return z + g1 / df + g2 / df**2 + g3 / df**3


@dataclass(frozen=True)
class Interval:
    """An estimate and its 95% interval (low == high == value when exact; NaN when the sample
    cannot give a variance). `bounded`: an end was moved to the figure's domain (`within`)."""

    value: float
    low: float
    high: float
    bounded: bool = False

    @property
    def known(self) -> bool:
        """True when the sample gave an interval (a variance)."""
        return not (math.isnan(self.low) or math.isnan(self.high))

    @property
    def relative_halfwidth(self) -> float:
        if not self.known:
            return math.inf
        if self.value == 0:
            return 0.0 if self.low == self.high else math.inf
        return (self.high - self.low) / (2 * abs(self.value))

    def within(self, lowest: float, highest: float = math.inf) -> Interval:
        """This interval with its ends moved into the figure's domain [lowest, highest]: a
        total of non-negative figures is at least what the sample itself holds, a
        utilisation lies in [0, 1]. The symmetric t interval ignores the domain, and with few
        streams it crosses it (two streams: t = 12.7 at one degree of freedom)."""
        if not self.known:
            return self
        low, high = max(self.low, lowest), min(self.high, highest)
        moved = low != self.low or high != self.high
        return Interval(self.value, low, high, self.bounded or moved)

    def as_list(self) -> list[float | None]:
        return [None if math.isnan(v) else v for v in (self.low, self.high)]


def stratified_total(
    values: Sequence[Sequence[float]], sizes: Sequence[int], fpc: bool = True
) -> tuple[float, float, float]:
    """(Ŷ, V, df): stratified total, its variance with the finite-population correction, and
    Satterthwaite degrees of freedom, from per-stratum sampled values and stratum sizes.
    V is NaN when a stratum with unsampled units has fewer than two samples. `fpc=False`
    drops the correction: the values are themselves estimates (a unit's windows were
    sampled), and the with-replacement formula then carries their own variance too."""
    if any(not sample and size for sample, size in zip(values, sizes, strict=True)):
        return math.nan, math.nan, math.nan
    total = _expanded(values, sizes)
    no_residual = [[0.0] * len(sample) for sample in values]
    first = [len(sample) for sample in values]
    return (total, *two_phase_variance(values, no_residual, first, sizes, fpc))


def _expanded(values: Sequence[Sequence[float]], sizes: Sequence[int]) -> float:
    """Σ_h N_h · mean(values_h) over the strata with values."""
    return sum(n * float(np.mean(v)) for v, n in zip(values, sizes, strict=True) if len(v))


def two_phase_variance(
    spread: Sequence[Sequence[float]],
    residuals: Sequence[Sequence[float]],
    first: Sequence[int],
    sizes: Sequence[int],
    fpc: bool = True,
    predicted: Sequence[tuple[float, float]] | None = None,
) -> tuple[float, float]:
    """(V, df) of a (linearised) two-phase stratified estimator.

    Stratum h holds N_h units (`sizes`); n1_h of them are in the first phase (`first`), and
    the second-phase values come from an SRS of n2_h of those. `spread` are the second
    phase's values of the estimator's linearised variable z, `residuals` those of the
    ratio's residuals d = y − R·x (Cochran's two-phase ratio estimator):

        V = Σ_h N_h² [ (1/n1_h − 1/N_h) s²(z)_h + (1/n2_h − 1/n1_h) s²(d)_h ]

    (`fpc=False` drops the 1/N_h). With n1_h = n2_h it is the stratified estimator's
    variance.

    `predicted`, per stratum (s²₁(ẑ), s²₂(ẑ)): the spread of z's predicted part over the
    first and the second phase's units. S²(z) is then estimated as s²(z) − s²₂(ẑ) + s²₁(ẑ)
    (≥ 0; `_linearised_variance` says why). df: Satterthwaite's, each stratum's term with
    n2_h − 1 degrees of freedom (with `predicted`, the part of its first-phase term that
    s²₁(ẑ) gives, n1_h − 1). V is NaN when a stratum that needs a variance has fewer than
    two second-phase values."""
    variance = 0.0
    df_denominator = 0.0
    for h, (z, d, n1, size) in enumerate(zip(spread, residuals, first, sizes, strict=True)):
        n = len(z)
        phase_one = 1 / n1 - (1 / size if fpc else 0.0) if n1 else 0.0
        phase_two = 1 / n - 1 / n1 if n and n1 else 0.0
        if phase_one <= 1e-15 and phase_two <= 1e-15:
            continue
        if n < 2:
            return math.nan, math.nan
        s2_z = s2_first = float(np.var(z, ddof=1))
        split = predicted is not None and n1 > n  # phase 1 knows more units than phase 2
        if split:
            first_spread, second_spread = predicted[h]  # type: ignore[index]
            s2_z = max(s2_z - second_spread + first_spread, 0.0)
            s2_first = min(first_spread, s2_z)
        term = size**2 * (
            max(phase_one, 0.0) * s2_z + max(phase_two, 0.0) * float(np.var(d, ddof=1))
        )
        variance += term
        if not split:
            df_denominator += term**2 / (n - 1)
        else:  # the first phase's part, on n1 units; the rest, on n
            known = size**2 * max(phase_one, 0.0) * s2_first
            df_denominator += known**2 / max(n1 - 1, 1) + (term - known) ** 2 / (n - 1)
    df = variance**2 / df_denominator if df_denominator > 0 else math.inf
    return variance, df


def two_phase_total(
    values: Sequence[Sequence[float]],
    aux: Sequence[Sequence[Any]],
    first_aux: Sequence[Any],
    sizes: Sequence[int],
    fpc: bool = True,
) -> tuple[float, float, float, np.ndarray]:
    """(Ŷ, V, df, B): the two-phase regression (GREG) estimate of a population total.

    `values` are the simulated units' figures y per stratum, `aux` their auxiliary figures
    x (a number, or p numbers, per unit; the first is the unit's size), `first_aux` those of
    every first-phase unit (a superset). B is the weighted least-squares fit of y on x over
    the second phase (weights N_h / n_h over the size x₀: with one auxiliary,
    B = Σ_h N_h ȳ_h / Σ_h N_h x̄_h, the ratio estimator), and
    Ŷ = Σ_h N_h ȳ_h + B · (X̂₁ − X̂₂), X̂ the first and second phases' expanded totals of x.
    The residuals y − B·x, over 1 − leverage, give the second phase's variance term
    (`_linearised_variance`). Without a usable auxiliary (x = 0)
    B = 0: the direct stratified estimate."""
    fitted = _regress(values, aux, first_aux, sizes)
    variance, df = _linearised_variance([(1.0, (values, aux, first_aux), fitted)], sizes, fpc)
    return fitted.total, variance, df, fitted.fit


#: Leverage above which a unit's residual is not inflated further (h → 1: the unit alone
#: fixes a coefficient, and its residual → 0 with it).
MAX_LEVERAGE = 0.99


@dataclass(frozen=True)
class _Regression:
    """One total's fit (`two_phase_total`): Ŷ, B, the g-weight X̂₁/X̂₂ of the size figure
    (1 without a fit), and per stratum each second-phase unit's leverage h_ii in the fit."""

    total: float
    fit: np.ndarray
    g: float
    leverage: tuple[np.ndarray, ...] = ()


def _regress(
    values: Sequence[Sequence[float]],
    aux: Sequence[Sequence[Any]],
    first_aux: Sequence[Any],
    sizes: Sequence[int],
) -> _Regression:
    """The point estimate and fit of `two_phase_total` (no variance)."""
    if any(not sample and size for sample, size in zip(values, sizes, strict=True)):
        return _Regression(math.nan, np.zeros(0), 1.0)
    x2 = [_matrix(x) for x in aux]
    x1 = [_matrix(x) for x in first_aux]
    width = next((m.shape[1] for m in x2 + x1 if m.size), 1)
    normal = np.zeros((width, width))
    right = np.zeros(width)
    weights = []
    for y, x, size in zip(values, x2, sizes, strict=True):
        unit_size = np.where(x[:, 0] > 0, x[:, 0], 1.0)
        weights.append(size / max(len(y), 1) / unit_size)
        if len(y):
            normal += (x * weights[-1][:, None]).T @ x
            right += (x * weights[-1][:, None]).T @ np.asarray(y, np.float64)
    fit = np.linalg.lstsq(normal, right, rcond=None)[0] if normal.any() else np.zeros(width)
    first_total, second_total = _expanded_rows(x1, sizes, width), _expanded_rows(x2, sizes, width)
    total = _expanded(values, sizes) + float(fit @ (first_total - second_total))
    g = first_total[0] / second_total[0] if fit.any() and second_total[0] > 0 else 1.0
    inverse = np.linalg.pinv(normal) if fit.any() else np.zeros((width, width))
    leverage = tuple(
        np.clip(w * np.einsum("ij,jk,ik->i", x, inverse, x), 0.0, MAX_LEVERAGE)
        for x, w in zip(x2, weights, strict=True)
    )
    return _Regression(total, fit, float(g), leverage)


def _matrix(rows: Sequence[Any]) -> np.ndarray:
    """Per-unit auxiliary figures as an (n, p) array (a number per unit: p = 1)."""
    array = np.asarray(rows, np.float64)
    return array.reshape(len(rows), -1) if array.size else np.zeros((0, 1))


def _expanded_rows(rows: Sequence[np.ndarray], sizes: Sequence[int], width: int) -> np.ndarray:
    """Σ_h N_h · (column means of rows_h) over the strata with rows."""
    out = np.zeros(width)
    for x, n in zip(rows, sizes, strict=True):
        if len(x):
            out += n * x.mean(axis=0)
    return out


#: (values, aux, first_aux) of one total, per stratum (`two_phase_total`).
Columns = tuple[Sequence[Sequence[float]], Sequence[Sequence[Any]], Sequence[Any]]


def two_phase_ratio(
    numerator: Columns,
    denominator: Columns,
    sizes: Sequence[int],
    fpc: bool = True,
) -> Interval:
    """95% interval of Y_top / Y_bottom, each total a `two_phase_total` given as (values,
    aux, first_aux). Linearised: z = y_top − θ·y_bottom and
    d = (y_top − B_top·x_top) − θ·(y_bottom − B_bottom·x_bottom), over Ŷ_bottom²."""
    top, bottom = _regress(*numerator, sizes), _regress(*denominator, sizes)
    if not bottom.total or math.isnan(bottom.total):
        if bottom.total == 0:
            return Interval(1.0, 1.0, 1.0)
        return Interval(math.nan, math.nan, math.nan)
    theta = top.total / bottom.total
    terms = [(1.0, numerator, top), (-theta, denominator, bottom)]
    return _linearised_interval(theta, terms, sizes, fpc, bottom.total)


def two_phase_sum(
    parts: Sequence[tuple[float, Columns]], sizes: Sequence[int], fpc: bool = True
) -> Interval:
    """95% interval of Σ_j c_j Y_j, each total a `two_phase_total` given as (c_j, (values,
    aux, first_aux)): each part carried out by its own auxiliary figures."""
    terms = [(c, columns, _regress(*columns, sizes)) for c, columns in parts]
    value = sum(c * fitted.total for c, _, fitted in terms)
    return _linearised_interval(value, terms, sizes, fpc, 1.0)


def _linearised_interval(
    value: float,
    terms: Sequence[tuple[float, Columns, _Regression]],
    sizes: Sequence[int],
    fpc: bool,
    divisor: float,
) -> Interval:
    """The interval of an estimate whose error is Σ_j c_j (Ŷ_j − Y_j) / divisor, for terms
    (c_j, columns_j, fit_j): z = Σ c_j y_j and d = Σ c_j (y_j − B_j·x_j) per unit."""
    if math.isnan(value):
        return Interval(value, math.nan, math.nan)
    variance, df = _linearised_variance(terms, sizes, fpc)
    if math.isnan(variance):
        return Interval(value, math.nan, math.nan)
    half = _t_quantile_975(df) * math.sqrt(variance) / abs(divisor) if variance > 0 else 0.0
    return Interval(value, value - half, value + half)


def _linearised_variance(
    terms: Sequence[tuple[float, Columns, _Regression]], sizes: Sequence[int], fpc: bool
) -> tuple[float, float]:
    """(V, df) of Σ_j c_j Ŷ_j for terms (c_j, columns_j, fit_j): z = Σ c_j y_j and
    d = Σ c_j g_j (y_j − B_j·x_j) / (1 − h_j) per unit, where g_j = X̂₁/X̂₂ of the term's
    size figure (the g-weight: the sample's residuals at the first phase's size) and h_j the
    unit's leverage in the term's fit. Dividing by 1 − h (HC3, close to the jackknife) makes
    each residual the unit's error as if it had been left out of the fit: a fit on two
    auxiliary figures from 8 streams otherwise leaves residuals too small (on a 64-stream
    cornell census at N = 12, 8 streams drawn 300 times: coverage of the 95% utilisation
    intervals T/I/S 89/90/83% with the (n − 1)/(n − p) scale it replaces, 96/95/91% with
    HC3).

    The first phase's term needs S²(z), the spread of z over the whole stratum. Its
    predicted part ẑ = Σ c_j B_j·x_j is known on every first-phase unit, so S²(z) is
    estimated as s²₂(z) − s²₂(ẑ) + s²₁(ẑ) (phase 2's spread of z, with its predicted part's
    spread taken from phase 1's n1 units instead of phase 2's few; ≥ 0): the same figure in
    expectation, but far steadier when z is mostly predicted (a dozen simulated streams
    guess the spread of a stage's per-stream utilisation poorly; a thousand traced ones
    give it)."""
    spread: list[list[float]] = []
    residuals: list[list[float]] = []
    predicted: list[tuple[float, float]] = []
    for h in range(len(sizes)):
        z = d = np.zeros(len(terms[0][1][0][h]))
        z2 = np.zeros(len(z))  # ẑ on the second phase's units
        z1 = np.zeros(len(terms[0][1][2][h]))  # ẑ on the first phase's units
        for coefficient, (values, aux, first_aux), fitted in terms:
            y = np.asarray(values[h], np.float64)
            z = z + coefficient * y
            if len(y):
                fit = _matrix(aux[h]) @ fitted.fit
                d = d + coefficient * fitted.g * (y - fit) / (1.0 - fitted.leverage[h])
                z2 = z2 + coefficient * fit
                if len(first_aux[h]):
                    z1 = z1 + coefficient * (_matrix(first_aux[h]) @ fitted.fit)
        spread.append(z.tolist())
        residuals.append(d.tolist())
        if len(z) > 1 and len(z1) > 1:
            predicted.append((float(np.var(z1, ddof=1)), float(np.var(z2, ddof=1))))
        else:
            predicted.append((0.0, 0.0))
    first = [len(x) for x in terms[0][1][2]]
    return two_phase_variance(spread, residuals, first, sizes, fpc, predicted)


def interval(total: float, variance: float, df: float, scale: float = 1.0) -> Interval:
    """The 95% interval of ``scale · total`` (Student t at ``df``)."""
    value = scale * total
    if math.isnan(variance):
        return Interval(value, math.nan, math.nan)
    half = abs(scale) * _t_quantile_975(df) * math.sqrt(variance) if variance > 0 else 0.0
    return Interval(value, value - half, value + half)


def total_interval(
    values: Sequence[Sequence[float]], sizes: Sequence[int], fpc: bool = True
) -> Interval:
    """95% interval of a population total (stratified estimator)."""
    return interval(*stratified_total(values, sizes, fpc))


def ratio_interval(
    numerators: Sequence[Sequence[float]],
    denominators: Sequence[Sequence[float]],
    sizes: Sequence[int],
    fpc: bool = True,
) -> Interval:
    """95% interval of Σ numerator / Σ denominator over the population (combined ratio
    estimator, linearised variance)."""
    return two_phase_ratio(
        (numerators, numerators, numerators), (denominators, denominators, denominators),
        sizes, fpc,
    )  # fmt: skip


# =============================================================================== the design
@dataclass
class StratifiedSampler:
    """Strata of (tile, sample) units and the seeded order units are drawn in."""

    strata: list[list[int]]  # unit (stream) ids per stratum, in draw order
    drawn: list[int] = field(default_factory=list)  # units drawn so far per stratum

    @classmethod
    def for_frame(cls, tiles: int, spp: int, strata: int, seed: int) -> StratifiedSampler:
        """H = `strata` contiguous groups of tiles (row-major); units tile × spp + sample."""
        if tiles < 1 or spp < 1:
            raise ValueError("a frame has at least one tile and one sample")
        count = max(1, min(tiles, strata))
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x534D52]))
        groups = []
        for h in range(count):
            lo, hi = h * tiles // count, (h + 1) * tiles // count
            units = np.arange(lo * spp, hi * spp, dtype=np.int64)
            groups.append([int(u) for u in rng.permutation(units)])
        return cls(groups, [0] * count)

    @classmethod
    def for_units(cls, groups: Sequence[Sequence[int]], seed: int) -> StratifiedSampler:
        """Strata given as lists of unit ids (drawn in a seeded random order)."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x534D52]))
        shuffled = [[int(u) for u in rng.permutation(np.asarray(g, np.int64))] for g in groups]
        return cls(shuffled, [0] * len(shuffled))

    @property
    def sizes(self) -> list[int]:
        return [len(g) for g in self.strata]

    @property
    def population(self) -> int:
        return sum(self.sizes)

    @property
    def sampled(self) -> int:
        return sum(self.drawn)

    def draw(self, count: int) -> list[tuple[int, int]]:
        """The next `count` (stratum, unit) draws (fewer when the population runs out)."""
        out: list[tuple[int, int]] = []
        sizes = self.sizes
        for _ in range(count):
            open_strata = [h for h in range(len(sizes)) if self.drawn[h] < sizes[h]]
            if not open_strata:
                break
            short = [h for h in open_strata if self.drawn[h] < 2]
            if short:
                h = min(short, key=lambda s: (self.drawn[s], s))
            else:
                h = min(open_strata, key=lambda s: (self.drawn[s] / sizes[s], s))
            out.append((h, self.strata[h][self.drawn[h]]))
            self.drawn[h] += 1
        return out


# =============================================================================== measuring
@dataclass(frozen=True)
class StreamMeasure:
    """One stream simulated alone on one core: additive figures (units in the names)."""

    stream_id: int
    steady_cycles: float
    fill_cycles: float
    steady_energy_pj: float
    fill_energy_pj: float
    busy_cycles: float
    stall_cycles: dict[str, float]
    useful: dict[str, float]  # secondary-ray useful lane-cycles per stage
    offered: dict[str, float]  # secondary-ray offered lane-cycles per stage
    op_counts: dict[str, float]
    buffer_hits: float
    buffer_accesses: float
    rays: float
    primary_rays: float
    generation_rays: tuple[float, ...] = ()
    windowed: bool = False  # True: the steady figures are estimates from sampled windows
    dram_standby_pj: float = 0.0  # the DRAM's standby energy within steady_energy_pj
    dram_refresh_pj: float = 0.0  # the DRAM's refresh energy within steady_energy_pj
    steady_leakage_pj: float = 0.0  # the core's leakage within steady_energy_pj (∝ cycles)
    steady_dram_pj: float = 0.0  # the DRAM's energy within steady_energy_pj
    fill_dram_pj: float = 0.0  # the DRAM's energy within fill_energy_pj
    #: secondary-ray oracle lane counts per stage: Σ n_in and Σ N·⌈n_in/N⌉ (no simulation)
    oracle_used: dict[str, float] = field(default_factory=dict)
    oracle_offered: dict[str, float] = field(default_factory=dict)
    #: secondary-ray lane-cycles of issued work and operand stalls per stage (the paper
    #: utilisation's denominator, `streamray_des.analysis.results`)
    paper_offered: dict[str, float] = field(default_factory=dict)
    #: secondary-ray lane-cycles per stage of the issued work alone (N × issue cycles,
    #: partition and spill included) and of the kernels' own issue slots (N × (issue −
    #: partition) cycles): the paper utilisation's denominator without its operand stalls,
    #: and without its partition too (the machine with no stalls)
    issue_offered: dict[str, float] = field(default_factory=dict)
    kernel_offered: dict[str, float] = field(default_factory=dict)
    #: the whole run's energy per block (pJ; fill included, the DRAM as "dram")
    block_energy_pj: dict[str, float] = field(default_factory=dict)
    #: the whole run's counters by name (one core: no core prefix), and their (unit,
    #: description)
    counters: dict[str, float] = field(default_factory=dict)
    counter_docs: dict[str, tuple[str, str]] = field(default_factory=dict, repr=False)


class _Counters:
    """A run's counters (`MachineRun.counters`) as (name, value) pairs, read many times by
    one measure: sums as the frame's column sums (`_sum`)."""

    def __init__(self, table: Any) -> None:
        self.pairs = list(zip(map(str, table["name"]), table["value"].tolist(), strict=True))
        self.dram = [(n, v) for n, v in self.pairs if n.startswith("dram.")]
        self.core = [(n, v) for n, v in self.pairs if not n.startswith(("link.", "dram."))]

    def total(self, suffix: str) -> float:
        """Σ of the counters whose name ends with `suffix`."""
        return _sum([v for n, v in self.pairs if n.endswith(suffix)])


def _sum(values: Sequence[float]) -> float:
    """Σ `values` as a float64 frame column sums them (numpy's pairwise sum)."""
    return float(np.sum(np.asarray(values, dtype=np.float64)))


def _energy_pj(
    counters: _Counters, cycles: int, arch: Any
) -> tuple[float, float, dict[str, float]]:
    """(energy, of which the core's leakage, {block: energy}) of the run (every block + the
    DRAM, "dram" in the dict) as if it lasted `cycles` core cycles, priced with `arch`'s
    energy figures (pJ)."""
    clock = arch.clock()
    inputs = energy_inputs(arch)
    core = block_rows(
        counters.core, cycles, clock, table=inputs.table, areas=inputs.areas, config=inputs.config
    )
    dram = block_rows(counters.dram, cycles, clock, table=inputs.table, config=inputs.config)
    blocks = {block: energy for block, _, _, _, energy, _ in core}
    blocks["dram"] = _sum([energy for _, _, _, _, energy, _ in dram])
    total = _sum([energy for _, _, _, _, energy, _ in core]) + blocks["dram"]
    return total, _sum([leakage for _, _, _, leakage, _, _ in core]), blocks


def oracle_lanes(steps: Iterable[StepJob], lanes: int) -> tuple[dict[str, float], ...]:
    """(used, offered) secondary-ray lanes per stage of `steps` at `lanes` lanes: Σ n_in and
    Σ N·⌈n_in/N⌉, the oracle utilisation's terms (`workloads.utilization`)."""
    used = dict.fromkeys(STAGES, 0.0)
    offered = dict.fromkeys(STAGES, 0.0)
    for step in steps:
        if step.generation < FIRST_SECONDARY_GENERATION:
            continue
        n_in = len(step.ray_ids)
        used[STAGES[step.stage]] += n_in
        offered[STAGES[step.stage]] += lanes * -(-n_in // lanes)
    return used, offered


def simulated_config(arch: Any) -> Any:
    """What a stream's simulation reads of `arch`: all of it but the cores (a stream is
    simulated alone on one core) and the energy figures (`components.energy` prices the
    run's counters afterwards; no block reads them). Configurations alike here simulate
    alike: `measure_each` simulates them once."""
    return replace(apply_overrides(arch, ["core.cores=1"]), energy=type(arch.energy)())


def plan_config(arch: Any) -> ComputeParams:
    """What kernel control's plans of a stream depend on (`ComputeParams`). A process keeps
    the compiled plans of its last configurations (`components.fast_compute.plan_cache_for`),
    so a stream measured at configurations alike here one after another compiles its plans
    once: compiling a conf 64x64 stream's ~5,000 costs about a quarter of simulating it."""
    return ComputeParams.from_arch(arch)


def measure_stream(job: StreamJob, arch: Any, mode: str = "fast") -> StreamMeasure:
    """Simulate `job` alone on one core of `arch` and take its additive figures."""
    return measure_each(job, [arch], mode)[0]


def measure_each(
    item: StreamJob | StreamWindows, archs: Sequence[Any], mode: str = "fast"
) -> list[StreamMeasure]:
    """`measure_windows(item, arch, mode)` at each of `archs`, which must simulate alike
    (one `simulated_config`): each stream or window is simulated once and priced at each."""
    if not archs:
        return []
    simulated = simulated_config(archs[0])
    for arch in archs[1:]:
        if simulated_config(arch) != simulated:
            raise ValueError("measure_each: the configurations do not simulate alike")

    def runs(job: StreamJob) -> list[StreamMeasure]:
        run = run_machine(simulated, [job], mode)
        return [_stream_measure(job, run, arch) for arch in archs]

    if isinstance(item, StreamJob):
        return runs(item)
    fills = runs(item.fill)
    windows = [(weight, runs(both), runs(warm)) for weight, warm, both in item.windows]
    out = []
    for i, arch in enumerate(archs):
        terms = [(1.0, fills[i])]
        terms += [(w, _window_marginal(both[i], warm[i], arch)) for w, both, warm in windows]
        estimate = _weighted_sum(terms, windowed=True)
        used, possible = oracle_lanes(item.steps, arch.core.simd_width)
        out.append(
            replace(
                estimate,
                useful=secondary_useful(item.steps, arch),
                oracle_used=used,
                oracle_offered=possible,
            )
        )
    return out


def _stream_measure(job: StreamJob, run: MachineRun, arch: Any) -> StreamMeasure:
    """The additive figures of `run` (`job` simulated alone on one core), priced with
    `arch`'s energy figures."""
    one = apply_overrides(arch, ["core.cores=1"])
    log = run.cores[0].log
    fill = int(log.first_fill_wait)
    steady = int(run.cycles) - fill
    counted = _Counters(run.counters)
    full_energy, _, blocks = _energy_pj(counted, int(run.cycles), one)
    steady_energy, steady_leakage, steady_blocks = _energy_pj(counted, steady, one)
    steady_dram = steady_blocks["dram"]
    causes = {k: float(v) for k, v in run.cores[0].kernel_causes.items()}
    busy = causes.pop(Cause.BUSY.value, 0.0)
    swap = Cause.BUFFER_SWAP_WAIT.value
    causes[swap] = causes.get(swap, 0.0) + float(log.swap_wait)
    accounted = busy + sum(causes.values())
    causes[Cause.IDLE.value] = causes.get(Cause.IDLE.value, 0) + steady - accounted
    lanes = one.core.simd_width
    stages = stage_cycles(log.steps, run.cores[0].kernel_causes, one)
    secondary = {s: stages.get((s, "secondary"), {}) for s in STAGES}
    offered = {s: row.get("offered_lane_cycles", 0.0) for s, row in secondary.items()}
    paper_offered = {s: row.get("paper_offered_lane_cycles", 0.0) for s, row in secondary.items()}
    issue_offered = {s: row.get("issue_offered_lane_cycles", 0.0) for s, row in secondary.items()}
    kernel_offered = {s: row.get("kernel_offered_lane_cycles", 0.0) for s, row in secondary.items()}
    kinds = (*COMPUTE_KINDS, "load", "store", "scatter_gather")
    ops = {k: counted.total(f".ops_{k}") for k in kinds}
    ops["partition"] = counted.total(".ops_partition")
    hits = counted.total("ray_buffer.hits")
    misses = counted.total("ray_buffer.misses")
    refresh = counted.total("dram.refreshes") * _refresh_pj(one)
    standby = counted.total("dram.energy_pj") - _dram_command_pj(counted, one) - refresh
    used, possible = oracle_lanes(job.steps, lanes)
    table = run.counters
    counters = dict(counted.pairs)
    docs = {
        str(n): (str(u), str(d))
        for n, u, d in zip(table["name"], table["unit"], table["description"], strict=True)
    }
    return StreamMeasure(
        stream_id=job.stream_id,
        steady_cycles=float(steady),
        fill_cycles=float(fill),
        steady_energy_pj=steady_energy,
        fill_energy_pj=full_energy - steady_energy,
        busy_cycles=busy,
        stall_cycles={k: float(v) for k, v in causes.items()},
        useful=secondary_useful(job.steps, one),
        offered=offered,
        paper_offered=paper_offered,
        issue_offered=issue_offered,
        kernel_offered=kernel_offered,
        op_counts=ops,
        buffer_hits=hits,
        buffer_accesses=hits + misses,
        rays=float(job.traced_rays),
        primary_rays=float(job.primary_rays),
        dram_standby_pj=standby,
        dram_refresh_pj=refresh,
        steady_leakage_pj=steady_leakage,
        oracle_used=used,
        oracle_offered=possible,
        block_energy_pj=blocks,
        steady_dram_pj=steady_dram,
        fill_dram_pj=blocks["dram"] - steady_dram,
        counters=counters,
        counter_docs=docs,
    )


def secondary_useful(steps: Iterable[StepJob], arch: Any) -> dict[str, float]:
    """Useful lane-cycles of `steps`' secondary-ray steps per stage on `arch`, from kernel
    control's plans (`useful_lane_cycles`): known without simulating. A step's figure
    depends on its kernel, rays in and rays active (the partition is not useful work), and
    on its mask only when the partition is fused into the test phase (`_step_useful`)."""
    params = ComputeParams.from_arch(arch)
    fused = params.control.partition_schedule == "fused"
    known: dict[tuple[Any, ...], int] = {}  # this call's memo: no hash of `params` per step
    useful = dict.fromkeys(STAGES, 0.0)
    for step in steps:
        if step.generation < FIRST_SECONDARY_GENERATION:
            continue
        key = (step.kernel, len(step.ray_ids), step.mask.count(True), step.mask if fused else ())
        lanes = known.get(key)
        if lanes is None:
            lanes = known[key] = _step_useful(params, *key)
        useful[STAGES[step.stage]] += lanes
    return useful


@functools.lru_cache(maxsize=1 << 16)
def _step_useful(
    params: ComputeParams, kernel: str, n_in: int, active: int, mask: tuple[bool, ...]
) -> int:
    """`useful_lane_cycles` of one step of `kernel` with `n_in` rays, `active` of them kept
    by verdicts `mask` (() : the first `active`), kept across one machine's streams."""
    request = MaskedKernelRequest(0, kernel, n_in, active, mask)
    phases = request_phases(params, microcode_for(params), request)  # a run's, if it planned it
    return useful_lane_cycles(phases, n_in)


def _refresh_pj(arch: Any) -> float:
    return float(arch.dram.energy_per_command_pj()["refresh"]) if arch.dram.refresh else 0.0


def _dram_command_pj(counters: _Counters, arch: Any) -> float:
    """The DRAM's activate, read and write energy in the run (pJ). A write request is one
    burst; the other bursts are reads."""
    energy = arch.dram.energy_per_command_pj()
    writes = counters.total("dram.writes")
    reads = counters.total("dram.bursts") - writes
    activates = counters.total("dram.activates")
    return activates * energy["activate"] + reads * energy["read"] + writes * energy["write"]


def dram_refresh_pj_per_cycle(arch: Any) -> float:
    """The long-run refresh energy per core cycle (pJ): one REF per rank every tREFI."""
    dram = arch.dram
    period_ns = dram.tREFI * dram.tck_ns
    return _refresh_pj(arch) * dram.channels * dram.ranks / period_ns / arch.core.clock_mhz * 1e3


# =============================================================================== windows
@dataclass(frozen=True)
class WindowPlan:
    """Second-stage sampling inside a stream (SMARTS's measurement units).

    The stream's steps are cut into windows of consecutive steps of about equal *work*: a
    step's work is the issue cycles its kernel's micro-code needs for its SIMD groups on the
    paper machine at `lanes` lanes (`kernel_issue_costs`) plus `step_overhead` cycles (phase
    drains, barriers and stream-control sequencing). Equal work makes the windows' cycles
    nearly equal, so few of them estimate a stream well. `lanes` and `step_overhead` only
    shape the windows: any values leave the estimate unbiased. Shading windows and the others
    are sampled apart: `shading_per_stream` and `per_stream` contiguous groups, one window
    drawn from each with probability proportional to its work (`window_bounds`; seeded by
    `seed` and the stream id). A window is measured as a marginal cost: simulate the `warmup` steps
    before it, then the warm-up plus the window, and take the difference of every additive
    figure (both runs start with an empty pipeline and no fill; ray-buffer residency is a
    static rule of the slot, so skipping the fill changes no hit; the DRAM's time-driven
    energy is priced as a rate, `_window_marginal`). A stream with no more windows than
    `per_stream` is simulated whole."""

    work: int = 6000  # cycles of work per window (about)
    per_stream: int = 32  # traversal/intersection windows drawn per stream
    shading_per_stream: int = 16  # shading windows drawn per stream
    warmup: int = 16  # steps simulated before a window and subtracted
    lanes: int = 16  # the SIMD width the work estimate assumes
    step_overhead: int = 40  # cycles per step beyond its issue cycles (window shaping only)
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("work", "per_stream", "shading_per_stream", "lanes"):
            if getattr(self, name) < 1:
                value = getattr(self, name)
                raise BadInputError(None, f"windows.{name}", f"must be >= 1, got {value}")
        for name in ("warmup", "step_overhead"):
            if getattr(self, name) < 0:
                value = getattr(self, name)
                raise BadInputError(None, f"windows.{name}", f"must be >= 0, got {value}")

    def step_work(self, job: StreamJob) -> list[int]:
        """Each step's work (cycles): its kernel's issue cycles + step_overhead."""
        costs = kernel_issue_costs(self.lanes)
        out = []
        for step in job.steps:
            fixed, per_group = costs[step.kernel]
            groups = -(-len(step.ray_ids) // self.lanes)
            out.append(fixed + per_group * groups + self.step_overhead)
        return out


@functools.cache
def kernel_issue_costs(lanes: int) -> dict[str, tuple[int, int]]:
    """{kernel: (fixed, per group)} issue cycles of the paper machine's micro-code at `lanes`
    lanes for all-active steps (`streamray_des.analysis.auxiliary.cost_model`)."""
    from streamray_des.analysis.auxiliary import cost_model
    from streamray_des.machine.config import load_config
    from workloads.recorder import KERNEL_NAMES

    issue = cost_model(load_config(overrides=[f"simd_width={lanes}"])).issue
    return {
        kernel: (int(issue[k, 0]), int(issue[k, 1] + issue[k, 2]))
        for k, kernel in enumerate(KERNEL_NAMES)
    }


@dataclass(frozen=True)
class StreamWindows:
    """The pieces a windowed measurement of one stream simulates: `fill` (the stream with no
    steps: its fill and its rays) and, per drawn window, (weight, warm-up only, warm-up +
    window), where weight is the number of windows the drawn one stands for; `steps`, all
    the stream's steps (for its exact useful lane-cycles)."""

    stream_id: int
    fill: StreamJob
    windows: tuple[tuple[float, StreamJob, StreamJob], ...]
    steps: tuple[StepJob, ...]


def window_edges(step_work: Sequence[int], work: int) -> list[int]:
    """Step indices cutting a stream into windows of about `work` each: window w is steps
    edges[w] .. edges[w+1] − 1; a cut falls after the step whose running total first reaches
    the previous cut's total + `work` (a step larger than that is a window alone)."""
    running = np.cumsum(np.asarray(step_work, np.int64))
    if running.size == 0:
        return [0]
    edges = [0]
    target = work
    while edges[-1] < running.size:
        cut = int(np.searchsorted(running, target, side="left")) + 1
        cut = max(cut, edges[-1] + 1)
        edges.append(min(cut, int(running.size)))
        target = int(running[edges[-1] - 1]) + work
    return edges


def window_bounds(
    step_work: Sequence[int], stages: Sequence[int], plan: WindowPlan, stream_id: int
) -> list[tuple[int, int, float]]:
    """(start, end, weight) of the step windows measured for one stream.

    The stream's steps fall in runs of shading steps (a generation's filter stack: few
    steps, many rays) and runs of traversal and intersection steps between them. Each run
    is cut into equal-work windows (`window_edges`; never across runs, so a short run is one
    small window). The two kinds are sampled apart (strata): the traversal/intersection
    windows are split into `plan.per_stream` contiguous groups, the shading windows into
    `plan.shading_per_stream`, and one window is drawn from each group with probability
    proportional to its work w, weight W_group / w (Hansen–Hurwitz). Σ weight × window is
    then an unbiased estimate of the stream's total, and nearly exact when a window's cost
    is proportional to its work. A group of one window has weight 1."""
    shading = np.asarray(stages, np.int64) == STAGES.index("shading")
    count = int(shading.size)
    kinds: dict[bool, list[tuple[int, int]]] = {False: [], True: []}
    start = 0
    while start < count:
        end = start + 1
        while end < count and shading[end] == shading[start]:
            end += 1
        edges = window_edges(step_work[start:end], plan.work)
        kinds[bool(shading[start])] += [
            (start + lo, start + hi) for lo, hi in itertools.pairwise(edges)
        ]
        start = end
    seeds = np.random.SeedSequence([int(plan.seed), int(stream_id), 0x57494E])
    rng = np.random.default_rng(seeds)
    running = np.concatenate([[0], np.cumsum(np.asarray(step_work, np.int64))])
    drawn = []
    for kind, draws in ((False, plan.per_stream), (True, plan.shading_per_stream)):
        windows = kinds[kind]
        work = np.array([running[b] - running[a] for a, b in windows], np.float64)
        groups = min(draws, len(windows))
        for g in range(groups):
            lo, hi = g * len(windows) // groups, (g + 1) * len(windows) // groups
            share = work[lo:hi]
            pick = lo + int(rng.choice(hi - lo, p=share / share.sum()))
            drawn.append((*windows[pick], float(share.sum() / work[pick])))
    return sorted(drawn)


def stream_windows(job: StreamJob, plan: WindowPlan) -> StreamJob | StreamWindows:
    """`job` cut into what `measure_windows` simulates: `job` itself when sampling would
    draw every window anyway (every weight 1)."""
    work = plan.step_work(job)
    stages = [step.stage for step in job.steps]
    bounds = window_bounds(work, stages, plan, job.stream_id)
    if all(weight == 1 for _, _, weight in bounds):
        return job
    return cut_windows(job, bounds, plan.warmup)


def cut_windows(
    job: StreamJob, bounds: Sequence[tuple[int, int, float]], warmup: int
) -> StreamWindows:
    """The runs that measure `job`'s windows (start, end, weight) after `warmup` steps each."""
    pieces = []
    for start, end, weight in bounds:
        lo = max(0, start - warmup)
        warm = replace(job, rays=0, steps=job.steps[lo:start])
        both = replace(job, rays=0, steps=job.steps[lo:end])
        pieces.append((float(weight), warm, both))
    fill = replace(job, steps=())
    return StreamWindows(job.stream_id, fill, tuple(pieces), tuple(job.steps))


def _weighted_sum(terms: Sequence[tuple[float, StreamMeasure]], windowed: bool) -> StreamMeasure:
    """Σ weight × measure over every additive figure (numbers, and dicts key by key); the
    stream id is the first term's."""
    values: dict[str, Any] = {
        "stream_id": terms[0][1].stream_id,
        "windowed": windowed,
        "counter_docs": terms[0][1].counter_docs,
    }
    for f in fields(StreamMeasure):
        if f.name in values or f.name in ("generation_rays", "counter_docs"):
            continue
        parts = [(w, getattr(m, f.name)) for w, m in terms]
        if isinstance(parts[0][1], dict):
            keys = sorted({k for _, d in parts for k in d})
            values[f.name] = {k: float(sum(w * d.get(k, 0.0) for w, d in parts)) for k in keys}
        else:
            values[f.name] = float(sum(w * v for w, v in parts))
    return StreamMeasure(**values)


def measure_windows(
    item: StreamJob | StreamWindows, arch: Any, mode: str = "fast"
) -> StreamMeasure:
    """A stream's additive figures from its drawn windows (`WindowPlan`): the fill run plus
    Σ weight × (warm-up + window − warm-up), but for the useful lane-cycles, which are the
    whole stream's exact ones (`secondary_useful`: no simulation needed, and far steadier
    than the windows' estimate where step sizes vary); a whole `StreamJob` is measured
    whole."""
    return measure_each(item, [arch], mode)[0]


def _window_marginal(both: StreamMeasure, warm: StreamMeasure, arch: Any) -> StreamMeasure:
    """both − warm, with the DRAM's time-driven energy priced as a rate: its standby state and
    refresh schedule carry over far longer than any warm-up (refresh runs on absolute time
    from cycle 0 of each run, and open rows stay open until a conflict or a refresh), so
    their difference between two short runs is noise, not the window's cost. The window pays
    its marginal cycles × (the warm-up + window run's standby energy per cycle + the long-run
    refresh rate, `dram_refresh_pj_per_cycle`)."""
    marginal = _weighted_sum([(1.0, both), (-1.0, warm)], windowed=True)
    standby_rate = both.dram_standby_pj / both.steady_cycles if both.steady_cycles > 0 else 0.0
    standby = marginal.steady_cycles * standby_rate
    refresh = marginal.steady_cycles * dram_refresh_pj_per_cycle(arch)
    timed = marginal.dram_standby_pj + marginal.dram_refresh_pj
    return replace(
        marginal,
        steady_energy_pj=marginal.steady_energy_pj - timed + standby + refresh,
        steady_dram_pj=marginal.steady_dram_pj - timed + standby + refresh,
        dram_standby_pj=standby,
        dram_refresh_pj=refresh,
    )


def windowed_population(population: FramePopulation, plan: WindowPlan) -> FramePopulation:
    """`population` whose units come cut into windows (use with `measure=measure_windows`)."""

    def job_of(unit: int) -> Any:
        return stream_windows(population.job_of(unit), plan)

    note = (
        f"; {plan.per_stream} + {plan.shading_per_stream} windows of ~{plan.work:,} cycles "
        "of work per stream, "
        f"{plan.warmup}-step warm-up"
    )
    return replace(population, job_of=job_of, description=population.description + note)


# =============================================================================== the frame
@dataclass
class FramePopulation:
    """Where a frame's streams come from: tiles × spp units and a way to get unit `id`'s
    `StreamJob` (traced on demand or read from a workload)."""

    scene: str
    tiles: int
    spp: int
    job_of: Callable[[int], StreamJob]
    camera_rays: int  # the frame's camera rays (pixels × spp)
    units: Sequence[int] | None = None  # the unit ids present (None: all tiles × spp)
    description: str = ""
    #: unit id -> its `StreamSteps` (what `job_of` builds its job from)
    steps_of: Callable[[int], Any] | None = None


def traced_population(
    scene_name: str,
    stream_size: tuple[int, int],
    *,
    width: int,
    height: int,
    spp: int,
    max_depth: int | None = None,
    seed: int = 0,
    simd_width: int = 12,
    leaf_size: int = DEFAULT_LEAF_SIZE,
) -> FramePopulation:
    """The streams of a frame of `scene_name`, each traced (with recording) when drawn, on a
    BVH of at most `leaf_size` triangles per leaf."""
    from workloads.tracer import image_tiles
    from workloads.workload_format import steps_from_pass, stream_id_of

    scene, tracer, address_map = recording_tracer(
        scene_name, stream_size, width=width, height=height, spp=spp,
        max_depth=max_depth, seed=seed, simd_width=simd_width, leaf_size=leaf_size,
    )  # fmt: skip
    grid = image_tiles(width, height, stream_size)

    def steps_of(unit: int) -> Any:
        tile, sample = divmod(int(unit), spp)
        result = tracer.trace_pass(grid[tile], sample, True)
        return steps_from_pass(stream_id_of(tile, sample, spp), result, tile)

    def job_of(unit: int) -> StreamJob:
        return stream_job(steps_of(unit), address_map, 0)

    return FramePopulation(
        scene.name,
        len(grid),
        spp,
        job_of,
        width * height * spp,
        description=f"{width}x{height} px at {spp} spp, {stream_size[0]}x{stream_size[1]} "
        f"streams, traced with seed {seed}"
        + ("" if leaf_size == DEFAULT_LEAF_SIZE else f" on BVH leaves of <= {leaf_size} triangles"),
        steps_of=steps_of,
    )


def recorded_population(directory: Any) -> FramePopulation:
    """The streams of a workload directory (a sampled workload's population is what it
    recorded); strata by tile need ``settings.spp`` (else one stratum per stream id range)."""
    from streamray_des.machine.replay import recorded_workload
    from workloads.workload_reader import WorkloadReader

    source = recorded_workload(directory)
    reader = WorkloadReader(directory)
    ids = list(reader.stream_ids)
    spp = int(source.settings.get("spp", 1) or 1)
    tiles = max(ids) // spp + 1 if ids else 0
    width = int(source.settings.get("width", 0) or 0)
    height = int(source.settings.get("height", 0) or 0)
    camera = width * height * spp if width and height and len(ids) == tiles * spp else 0

    def steps_of(unit: int) -> Any:
        return reader.stream(int(unit))

    def job_of(unit: int) -> StreamJob:
        return stream_job(steps_of(unit), source.address_map, 0)

    return FramePopulation(
        source.scene,
        tiles,
        spp,
        job_of,
        camera,
        units=ids,
        description=f"workload {directory} ({len(ids)} recorded streams)",
        steps_of=steps_of,
    )


@dataclass
class FrameEstimate:
    """A frame's figures estimated from sampled streams, each with its 95% interval."""

    scene: str
    mode: str
    config: Any  # the `ArchConfig` simulated
    streams_simulated: int
    streams_total: int
    strata: int
    cores: int
    frame_cycles: Interval  # machine cycles for the sampled frame (C cores)
    core_cycles: Interval  # one core doing the whole frame (steady)
    fps: Interval  # for ArchConfig.frame
    utilization: dict[str, Interval]  # stall-adjusted (`streamray_des.analysis.results`)
    energy_pj: Interval
    busy_cycles: float
    stall_cycles: dict[str, float]
    op_counts: dict[str, float]
    buffer_hit_rate: float
    rays_per_second: float
    power_mw_per_core: float
    seconds: float
    description: str
    history: list[tuple[int, float]] = field(default_factory=list)  # (n, max rel half-width)
    #: the per-stratum stream measures it came from (for paired comparisons of two configs
    #: measured on the same streams: `paired_ratio`)
    measures: list[list[StreamMeasure]] = field(default_factory=list, repr=False)
    strata_sizes: list[int] = field(default_factory=list, repr=False)
    first_phase_streams: int = 0  # streams traced for the auxiliary figures (two-phase)
    oracle_utilization: dict[str, float] = field(default_factory=dict)  # no-stall bound
    #: Table 4's figure (`streamray_des.analysis.results`: drains and barriers left out)
    utilization_paper: dict[str, Interval] = field(default_factory=dict)
    #: Table 4's figure with no stall at all: the useful lane-cycles over the kernels' own
    #: issue slots (neither operand waits nor partition slots: the paper's "oracle system
    #: with no stalls" on this machine's kernels), and over the issued work with the
    #: partition in (no operand wait); diagnostics, not targets (`headline`)
    utilization_no_stall: dict[str, Interval] = field(default_factory=dict)
    utilization_no_operand_stall: dict[str, Interval] = field(default_factory=dict)
    block_energy_pj: dict[str, float] = field(default_factory=dict)  # the frame's, per block
    counters: dict[str, float] = field(default_factory=dict)  # the frame's estimated totals
    frame: tuple[int, int, int] = (0, 0, 0)  # width, height (px), spp the fps is for

    @property
    def cycles(self) -> float:
        return self.frame_cycles.value

    @property
    def simulated(self) -> str:
        """What was simulated: how many streams of the population, each alone on one core."""
        return (
            f"{self.streams_simulated:,} of {self.streams_total:,} streams of "
            f"{self.description}, each simulated alone on one core"
        )

    def _intervals(self) -> dict[str, Interval]:
        out = {"cycles": self.frame_cycles, "energy_pj": self.energy_pj, "fps": self.fps}
        out.update({f"utilization.{k}": v for k, v in self.utilization.items()})
        out.update({f"utilization_paper.{k}": v for k, v in self.utilization_paper.items()})
        return out

    @property
    def frames(self) -> dict[str, Any]:
        """The tables of a full run (`streamray_des.analysis.results`), estimated for the frame,
        with 95% intervals where the estimator gives one; ``streams`` (the simulated streams'
        own figures) stands where a full run has ``cores``."""
        import pandas as pd

        from streamray_des.analysis.results import (
            CAUSE_BLOCK,
            OP_MIX_KINDS,
            REQUEST_WAIT_COLUMNS,
            STALL_COLUMNS,
        )

        d = self.to_dict()

        def ends(x: Interval) -> tuple[float | None, float | None]:
            low, high = x.as_list()
            return low, high

        summary = {k: v for k, v in d.items() if not isinstance(v, dict | list)}
        summary["cores"] = self.cores
        summary["frame"] = d["frame"]["label"]
        for name, x in self._intervals().items():
            summary[f"{name}_ci95_low"], summary[f"{name}_ci95_high"] = ends(x)
        nan = Interval(math.nan, math.nan, math.nan)
        stages = pd.DataFrame(
            [
                (
                    s,
                    "secondary",
                    x.value,
                    *ends(x),
                    self.utilization_paper.get(s, nan).value,
                    *ends(self.utilization_paper.get(s, nan)),
                    self.oracle_utilization.get(s),
                )
                for s, x in self.utilization.items()
            ],
            columns=[
                "stage",
                "rays",
                "utilization",
                "ci95_low",
                "ci95_high",
                "utilization_paper",
                "paper_ci95_low",
                "paper_ci95_high",
                "oracle_utilization",
            ],
        )
        stalls = pd.DataFrame(
            [(-1, CAUSE_BLOCK.get(c, ""), c, v) for c, v in self.stall_cycles.items() if v],
            columns=list(STALL_COLUMNS),
        )
        waits = [
            ("ray_buffer", "bank_conflict", "ray_buffer.conflict_wait_cycles"),
            ("interconnect", "interconnect_conflict", "interconnect.conflict_wait_cycles"),
        ]
        request_waits = pd.DataFrame(
            [(-1, b, c, self.counters.get(n, 0.0)) for b, c, n in waits],
            columns=list(REQUEST_WAIT_COLUMNS),
        )
        mix = d["op_mix"]
        ops = {
            "compute": sum(self.op_counts.get(k, 0.0) for k in COMPUTE_KINDS),
            **{k: self.op_counts.get(k, 0.0) for k in OP_MIX_KINDS if k != "compute"},
        }
        op_mix = pd.DataFrame(
            [(k, ops[k], mix[k]) for k in OP_MIX_KINDS], columns=["category", "ops", "fraction"]
        )
        energy = pd.DataFrame(
            [(-1, b, e) for b, e in self.block_energy_pj.items()],
            columns=["core", "block", "energy_pj"],
        )
        streams = pd.DataFrame(
            [
                (
                    h,
                    m.stream_id,
                    m.steady_cycles,
                    m.fill_cycles,
                    m.steady_energy_pj + m.fill_energy_pj,
                    m.windowed,
                )
                for h, group in enumerate(self.measures)
                for m in group
            ],
            columns=["stratum", "stream", "steady_cycles", "fill_cycles", "energy_pj", "windowed"],
        )
        docs = next((m.counter_docs for g in self.measures for m in g if m.counter_docs), {})
        counters = pd.DataFrame(
            [(n, v, *docs.get(n, ("", ""))) for n, v in self.counters.items()],
            columns=["name", "value", "unit", "description"],
        )
        return {
            "summary": pd.DataFrame([summary]),
            "stages": stages,
            "stalls": stalls,
            "request_waits": request_waits,
            "op_mix": op_mix,
            "energy": energy,
            "streams": streams,
            "counters": counters,
        }

    def write(self, directory: Any) -> list[Any]:
        """Write every table as ``<name>.csv`` and the figures as ``result.json`` (strict JSON,
        every file or none)."""
        out = check_output_dir(directory)
        written = [out / f"{name}.csv" for name in self.frames] + [out / "result.json"]
        with Staging() as staging:
            for frame, path in zip(self.frames.values(), written, strict=False):
                frame.to_csv(staging.path(path), index=False)
            staging.path(written[-1]).write_text(dumps_strict(self.to_dict(), indent=2) + "\n")
        return written

    @property
    def estimator(self) -> str:
        """How the figures were estimated (for the report and ``--json``)."""
        if self.first_phase_streams > self.streams_simulated:
            return (
                f"two-phase: {self.first_phase_streams} streams traced, "
                f"{self.streams_simulated} of them simulated; every total is the regression "
                "estimate on its auxiliary figures (work, issue cycles, exact useful "
                "lane-cycles, ...: streamray_des.analysis.auxiliary) with Cochran's two-phase "
                "variance; utilisation: ratio of two such totals; Student t (Satterthwaite df)"
            )
        return (
            "stratified mean x N_h with finite-population correction, "
            "Student t (Satterthwaite df); utilisation: combined ratio estimator"
        )

    @property
    def headline(self) -> dict[str, Interval]:
        """The figures the target interval applies to."""
        out = {"cycles": self.frame_cycles, "energy_pj": self.energy_pj}
        out.update({f"utilization.{k}": v for k, v in self.utilization.items()})
        out.update({f"utilization_paper.{k}": v for k, v in self.utilization_paper.items()})
        return out

    @property
    def max_relative_halfwidth(self) -> float:
        widths = [v.relative_halfwidth for v in self.headline.values()]
        return max((math.inf if math.isnan(w) else w) for w in widths)

    def to_dict(self) -> dict[str, Any]:
        """`streamray simulate --json` keys (DESIGN.md) plus ``ci95`` and ``sampling``."""
        total_ops = sum(
            self.op_counts.get(k, 0.0)
            for k in ("load", "store", "scatter_gather", "partition", *COMPUTE_KINDS)
        )
        mix = {
            "load": self.op_counts.get("load", 0.0),
            "store": self.op_counts.get("store", 0.0),
            "compute": sum(self.op_counts.get(k, 0.0) for k in COMPUTE_KINDS),
            "scatter_gather": self.op_counts.get("scatter_gather", 0.0),
            "partition": self.op_counts.get("partition", 0.0),
        }
        width, height, spp = self.frame
        return {
            "scene": self.scene,
            "config": self.config.to_dict(),
            "frame": {
                "width_px": width,
                "height_px": height,
                "spp": spp,
                "label": f"{width}x{height} px at {spp} spp",
            },
            "simulated": self.simulated,
            "cores_with_work": self.cores,
            "mode": self.mode,
            "streams_simulated": self.streams_simulated,
            "streams_total": self.streams_total,
            "streams_traced": self.first_phase_streams,
            "cycles": round(self.frame_cycles.value),
            "busy_cycles": round(self.busy_cycles),
            "stall_cycles": {k: round(v) for k, v in self.stall_cycles.items()},
            "utilization": {k: v.value for k, v in self.utilization.items()},
            "utilization_paper": {k: v.value for k, v in self.utilization_paper.items()},
            "oracle_utilization": dict(self.oracle_utilization),
            "utilization_no_stall": {k: v.value for k, v in self.utilization_no_stall.items()},
            "utilization_no_operand_stall": {
                k: v.value for k, v in self.utilization_no_operand_stall.items()
            },
            "op_mix": {k: (v / total_ops if total_ops else 0.0) for k, v in mix.items()},
            "buffer_hit_rate": self.buffer_hit_rate,
            "energy_pj": self.energy_pj.value,
            "power_mw_per_core": self.power_mw_per_core,
            "fps": self.fps.value,
            "fps_ci95": self.fps.as_list(),
            "rays_per_second": self.rays_per_second,
            "seconds": self.seconds,
            "op_counts": {k: round(v) for k, v in self.op_counts.items()},
            "ci95": {
                "cycles": self.frame_cycles.as_list(),
                "utilization": {k: v.as_list() for k, v in self.utilization.items()},
                "utilization_paper": {k: v.as_list() for k, v in self.utilization_paper.items()},
                "energy_pj": self.energy_pj.as_list(),
                "fps": self.fps.as_list(),
                "bounded": sorted(k for k, v in self._intervals().items() if v.bounded),
            },
            "sampling": {
                "estimator": self.estimator,
                "strata": self.strata,
                "cores": self.cores,
                "fps_rule": "frame cycles = mean first fill + sum of streams' steady cycles / "
                "cores (balanced queue, no inter-core DRAM contention)",
                "frame": self.description,
                "history": [[n, w if math.isfinite(w) else None] for n, w in self.history],
            },
        }


@dataclass(frozen=True)
class FirstPhase:
    """Two-phase sampling's first phase: per stratum, the auxiliary figures
    (`streamray_des.analysis.auxiliary.auxiliary`) of every unit traced, by unit (stream) id. The
    simulated units must be among them."""

    strata: list[dict[int, dict[str, float]]]
    #: (names) -> per stratum, the (units, len(names)) array of those figures, in the
    #: strata's unit order: built once per choice of auxiliary figures, for every estimate
    _arrays: dict[tuple[str, ...], list[np.ndarray]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    @property
    def units(self) -> int:
        return sum(len(s) for s in self.strata)

    def arrays(self, names: tuple[str, ...]) -> list[np.ndarray]:
        """Per stratum, every unit's figures `names` as one row (the first phase's side of
        a two-phase total, shared by every total regressed on the same figures)."""
        if names not in self._arrays:
            arrays = [
                _matrix([[figures[n] for n in names] for figures in stratum.values()])
                for stratum in self.strata
            ]
            for array in arrays:
                array.setflags(write=False)  # shared by every later estimate
            self._arrays[names] = arrays
        return self._arrays[names]


#: The auxiliary figures (`streamray_des.analysis.auxiliary`; the first is the unit's size) each
#: measured figure is regressed on; any other figure: ``DEFAULT_AUXILIARY``.
AUXILIARY_OF: dict[str, tuple[str, ...]] = {
    # Its part that is not time-driven (`_steady_energy`): per operation (the issue cycles)
    # and per gathered element (bank accesses, copies, mux transfers). On a cornell 128x128
    # census (64 32x32 streams, N = 12) it varied 1.6% per stream around the fit on both
    # where 16% around the issue cycles alone (aligned assembly; in place 1.5% and 16%).
    "steady_energy_pj": ("issue", "elements"),
    "rays": ("rays",),
    "primary_rays": ("primary_rays",),
    **{f"useful.{s}": (f"useful.{s}",) for s in STAGES},
    # A step's held cycles are not proportional to its issue cycles (a fixed cost per step,
    # a cost per ray): regressed on the useful lane-cycles too, a stage's offered lane-cycles
    # varied 0.6% per stream around the fit where they varied 4.8% around the ratio (rtrt
    # intersection, 24 64x64 streams at N = 8), and 2.9% where 6.2% (conf shading, N = 16).
    # Adding the steps as a third figure gained little more and overfitted 8 streams (on
    # 64-stream censuses of four scenes, 8 drawn 300 times).
    **{f"offered.{s}": (f"offered.{s}", f"useful.{s}") for s in STAGES},
    # The paper's denominator is the issue cycles and the operand stalls: the issue cycles
    # carry most of it (`auxiliary`'s ``issue.<stage>``), the useful lane-cycles the rest.
    **{f"paper_offered.{s}": (f"issue.{s}", f"useful.{s}") for s in STAGES},
    # Its parts without the operand stalls (and without the partition): the same figures.
    **{f"issue_offered.{s}": (f"issue.{s}", f"useful.{s}") for s in STAGES},
    **{f"kernel_offered.{s}": (f"issue.{s}", f"useful.{s}") for s in STAGES},
}
DEFAULT_AUXILIARY: tuple[str, ...] = ("work",)


def estimate(
    measures: Sequence[Sequence[StreamMeasure]],
    sizes: Sequence[int],
    arch: Any,
    *,
    scene: str,
    mode: str,
    camera_rays: int,
    description: str = "",
    first_phase: FirstPhase | None = None,
) -> FrameEstimate:
    """The frame's figures from per-stratum measures (see the module docstring); with
    `first_phase`, every total is the two-phase ratio estimate on its auxiliary figure
    (`AUXILIARY_OF`)."""
    cores = int(arch.core.cores)
    flat = [m for group in measures for m in group]
    if not flat:
        raise ValueError("no stream measured")
    fpc = not any(m.windowed for m in flat)

    def columns(get: Callable[[StreamMeasure], float], figure: str) -> Columns:
        values = [[get(m) for m in group] for group in measures]
        if first_phase is None:
            return values, values, values
        names = AUXILIARY_OF.get(figure, DEFAULT_AUXILIARY)
        aux = [
            [[known[m.stream_id][n] for n in names] for m in group]
            for group, known in zip(measures, first_phase.strata, strict=True)
        ]
        return values, aux, first_phase.arrays(names)

    def total(get: Callable[[StreamMeasure], float], figure: str = "") -> Interval:
        value, variance, df, _ = two_phase_total(*columns(get, figure), sizes, fpc)
        return interval(value, variance, df)

    def tot(get: Callable[[StreamMeasure], float], figure: str = "") -> float:
        return _regress(*columns(get, figure), sizes).total

    fill = float(np.mean([m.fill_cycles for m in flat]))
    fill_energy = float(np.mean([m.fill_energy_pj for m in flat]))
    # A frame total is at least what its simulated streams hold (when they were simulated
    # whole; a windowed stream's figures are themselves estimates, so only >= 0 holds).
    seen_cycles = sum(m.steady_cycles for m in flat) if fpc else 0.0
    seen_energy = sum(m.steady_energy_pj for m in flat) if fpc else 0.0
    steady = total(lambda m: m.steady_cycles, "steady_cycles").within(seen_cycles)
    frame = Interval(
        fill + steady.value / cores,
        fill + steady.low / cores,
        fill + steady.high / cores,
        steady.bounded,
    )
    e = _steady_energy(columns, sizes, fpc).within(seen_energy)
    extra = cores * fill_energy
    energy = Interval(e.value + extra, e.low + extra, e.high + extra, e.bounded)
    clock = arch.clock()
    primary = tot(lambda m: m.primary_rays, "primary_rays")
    rays = tot(lambda m: m.rays, "rays")
    scale = arch.frame.primary_rays / (camera_rays or primary) if (camera_rays or primary) else 1.0

    def fps_of(cycles: float) -> float:
        if not math.isfinite(cycles) or cycles <= 0:
            return math.nan
        seconds = clock.cycles_to_seconds(cycles) * scale
        return 1.0 / seconds if seconds > 0 else math.nan

    fps = Interval(fps_of(frame.value), fps_of(frame.high), fps_of(frame.low), frame.bounded)

    def utilization_of(stage: str) -> Interval:
        return two_phase_ratio(
            columns(lambda m: m.useful[stage], f"useful.{stage}"),
            columns(lambda m: m.offered[stage], f"offered.{stage}"),
            sizes,
            fpc,
        ).within(0.0, 1.0)

    utilization = {s: utilization_of(s) for s in STAGES}

    def useful_over(stage: str, offered: str) -> Interval:
        """The stage's useful lane-cycles over the measure's `offered` lane-cycles."""
        return two_phase_ratio(
            columns(lambda m: m.useful[stage], f"useful.{stage}"),
            columns(lambda m: getattr(m, offered).get(stage, 0.0), f"{offered}.{stage}"),
            sizes,
            fpc,
        ).within(0.0, 1.0)

    utilization_paper = {s: useful_over(s, "paper_offered") for s in STAGES}
    utilization_no_stall = {s: useful_over(s, "kernel_offered") for s in STAGES}
    utilization_no_operand_stall = {s: useful_over(s, "issue_offered") for s in STAGES}
    oracle = {}
    for stage in STAGES:
        possible = tot(functools.partial(_lanes_of, table="oracle_offered", stage=stage))
        used = tot(functools.partial(_lanes_of, table="oracle_used", stage=stage))
        oracle[stage] = used / possible if possible else 1.0
    frame_energy = energy.value
    sample_energy = sum(sum(m.block_energy_pj.values()) for m in flat)
    blocks = sorted({b for m in flat for b in m.block_energy_pj})
    block_energy = (
        {  # the frame's energy shared out as the sampled streams' energy is
            b: frame_energy * sum(m.block_energy_pj.get(b, 0.0) for m in flat) / sample_energy
            for b in blocks
        }
        if sample_energy
        else {}
    )
    names = sorted({n for m in flat for n in m.counters})
    counters = {n: tot(functools.partial(_counter_of, name=n)) for n in names}
    causes = sorted({c for m in flat for c in m.stall_cycles})
    stalls = {c: tot(functools.partial(_stall_of, cause=c)) for c in causes}
    stalls[Cause.DRAM_WAIT.value] = stalls.get(Cause.DRAM_WAIT.value, 0.0) + cores * fill
    kinds = sorted({k for m in flat for k in m.op_counts})
    ops = {k: tot(functools.partial(_ops_of, kind=k)) for k in kinds}
    accesses = tot(lambda m: m.buffer_accesses)
    seconds = clock.cycles_to_seconds(frame.value) if frame.value > 0 else 0.0
    dram_energy = tot(lambda m: m.steady_dram_pj, "steady_cycles") + cores * float(
        np.mean([m.fill_dram_pj for m in flat])
    )
    core_energy = e.value + extra - dram_energy  # power per core excludes the DRAM
    history: list[tuple[int, float]] = []
    result = FrameEstimate(
        scene=scene,
        mode=mode,
        config=arch,
        streams_simulated=len(flat),
        streams_total=sum(sizes),
        strata=len(sizes),
        cores=cores,
        frame_cycles=frame,
        core_cycles=steady,
        fps=fps,
        utilization=utilization,
        energy_pj=energy,
        busy_cycles=tot(lambda m: m.busy_cycles),
        stall_cycles=stalls,
        op_counts=ops,
        buffer_hit_rate=tot(lambda m: m.buffer_hits) / accesses if accesses else 1.0,
        rays_per_second=rays / seconds if seconds else 0.0,
        power_mw_per_core=core_energy * 1e-9 / seconds / cores if seconds else 0.0,
        seconds=seconds,
        description=description,
        history=history,
        measures=[list(group) for group in measures],
        strata_sizes=list(sizes),
        first_phase_streams=first_phase.units if first_phase is not None else len(flat),
        oracle_utilization=oracle,
        utilization_paper=utilization_paper,
        utilization_no_stall=utilization_no_stall,
        utilization_no_operand_stall=utilization_no_operand_stall,
        block_energy_pj=block_energy,
        counters=counters,
        frame=(arch.frame.width_px, arch.frame.height_px, arch.frame.samples_per_pixel),
    )
    return result


def _steady_energy(
    columns: Callable[[Callable[[StreamMeasure], float], str], Columns],
    sizes: Sequence[int],
    fpc: bool,
) -> Interval:
    """The frame's steady energy in two parts, each carried out by its own auxiliary: the
    time-driven part (the core's leakage, the DRAM's standby and refresh), which follows the
    cycles, and the rest (dynamic energy), which follows the issue cycles."""
    parts = [
        (1.0, columns(_timed_energy, "steady_cycles")),
        (1.0, columns(lambda m: m.steady_energy_pj - _timed_energy(m), "steady_energy_pj")),
    ]
    return two_phase_sum(parts, sizes, fpc)


def _timed_energy(m: StreamMeasure) -> float:
    return m.steady_leakage_pj + m.dram_standby_pj + m.dram_refresh_pj


def _stall_of(m: StreamMeasure, cause: str) -> float:
    return m.stall_cycles.get(cause, 0.0)


def _ops_of(m: StreamMeasure, kind: str) -> float:
    return m.op_counts.get(kind, 0.0)


def _lanes_of(m: StreamMeasure, table: str, stage: str) -> float:
    return float(getattr(m, table).get(stage, 0.0))


def _counter_of(m: StreamMeasure, name: str) -> float:
    return m.counters.get(name, 0.0)


def paired_ratio(
    top: FrameEstimate,
    bottom: FrameEstimate,
    get: Callable[[StreamMeasure], float],
) -> Interval:
    """95% interval of Σ get(top) / Σ get(bottom) over the frame, for two configs measured on
    the same sampled streams (common random numbers: the ratio's interval is far narrower
    than either total's)."""
    numerators = [[get(m) for m in group] for group in top.measures]
    denominators = [[get(m) for m in group] for group in bottom.measures]
    for a, b in zip(top.measures, bottom.measures, strict=True):
        if [m.stream_id for m in a] != [m.stream_id for m in b]:
            raise ValueError("paired_ratio needs both estimates measured on the same streams")
    fpc = not any(m.windowed for group in top.measures + bottom.measures for m in group)
    return ratio_interval(numerators, denominators, top.strata_sizes, fpc)


def second_phase(draws: Sequence[tuple[int, int]], strata: int) -> StratifiedSampler:
    """The second phase's sampler over the first phase's `draws` (stratum, unit): each
    stratum's first-phase units in their (random) draw order, so that any prefix of a
    stratum is an SRS of its first-phase units."""
    groups: list[list[int]] = [[] for _ in range(strata)]
    for h, unit in draws:
        groups[h].append(int(unit))
    return StratifiedSampler(groups, [0] * strata)


def first_phase_figures(
    second: StratifiedSampler, profiles: Callable[[int], Any], arch: Any
) -> FirstPhase:
    """`arch`'s auxiliary figures of every first-phase unit (`profiles(unit)`: its
    `StepProfile`), per stratum of the `second_phase` sampler."""
    from streamray_des.analysis.auxiliary import auxiliary, cost_model

    model = cost_model(arch)
    return FirstPhase([{u: auxiliary(profiles(u), model) for u in g} for g in second.strata])


def estimate_frame(
    population: FramePopulation,
    arch: Any,
    *,
    mode: str = "fast",
    streams: int | None = None,
    target_ci: float | None = None,
    batch: int = DEFAULT_BATCH,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    measure: Callable[[StreamJob, Any, str], StreamMeasure] = measure_stream,
    first_phase: int = 0,
    traced: Callable[[int, int], None] | None = None,
) -> FrameEstimate:
    """Sample `population`'s streams and estimate the frame (module docstring).

    `streams`: simulate exactly K sampled streams. `target_ci`: simulate batches of `batch`
    streams until every headline figure's relative half-width is ≤ target_ci (or all streams
    are done). `progress(done, planned)` after every stream. `first_phase` > 0: two-phase
    sampling, tracing that many streams first (`traced(done, planned)` after each) and
    simulating streams among them only.
    """
    if streams is not None and streams < 1:
        raise BadInputError(None, "--streams", f"must be >= 1, got {streams}")
    if target_ci is not None and not target_ci > 0:
        raise BadInputError(None, "--target-ci", f"must be > 0, got {target_ci}")
    if batch < 2:
        raise BadInputError(None, "batch", f"must be >= 2, got {batch}")
    if first_phase < 0:
        raise BadInputError(None, "--first-phase", f"must be >= 0, got {first_phase}")
    if first_phase and population.steps_of is None:
        raise BadInputError(None, "--first-phase", "this population cannot be traced alone")
    first = streams if streams is not None else batch
    strata = max(1, min(population.tiles, first // 2))
    if population.units is None:
        sampler = StratifiedSampler.for_frame(population.tiles, population.spp, strata, seed)
    else:
        groups: list[list[int]] = [[] for _ in range(strata)]
        for unit in population.units:
            tile = int(unit) // population.spp
            groups[min(strata - 1, tile * strata // max(1, population.tiles))].append(int(unit))
        sampler = StratifiedSampler.for_units([g for g in groups if g], seed)
    sizes = sampler.sizes
    figures: FirstPhase | None = None
    if first_phase:
        from streamray_des.analysis.auxiliary import step_profile

        steps_of = population.steps_of
        assert steps_of is not None
        draws = sampler.draw(max(first_phase, first))
        profiles = {}
        for done, (_, unit) in enumerate(draws, 1):
            profiles[unit] = step_profile(steps_of(unit))
            if traced is not None:
                traced(done, len(draws))
        sampler = second_phase(draws, len(sizes))
        figures = first_phase_figures(sampler, profiles.__getitem__, arch)
    measures: list[list[StreamMeasure]] = [[] for _ in sampler.strata]
    history: list[tuple[int, float]] = []
    planned = min(first, sampler.population)
    while True:
        for h, unit in sampler.draw(planned - sampler.sampled):
            measures[h].append(measure(population.job_of(unit), arch, mode))
            if progress is not None:
                progress(sampler.sampled, planned)
        result = estimate(
            measures,
            sizes,
            arch,
            scene=population.scene,
            mode=mode,
            camera_rays=population.camera_rays,
            description=population.description,
            first_phase=figures,
        )
        history.append((sampler.sampled, result.max_relative_halfwidth))
        result.history = list(history)
        if streams is not None or target_ci is None or sampler.sampled >= sampler.population:
            return result
        if result.max_relative_halfwidth <= target_ci:
            return result
        planned = min(sampler.population, sampler.sampled + batch)


__all__ = [
    "FirstPhase",
    "FrameEstimate",
    "FramePopulation",
    "Interval",
    "StratifiedSampler",
    "StreamMeasure",
    "StreamWindows",
    "WindowPlan",
    "cut_windows",
    "estimate",
    "estimate_frame",
    "first_phase_figures",
    "measure_each",
    "measure_stream",
    "measure_windows",
    "paired_ratio",
    "ratio_interval",
    "recorded_population",
    "second_phase",
    "simulated_config",
    "stratified_total",
    "stream_windows",
    "total_interval",
    "traced_population",
    "two_phase_ratio",
    "two_phase_sum",
    "two_phase_total",
    "window_bounds",
    "window_edges",
    "windowed_population",
]
