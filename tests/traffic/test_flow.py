import pytest

from signalsight.traffic.flow import LaneWindow, window_flow_veh_s
from signalsight.traffic.measurements import Measurements


def test_window_flow():
    assert window_flow_veh_s(6, 40.0) == 0.15
    with pytest.raises(ValueError, match="> 0 s"):
        window_flow_veh_s(3, 0.0)
    with pytest.raises(ValueError, match=">= 0"):
        window_flow_veh_s(-1, 10.0)


def test_lane_window_step_sequence():
    w = LaneWindow(["a", "b"])
    w.add({"a": 5})  # before the first open: ignored
    assert w.close(10.0) is None  # first close opens the first window
    w.add({"a": 2, "b": 1})
    w.add({"a": 1, "c": 9})  # unknown lanes are not this road's
    closed = w.close(40.0)
    assert closed is not None
    assert closed.counts == {"a": 3, "b": 1}
    assert closed.duration_s == 30.0
    assert closed.max_flow_veh_s() == pytest.approx(0.1)
    w.add({"b": 6})
    again = w.close(70.0)  # windows are back to back
    assert again.start_s == 40.0 and again.counts == {"a": 0, "b": 6}


def test_lane_window_needs_lanes():
    with pytest.raises(ValueError, match="at least one lane"):
        LaneWindow([])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"t_s": 1.0, "since_s": 2.0}, "backwards", id="backwards"),
        pytest.param({"t_s": 2.0, "since_s": 1.0, "counts": {"a": -1}}, ">= 0", id="negative"),
        pytest.param({"t_s": 2.0, "since_s": 1.0, "counts": {"a": 1.5}}, "integer", id="float"),
    ],
)
def test_measurements_reject_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Measurements(**kwargs)
