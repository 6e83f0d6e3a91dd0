import itertools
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


# a protected left (link 1, stage 0 ``G``) that is permitted (``g``) in stage 1 beside the
# oncoming through (link 0), which it gives way to; link 2 crosses both
FYA = ConflictMatrix.from_pairs(3, [(0, 1), (0, 2), (1, 2)], yields=[(1, 0)])


@pytest.mark.parametrize(
    ("matrix", "trace", "problems"),
    [
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yryr"), (24, "rrrr"), (26, "rGrG"), (40, "ryry"), (44, "rrrr")],
            [],
            id="clean-cycle",
        ),
        pytest.param(
            CROSS, [(0, "GGrr")], [("conflict", "links 0 and 1 both green")], id="conflict"
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "rrrr")],
            [("sequence", "green -> red with no yellow")] * 2,
            id="green-to-red",
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yryr"), (23, "rrrr")],
            [("yellow", "yellow lasted 3.000")] * 2,
            id="short-yellow",
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yryr"), (24, "rrrr"), (25, "rGrG")],
            [("red", "red clearance must last")] * 4,
            id="short-red-clearance",
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yryr"), (24, "rGrG")],
            [("red", "no red")] * 4,
            id="no-red-clearance",
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yGyr")],
            [("red", "while foe 0 yellow"), ("red", "while foe 2 yellow")],
            id="green-beside-yellow",
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yryr"), (24, "GrGr")],
            [("sequence", "yellow -> protected green")] * 2,
            id="yellow-back-to-protected-green",
        ),
        pytest.param(
            CROSS,
            [(0, "GrGr"), (20, "yryr"), (24, "rrrr"), (26, "rGrG"), (40, "rGgG")],
            [("conflict", "links 1 and 2 both green"), ("conflict", "links 2 and 3 both green")],
            id="permitted-green-without-a-yield",
        ),
        pytest.param(
            CROSS, [(0, "GrGr"), (10, "GyGr")], [("sequence", "red -> yellow")], id="red-to-yellow"
        ),
        pytest.param(CROSS, [(0, "GrGx")], [("dual", "link 3 shows 'x'")], id="bad-char"),
        pytest.param(
            CROSS, [(0, "GrGu")], [("dual", "link 3 shows 'u'")], id="red-and-yellow-together"
        ),
        pytest.param(CROSS, [(0, "GrGO")], [("red_fail", "link 3 dark")], id="dark-link"),
        pytest.param(
            CROSS, [(0, "GrG")], [("red_fail", "expected 4 link states")], id="missing-link"
        ),
        # the protected left ends: G -> y -> r through the red clearance -> g beside the through
        pytest.param(
            FYA,
            [(0, "rGr"), (20, "ryr"), (24, "rrr"), (26, "Ggr"), (40, "yyr"), (44, "rrr")],
            [],
            id="protected-left-yellow-then-permitted",
        ),
        pytest.param(
            FYA,
            [(0, "rGr"), (20, "Ggr")],
            [("sequence", "G -> g with no yellow")],
            id="protected-to-permitted-with-no-yellow",
        ),
        pytest.param(
            FYA,
            [(0, "rGr"), (20, "ryr"), (24, "Ggr")],
            [("red", "leaves its yellow: no red")],
            id="permitted-straight-from-yellow-as-the-through-starts",
        ),
    ],
)
def test_link_monitor_judges_every_transition(matrix, trace, problems):
    m = LinkMonitor(matrix, amber_s=4.0, all_red_s=2.0)
    for t, links in trace:
        m.observe(float(t), links)
    assert len(m.problems) == len(problems), [p.reason for p in m.problems]
    for p, (kind, expected) in zip(m.problems, problems, strict=True):
        assert p.kind == kind and expected in p.reason, p


def test_every_link_transition_has_one_rule():
    from signalsight.control.monitor import TRANSITIONS

    chars = "Ggyr"
    assert set(TRANSITIONS) == {(a, b) for a in chars for b in chars if a != b}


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


# -- issue 24: loss of protection, the service bound, a clean take-over -------------------------

# stage 0: through 0 protected, left 1 permitted beside it (gives way to 0); stage 1: left 1
# protected, through 0 red; stage 2: the cross street (link 2)
FYA_J = Junction((Stage("Ggr", 4.0, 2.0), Stage("rGr", 4.0, 2.0), Stage("rrG", 4.0, 2.0)), FYA)


def test_the_end_of_a_protected_left_shows_yellow_then_red_before_the_permissive_green():
    guard, head, _ = make_guard(FYA_J, fallback=(10.0, 10.0, 10.0))
    guard.start(0.0, stage=1)
    for t, req in [
        (10.0, SignalState(1, A, 10.0, next_stage=0)),
        (14.0, SignalState(1, R, 14.0, next_stage=0)),
        (16.0, SignalState(0, G, 16.0)),
    ]:
        guard.step(t, req)
    assert head.links == ["rGr", "ryr", "rrr", "Ggr"]
    assert guard.violations == 0 and guard.monitor.problems == []


def run_sequencer(controller, junction, seconds=3600.0, tick=1.0, **rules):
    from signalsight.control.signal import SignalSequencer

    head = RecordingHead()
    n = junction.n_stages
    seq = SignalSequencer(
        head, TimingRules(n_phases=n, **rules), GuardConfig(junction, fallback_greens_s=(10.0,) * n)
    )
    seq.start(0.0)
    t = 0.0
    while t < seconds:
        t += tick
        seq.step(t, controller(t, seq.state))
    return seq, head


def green_starts(seq):
    starts: dict[int, list[float]] = {}
    for tr in seq.transitions:
        if tr.state.interval is G:
            starts.setdefault(tr.state.stage, []).append(tr.t_s)
    return starts


def assert_served_within(seq, n, bound, end):
    starts = green_starts(seq)
    for k in range(n):
        times = [0.0, *starts.get(k, [])] if k else starts.get(k, [])
        assert times, f"stage {k} never served"
        gaps = [b - a for a, b in itertools.pairwise(times)] + [end - times[-1]]
        assert max(gaps) <= bound + 1e-6, (k, max(gaps), times[:10])


THREE_J = Junction.from_link_stages([0, 1, 2], ConflictMatrix.all_conflicting(3), 4.0, 2.0)


@pytest.mark.parametrize(
    "adversary",
    [
        pytest.param(lambda t, s: Decision(True, 2 if s.stage == 0 else 0), id="alternate-0-2"),
        pytest.param(lambda t, s: Decision(True, 0 if s.stage else 2), id="never-stage-1"),
        pytest.param(lambda t, s: HOLD, id="never-end-a-green"),
        pytest.param(lambda t, s: Decision(t % 7 == 0, 2 if s.stage != 2 else 0), id="late-ends"),
    ],
)
def test_the_guard_serves_every_stage_within_the_max_cycle_whatever_the_controller_asks(
    adversary,
):
    seq, _ = run_sequencer(adversary, THREE_J, max_cycle_s=90.0, max_green_s=200.0)
    assert_served_within(seq, 3, 90.0, 3600.0)
    assert seq.guard.violations == 0


def test_a_per_stage_max_red_is_held():
    from signalsight.control.signal import SignalSequencer

    head = RecordingHead()
    seq = SignalSequencer(
        head,
        TimingRules(n_phases=3, max_cycle_s=120.0),
        GuardConfig(THREE_J, fallback_greens_s=(10.0,) * 3, max_red_s=(None, 40.0, None)),
    )
    seq.start(0.0)
    ends: list[float] = []
    t = 0.0
    while t < 1800.0:
        t += 1.0
        before = seq.state
        seq.step(t, Decision(True, 2 if before.stage == 0 else 0))
        if before.is_green(1) and not seq.state.is_green(1):
            ends.append(t)
    starts = green_starts(seq)[1]
    waits = [s - e for e, s in zip(ends, starts[1:], strict=False)]
    assert waits and max(waits) <= 40.0 + 1e-6
    assert seq.guard.service_overrides > 0


def test_a_max_red_too_short_for_the_other_stages_is_refused():
    with pytest.raises(ValueError, match="max red 20"):
        make_guard_cfg = GuardConfig(THREE_J, max_red_s=(None, 20.0, None))
        SignalGuard(RecordingHead(), TimingRules(n_phases=3), make_guard_cfg)


def test_take_over_completes_a_running_yellow_and_the_red_clearance():
    guard, head, _ = make_guard()
    guard.observe(0.0, "GrGr")
    guard.observe(20.0, "yryr")
    problems = guard.observe(21.0, "yrGO")  # a dark link: the other logic has failed
    assert problems and guard.in_fallback and guard.violations == len(problems)
    guard.take_over(21.0, problems[0].reason)
    t, shown = 21.0, [(21.0, head.links[-1])]
    while t < 40.0:
        t += 0.5
        guard.step(t, guard.state)
        if head.links[-1] != shown[-1][1]:
            shown.append((t, head.links[-1]))
    # link 2, shown green at 21 s, gets a whole yellow (link 0's, from 20 s, runs on with it),
    # the dark link 3 goes red, then 2 s red clearance, then the fallback's green
    assert shown[:3] == [(21.0, "yryr"), (25.0, "rrrr"), (27.0, "rGrG")]
    assert guard.violations == len(problems)
    assert guard.shown_log[:3] == [(0.0, "GrGr"), (20.0, "yryr"), (21.0, "yrGO")]


def test_take_over_of_a_yellow_alone_runs_only_what_is_left_of_it():
    guard, head, _ = make_guard()
    guard.observe(0.0, "GrGr")
    guard.observe(20.0, "yryr")
    guard.take_over(22.0, "operator")
    t, shown = 22.0, [(22.0, head.links[-1])]
    while t < 40.0:
        t += 0.5
        guard.step(t, guard.state)
        if head.links[-1] != shown[-1][1]:
            shown.append((t, head.links[-1]))
    assert shown[:3] == [(22.0, "yryr"), (24.0, "rrrr"), (26.0, "rGrG")]
    assert guard.violations == 0 and guard.monitor.problems == []
