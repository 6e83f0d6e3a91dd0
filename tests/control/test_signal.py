import pytest

from signalsight.control.signal import END_GREEN, HOLD, Interval, SignalSequencer, SignalState
from signalsight.control.timing import TimingRules


class RecordingHead:
    def __init__(self):
        self.applied: list[SignalState] = []

    def apply(self, state, links):
        self.applied.append(state)


def make_sequencer(**rules):
    head = RecordingHead()
    return SignalSequencer(head, TimingRules(**rules)), head


def run(seq, decisions, dt=1.0):
    """Step the sequencer with (decision per tick) and return (t, stage, interval) per tick."""
    out = []
    for k, d in enumerate(decisions, start=1):
        s = seq.step(k * dt, d)
        out.append((k * dt, s.stage, s.interval.value))
    return out


def test_full_cycle_step_sequence():
    seq, head = make_sequencer(min_green_s=2.0)
    seq.start(0.0)
    trace = run(seq, [HOLD, END_GREEN, HOLD, HOLD, HOLD, HOLD, HOLD, HOLD, END_GREEN])
    assert [x[1:] for x in trace] == [
        (0, "green"),
        (0, "amber"),  # t=2: end requested at min green
        (0, "amber"),
        (0, "amber"),
        (0, "amber"),
        (0, "all_red"),  # t=6: amber lasted exactly 4 s
        (0, "all_red"),
        (1, "green"),  # t=8: all-red lasted exactly 2 s
        (1, "green"),  # t=9: end requested before min green 2 s: held
    ]
    assert [s.interval for s in head.applied] == [
        Interval.GREEN,
        Interval.AMBER,
        Interval.ALL_RED,
        Interval.GREEN,
    ]


def test_min_green_holds_an_early_end():
    seq, _ = make_sequencer(min_green_s=5.0)
    seq.start(0.0)
    trace = run(seq, [END_GREEN] * 6)
    assert [x[2] for x in trace] == ["green"] * 4 + ["amber", "amber"]


def test_max_green_ends_a_green_the_controller_holds():
    seq, _ = make_sequencer(min_green_s=1.0, max_green_s=3.0)
    seq.start(0.0)
    trace = run(seq, [HOLD] * 4)
    assert [x[2] for x in trace] == ["green", "green", "amber", "amber"]


def test_phases_rotate():
    seq, _ = make_sequencer(min_green_s=1.0, amber_s=1.0, all_red_s=1.0)
    seq.start(0.0)
    trace = run(seq, [END_GREEN] * 12)
    # green 1 s, amber 1 s, all-red 1 s: a new green every 3 ticks, alternating roads
    assert [(t, stage) for t, stage, i in trace if i == "green"] == [
        (3.0, 1),
        (6.0, 0),
        (9.0, 1),
        (12.0, 0),
    ]


def test_step_before_start_is_an_error():
    seq, _ = make_sequencer()
    with pytest.raises(RuntimeError, match="start"):
        seq.step(1.0, HOLD)


@pytest.mark.parametrize(
    ("rules", "match"),
    [
        pytest.param({"amber_s": 0}, "amber > 0", id="no-amber"),
        pytest.param({"all_red_s": -1}, "all-red >= 0", id="negative-all-red"),
        pytest.param(
            {"min_green_s": 10, "max_green_s": 5}, "min_green_s <= max_green_s", id="min>max"
        ),
        pytest.param({"n_phases": 1}, ">= 2 phases", id="one-phase"),
    ],
)
def test_timing_rules_reject_bad_values(rules, match):
    with pytest.raises(ValueError, match=match):
        TimingRules(**rules)


def test_lost_time_is_the_papers_12_s():
    assert TimingRules().lost_time_s == 12.0
