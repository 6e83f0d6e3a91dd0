import pytest

from signalsight.vision.count import Crossing, FlowEstimator


def make_crossings(lane, times, vehicles=1):
    return [Crossing(lane, k, t, vehicles) for k, t in enumerate(times)]


@pytest.mark.parametrize(
    ("window", "expected"),
    [
        pytest.param((0.0, 10.0), {"a": 3, "b": 1}, id="all"),
        pytest.param((1.0, 5.0), {"a": 1, "b": 1}, id="start-exclusive-end-inclusive"),
        pytest.param((5.0, 5.0), {"a": 0, "b": 0}, id="empty-window"),
        pytest.param((9.5, 20.0), {"a": 0, "b": 0}, id="after-everything"),
    ],
)
def test_counts_over_windows(window, expected):
    fe = FlowEstimator(["a", "b"])
    fe.add(make_crossings("a", [1.0, 5.0, 9.0]))
    fe.add(make_crossings("b", [3.0]))
    assert fe.counts(*window) == expected


def test_flows_are_eq4_and_merged_boxes_weigh_two():
    fe = FlowEstimator(["a"])
    fe.add(make_crossings("a", [2.0, 4.0]))
    fe.add([Crossing("a", 9, 6.0, vehicles=2)])
    assert fe.flows_veh_s(0.0, 8.0) == {"a": pytest.approx(4 / 8.0)}
    w = fe.window(0.0, 8.0)
    assert w.counts == {"a": 4} and w.max_flow_veh_s() == pytest.approx(0.5)


def test_out_of_order_crossings_and_measurements():
    fe = FlowEstimator(["a"])
    fe.add(make_crossings("a", [5.0, 1.0, 3.0]))
    m = fe.measurements(2.0, 5.0)
    assert dict(m.counts) == {"a": 2} and (m.since_s, m.t_s) == (2.0, 5.0)


def test_intervals_cover_the_span():
    fe = FlowEstimator(["a"])
    fe.add(make_crossings("a", [10.0, 59.9, 60.0, 61.0, 125.0]))
    got = [(w.start_s, w.end_s, w.counts["a"]) for w in fe.intervals(0.0, 130.0, 60.0)]
    assert got == [(0.0, 60.0, 3), (60.0, 120.0, 1), (120.0, 130.0, 1)]


def test_horizon_prunes_old_crossings_but_keeps_totals():
    fe = FlowEstimator(["a"], horizon_s=10.0)
    fe.add(make_crossings("a", [1.0, 2.0]))
    fe.add(make_crossings("a", [30.0]))
    assert fe.counts(0.0, 5.0) == {"a": 0}  # forgotten
    assert fe.counts(20.0, 31.0) == {"a": 1} and fe.total("a") == 3


@pytest.mark.parametrize(
    ("call", "match"),
    [
        pytest.param(lambda fe: fe.add([Crossing("zz", 1, 0.0)]), "unknown lane", id="lane"),
        pytest.param(lambda fe: fe.counts(5.0, 1.0), "start <= end", id="backwards"),
        pytest.param(lambda fe: fe.window(1.0, 1.0), "> 0 s", id="zero-window"),
        pytest.param(lambda fe: fe.intervals(0.0, 10.0, 0.0), "interval_s", id="interval"),
    ],
)
def test_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call(FlowEstimator(["a"]))


def test_needs_lanes():
    with pytest.raises(ValueError, match="at least one lane"):
        FlowEstimator([])
