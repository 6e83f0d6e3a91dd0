"""Statistics of a paired comparison over seeds (common random numbers).

Every controller runs on the same seeds, so a controller's value on seed ``s`` is paired with the
reference's on ``s``. One method makes every claim: the **studentised (bootstrap-t) equal-tailed
interval** (Efron & Tibshirani 1993, ch. 12.5; Hall 1992, sec. 3.6), and the test that it
inverts. For a mean of values ``x`` (n of them, standard error ``se``), the bootstrap gives the
distribution of ``T* = (mean* − mean) / se*``; the hypothesis "the mean is δ" has the p-value

    p(δ) = min(1, 2 · min(#{T* ≥ T(δ)} + 1, #{T* ≤ T(δ)} + 1) / (B + 1)),  T(δ) = (mean − δ) / se,

(a Monte Carlo p never 0: Davison & Hinkley 1997, eq. 4.11), and the interval at level ``1 − α``
is every δ with ``p(δ) > α``. So a difference interval excludes 0 exactly when its p is ≤ α:
the interval and the test cannot disagree.

Why this one: the percentile bootstrap it replaces covered 74 % at n = 3, 84 % at n = 5; BCa
does no better at n ≤ 10 (83 % at n = 5 on normal data, our check); inverting the exact
sign-flip test cannot reject anything at α = 0.05 below 6 seeds (its smallest p is 2 / 2ⁿ, 0.0625
at n = 5), so its intervals would be unbounded there. The bootstrap-t covered 92–96 % at n = 5 and
n = 10 on normal, exponential, gamma and χ² differences (``tests/experiments/compare/
test_stats.py`` holds 93–97 % in CI).

Across scenarios the p-values of one controller against the reference go through Holm's
step-down (Holm 1979): a difference is marked only if Holm rejects it, and its interval is drawn
at the level of the step that decided it — rank *i* rejected at ``1 − α / (m − i + 1)``, every
hypothesis after the step where Holm stopped at that stopping step's level — so an interval
excludes zero exactly when Holm rejects.

Below :data:`MIN_SEEDS` seeds no interval or p-value is given (the bootstrap of 4 values has
at most 35 distinct resamples).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "MIN_SEEDS",
    "Interval",
    "TooFewSeeds",
    "bootstrap_mean",
    "holm",
    "holm_levels",
    "paired_difference",
    "studentised_p",
]

BOOTSTRAP_RESAMPLES = 9_999  # B + 1 = 10 000: the Monte Carlo p is a multiple of 1e-4
MIN_SEEDS = 5


class TooFewSeeds(ValueError):
    """Fewer than :data:`MIN_SEEDS` values: no interval or p-value is given."""


@dataclass(frozen=True)
class Interval:
    """A mean and its confidence interval."""

    mean: float
    low: float
    high: float
    level: float

    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0


def _check(values: Sequence[float], level: float) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"expected finite values to average, got {list(values)}")
    if not 0 < level < 1:
        raise ValueError(f"confidence level must be in (0, 1), got {level}")
    if x.size < MIN_SEEDS:
        raise TooFewSeeds(
            f"too few seeds: an interval needs at least {MIN_SEEDS} values, got {x.size}"
        )
    return x


@dataclass(frozen=True)
class _Studentised:
    """The sorted bootstrap ``T*`` of a sample, its mean and standard error."""

    mean: float
    se: float
    t: np.ndarray  # sorted
    resamples: int

    @classmethod
    def of(cls, x: np.ndarray, seed: int, resamples: int) -> _Studentised:
        n = x.size
        mean, se = float(x.mean()), float(x.std(ddof=1) / math.sqrt(n))
        rng = np.random.default_rng(seed)
        xs = x[rng.integers(0, n, size=(resamples, n))]
        ms, ss = xs.mean(axis=1), xs.std(axis=1, ddof=1) / math.sqrt(n)
        keep = ss > 0  # a resample of one repeated value has no spread: no T*
        return cls(mean, se, np.sort((ms[keep] - mean) / ss[keep]), resamples)

    def p_at(self, t0: float) -> float:
        b = self.t.size
        above = b - int(np.searchsorted(self.t, t0, side="left"))  # T* >= t0
        below = int(np.searchsorted(self.t, t0, side="right"))  # T* <= t0
        return min(1.0, 2.0 * (min(above, below) + 1) / (b + 1))

    def p(self, delta: float) -> float:
        if self.se == 0:  # every value the same: no spread to test against
            return 1.0 if self.mean == delta else 2.0 / (self.resamples + 1)  # the smallest p
        return self.p_at((self.mean - delta) / self.se)

    def interval(self, level: float) -> Interval:
        if self.se == 0 or self.t.size == 0:
            return Interval(self.mean, self.mean, self.mean, level)
        alpha = 1 - level
        # p is unimodal in T and steps only at the T*: the accepted T form a run of them
        b = self.t.size
        above = b - np.searchsorted(self.t, self.t, side="left")
        below = np.searchsorted(self.t, self.t, side="right")
        p = np.minimum(1.0, 2.0 * (np.minimum(above, below) + 1) / (b + 1))
        accepted = self.t[p > alpha]
        if accepted.size == 0:
            return Interval(self.mean, self.mean, self.mean, level)
        lo_t, hi_t = float(accepted[0]), float(accepted[-1])
        return Interval(self.mean, self.mean - hi_t * self.se, self.mean - lo_t * self.se, level)


def bootstrap_mean(
    values: Sequence[float],
    *,
    level: float = 0.95,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> Interval:
    """The mean of ``values`` with its studentised bootstrap interval (seeded, reproducible).

    Raises:
        TooFewSeeds: fewer than :data:`MIN_SEEDS` values.

    >>> iv = bootstrap_mean([1.0, 2.0, 3.0, 4.0, 5.0])
    >>> iv.mean, 0.0 < iv.low < 3.0 < iv.high < 6.0
    (3.0, True)
    """
    x = _check(values, level)
    return _Studentised.of(x, seed, resamples).interval(level)


def studentised_p(
    differences: Sequence[float], *, seed: int = 0, resamples: int = BOOTSTRAP_RESAMPLES
) -> float:
    """Two-sided p-value of "the mean paired difference is 0", by the studentised bootstrap
    (the test :func:`paired_difference`'s interval inverts); never exactly 0.

    >>> p = studentised_p([1.2, 0.8, 1.1, 0.9, 1.3, 1.0])
    >>> 1e-4 <= p < 0.01
    True
    >>> studentised_p([0.0] * 5)
    1.0
    """
    d = _check(differences, 0.95)
    return _Studentised.of(d, seed, resamples).p(0.0)


def holm(p_values: Sequence[float], alpha: float = 0.05) -> tuple[list[float], list[float]]:
    """Holm's step-down correction: the adjusted p-values and each test's level
    ``α / (m − rank + 1)`` (rank 1 = the smallest p), in the input order.

    >>> holm([0.01, 0.04, 0.03])
    ([0.03, 0.06, 0.06], [0.016666666666666666, 0.05, 0.025])
    """
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    adjusted = [0.0] * m
    levels = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        adjusted[i] = round(running, 12)
        levels[i] = alpha / (m - rank)
    return adjusted, levels


def holm_levels(p_values: Sequence[float], alpha: float = 0.05) -> tuple[list[bool], list[float]]:
    """Which hypotheses Holm rejects, and the α of the interval to draw for each: its own step's
    ``α / (m − rank + 1)`` if rejected, else the step where Holm stopped (every later hypothesis
    too), so that an interval excludes zero exactly when Holm rejects.

    >>> holm_levels([0.03, 0.04])  # Holm rejects neither: both drawn at α / 2
    ([False, False], [0.025, 0.025])
    >>> holm_levels([0.001, 0.04, 0.5])
    ([True, False, False], [0.016666666666666666, 0.025, 0.025])
    """
    m = len(p_values)
    order = sorted(range(m), key=lambda i: p_values[i])
    rejected = [False] * m
    levels = [0.0] * m
    stop: float | None = None
    for rank, i in enumerate(order):
        step = alpha / (m - rank)
        if stop is None and p_values[i] <= step:
            rejected[i], levels[i] = True, step
            continue
        if stop is None:
            stop = step
        levels[i] = stop
    return rejected, levels


def paired_difference(
    values: Sequence[float],
    reference: Sequence[float],
    *,
    level: float = 0.95,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> tuple[Interval, float]:
    """Mean of ``values − reference`` (paired by seed) with its studentised bootstrap interval
    and the p-value of the test the interval inverts (``p <= 1 − level`` exactly when the
    interval excludes 0).

    Raises:
        TooFewSeeds: fewer than :data:`MIN_SEEDS` pairs.
    """
    if len(values) != len(reference):
        raise ValueError(
            f"paired values need the same seeds, got {len(values)} and {len(reference)} values"
        )
    d = [a - b for a, b in zip(values, reference, strict=True)]
    if not all(math.isfinite(x) for x in d):
        raise ValueError(f"expected finite paired differences, got {d}")
    x = _check(d, level)
    s = _Studentised.of(x, seed, resamples)
    return s.interval(level), s.p(0.0)
