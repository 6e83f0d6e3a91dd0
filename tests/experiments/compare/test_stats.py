"""Paired statistics of a comparison."""

import pytest

from signalsight.experiments.compare.stats import (
    bootstrap_mean,
    holm,
    paired_difference,
    sign_flip_p,
)


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    values = [10.0, 12.0, 9.5, 11.0, 13.0, 10.5]
    a, b = bootstrap_mean(values), bootstrap_mean(values)
    assert a == b
    assert a.low < a.mean < a.high and a.mean == pytest.approx(sum(values) / 6)
    assert bootstrap_mean(values, level=0.99).high >= a.high


@pytest.mark.parametrize(
    ("values", "match"),
    [
        pytest.param([], "finite values", id="empty"),
        pytest.param([1.0, float("nan")], "finite values", id="nan"),
    ],
)
def test_bootstrap_rejects_bad_values(values, match):
    with pytest.raises(ValueError, match=match):
        bootstrap_mean(values)


@pytest.mark.parametrize(
    ("diffs", "expected"),
    [
        pytest.param([1.0] * 10, 2 / 1024, id="all-better-exact"),
        pytest.param([1.0, -1.0] * 5, 1.0, id="balanced"),
        pytest.param([0.0] * 3, 1.0, id="no-difference"),
    ],
)
def test_sign_flip_p(diffs, expected):
    assert sign_flip_p(diffs) == pytest.approx(expected)


def test_sign_flip_p_monte_carlo_beyond_16_pairs():
    p = sign_flip_p([1.0] * 20)
    assert p < 0.001


def test_holm_step_down():
    adjusted, levels = holm([0.01, 0.04, 0.03, 0.5])
    assert adjusted == pytest.approx([0.04, 0.09, 0.09, 0.5])
    assert levels == pytest.approx([0.0125, 0.025, 1 / 60, 0.05])


def test_paired_difference_pairs_by_seed():
    iv, p = paired_difference([5.0, 6.0, 7.0, 8.0], [6.0, 7.0, 8.0, 9.0])
    assert (iv.mean, iv.low, iv.high) == (-1.0, -1.0, -1.0)
    assert iv.excludes_zero() and p == pytest.approx(2 / 16)
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference([1.0], [1.0, 2.0])
