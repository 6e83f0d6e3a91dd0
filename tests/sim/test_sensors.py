import pytest

from signalsight.sim.sensors import LaneExitCounter


@pytest.mark.parametrize(
    ("steps", "expected_counts", "expected_total"),
    [
        pytest.param([{"a": ["1"]}, {"a": ["1"]}, {"a": []}], [0, 0, 1], 1, id="clean-pass"),
        pytest.param([{"a": ["1", "2"]}, {"a": ["2"]}, {"a": []}], [0, 1, 1], 2, id="two-in-a-row"),
        pytest.param(
            [{"a": ["1"]}, {"a": ["1", "2"]}, {"a": ["2"]}], [0, 0, 1], 1, id="enter-and-leave"
        ),
        pytest.param(
            [{"a": []}, {"a": ["1"]}, {}, {"a": ["1"]}, {}],
            [0, 0, 1, 0, 1],
            2,
            id="lap-counts-again",
        ),
        pytest.param([{"a": ["1"]}] * 4, [0, 0, 0, 0], 0, id="waiting-at-red"),
    ],
)
def test_lane_exit_counter_step_sequences(steps, expected_counts, expected_total):
    c = LaneExitCounter(["a"])
    assert [c.update(s)["a"] for s in steps] == expected_counts
    assert c.total["a"] == expected_total


def test_lanes_are_counted_separately():
    c = LaneExitCounter(["a", "b"])
    c.update({"a": ["1"], "b": ["2"]})
    assert c.update({"a": [], "b": ["2"]}) == {"a": 1, "b": 0}
    c.reset()
    assert c.update({"a": [], "b": []}) == {"a": 0, "b": 0}


def test_counter_needs_lanes():
    with pytest.raises(ValueError, match="at least one lane"):
        LaneExitCounter([])


def test_a_lane_change_or_a_trip_end_is_not_a_stop_line_pass():
    c = LaneExitCounter(["a_0"])
    c.update({"a_0": ["1", "2", "3"]})
    # 1 crossed, 2 changed lane on the same edge, 3 ended its trip on the lane
    stayed = {"2", "3"}
    counts = c.update({"a_0": []}, crossed=lambda lane, v: v not in stayed)
    assert counts == {"a_0": 1} and c.total == {"a_0": 1}
