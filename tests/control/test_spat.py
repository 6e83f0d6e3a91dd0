"""SPaT (control/spat.py): the J2735 states, TimeMarks, hand-worked windows, and the check on
recorded runs — at every tick of a run the SPaT of every signal group is computed, and each
actual change of a group must lie within ``[minEndTime, maxEndTime]`` as computed at every
earlier tick since the group's previous change.

The runs: random junctions (shared, permitted and protected greens) driven through the
sequencer and the guard by random, hold-everything, end-at-once and fixed-time controllers, with
every stage on recall or with locking calls (a call, once placed, stays until its stage's green);
and SUMO runs of the four-arm junction under the truth sensor with ``lookahead`` and ``fixed``.
"""

from __future__ import annotations

import datetime as dt
import math
import random
from dataclasses import dataclass, field

import pytest

from signalsight.control.controllers import FixedTimeController
from signalsight.control.guard import GuardConfig
from signalsight.control.junction import GREEN_CHARS, ConflictMatrix, Junction, Stage
from signalsight.control.signal import SignalSequencer
from signalsight.control.spat import (
    TIMEMARK_UNKNOWN,
    GroupClock,
    MovementPhaseState,
    guard_deadlines,
    movement_state,
    spat,
    time_mark,
)
from signalsight.control.state import Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.measurements import Measurements

M = MovementPhaseState


# -- the J2735 values ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("char", "before", "want"),
    [
        pytest.param("G", "G", M.PROTECTED_MOVEMENT_ALLOWED, id="G"),
        pytest.param("g", "g", M.PERMISSIVE_MOVEMENT_ALLOWED, id="g"),
        pytest.param("y", "G", M.PROTECTED_CLEARANCE, id="y-after-G"),
        pytest.param("y", "g", M.PERMISSIVE_CLEARANCE, id="y-after-g"),
        pytest.param("r", "G", M.STOP_AND_REMAIN, id="r"),
        pytest.param("x", "G", ValueError, id="unknown-char"),
    ],
)
def test_link_chars_are_j2735_movement_states(char, before, want):
    if want is ValueError:
        with pytest.raises(
            ValueError, match="expected a link state of 'G', 'g', 'y', 'r', got 'x'"
        ):
            movement_state(char, before)
        return
    assert movement_state(char, before) is want


NOW = dt.datetime(2026, 1, 5, 7, 59, 50, tzinfo=dt.UTC)


@pytest.mark.parametrize(
    ("offset_s", "want"),
    [
        pytest.param(0.0, 35900, id="now"),
        pytest.param(9.94, 35999, id="last-tenth-of-the-hour"),
        pytest.param(10.0, 0, id="top-of-the-hour"),
        pytest.param(12.34, 23, id="next-hour"),
        pytest.param(3600.0, 35900, id="exactly-an-hour"),
        pytest.param(3600.2, TIMEMARK_UNKNOWN, id="over-an-hour"),
        pytest.param(None, TIMEMARK_UNKNOWN, id="unknown"),
    ],
)
def test_time_marks_are_tenths_of_the_utc_hour(offset_s, want):
    at = None if offset_s is None else NOW + dt.timedelta(seconds=offset_s)
    assert time_mark(at, NOW) == want


# -- hand-worked windows ------------------------------------------------------------------------

TWO = Junction.from_link_stages([0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4.0, 2.0)
RULES = TimingRules(min_green_s=5.0, max_green_s=40.0, max_cycle_s=120.0)
# link 0: permitted in stage 0, protected in stage 1; link 1: protected in 0, red in 1;
# link 2: green in both; link 3: red, then green
FOUR = Junction(
    (Stage("gGGr", 3.0, 1.0), Stage("GrGG", 3.0, 1.0)),
    ConflictMatrix.from_pairs(4, [(1, 3)]),
)


def windows(junction, state, t_s, deadlines, **kw):
    s = spat(junction, state, t_s, RULES, deadlines, tick_s=1.0, **kw)
    return [(g.char, int(g.state), g.min_end_s, g.max_end_s, g.likely_s) for g in s.groups]


@pytest.mark.parametrize(
    ("junction", "state", "t_s", "deadlines", "planned", "want"),
    [
        pytest.param(
            TWO,
            SignalState(0, Interval.GREEN, 0.0),
            1.0,
            (120.0, 120.0),
            None,
            [("G", 6, 5.0, 40.0, 5.0), ("r", 3, 11.0, 46.0, 11.0)],
            id="green-max-green",
        ),
        pytest.param(
            TWO,
            SignalState(0, Interval.GREEN, 0.0),
            30.0,
            (120.0, 30.0),
            (25.0, 25.0),
            # stage 1 is due by 30 s: stage 0 must end by 30 - 6; at 30 s it is past that
            [("G", 6, 30.0, 30.0, 30.0), ("r", 3, 36.0, 36.0, 36.0)],
            id="green-past-the-service-bound",
        ),
        pytest.param(
            TWO,
            SignalState(0, Interval.GREEN, 0.0),
            2.0,
            (120.0, 50.0),
            (25.0, 25.0),
            [("G", 6, 5.0, 40.0, 25.0), ("r", 3, 11.0, 46.0, 31.0)],
            id="green-with-a-plan",
        ),
        pytest.param(
            TWO,
            SignalState(0, Interval.GREEN, 0.0),
            2.0,
            (120.0, None),
            None,
            [("G", 6, 5.0, 40.0, 5.0), ("r", 3, 11.0, 46.0, 11.0)],
            id="no-call-two-stages-still-bounded",
        ),
        pytest.param(
            TWO,
            SignalState(0, Interval.AMBER, 20.0),
            21.0,
            (120.0, 100.0),
            None,
            [("y", 8, 24.0, 24.0, 24.0), ("r", 3, 26.0, 26.0, 26.0)],
            id="amber",
        ),
        pytest.param(
            TWO,
            SignalState(0, Interval.ALL_RED, 24.0),
            25.0,
            (120.0, 100.0),
            None,
            [("r", 3, 37.0, 72.0, 37.0), ("r", 3, 26.0, 26.0, 26.0)],
            id="all-red",
        ),
        pytest.param(
            FOUR,
            SignalState(0, Interval.GREEN, 0.0),
            1.0,
            (120.0, 100.0),
            None,
            # link 0 g -> G: at stage 1's start; link 1 ends with the green; link 2 never;
            # link 3 starts with stage 1
            [
                ("g", 5, 9.0, 44.0, 9.0),
                ("G", 6, 5.0, 40.0, 5.0),
                ("G", 6, None, None, None),
                ("r", 3, 9.0, 44.0, 9.0),
            ],
            id="kept-and-protected-links",
        ),
        pytest.param(
            FOUR,
            SignalState(1, Interval.AMBER, 40.0),
            41.0,
            (90.0, 160.0),
            None,
            # towards stage 0: link 0 G -> y (loses its protection), link 1 red until stage 0
            [
                ("y", 8, 43.0, 43.0, 43.0),
                ("r", 3, 44.0, 44.0, 44.0),
                ("G", 6, None, None, None),
                ("y", 8, 43.0, 43.0, 43.0),
            ],
            id="protection-lost-in-amber",
        ),
    ],
)
def test_windows_by_hand(junction, state, t_s, deadlines, planned, want):
    assert windows(junction, state, t_s, deadlines, planned_greens_s=planned) == want


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"deadlines_s": (1.0,)}, "deadlines_s for each of 2, got 1", id="deadlines"),
        pytest.param({"planned_greens_s": (1.0,) * 3}, "planned_greens_s for each of 2", id="plan"),
        pytest.param({"link_phases": (2,)}, "link_phases for each of 2, got 1", id="phases"),
        pytest.param({"since_s": ()}, "since_s for each of 2, got 0", id="since"),
    ],
)
def test_inputs_of_the_wrong_length_are_refused(kwargs, match):
    args = {"deadlines_s": (120.0, 120.0), **kwargs}
    with pytest.raises(ValueError, match=match):
        spat(TWO, SignalState(0, Interval.GREEN, 0.0), 0.0, RULES, **args)


def test_the_message_carries_seconds_and_time_marks():
    clock = GroupClock()
    clock.update(0.0, "Gr")
    s = spat(
        TWO,
        SignalState(0, Interval.GREEN, 0.0),
        2.0,
        RULES,
        (120.0, 120.0),
        link_phases=(2, 4),
        since_s=clock.since_s,
    )
    msg = s.to_dict(dt.datetime(2026, 1, 5, 7, 0, 0, tzinfo=dt.UTC))
    assert (msg["moy"], msg["time_stamp_ms"], msg["utc"]) == (
        4 * 1440 + 7 * 60,
        2000,
        "2026-01-05T07:00:02.000+00:00",
    )
    g1 = msg["groups"][0]
    assert g1["nema_phase"] == 2 and g1["event_state_name"] == "protected-Movement-Allowed"
    assert (g1["start_time"], g1["min_end_time"], g1["max_end_time"]) == (0, 50, 400)
    assert (g1["min_end_time_s"], g1["max_end_time_s"]) == (5.0, 40.0)


# -- recorded runs ------------------------------------------------------------------------------


@dataclass
class Tally:
    """Predictions checked against the changes that came."""

    ticks: int = 0
    changes: int = 0
    lower_checks: int = 0
    upper_checks: int = 0
    unbounded: int = 0  # predictions with no maxEndTime (a stage without a call)
    likely_hits: int = 0  # predictions whose likelyTime was the change's time (within 0.5 s)
    violations: list[str] = field(default_factory=list)

    def add(self, other: Tally) -> None:
        for name in (
            "ticks",
            "changes",
            "lower_checks",
            "upper_checks",
            "unbounded",
            "likely_hits",
        ):
            setattr(self, name, getattr(self, name) + getattr(other, name))
        self.violations += other.violations

    @property
    def checks(self) -> int:
        return self.lower_checks + self.upper_checks


class SpatChecker:
    """Fed the SPaT and the shown link string at every tick; checks each change against every
    window predicted since the group's previous change."""

    def __init__(self) -> None:
        self.tally = Tally()
        self._links = ""
        self._pending: list[list[tuple[float, float | None, float | None, float | None]]] = []

    def tick(self, t_s: float, links: str, s) -> None:
        tally = self.tally
        tally.ticks += 1
        if len(links) != len(self._links):
            self._pending = [[] for _ in links]
        for i, (a, b) in enumerate(zip(self._links, links, strict=False)):
            if a == b:
                continue
            tally.changes += 1
            for t_pred, lo, hi, likely in self._pending[i]:
                tally.lower_checks += 1
                tally.likely_hits += likely is not None and abs(likely - t_s) <= 0.5
                if lo is None or t_s < lo - 1e-6:
                    tally.violations.append(f"link {i} {a}->{b} at {t_s}: min {lo} from {t_pred}")
                if hi is not None:
                    tally.upper_checks += 1
                    if t_s > hi + 1e-6:
                        tally.violations.append(
                            f"link {i} {a}->{b} at {t_s}: max {hi} from {t_pred}"
                        )
            self._pending[i] = []
        self._links = links
        for i, g in enumerate(s.groups):
            assert g.char == links[i], (t_s, links, [x.char for x in s.groups])
            if g.min_end_s is not None and g.max_end_s is not None:
                assert g.min_end_s <= g.max_end_s + 1e-9, (t_s, g)
            if g.likely_s is not None:
                assert g.min_end_s <= g.likely_s <= (g.max_end_s or math.inf) + 1e-9, (t_s, g)
            tally.unbounded += g.max_end_s is None
            self._pending[i].append((t_s, g.min_end_s, g.max_end_s, g.likely_s))


class TraceHead:
    def __init__(self) -> None:
        self.links = ""

    def apply(self, state: SignalState, links: str) -> None:
        self.links = links


def make_junction(seed: int) -> tuple[Junction, TimingRules]:
    """A random junction: 2 to 5 stages over 3 to 9 links, each link protected, permitted or
    red per stage (shared greens and g <-> G changes included); links conflict where no stage
    shows them green together."""
    rng = random.Random(seed)
    n_links, n_stages = rng.randint(3, 9), rng.randint(2, 5)
    stages = []
    for _ in range(n_stages):
        green = [rng.choice("GGgrrr") for _ in range(n_links)]
        if not any(c in GREEN_CHARS for c in green):
            green[rng.randrange(n_links)] = "G"
        stages.append(Stage("".join(green), rng.choice([3.0, 4.0]), rng.choice([0.0, 1.0, 2.0])))
    pairs = [
        (i, j)
        for i in range(n_links)
        for j in range(i + 1, n_links)
        if not any(s.green[i] in GREEN_CHARS and s.green[j] in GREEN_CHARS for s in stages)
    ]
    junction = Junction(tuple(stages), ConflictMatrix.from_pairs(n_links, pairs))
    min_green = 5.0
    need = n_stages * min_green + junction.lost_time_s
    rules = TimingRules(
        amber_s=3.0,
        all_red_s=0.0,
        min_green_s=min_green,
        max_green_s=rng.choice([15.0, 30.0, 60.0]),
        max_cycle_s=math.ceil(need + rng.choice([0.0, 10.0, 40.0, 80.0])),
        n_phases=n_stages,
    )
    return junction, rules


class RandomController:
    """``kind``: random ends and next stages; ``hold`` never ends a green (the guard's maximum
    and service bound end them); ``spam`` ends every green at once towards a random stage."""

    name = "random"

    def __init__(self, kind: str, n: int, seed: int) -> None:
        self.kind, self.n, self.rng = kind, n, random.Random(seed)

    def reset(self) -> None:
        return None

    def decide(self, t_s, measurements, state):
        r = self.rng
        nxt = r.choice([None, *(k for k in range(self.n) if k != state.stage)])
        if self.kind == "hold":
            return Decision(False, nxt)
        if self.kind == "spam":
            return Decision(True, nxt)
        return Decision(r.random() < 0.08, nxt)


def run_sequencer(
    junction: Junction,
    rules: TimingRules,
    controller,
    *,
    seconds: float,
    tick: float,
    locking_calls_seed: int | None,
    planned: tuple[float, ...] | None = None,
) -> Tally:
    """Run the sequencer and the guard, computing the SPaT after every step."""
    seq = SignalSequencer(TraceHead(), rules, GuardConfig(junction))
    seq.start(0.0)
    n = junction.n_stages
    rng = random.Random(locking_calls_seed)
    called: set[int] = set(range(n))
    checker = SpatChecker()
    clock = GroupClock()
    k = 0
    while True:
        k += 1
        t = round(k * tick, 9)
        if t > seconds:
            break
        calls = None
        if locking_calls_seed is not None:
            for stage in range(n):
                if seq.state.is_green(stage):
                    called.discard(stage)  # served: its call is answered
                elif rng.random() < 0.02:
                    called.add(stage)
            calls = frozenset(called)
        m = Measurements(t, t)
        seq.step(t, controller.decide(t, m, seq.state), calls)
        state, guard = seq.state, seq.guard
        deadlines = guard_deadlines(guard, state, t, calls)
        if calls is not None:  # what the guard itself says agrees with the calls given
            assert guard_deadlines(guard, state, t) == deadlines, (t, calls)
        clock.update(t, guard.last_links)
        s = spat(
            junction,
            state,
            t,
            rules,
            deadlines,
            tick_s=tick,
            planned_greens_s=planned,
            since_s=clock.since_s,
        )
        checker.tick(t, guard.last_links, s)
    assert seq.guard.violations == 0, seq.guard.refusals[:3]
    return checker.tally


TOTAL = Tally()


@pytest.mark.parametrize(
    ("kind", "calls", "tick"),
    [
        pytest.param("random", False, 1.0, id="random-recall"),
        pytest.param("random", True, 0.5, id="random-locking-calls"),
        pytest.param("hold", False, 1.0, id="hold-recall"),
        pytest.param("hold", True, 0.2, id="hold-locking-calls"),
        pytest.param("spam", True, 1.0, id="spam-locking-calls"),
        pytest.param("fixed", False, 0.2, id="fixed-recall"),
        pytest.param("fixed", True, 0.5, id="fixed-locking-calls"),
    ],
)
def test_every_change_lies_in_every_window_predicted_for_it(kind, calls, tick):
    tally = Tally()
    for seed in range(10):
        junction, rules = make_junction(seed)
        n = junction.n_stages
        planned = None
        if kind == "fixed":
            greens = tuple(
                random.Random(seed).uniform(rules.min_green_s, rules.max_green_s) for _ in range(n)
            )
            controller = FixedTimeController(greens, tick_s=tick)
            planned = greens
        else:
            controller = RandomController(kind, n, seed)
        tally.add(
            run_sequencer(
                junction,
                rules,
                controller,
                seconds=600.0,
                tick=tick,
                locking_calls_seed=seed if calls else None,
                planned=planned,
            )
        )
    TOTAL.add(tally)
    print(
        f"SPaT {kind} calls={calls} tick={tick}: {tally.ticks} ticks, {tally.changes} changes, "
        f"{tally.checks} checks ({tally.upper_checks} of maxEndTime), {tally.unbounded} windows "
        f"without a maxEndTime, {tally.likely_hits} likelyTime hits, "
        f"{len(tally.violations)} violations; all cases so far: "
        f"{TOTAL.checks} checks, {len(TOTAL.violations)} violations"
    )
    assert tally.violations == [], tally.violations[:10]
    assert tally.changes > 500 and tally.upper_checks > 10_000


# -- SUMO runs ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    from signalsight.sim.fourarm import build_four_arm

    return build_four_arm(tmp_path_factory.mktemp("spat_four_arm"), end_s=900.0)


@pytest.mark.sumo
@pytest.mark.parametrize("controller", ["lookahead", "fixed"])
def test_a_sumo_run_changes_within_its_windows(four_arm, tmp_path, controller):
    """The four-arm junction (four stages, permitted lefts becoming protected) under the truth
    sensor: the Wiring's own sequencer, guard and calls (the vehicles in view)."""
    from signalsight.control.eventlog import NULL_LOG
    from signalsight.sim.netscenario import NetScenario
    from signalsight.sim.run_types import RunConfig
    from signalsight.sim.runner import prepare, sumo_args
    from signalsight.sim.sumo import import_libsumo
    from signalsight.sim.wiring import Wiring, make_controller

    config = RunConfig(controller=controller, duration_s=900.0, sensor="truth")
    scenario = NetScenario(four_arm.net_file, (four_arm.route_file,), begin_s=0.0, end_s=900.0)
    prepared = prepare(scenario, config, workdir=tmp_path)
    sumo = import_libsumo()
    ctl, _, extra = make_controller(prepared, config, NULL_LOG, tmp_path)
    sumo.start(sumo_args(prepared, config, tmp_path, extra))
    checker = SpatChecker()
    clock = GroupClock()
    try:
        w = Wiring(sumo, prepared, config, ctl, None, NULL_LOG)
        seq, guard, j = w.sequencer, w.sequencer.guard, prepared.junction
        planned = tuple(ctl.greens_s) if isinstance(ctl, FixedTimeController) else None
        for k in range(round(900.0 / config.step_s)):
            t = k * config.step_s
            w.tick(k, t)
            clock.update(t, guard.last_links)
            s = spat(
                j,
                seq.state,
                t,
                prepared.rules,
                guard_deadlines(guard, seq.state, t),
                tick_s=config.step_s,
                planned_greens_s=planned,
                since_s=clock.since_s,
            )
            checker.tick(t, guard.last_links, s)
    finally:
        sumo.close()
    tally = checker.tally
    print(
        f"SPaT four-arm {controller}: {tally.ticks} ticks, {tally.changes} changes, "
        f"{tally.checks} checks ({tally.upper_checks} of maxEndTime), {tally.unbounded} windows "
        f"without a maxEndTime, {tally.likely_hits} likelyTime hits, "
        f"{len(tally.violations)} violations"
    )
    assert tally.violations == [], tally.violations[:10]
    assert tally.changes > 50
