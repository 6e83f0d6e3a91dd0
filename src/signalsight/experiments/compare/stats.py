"""Statistics of a paired comparison over seeds (common random numbers).

Every controller runs on the same seeds, so a controller's value on seed ``s`` is paired with the
reference's on ``s``. The mean gets a percentile bootstrap interval (Efron & Tibshirani 1993,
ch. 13); the mean paired difference gets one too, and a two-sided sign-flip permutation test
(exact up to 16 seeds, Monte Carlo beyond) gives its p-value. Across scenarios the p-values of one
controller against the reference are corrected with Holm's step-down method (Holm 1979), and each
difference interval is drawn at the level of its step (``1 − α / (m − rank + 1)``), so an interval
that excludes zero is a Holm-significant difference.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["Interval", "bootstrap_mean", "holm", "paired_difference", "sign_flip_p"]

BOOTSTRAP_RESAMPLES = 10_000


@dataclass(frozen=True)
class Interval:
    """A mean and its confidence interval."""

    mean: float
    low: float
    high: float
    level: float

    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0


def bootstrap_mean(
    values: Sequence[float],
    *,
    level: float = 0.95,
    seed: int = 0,
    resamples: int = BOOTSTRAP_RESAMPLES,
) -> Interval:
    """The mean of ``values`` with a percentile bootstrap interval (seeded, reproducible).

    >>> iv = bootstrap_mean([1.0, 2.0, 3.0, 4.0])
    >>> iv.mean, 1.0 <= iv.low < 2.5 < iv.high <= 4.0
    (2.5, True)
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"expected finite values to average, got {list(values)}")
    if not 0 < level < 1:
        raise ValueError(f"confidence level must be in (0, 1), got {level}")
    mean = float(x.mean())
    if x.size == 1:
        return Interval(mean, mean, mean, level)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    a = (1 - level) / 2
    return Interval(mean, float(np.quantile(means, a)), float(np.quantile(means, 1 - a)), level)


def sign_flip_p(differences: Sequence[float], *, seed: int = 0, resamples: int = 20_000) -> float:
    """Two-sided p-value of "mean paired difference = 0" by flipping signs (exact for ≤ 16 pairs).

    >>> sign_flip_p([1.0, 1.0, 1.0, 1.0, 1.0])  # 2 of 32 sign patterns are as extreme
    0.0625
    >>> sign_flip_p([0.0, 0.0])
    1.0
    """
    d = np.asarray(differences, dtype=float)
    if d.size == 0:
        raise ValueError("expected at least one paired difference, got none")
    observed = abs(d.mean())
    if observed == 0:
        return 1.0
    if d.size <= 16:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=d.size)))
    else:
        signs = np.random.default_rng(seed).choice((1.0, -1.0), size=(resamples, d.size))
    means = np.abs((signs * d).mean(axis=1))
    return float(np.mean(means >= observed - 1e-12))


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


def paired_difference(
    values: Sequence[float],
    reference: Sequence[float],
    *,
    level: float = 0.95,
    seed: int = 0,
) -> tuple[Interval, float]:
    """Mean of ``values − reference`` (paired by seed) with its bootstrap interval, and the
    sign-flip p-value."""
    if len(values) != len(reference):
        raise ValueError(
            f"paired values need the same seeds, got {len(values)} and {len(reference)} values"
        )
    d = [a - b for a, b in zip(values, reference, strict=True)]
    if not all(math.isfinite(x) for x in d):
        raise ValueError(f"expected finite paired differences, got {d}")
    return bootstrap_mean(d, level=level, seed=seed), sign_flip_p(d, seed=seed)
