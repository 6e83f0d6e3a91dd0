import pytest
from numpy.testing import assert_allclose

from signalsight.experiments.paper import paper_groups
from signalsight.traffic.paper_metrics import average_passes, paper_measures, total_time_lost_s

CASES = [(g, c) for g in paper_groups() for c in ("fixed", "smart")]


@pytest.mark.reference
@pytest.mark.parametrize(
    ("group", "controller"), CASES, ids=[f"{g.experiment}-{g.group}-{c}" for g, c in CASES]
)
def test_eqs_10_to_12_reproduce_tables_vii_viii_from_tables_v_vi(group, controller):
    row = group.paper[controller]
    m = paper_measures(row["avg_speed_kmh"], row["sim_min"] * 60)
    assert_allclose(m.time_lost_per_pass_s, row["time_lost_s"], atol=0.05)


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
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()
