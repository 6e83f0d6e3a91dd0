import time

import pytest

from signalsight.control.eventlog import MemoryEventLog
from signalsight.control.guard import (
    ConflictMatrix,
    GuardConfig,
    LinkMonitor,
    SignalGuard,
    WatchedController,
)
from signalsight.control.signal import END_GREEN, HOLD, Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.measurements import Measurements

G, A, R = Interval.GREEN, Interval.AMBER, Interval.ALL_RED

# the two-ring junction: links 0, 2 (north-south, stage 0) cross links 1, 3 (east-west, stage 1)
CROSS = ConflictMatrix.from_pairs([0, 1, 0, 1], [(0, 1), (0, 3), (2, 1), (2, 3)])


class RecordingHead:
    def __init__(self):
        self.applied: list[SignalState] = []

    def apply(self, state):
        self.applied.append(state)


def make_guard(conflicts=CROSS, fallback=(10.0, 10.0), release=1, **rules):
    head = RecordingHead()
    events = MemoryEventLog()
    guard = SignalGuard(
        head,
        TimingRules(**rules),
        GuardConfig(conflicts, fallback_greens_s=fallback, release_after_cycles=release),
        log=events,
    )
    return guard, head, events


# -- conflict matrix -------------------------------------------------------------------------


def test_conflict_matrix_from_pairs_is_symmetric_and_renders_states():
    assert CROSS.conflict(1, 0) and CROSS.conflict(3, 2)
    assert not CROSS.conflict(0, 2)
    assert CROSS.state_string(SignalState(0, G, 0.0)) == "GrGr"
    assert CROSS.state_string(SignalState(1, A, 0.0)) == "ryry"
    assert CROSS.state_string(SignalState(1, R, 0.0)) == "rrrr"


@pytest.mark.parametrize(
    ("stages", "pairs", "match"),
    [
        pytest.param([0, 1], [(0, 0)], "another link", id="self-conflict"),
        pytest.param([0, 1], [(0, 5)], "outside", id="unknown-link"),
        pytest.param([0, 0], [(0, 1)], "both turn green in stage 0", id="same-stage-foes"),
        pytest.param([], [], "at least one", id="no-links"),
    ],
)
def test_conflict_matrix_rejects_bad_input(stages, pairs, match):
    with pytest.raises(ValueError, match=match):
        ConflictMatrix.from_pairs(stages, pairs)


@pytest.mark.sumo
def test_conflict_matrix_from_sumo_net_reads_the_junction_foes(tmp_path):
    from signalsight.sim.network import JUNCTION_ID, build_two_ring_network

    net = build_two_ring_network(tmp_path)
    # SUMO's link order at J: Lne_J (0, left ring), Rse_J (1), Lse_J (2), Rsw_J (3)
    m = ConflictMatrix.from_sumo_net(net.net_file, JUNCTION_ID, [0, 1, 0, 1])
    assert m.foes == CROSS.foes
    with pytest.raises(ValueError, match="both turn green"):
        ConflictMatrix.from_sumo_net(net.net_file, JUNCTION_ID, [0, 0, 1, 1])
    with pytest.raises(ValueError, match=r"expected 0\.\.2"):
        ConflictMatrix.from_sumo_net(net.net_file, JUNCTION_ID, [0, 1, 0])
    with pytest.raises(ValueError, match="junction 'nope'"):
        ConflictMatrix.from_sumo_net(net.net_file, "nope", [0, 1, 0, 1])


# -- link monitor ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("trace", "problems"),
    [
        pytest.param(
            [(0, "GrGr"), (20, "yryr"), (24, "rrrr"), (26, "rGrG"), (40, "ryry"), (44, "rrrr")],
            [],
            id="clean-cycle",
        ),
        pytest.param([(0, "GGrr")], ["links 0 and 1 conflict, both green"], id="conflict"),
        pytest.param([(0, "GrGr"), (20, "rrrr")], ["no amber"] * 2, id="green-to-red"),
        pytest.param(
            [(0, "GrGr"), (20, "yryr"), (23, "rrrr")], ["amber lasted 3.000"] * 2, id="short-amber"
        ),
        pytest.param(
            [(0, "GrGr"), (20, "yryr"), (24, "rrrr"), (25, "rGrG")],
            ["all-red must last"] * 4,
            id="short-all-red",
        ),
        pytest.param(
            [(0, "GrGr"), (20, "yryr"), (24, "rGrG")],
            ["no all-red"] * 4,
            id="no-all-red",
        ),
        pytest.param(
            [(0, "GrGr"), (20, "yGyr")],
            ["while foe 0 amber", "while foe 2 amber"],
            id="green-beside-amber",
        ),
        pytest.param(
            [(0, "GrGr"), (20, "yryr"), (22, "GrGr")],
            ["ended into 'G'"] * 2,
            id="amber-back-to-green",
        ),
        pytest.param([(0, "GrGx")], ["unexpected link state 'x'"], id="bad-char"),
        pytest.param([(0, "GrG")], ["expected 4 link states"], id="short-string"),
    ],
)
def test_link_monitor_step_sequences(trace, problems):
    m = LinkMonitor(CROSS, amber_s=4.0, all_red_s=2.0)
    for t, links in trace:
        m.observe(float(t), links)
    assert len(m.problems) == len(problems), [p.reason for p in m.problems]
    for p, expected in zip(m.problems, problems, strict=True):
        assert expected in p.reason


def test_link_monitor_check_does_not_record():
    m = LinkMonitor(CROSS, 4.0, 2.0)
    m.observe(0.0, "GrGr")
    assert m.check(1.0, "rrrr")
    assert m.problems == []
    assert m.check(0.5, "GrGr") == []


# -- guard -----------------------------------------------------------------------------------


def cycle_requests():
    """A legal cycle: green 0 for 10 s, amber 4, all-red 2, green 1 ..."""
    return [
        (10.0, SignalState(0, A, 10.0)),
        (14.0, SignalState(0, R, 14.0)),
        (16.0, SignalState(1, G, 16.0)),
        (26.0, SignalState(1, A, 26.0)),
        (30.0, SignalState(1, R, 30.0)),
        (32.0, SignalState(0, G, 32.0)),
    ]


def test_guard_passes_a_legal_cycle_and_applies_only_changes():
    guard, head, events = make_guard()
    guard.start(0.0)
    for t, req in cycle_requests():
        assert guard.step(t, req) == req
        assert guard.step(t + 0.5, req) == req  # holding is not a change
    assert guard.violations == 0 and events.of_kind("refusal") == []
    assert [s.interval for s in head.applied] == [G, A, R, G, A, R, G]
    assert guard.monitor.problems == []


@pytest.mark.parametrize(
    ("setup", "t", "asked", "match"),
    [
        pytest.param(
            [], 3.0, SignalState(0, A, 3.0), "ended after 3.000 s < min 5.0", id="green-under-min"
        ),
        pytest.param(
            [], 10.0, SignalState(1, G, 10.0), "only be followed by its amber", id="green-to-green"
        ),
        pytest.param(
            [], 10.0, SignalState(0, R, 10.0), "only be followed by its amber", id="skip-amber"
        ),
        pytest.param(
            [(10.0, SignalState(0, A, 10.0))],
            12.0,
            SignalState(0, R, 12.0),
            "amber of stage 0 cut at 2.000",
            id="short-amber",
        ),
        pytest.param(
            [(10.0, SignalState(0, A, 10.0))],
            14.0,
            SignalState(1, G, 14.0),
            "only be followed by all-red",
            id="amber-to-green",
        ),
        pytest.param(
            [(10.0, SignalState(0, A, 10.0)), (14.0, SignalState(0, R, 14.0))],
            15.0,
            SignalState(1, G, 15.0),
            "all-red after stage 0 cut at 1.000",
            id="short-all-red",
        ),
        pytest.param(
            [(10.0, SignalState(0, A, 10.0)), (14.0, SignalState(0, R, 14.0))],
            16.0,
            SignalState(0, G, 16.0),
            "followed by stage 1's green",
            id="same-stage-again",
        ),
        pytest.param([], 10.0, SignalState(0, A, 9.0), "must start now", id="back-dated"),
        pytest.param(
            [], 61.0, SignalState(0, G, 0.0), "held past its deadline 60.000", id="past-max-green"
        ),
    ],
)
def test_guard_refuses_and_runs_the_safe_sequence(setup, t, asked, match):
    guard, _, events = make_guard()
    guard.start(0.0)
    for ts, req in setup:
        guard.step(ts, req)
    before = guard.state
    shown = guard.step(t, asked)
    assert guard.violations == 1
    assert match in guard.refusals[0].reason
    assert events.of_kind("refusal")[0]["reason"] == guard.refusals[0].reason
    assert guard.in_fallback
    # the shown state is the safe successor of what was in force, never the refused request
    assert shown == before or shown.since_s == t
    assert shown.interval in (before.interval, A, R, G)
    assert guard.monitor.problems == []


def test_guard_fallback_runs_proper_transitions_then_releases():
    guard, _, _ = make_guard(fallback=(8.0, 12.0), release=1)
    guard.start(0.0)
    guard.fault(1.0, "controller raised")
    trace = []
    t = 1.0
    while t < 90.0:
        t = round(t + 0.5, 6)
        s = guard.step(t, guard.state)  # the requester just holds; the guard drives
        if not trace or trace[-1][1:] != (s.stage, s.interval):
            trace.append((t, s.stage, s.interval))
    # green 0 ends at its fallback 8 s, then 4 s amber, 2 s all-red, green 1 for 12 s ...
    assert trace[:6] == [
        (1.5, 0, G),
        (8.0, 0, A),
        (12.0, 0, R),
        (14.0, 1, G),
        (26.0, 1, A),
        (30.0, 1, R),
    ]
    assert guard.monitor.problems == []
    assert guard.violations == 1 and guard.fallback_entries == 1
    # after one full fallback cycle (2 greens) control returns at the next green start
    assert not guard.in_fallback
    released_at = next(tr for tr in trace if tr[0] > 30.0)
    assert released_at[2] is G


def test_guard_latches_when_release_is_none():
    guard, _, _ = make_guard(release=None)
    guard.start(0.0)
    guard.fault(0.5, "boom")
    for k in range(1, 600):
        guard.step(k * 0.5, guard.state)
    assert guard.in_fallback


def test_guard_ends_a_green_early_for_the_max_cycle():
    # max green 60 s each, but the cycle may last only 100 s: 60 + 6 + green 1 + 6 <= 100
    guard, _, _ = make_guard(max_cycle_s=100.0)
    guard.start(0.0)
    assert guard.green_deadline_s(SignalState(0, G, 0.0)) == pytest.approx(60.0)
    for t, req in [
        (60.0, SignalState(0, A, 60.0)),
        (64.0, SignalState(0, R, 64.0)),
        (66.0, SignalState(1, G, 66.0)),
    ]:
        guard.step(t, req)
    assert guard.green_deadline_s(guard.state) == pytest.approx(94.0)
    guard.step(94.5, guard.state)
    assert guard.violations == 1 and "deadline 94.000" in guard.refusals[0].reason


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"max_cycle_s": 20.0}, "cannot hold 2 minimum greens", id="cycle-too-short"),
        pytest.param({"fallback": (10.0,)}, "expected 2 fallback greens", id="fallback-length"),
        pytest.param(
            {"conflicts": ConflictMatrix.stages_only(3)}, "names 3 stages", id="too-many-stages"
        ),
    ],
)
def test_guard_rejects_bad_configuration(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_guard(**kwargs)


def test_guard_config_validates():
    with pytest.raises(ValueError, match="fallback greens"):
        GuardConfig(fallback_greens_s=(10.0, float("nan")))
    with pytest.raises(ValueError, match="release_after_cycles"):
        GuardConfig(release_after_cycles=0)


def test_guard_step_before_start_is_an_error():
    guard, _, _ = make_guard()
    with pytest.raises(RuntimeError, match="start"):
        guard.step(1.0, SignalState(0, G, 0.0))


# -- watched controller ----------------------------------------------------------------------


class Scripted:
    name = "scripted"

    def __init__(self, answers):
        self.answers = list(answers)

    def decide(self, t_s, measurements, state):
        a = self.answers.pop(0)
        if isinstance(a, Exception):
            raise a
        if a == "sleep":
            time.sleep(0.5)
            return HOLD
        return a

    def reset(self):
        pass


M = Measurements(1.0, 0.0, {})


@pytest.mark.parametrize(
    ("answer", "match"),
    [
        pytest.param(RuntimeError("boom"), "raised RuntimeError: boom", id="raises"),
        pytest.param(None, "answered None", id="answers-nothing"),
        pytest.param("end", "answered 'end'", id="answers-nonsense"),
    ],
)
def test_watched_controller_turns_failures_into_guard_faults(answer, match):
    guard, _, events = make_guard()
    guard.start(0.0)
    w = WatchedController(Scripted([answer]), guard)
    assert w.decide(1.0, M, guard.state) == HOLD
    assert guard.in_fallback and match in guard.faults[0].reason
    assert events.of_kind("fault")[0]["source"] == "controller"


def test_watched_controller_passes_good_decisions():
    guard, _, _ = make_guard()
    guard.start(0.0)
    w = WatchedController(Scripted([END_GREEN, HOLD]), guard)
    assert w.decide(1.0, M, guard.state) is END_GREEN
    assert isinstance(w.decide(1.2, M, guard.state), Decision)
    assert not guard.in_fallback and guard.violations == 0


def test_watched_controller_deadline_catches_a_hang_without_stalling():
    guard, _, _ = make_guard()
    guard.start(0.0)
    w = WatchedController(Scripted(["sleep", END_GREEN]), guard, deadline_s=0.05)
    started = time.monotonic()
    assert w.decide(1.0, M, guard.state) == HOLD
    assert w.decide(1.2, M, guard.state) == HOLD  # still busy: a fault, no new call
    assert time.monotonic() - started < 0.4
    assert guard.in_fallback and "did not answer" in guard.faults[0].reason
    w.close()
    with pytest.raises(ValueError, match="deadline"):
        WatchedController(Scripted([]), guard, deadline_s=0.0)
