import threading

import pytest

from signalsight.control.eventlog import MemoryEventLog
from signalsight.control.guard import GuardConfig, SignalGuard
from signalsight.control.junction import ConflictMatrix, Junction, Stage
from signalsight.control.monitor import LinkMonitor
from signalsight.control.signal import END_GREEN, HOLD, Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.control.watchdog import WatchedController
from signalsight.traffic.measurements import Measurements

G, A, R = Interval.GREEN, Interval.AMBER, Interval.ALL_RED

# the two-ring junction: links 0, 2 (north-south, stage 0) cross links 1, 3 (east-west, stage 1)
CROSS = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
CROSS_J = Junction.from_link_stages([0, 1, 0, 1], CROSS, 4.0, 2.0)


class RecordingHead:
    def __init__(self):
        self.applied: list[SignalState] = []
        self.links: list[str] = []

    def apply(self, state, links):
        self.applied.append(state)
        self.links.append(links)


def make_guard(junction=CROSS_J, fallback=(10.0, 10.0), release=1, **rules):
    head = RecordingHead()
    events = MemoryEventLog()
    guard = SignalGuard(
        head,
        TimingRules(**rules),
        GuardConfig(junction, fallback_greens_s=fallback, release_after_cycles=release),
        log=events,
    )
    return guard, head, events


# -- conflict matrix and junction ------------------------------------------------------------


def test_conflict_matrix_from_pairs_is_symmetric_and_the_junction_renders_states():
    assert CROSS.conflict(1, 0) and CROSS.conflict(3, 2)
    assert not CROSS.conflict(0, 2)
    assert CROSS_J.links(SignalState(0, G, 0.0)) == "GrGr"
    assert CROSS_J.links(SignalState(1, A, 0.0)) == "ryry"
    assert CROSS_J.links(SignalState(1, R, 0.0)) == "rrrr"


@pytest.mark.parametrize(
    ("n", "pairs", "yields", "match"),
    [
        pytest.param(2, [(0, 0)], [], "another link", id="self-conflict"),
        pytest.param(2, [(0, 5)], [], "outside", id="unknown-link"),
        pytest.param(0, [], [], "at least one", id="no-links"),
        pytest.param(3, [(0, 1)], [(0, 2)], "not its foes", id="yield-to-a-non-foe"),
    ],
)
def test_conflict_matrix_rejects_bad_input(n, pairs, yields, match):
    with pytest.raises(ValueError, match=match):
        ConflictMatrix.from_pairs(n, pairs, yields=yields)


# a through movement (link 0), the opposing left turn (link 1, yields to 0), a crossing road (2)
PERMITTED = ConflictMatrix.from_pairs(3, [(0, 1), (0, 2), (1, 2)], yields=[(1, 0)])


@pytest.mark.parametrize(
    ("stages", "match"),
    [
        pytest.param(["Ggr", "rrG"], None, id="permitted-left-beside-its-major"),
        pytest.param(["GGr", "rrG"], "conflicting links 0 and 1", id="both-protected"),
        pytest.param(["gGr", "rrG"], "conflicting links 0 and 1", id="the-major-shown-permitted"),
        pytest.param(["Grr"], "2 to 8", id="one-stage"),
        pytest.param(["Grr"] * 9, "2 to 8", id="nine-stages"),
        pytest.param(["Gr", "rrG"], "expected 3 link states", id="short-state"),
    ],
)
def test_junction_validates_its_stages(stages, match):
    make = lambda: Junction(tuple(Stage(s, 3.0, 0.0) for s in stages), PERMITTED)  # noqa: E731
    if match is None:
        assert make().n_stages == len(stages)
    else:
        with pytest.raises(ValueError, match=match):
            make()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"green": "GxG"}, "expected link states", id="bad-char"),
        pytest.param({"green": "rrr"}, "no green", id="no-green"),
        pytest.param({"amber_s": 0.0}, "amber must be > 0", id="no-amber"),
        pytest.param({"all_red_s": -1.0}, "all-red must be >= 0", id="negative-all-red"),
    ],
)
def test_stage_rejects_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Stage(**{"green": "Grr", "amber_s": 3.0, "all_red_s": 0.0, **kwargs})


def test_transitions_keep_links_green_in_both_stages_and_clear_the_rest():
    # stage 0 GGr -> stage 1 rGG: link 1 stays green, link 0 clears, link 2 waits for the green
    j = Junction(
        (Stage("GGr", 3.0, 1.0), Stage("rGG", 3.0, 1.0), Stage("Grr", 3.0, 1.0)),
        ConflictMatrix.from_pairs(3, [(0, 2)]),
    )
    assert j.links(SignalState(0, A, 0.0)) == "yGr"
    assert j.links(SignalState(0, R, 0.0)) == "rGr"
    assert j.links(SignalState(0, A, 0.0, next_stage=2)) == "Gyr"
    assert j.lost_time_s == 12.0


@pytest.mark.sumo
def test_read_junction_reads_the_rings_foes_and_program(tmp_path):
    from signalsight.sim.junction import read_junction
    from signalsight.sim.network import JUNCTION_ID, build_two_ring_network

    net = build_two_ring_network(tmp_path)
    # SUMO's link order at J: Lne_J (0, left ring), Rse_J (1), Lse_J (2), Rsw_J (3)
    j = read_junction(net.net_file, JUNCTION_ID)
    assert j.conflicts.foes == CROSS.foes
    assert [s.green for s in j.stages] == ["GrGr", "rGrG"]
    assert j.link_lanes == ("Lne_J_0", "Rse_J_0", "Lse_J_0", "Rsw_J_0")
    with pytest.raises(ValueError, match="no traffic light 'nope'"):
        read_junction(net.net_file, "nope")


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
        pytest.param(
            [(0, "GrGr"), (20, "yryr"), (24, "rrrr"), (26, "rGrG"), (40, "rGgG")],
            ["links 1 and 2 conflict", "links 2 and 3 conflict"],
            id="permitted-green-without-a-yield",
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
            {"junction": CROSS_J.with_clearances(3.0, 2.0)}, "below the rules", id="short-amber"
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


class FakeClock:
    """A monotonic clock that moves only when told to."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class Scripted:
    """Answers from a list; ``"hang"`` moves ``clock`` past any deadline, then blocks until the
    test sets ``release`` (a controller that stops answering, without racing a real timer)."""

    name = "scripted"

    def __init__(self, answers, clock=None):
        self.answers = list(answers)
        self.clock = clock
        self.release = threading.Event()
        self.hanging = threading.Event()
        self.returned = threading.Event()  # set when a hang ends

    def decide(self, t_s, measurements, state):
        a = self.answers.pop(0)
        if isinstance(a, Exception):
            raise a
        if a == "hang":
            self.clock.now += 60.0
            self.hanging.set()
            self.release.wait(30)
            self.returned.set()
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
    clock = FakeClock()
    hung = Scripted(["hang", END_GREEN], clock)
    w = WatchedController(hung, guard, deadline_s=0.05, clock=clock)
    try:
        assert w.decide(1.0, M, guard.state) == HOLD
        assert w.decide(1.2, M, guard.state) == HOLD  # still busy: a fault, no new call
        # both ticks came back while the controller was still hanging, and the second one did
        # not call it again
        assert hung.hanging.is_set() and not hung.returned.is_set() and w.busy
        assert hung.answers == [END_GREEN]
        assert guard.in_fallback and len(guard.faults) == 2
        assert "no decision within 0.05 s" in guard.faults[0].reason
        assert "still busy" in guard.faults[1].reason
        assert all("did not answer" in f.reason for f in guard.faults)
    finally:
        hung.release.set()
        w.close()
    with pytest.raises(ValueError, match="deadline"):
        WatchedController(Scripted([]), guard, deadline_s=0.0)


def test_watched_controller_measures_its_deadline_on_its_clock():
    """A decision that outlasts its deadline on the wall (it answers only once the watchdog has
    looked at its clock six times, a poll of 50 ms apart each) while the clock stands still is
    in time: the clock, not the wall, says when a decision is late."""
    looked = threading.Event()
    looks = []

    def clock():
        looks.append(None)
        if len(looks) > 6:
            looked.set()
        return 100.0

    class Slow:
        name = "slow"

        def decide(self, t_s, measurements, state):
            assert looked.wait(30)
            return END_GREEN

    guard, _, _ = make_guard()
    guard.start(0.0)
    w = WatchedController(Slow(), guard, deadline_s=0.05, clock=clock)
    try:
        assert w.decide(1.0, M, guard.state) is END_GREEN and not w.busy
        assert guard.faults == [] and not guard.in_fallback
    finally:
        looked.set()
        w.close()


# -- N stages, chosen next stage, no all-red ----------------------------------------------------

THREE = Junction(
    (Stage("Grr", 3.0, 0.0), Stage("rGr", 3.0, 0.0), Stage("rrG", 3.0, 0.0)),
    ConflictMatrix.all_conflicting(3),
)


def test_guard_lets_a_controller_choose_the_next_stage_and_skips_a_zero_all_red():
    guard, head, _ = make_guard(THREE, fallback=(10.0, 10.0, 10.0), amber_s=3.0, all_red_s=0.0)
    guard.start(0.0)
    assert guard.step(10.0, SignalState(0, A, 10.0, next_stage=2)) == SignalState(0, A, 10.0, 2)
    assert head.links[-1] == "yrr"
    # no all-red: the amber ends straight into the chosen stage's green
    assert guard.step(13.0, SignalState(2, G, 13.0)) == SignalState(2, G, 13.0)
    assert head.links[-1] == "rrG"
    assert guard.violations == 0 and guard.monitor.problems == []


@pytest.mark.parametrize(
    ("asked", "match"),
    [
        pytest.param(SignalState(1, G, 13.0), "followed by stage 2", id="not-the-announced-stage"),
        pytest.param(SignalState(0, G, 13.0), "followed by stage 2", id="back-to-itself"),
    ],
)
def test_guard_holds_the_announced_next_stage(asked, match):
    guard, _, _ = make_guard(THREE, fallback=(10.0, 10.0, 10.0), amber_s=3.0, all_red_s=0.0)
    guard.start(0.0)
    guard.step(10.0, SignalState(0, A, 10.0, next_stage=2))
    guard.step(13.0, asked)
    assert guard.violations == 1 and match in guard.refusals[0].reason


def test_guard_observes_another_logic_and_takes_over_safely():
    guard, head, _ = make_guard()
    assert guard.observe(0.0, "GrGr") == []
    assert guard.observe(20.0, "yryr") == []
    problems = guard.observe(22.0, "rGrG")  # amber 2 s, no all-red: the other logic is unsafe
    assert problems and guard.violations == len(problems)
    state = guard.take_over(22.0, problems[0].reason)
    assert head.links[-1] == "ryry" and state.interval is A and guard.in_fallback
    t = 22.0
    while t < 40.0:
        t += 0.5
        guard.step(t, guard.state)
    # the take-over cleared with the rules' amber and all-red, then ran the fallback plan
    assert head.links[:3] == ["ryry", "rrrr", "GrGr"]
    assert guard.violations == len(problems)
