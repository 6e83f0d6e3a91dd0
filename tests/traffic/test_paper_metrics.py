import pytest
from numpy.testing import assert_allclose

from signalsight.experiments.paper.groups import paper_groups
from signalsight.traffic.paper_metrics import (
    average_passes,
    average_speed_kmh,
    counting_accuracy,
    paper_measures,
    time_lost_per_pass_s,
    total_time_lost_s,
)

CASES = [(g, c) for g in paper_groups() for c in ("fixed", "smart")]


@pytest.mark.reference
@pytest.mark.parametrize(
    ("group", "controller"), CASES, ids=[f"{g.experiment}-{g.group}-{c}" for g, c in CASES]
)
def test_eqs_10_to_12_reproduce_tables_vii_viii_from_tables_v_vi(group, controller):
    row = group.paper[controller]
    m = paper_measures(row["avg_speed_kmh"], row["sim_min"] * 60)
    assert_allclose(m.time_lost_per_pass_s, row["time_lost_s"], atol=0.05)


def test_eq_9_average_speed_is_the_mean_of_every_sample_in_kmh():
    # two cars over three samples: one at 10 m/s throughout, one stopped for the last two
    assert average_speed_kmh(10 + 10 + 10 + 5 + 0 + 0, 6) == pytest.approx(35 / 6 * 3.6)
    assert average_speed_kmh(0.0, 0) == 0.0  # nothing sampled


def test_eq_12_is_eq_10_over_eq_11():
    m = paper_measures(53.704, 15.2 * 60)
    assert time_lost_per_pass_s(m.total_time_lost_s, m.average_passes) == m.time_lost_per_pass_s
    assert time_lost_per_pass_s(60.0, 3.0) == 20.0


def test_counting_accuracy_lives_with_the_metrics_and_where_it_was():
    from signalsight.sim import vision_loop

    assert vision_loop.counting_accuracy is counting_accuracy
    overall, per_lane = counting_accuracy({"a": 12, "b": 8, "c": 5}, {"a": 10, "b": 10, "c": 0})
    assert overall == pytest.approx(1 - (2 + 2 + 5) / 20)
    assert per_lane == {"a": pytest.approx(0.8), "b": pytest.approx(0.8), "c": None}


def test_free_flow_loses_nothing():
    m = paper_measures(60.0, 900.0)
    assert m.total_time_lost_s == 0
    assert_allclose(m.average_passes, 5.0)
    assert m.time_lost_per_pass_s == 0


@pytest.mark.parametrize(
    ("call", "match"),
    [
        pytest.param(lambda: total_time_lost_s(50, 0, 900), "speed limit", id="zero-limit"),
        pytest.param(lambda: average_passes(900, 10, 0), "lap time", id="zero-lap"),
        pytest.param(lambda: paper_measures(-400.0, 900.0), "breaks down", id="no-passes"),
        pytest.param(lambda: average_speed_kmh(1.0, -1), "samples", id="negative-samples"),
        pytest.param(lambda: time_lost_per_pass_s(10.0, 0.0), "passes", id="zero-passes"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
