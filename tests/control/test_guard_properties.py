"""Property tests of the guard (issue 24): random junctions — 2 to 8 stages, generated conflict
matrices with permitted movements, and SUMO nets built by netgenerate/netconvert — under random
and adversarial controllers and faulty sensors. On every step of every run the per-link trace the
head was handed is judged by a checker written here, apart from the guard's monitor:

* no two conflicting links green unless one is a permitted ``g`` that gives way to the other;
* every yellow at least the minimum, every green start at least the minimum red clearance after
  each conflicting link's yellow, never green while a conflicting link is yellow;
* ``G`` → ``g`` only through ``y`` (and never green → red without it, never yellow → ``G``);
* every stage with demand is served within the max cycle: its green starts at most
  ``max_cycle_s`` after its previous green start (or the run's start), or after its demand arose
  where demand comes and goes (``SignalSequencer.step(..., calls)``).

The first test checks at least 10 000 steps on its own (it asserts the count); the others add
more.
"""

from __future__ import annotations

import math
import random
import subprocess
from dataclasses import dataclass

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from signalsight.control.controllers import MaxPressureConfig, MaxPressureController
from signalsight.control.guard import GuardConfig
from signalsight.control.junction import GREEN_CHARS, ConflictMatrix, Junction, Stage
from signalsight.control.signal import SignalSequencer
from signalsight.control.state import Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.control.watchdog import WatchedController
from signalsight.traffic.measurements import Measurements

STEPS = {"n": 0}  # steps checked in this session


class TraceHead:
    def __init__(self) -> None:
        self.trace: list[tuple[float, str]] = []

    def apply(self, state: SignalState, links: str) -> None:
        self.trace.append((state.since_s, links))


# -- the independent checker -------------------------------------------------------------------


def trace_problems(trace, m: ConflictMatrix, amber_s: float, all_red_s: float) -> list[str]:
    out: list[str] = []
    since = [-math.inf] * m.n_links
    prev: str | None = None
    for t, links in trace:
        for i, a in enumerate(links):
            for j in m.foes[i]:
                b = links[j]
                if j > i and a in GREEN_CHARS and b in GREEN_CHARS:
                    ok = (a == "g" and j in m.yields[i]) or (b == "g" and i in m.yields[j])
                    if not ok:
                        out.append(f"{t}: conflicting greens {i} {j} in {links}")
        if prev is not None:
            for i, (a, b) in enumerate(zip(prev, links, strict=True)):
                if a == b:
                    continue
                if a in GREEN_CHARS and b == "r":
                    out.append(f"{t}: link {i} green -> red without yellow")
                if a == "G" and b == "g":
                    out.append(f"{t}: link {i} G -> g without yellow")
                if a == "y" and b == "G":
                    out.append(f"{t}: link {i} yellow -> G")
                if a == "y" and t - since[i] < amber_s - 1e-6:
                    out.append(f"{t}: link {i} yellow {t - since[i]:.3f} s")
                if b in GREEN_CHARS and a not in GREEN_CHARS:
                    for j in m.foes[i]:
                        if links[j] in GREEN_CHARS and prev[j] in GREEN_CHARS:
                            continue  # a permitted pair (the conflict check above judges it)
                        if links[j] == "y" or (prev[j] == "y" and all_red_s > 0):
                            out.append(f"{t}: link {i} green beside yellow foe {j}")
                        elif t - since[j] < all_red_s - 1e-6:
                            out.append(f"{t}: link {i} green {t - since[j]:.3f} s after foe {j}")
            for i, (a, b) in enumerate(zip(prev, links, strict=True)):
                if a != b:
                    since[i] = t
        prev = links
    return out


def service_gaps(seq: SignalSequencer, n: int, start_s: float, end_s: float) -> list[float]:
    """Per stage, the longest time between its green starts (the run's start counts as one)."""
    starts: dict[int, list[float]] = {k: [start_s] for k in range(n)}
    for tr in seq.transitions:
        if tr.state.interval is Interval.GREEN:
            starts[tr.state.stage].append(tr.t_s)
    gaps = []
    for k in range(n):
        times = starts[k]
        # the last wait: until the end, but only once the bound could have been reached
        gaps.append(max(b - a for a, b in zip(times, [*times[1:], end_s], strict=True)))
    return gaps


# -- random junctions ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Case:
    junction: Junction
    rules: TimingRules


@st.composite
def junctions(draw) -> Case:
    n_links = draw(st.integers(2, 12))
    n_stages = draw(st.integers(2, 8))
    rng = random.Random(draw(st.integers(0, 2**32 - 1)))
    p_conflict = draw(st.floats(0.2, 0.9))
    p_yield = draw(st.floats(0.0, 0.8))
    pairs = [
        (i, j) for i in range(n_links) for j in range(i + 1, n_links) if rng.random() < p_conflict
    ]
    yields = []
    for i, j in pairs:
        if rng.random() < p_yield:
            yields.append((i, j) if rng.random() < 0.5 else (j, i))
    m = ConflictMatrix.from_pairs(n_links, pairs, yields=yields)
    min_amber = draw(st.sampled_from([3.0, 4.0]))
    min_red = draw(st.sampled_from([0.0, 1.0, 2.0]))
    stages = []
    for _ in range(n_stages):
        order = list(range(n_links))
        rng.shuffle(order)
        green = ["r"] * n_links
        for i in order[: rng.randint(1, n_links)]:
            foes = [j for j in m.foes[i] if green[j] in GREEN_CHARS]
            if not foes:
                green[i] = "G"
            elif all(j in m.yields[i] and green[j] == "G" for j in foes):
                green[i] = "g"
        stages.append(
            Stage(
                "".join(green),
                min_amber + rng.choice([0.0, 0.0, 1.0]),
                min_red + rng.choice([0.0, 0.0, 1.0]),
            )
        )
    junction = Junction(tuple(stages), m)
    min_green = draw(st.sampled_from([5.0, 7.0]))
    need = n_stages * min_green + junction.lost_time_s
    rules = TimingRules(
        amber_s=min_amber,
        all_red_s=min_red,
        min_green_s=min_green,
        max_green_s=draw(st.sampled_from([20.0, 45.0, 90.0])),
        max_cycle_s=math.ceil(need + draw(st.sampled_from([0.0, 10.0, 40.0, 80.0]))),
        n_phases=n_stages,
    )
    return Case(junction, rules)


# -- controllers ------------------------------------------------------------------------------


class Adversary:
    """Random and hostile answers: random ends and next stages (some invalid), end-green spam,
    one stage starved, exceptions, non-decisions, NaN."""

    name = "adversary"

    def __init__(self, kind: str, n: int, seed: int) -> None:
        self.kind, self.n, self.rng = kind, n, random.Random(seed)

    def reset(self) -> None:
        return None

    def decide(self, t_s, measurements, state):
        r, n = self.rng, self.n
        if self.kind == "random":
            nxt = r.choice([None, *range(n), -1, n, state.stage, True, 1.5])
            return Decision(r.random() < 0.2, nxt)
        if self.kind == "spam":  # end every green at once, towards any other stage
            return Decision(True, r.choice([None, *(k for k in range(n) if k != state.stage)]))
        if self.kind == "starve":  # never the last stage; never end the first one
            if state.stage == 0:
                return Decision(False)
            return Decision(True, 0 if state.stage != 1 else (2 % (n - 1) or 0))
        if self.kind == "faulty":
            x = r.random()
            if x < 0.05:
                raise RuntimeError("controller crashed")
            if x < 0.1:
                return math.nan
            if x < 0.15:
                return Decision(math.nan, None)  # type: ignore[arg-type]
            if x < 0.2:
                return None
            return Decision(r.random() < 0.3, r.choice([None, *range(n)]))
        raise AssertionError(self.kind)


class FaultySensorMaxPressure:
    """Max-pressure on queues from a faulty sensor: lanes stuck high, dropped, noisy, zero."""

    name = "max-pressure-faulty-sensor"

    def __init__(self, junction: Junction, seed: int, hold_s: float) -> None:
        self.rng = random.Random(seed)
        lanes = [f"l{i}" for i in range(junction.n_links)]
        movements = tuple(
            tuple((lanes[i], f"out{i}") for i, c in enumerate(s.green) if c in GREEN_CHARS)
            for s in junction.stages
        )
        self.inner = MaxPressureController(MaxPressureConfig(movements, hold_s=hold_s))
        self.lanes = lanes
        self.stuck = {lane for lane in lanes if self.rng.random() < 0.3}

    def reset(self) -> None:
        self.inner.reset()

    def decide(self, t_s, measurements, state):
        r = self.rng
        queues = {}
        for lane in self.lanes:
            if lane in self.stuck:
                queues[lane] = 999
            elif r.random() < 0.2:
                continue  # dropped
            else:
                queues[lane] = r.choice([0, 0, 1, 3, 40])
        return self.inner.decide(t_s, Measurements(t_s, t_s, queue_veh=queues), state)


def run_case(
    case: Case, controller, *, seconds: float, tick: float = 1.0, calls_seed: int | None = None
):
    """Run ``controller`` at ``case``'s junction; with ``calls_seed`` the stages' demand comes
    and goes at random (each stage called 60 % of the time, redrawn every ~10 steps), else every
    stage has demand. Checks the trace, and that every stage with demand is served within the
    max cycle of its demand arising (or of its last green, if later)."""
    head = TraceHead()
    n = case.junction.n_stages
    bound = case.rules.max_cycle_s
    seq = SignalSequencer(head, case.rules, GuardConfig(case.junction))
    watched = WatchedController(controller, seq.guard)
    seq.start(0.0)
    rng = random.Random(calls_seed)
    calls: frozenset[int] | None = None
    clock = [0.0] * n  # since when each stage has waited with demand
    waits: list[float] = []
    t = 0.0
    steps = 0
    while t < seconds - 1e-9:
        t = round(t + tick, 6)
        if calls_seed is not None and (calls is None or rng.random() < 0.1):
            calls = frozenset(k for k in range(n) if rng.random() < 0.6)
        before = seq.state
        seq.step(t, watched.decide(t, Measurements(t, t), seq.state), calls)
        now = seq.state
        for k in range(n):
            if now.is_green(k) and not before.is_green(k):
                waits.append(t - clock[k])
                assert t - clock[k] <= bound + 1e-6, (k, t, clock[k], bound, case)
                clock[k] = t
            elif calls is not None and k not in calls and not now.is_green(k):
                clock[k] = max(clock[k], t)
        steps += 1
    for k in range(n):
        if not seq.state.is_green(k) and (calls is None or k in calls):
            assert t - clock[k] <= bound + 1e-6, (k, t, clock[k], bound, case)
    STEPS["n"] += steps
    problems = trace_problems(
        head.trace, case.junction.conflicts, case.rules.amber_s, case.rules.all_red_s
    )
    assert problems == [], (problems[:5], case, head.trace[:20])
    assert waits, "no green started"
    if calls_seed is None:
        gaps = service_gaps(seq, n, 0.0, t)
        assert max(gaps) <= bound + 1e-6, (gaps, bound, case, seq.transitions[:40])
    return seq, steps


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    case=junctions(),
    kind=st.sampled_from(["random", "spam", "starve", "faulty"]),
    seed=st.integers(0, 2**16),
    tick=st.sampled_from([1.0, 0.5]),
    with_calls=st.booleans(),
)
def random_junctions_and_hostile_controllers(case, kind, seed, tick, with_calls):
    seq, steps = run_case(
        case,
        Adversary(kind, case.junction.n_stages, seed),
        seconds=400.0,
        tick=tick,
        calls_seed=seed if with_calls else None,
    )
    assert steps >= 400
    if kind == "faulty":
        # nonsense answers are faults the guard counts; the lights stay safe all the same
        assert seq.guard.faults
    if kind == "starve" and case.junction.n_stages >= 3 and not with_calls:
        assert seq.guard.service_overrides > 0  # the starved stage was put in by the guard
    if kind in ("spam", "starve"):
        assert seq.guard.violations == 0, (seq.guard.refusals[:3], seq.guard.faults[:3], case)


def test_random_junctions_and_hostile_controllers_stay_safe_and_serve_every_stage():
    """60 generated junctions and controllers, every one run 400 s; the steps are counted."""
    before = STEPS["n"]
    random_junctions_and_hostile_controllers()
    checked = STEPS["n"] - before
    print(f"guard property test: {checked} steps checked")
    assert checked >= 10_000


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=junctions(), seed=st.integers(0, 2**16), hold=st.sampled_from([0.0, 5.0, 20.0]))
def test_max_pressure_on_a_faulty_sensor_cannot_starve_a_stage(case, seed, hold):
    controller = FaultySensorMaxPressure(case.junction, seed, hold)
    seq, _ = run_case(case, controller, seconds=400.0, calls_seed=seed if hold else None)
    assert seq.guard.violations == 0, (seq.guard.refusals[:3], seq.guard.faults[:3], case)


class Hang:
    """A controller that stops answering from time to time (a fake clock jumps past the
    deadline inside the call)."""

    name = "hang"

    def __init__(self, clock, n: int, seed: int) -> None:
        self.clock, self.n, self.rng = clock, n, random.Random(seed)

    def reset(self) -> None:
        return None

    def decide(self, t_s, measurements, state):
        if self.rng.random() < 0.1:
            self.clock.now += 10.0  # the call "takes" 10 s
        return Decision(True, self.rng.randrange(self.n))


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=junctions(), seed=st.integers(0, 2**16))
def test_a_hanging_controller_is_a_fault_and_the_lights_stay_safe(case, seed):
    class Clock:
        now = 0.0

        def __call__(self):
            return self.now

    clock = Clock()
    head = TraceHead()
    seq = SignalSequencer(head, case.rules, GuardConfig(case.junction))
    watched = WatchedController(
        Hang(clock, case.junction.n_stages, seed), seq.guard, deadline_s=1.0, clock=clock
    )
    seq.start(0.0)
    t = 0.0
    try:
        for _ in range(200):
            t += 1.0
            seq.step(t, watched.decide(t, Measurements(t, t), seq.state))
    finally:
        watched.close()
    STEPS["n"] += 200
    m = case.junction.conflicts
    assert trace_problems(head.trace, m, case.rules.amber_s, case.rules.all_red_s) == []
    assert max(service_gaps(seq, case.junction.n_stages, 0.0, t)) <= case.rules.max_cycle_s + 1e-6


# -- SUMO nets ------------------------------------------------------------------------------------


def _random_net(tmp_path, seed: int):
    from signalsight.sim.junction import read_junction
    from signalsight.sim.network import sumo_binary

    rng = random.Random(seed)
    arms = rng.choice([3, 4, 5])
    lanes = rng.choice([1, 2, 3])
    net = tmp_path / f"net{seed}.net.xml"
    args = [
        sumo_binary("netgenerate"),
        "--spider",
        "--spider.arm-number",
        str(arms),
        "--spider.circle-number",
        "1",
        "--spider.omit-center",
        "false",
        "--default.lanenumber",
        str(lanes),
        "--turn-lanes",
        str(rng.choice([0, 1])),
        "--tls.guess",
        "true",
        "--tls.guess.threshold",
        "0",
        "--tls.layout",
        "opposites" if seed % 2 == 0 else "incoming",  # opposites: permitted lefts
        "--tls.left-green.time",
        str(rng.choice([0, 6])),
        "--seed",
        str(seed),
        "--no-turnarounds",
        "true",
        "-o",
        str(net),
    ]
    subprocess.run(args, check=True, capture_output=True, timeout=60)
    import sumolib

    lights = sumolib.net.readNet(str(net), withPrograms=True).getTrafficLights()
    centre = max(lights, key=lambda tl: len(tl.getConnections()))  # the spider's centre
    return read_junction(net, centre.getID(), min_amber_s=3.0, min_all_red_s=1.0)


@pytest.mark.parametrize("seed", range(8))
def test_sumo_nets_built_by_netgenerate_under_hostile_controllers(tmp_path, seed):
    junction = _random_net(tmp_path, seed)
    n = junction.n_stages
    need = n * 5.0 + junction.lost_time_s
    rules = TimingRules(amber_s=3.0, all_red_s=1.0, max_cycle_s=math.ceil(need + 30.0), n_phases=n)
    case = Case(junction, rules)
    for kind in ("spam", "starve", "faulty"):
        run_case(case, Adversary(kind, n, seed), seconds=600.0)
    run_case(case, FaultySensorMaxPressure(junction, seed, 5.0), seconds=600.0)


def test_a_stage_losing_its_demand_as_the_green_ends_does_not_make_another_miss_its_bound():
    """Found by the property test: three stages, the second with a 4 s amber, a 25 s max cycle
    that their minimum greens and clearances fill. Stage 2 lost its demand at the moment stage
    0's green ended (at the latest end that serving 2 next allowed); serving the earliest-deadline
    stage 1 next (4 s amber) made stage 0 wait 26 s. The guard now serves the stage that leaves
    the most time (stage 2), and every bound holds."""
    junction = Junction(
        stages=(
            Stage(green="rG", amber_s=3.0, all_red_s=0.0),
            Stage(green="Gr", amber_s=4.0, all_red_s=0.0),
            Stage(green="rG", amber_s=3.0, all_red_s=0.0),
        ),
        conflicts=ConflictMatrix(
            foes=(frozenset({1}), frozenset({0})), yields=(frozenset(), frozenset())
        ),
        link_lanes=("", ""),
        link_out_lanes=("", ""),
    )
    rules = TimingRules(
        amber_s=3.0, all_red_s=0.0, min_green_s=5.0, max_green_s=45.0, max_cycle_s=25, n_phases=3
    )
    case = Case(junction=junction, rules=rules)
    seq, _ = run_case(case, Adversary("random", 3, 13), seconds=400.0, tick=1.0, calls_seed=13)
    assert seq.guard.service_overrides > 0
