"""The guard on real SUMO junctions (issue 24): the four-arm junction's protected lefts, a
stage-starving controller, and SUMO's own logics checked before their states reach the lights."""

from __future__ import annotations

import pytest

from signalsight.control.guard import GuardConfig
from signalsight.control.monitor import LinkMonitor
from signalsight.control.signal import SignalSequencer
from signalsight.control.state import Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.sim.fourarm import build_four_arm
from signalsight.sim.junction import read_junction


class Head:
    def __init__(self) -> None:
        self.trace: list[tuple[float, str]] = []

    def apply(self, state: SignalState, links: str) -> None:
        self.trace.append((state.since_s, links))


@pytest.fixture(scope="module")
def four_arm(tmp_path_factory):
    built = build_four_arm(tmp_path_factory.mktemp("four_arm_guard"))
    return read_junction(built.net_file, min_amber_s=4.0, min_all_red_s=2.0)


def test_the_four_arm_protected_lefts_yield_to_yellow_before_turning_permitted(four_arm):
    """Stage 1 (protected lefts) to stage 0 (through, lefts permitted): the issue's
    ``rrGrrrrrGrrr`` -> ``GGgrrrGGgrrr`` now passes ``y`` and red on the left links."""
    j = four_arm
    lefts = [
        i
        for i, (a, b) in enumerate(zip(j.stages[1].green, j.stages[0].green, strict=True))
        if a == "G" and b == "g"
    ]
    assert lefts, [s.green for s in j.stages]
    head = Head()
    seq = SignalSequencer(head, TimingRules(n_phases=j.n_stages), GuardConfig(j))
    seq.start(0.0, stage=1)
    t = 0.0
    while t < 40.0:
        t += 1.0
        nxt = 0 if seq.state.stage == 1 else None
        seq.step(t, Decision(seq.state.is_green(1) and t >= 10.0, nxt))
    shown = [links for _, links in head.trace]
    start = shown.index(j.stages[0].green)
    before = shown[:start]
    for i in lefts:
        assert [s[i] for s in before] == ["G", "y", "r"], before
    m = LinkMonitor(j.conflicts, 4.0, 2.0)
    for when, links in head.trace:
        m.observe(when, links)
    assert m.problems == [] and seq.guard.violations == 0


def test_a_controller_alternating_two_stages_cannot_leave_the_third_red(four_arm):
    """The issue's max-pressure case: stages 0 and 2 asked for in turn, stage 1 never; the guard
    serves stage 1 within the max cycle all the same."""
    j = four_arm
    assert j.n_stages >= 3
    head = Head()
    rules = TimingRules(n_phases=j.n_stages, max_green_s=30.0)
    seq = SignalSequencer(head, rules, GuardConfig(j))
    seq.start(0.0)
    t, starts = 0.0, {k: [0.0] for k in range(j.n_stages)}
    while t < 3600.0:
        t += 1.0
        s = seq.state
        before = s
        seq.step(t, Decision(True, 2 if s.stage == 0 else 0))
        if seq.state != before and seq.state.interval is Interval.GREEN:
            starts[seq.state.stage].append(t)
    for k, times in starts.items():
        gaps = [b - a for a, b in zip(times, [*times[1:], t], strict=True)]
        assert max(gaps) <= rules.max_cycle_s + 1e-6, (k, max(gaps))
    assert len(starts[1]) > 20 and seq.guard.service_overrides > 0
    assert seq.guard.violations == 0


def test_an_unsafe_sumo_program_is_stopped_before_its_state_reaches_the_lights(
    tmp_path, monkeypatch
):
    """SUMO's actuated program with 3 s yellows under a 4 s rule: the guard judges the red SUMO
    would switch to before the step, takes the lights, and SUMO's own record of what it displayed
    shows no short yellow."""
    from signalsight.experiments.paper.groups import find_group
    from signalsight.sim import programs, wiring
    from signalsight.sim.runner import RunConfig, run
    from signalsight.sim.scenario import RingScenario

    def short_yellows(junction, kind, rules, params, path, **kw):
        out = programs.write_program(junction, kind, rules, params, path, **kw)
        text = out.read_text().replace('duration="4" state="y', 'duration="3" state="y')
        assert 'duration="3"' in text
        out.write_text(text)
        return out

    monkeypatch.setattr(wiring, "write_program", short_yellows)
    g = find_group("80/20")
    result = run(
        RingScenario(g.left, g.right, label=g.group),
        RunConfig(controller="actuated", duration_s=120.0, check_tls=True),
        workdir=tmp_path,
    )
    assert result.guard_violations > 0
    first = result.guard_refusals[0]
    assert (
        first["current"] == "external program (next state)"
        and "yellow lasted 3.000" in (first["reason"])
    )
    check = result.tls_check
    assert check["n_problems"] == 0, check


@pytest.mark.sumo
@pytest.mark.parametrize("controller", ["lookahead", "max-pressure"])
def test_queue_reading_controllers_in_sumo_serve_every_stage_with_demand_in_time(
    tmp_path, monkeypatch, controller
):
    """``lookahead`` (free stage order) and ``max-pressure`` on the four-arm junction, with a
    max cycle of 75 s so that the bound binds: every stage with demand (the calls the run loop
    hands the guard) gets its green within 75 s of its demand arising or its previous green."""
    from signalsight.sim import wiring
    from signalsight.sim.netscenario import load_sumocfg
    from signalsight.sim.runner import RunConfig, run

    steps: list[tuple[float, frozenset[int] | None, SignalState]] = []

    class Recording(SignalSequencer):
        def step(self, t_s, decision, calls=None):
            state = super().step(t_s, decision, calls)
            steps.append((t_s, None if calls is None else frozenset(calls), state))
            return state

    monkeypatch.setattr(wiring, "SignalSequencer", Recording)
    built = build_four_arm(tmp_path, end_s=900.0)
    rules = TimingRules(max_cycle_s=75.0)
    result = run(
        load_sumocfg(built.sumocfg),
        RunConfig(controller=controller, rules=rules, min_amber_s=4.0, min_all_red_s=2.0),
        workdir=tmp_path,
    )
    assert result.guard_violations == 0
    assert steps and all(calls is not None for _, calls, _ in steps)
    n = len(result.junction["stages"])
    clock = [steps[0][0]] * n
    prev = steps[0][2]
    worst = 0.0
    for t, calls, state in steps[1:]:
        for k in range(n):
            if state.is_green(k) and not prev.is_green(k):
                worst = max(worst, t - clock[k])
                clock[k] = t
            elif k not in calls and not state.is_green(k):
                clock[k] = max(clock[k], t)
        prev = state
    print(
        f"{controller}: longest wait with demand {worst:.1f} s, "
        f"{result.service_overrides} overrides"
    )
    assert 0 < worst <= 75.0 + 1e-6
