import math

import pytest
from numpy.testing import assert_allclose

from signalsight.experiments.paper.groups import constants, paper_groups
from signalsight.traffic.webster import (
    WebsterLimits,
    cycle_paper_s,
    cycle_webster_s,
    flow_ratio,
    green_splits_s,
    lost_time_s,
    plan_greens,
)

L = lost_time_s(2, 4.0, 2.0)


@pytest.mark.reference
@pytest.mark.parametrize("group", paper_groups(1), ids=lambda g: g.group)
def test_webster_original_reproduces_table_iii_cycle_within_3_percent(group):
    y = flow_ratio(group.flow_veh_s * 3600, constants()["max_flow_veh_h"])
    assert_allclose(cycle_webster_s(2 * y, L), group.fixed_cycle_s, rtol=0.03)


@pytest.mark.parametrize(
    ("y_sum", "paper", "webster"),
    [
        pytest.param(0.0, 18.0, 23.0, id="no-flow"),
        pytest.param(0.5, 36.0, 46.0, id="half"),
        pytest.param(0.9, 180.0, 230.0, id="near-saturation"),
    ],
)
def test_cycle_formulas(y_sum, paper, webster):
    assert_allclose(cycle_paper_s(y_sum, L), paper)
    assert_allclose(cycle_webster_s(y_sum, L), webster)


def test_paper_cycle_is_infinite_at_y_one_and_webster_refuses():
    assert math.isinf(cycle_paper_s(1.0, L))
    with pytest.raises(ValueError, match="must be < 1"):
        cycle_webster_s(1.0, L)


def test_green_splits_follow_ratios():
    assert_allclose(green_splits_s([0.1, 0.3], 52.0, 12.0), (10.0, 30.0))
    with pytest.raises(ValueError, match="Y > 0"):
        green_splits_s([0.0, 0.0], 52.0, 12.0)


@pytest.mark.parametrize(
    ("ratios", "formula", "greens", "flags"),
    [
        pytest.param([0.2, 0.2], "paper", (9.0, 9.0), (), id="equal-flows-paper"),
        pytest.param([0.2, 0.2], "webster", (13.166667, 13.166667), (), id="equal-flows-webster"),
        pytest.param([0.0, 0.0], "paper", (5.0, 5.0), ("no_demand",), id="zero-flows-min-green"),
        pytest.param([0.3, 0.0], "paper", (13.714286, 5.0), ("clamped",), id="one-zero-flow"),
        pytest.param([0.5, 0.5], "paper", (54.0, 54.0), ("oversaturated",), id="y-equals-1"),
        pytest.param([0.8, 0.7], "paper", (57.6, 50.4), ("oversaturated",), id="y-above-1"),
        pytest.param(
            [0.5, 0.47], "webster", (55.670103, 52.329897), ("oversaturated",), id="y-0.97"
        ),
        pytest.param([0.46, 0.46], "paper", (54.0, 54.0), ("clamped",), id="cycle-capped"),
        pytest.param([0.85, 0.05], "paper", (60.0, 6.0), ("clamped",), id="max-green"),
    ],
)
def test_plan_greens_within_limits(ratios, formula, greens, flags):
    plan = plan_greens(ratios, L, formula=formula)
    assert_allclose(plan.greens_s, greens, rtol=1e-6)
    for flag in ("oversaturated", "no_demand", "clamped"):
        assert getattr(plan, flag) is (flag in flags), flag
    lim = WebsterLimits()
    assert all(lim.min_green_s - 1e-9 <= g <= lim.max_green_s + 1e-9 for g in plan.greens_s)
    assert plan.cycle_s <= lim.max_cycle_s + 1e-9
    assert_allclose(plan.cycle_s, sum(plan.greens_s) + L)


@pytest.mark.parametrize(
    ("ratios", "formula", "match"),
    [
        pytest.param([0.2, -0.1], "paper", "finite and >= 0", id="negative"),
        pytest.param([0.2, math.nan], "paper", "finite and >= 0", id="nan"),
        pytest.param([math.inf, 0.1], "paper", "finite and >= 0", id="inf"),
        pytest.param([], "paper", "at least one", id="empty"),
        pytest.param([0.2, 0.2], "magic", "one of", id="unknown-formula"),
    ],
)
def test_plan_greens_rejects_bad_input(ratios, formula, match):
    with pytest.raises(ValueError, match=match):
        plan_greens(ratios, L, formula=formula)


@pytest.mark.parametrize(
    ("flow", "qmax", "match"),
    [
        pytest.param(100.0, 0.0, "maximum flow", id="zero-qmax"),
        pytest.param(-1.0, 1679.0, "flow must be", id="negative-flow"),
        pytest.param(math.nan, 1679.0, "flow must be", id="nan-flow"),
    ],
)
def test_flow_ratio_rejects_bad_input(flow, qmax, match):
    with pytest.raises(ValueError, match=match):
        flow_ratio(flow, qmax)


def test_ratios_whose_sum_overflows_still_give_a_bounded_plan():
    """Found by the fault suite's hypothesis search: two ratios near 9e307 sum to inf."""
    plan = plan_greens([8.988465674311579e307, 8.98846567431158e307], 12.0)
    assert plan.oversaturated
    assert plan.cycle_s == pytest.approx(120.0)
    assert all(5.0 <= g <= 60.0 for g in plan.greens_s)
