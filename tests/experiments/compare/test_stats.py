"""Paired statistics of a comparison: one method (the studentised bootstrap) for the interval and
the test, Holm's step-down honoured by both, and the interval's coverage."""

import numpy as np
import pytest

from signalsight.experiments.compare.stats import (
    BOOTSTRAP_RESAMPLES,
    MIN_SEEDS,
    TooFewSeeds,
    bootstrap_mean,
    holm,
    holm_levels,
    paired_difference,
    studentised_p,
)


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    values = [10.0, 12.0, 9.5, 11.0, 13.0, 10.5]
    a, b = bootstrap_mean(values), bootstrap_mean(values)
    assert a == b
    assert a.low < a.mean < a.high and a.mean == pytest.approx(sum(values) / 6)
    assert bootstrap_mean(values, level=0.99).high >= a.high


@pytest.mark.parametrize(
    ("values", "error", "match"),
    [
        pytest.param([], ValueError, "finite values", id="empty"),
        pytest.param([1.0, float("nan")] * 3, ValueError, "finite values", id="nan"),
        pytest.param([1.0, 2.0, 3.0, 4.0], TooFewSeeds, "too few seeds", id="four-seeds"),
        pytest.param([1.0], TooFewSeeds, "too few seeds", id="one-seed"),
    ],
)
def test_bootstrap_rejects_bad_or_too_few_values(values, error, match):
    with pytest.raises(error, match=match):
        bootstrap_mean(values)


@pytest.mark.parametrize(
    "diffs",
    [
        # the percentile interval excluded 0 here while the exact sign-flip p was 0.0625
        pytest.param([0.2, 0.3, 0.4, 0.35, 0.25], id="five-positive"),
        pytest.param([1.0, -0.2, 0.4, 0.1, 0.3, -0.1], id="mixed"),
        pytest.param([-3.0, -2.5, -4.0, -3.2, -2.8, -3.1, -2.9, -3.3, -3.0, -2.7], id="ten"),
        pytest.param([0.0, 0.1, -0.1, 0.05, -0.05], id="near-zero"),
    ],
)
@pytest.mark.parametrize("level", [0.95, 1 - 0.05 / 3, 0.99])
def test_the_interval_excludes_zero_exactly_when_the_test_rejects(diffs, level):
    iv, p = paired_difference(diffs, [0.0] * len(diffs), level=level)
    assert iv.excludes_zero() == (p <= 1 - level), (iv, p)


def test_agreement_on_many_random_samples():
    rng = np.random.default_rng(7)
    disagree = 0
    for k in range(200):
        n = int(rng.integers(MIN_SEEDS, 13))
        d = rng.normal(rng.uniform(-1.5, 1.5), 1.0, n)
        iv, p = paired_difference(list(d), [0.0] * n, seed=k)
        disagree += iv.excludes_zero() != (p <= 0.05)
    assert disagree == 0


def test_the_monte_carlo_p_is_never_zero():
    d = [5.0 + 0.01 * k for k in range(20)]
    smallest = 2 / (BOOTSTRAP_RESAMPLES + 1)  # two-sided: (0 + 1) / (B + 1), twice
    assert studentised_p(d) == pytest.approx(smallest)
    assert studentised_p([2.0] * 6) == pytest.approx(smallest)
    assert studentised_p([0.0] * 6) == 1.0


def test_holm_step_down():
    adjusted, levels = holm([0.01, 0.04, 0.03, 0.5])
    assert adjusted == pytest.approx([0.04, 0.09, 0.09, 0.5])
    assert levels == pytest.approx([0.0125, 0.025, 1 / 60, 0.05])


@pytest.mark.parametrize(
    ("p_values", "rejected", "alphas"),
    [
        pytest.param([0.03, 0.04], [False, False], [0.025, 0.025], id="holm-rejects-neither"),
        pytest.param([0.001, 0.02], [True, True], [0.025, 0.05], id="both"),
        pytest.param(
            [0.001, 0.04, 0.5], [True, False, False], [0.05 / 3, 0.025, 0.025], id="stops"
        ),
        pytest.param([0.2], [False], [0.05], id="one"),
    ],
)
def test_holm_levels_follow_the_step_down(p_values, rejected, alphas):
    got_rejected, got_alphas = holm_levels(p_values)
    assert got_rejected == rejected
    assert got_alphas == pytest.approx(alphas)
    # an interval at its alpha excludes 0 exactly when Holm rejects (p <= alpha)
    assert [p <= a for p, a in zip(p_values, got_alphas, strict=True)] == rejected


def test_paired_difference_pairs_by_seed():
    iv, p = paired_difference([5.0, 6.0, 7.0, 8.0, 9.5], [6.0, 7.0, 8.0, 9.0, 10.0])
    assert iv.mean == pytest.approx(-0.9) and iv.high < 0 and p <= 0.05
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference([1.0], [1.0, 2.0])
    with pytest.raises(TooFewSeeds):
        paired_difference([1.0, 2.0], [1.0, 2.0])


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 10])
@pytest.mark.parametrize(
    ("draw", "mean"),
    [
        pytest.param(lambda r, n: r.normal(1.0, 1.0, n), 1.0, id="normal"),
        pytest.param(lambda r, n: r.gamma(2.0, 1.0, n), 2.0, id="skewed-gamma2"),
    ],
)
def test_nominal_95_covers_93_to_97_percent(draw, mean, n):
    """2000 samples (binomial s.e. 0.5 %): the 95 % interval holds the true mean 93-97 % of the
    time. (Measured with 3000: normal 94.2 / 95.1 %, gamma(2) 94.8 / 95.7 %, exponential 92.8 /
    94.1 %, chi-squared(3) 93.7 / 95.0 % at n = 5 / 10.)"""
    rng = np.random.default_rng(2026 + n)
    trials = 2000
    hits = sum(
        (iv := bootstrap_mean(draw(rng, n), seed=k)).low <= mean <= iv.high for k in range(trials)
    )
    assert 0.93 <= hits / trials <= 0.97
