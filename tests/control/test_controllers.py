import itertools

import pytest
from numpy.testing import assert_allclose

from signalsight.control.controllers import (
    FixedTimeController,
    MaxPressureConfig,
    MaxPressureController,
    WebsterConfig,
    WebsterController,
)
from signalsight.control.signal import HOLD, Decision, Interval, SignalSequencer, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.measurements import LaneApproach, Measurements
from signalsight.traffic.webster import plan_greens

ROADS = (("n", "s"), ("e", "w"))


class NullHead:
    def apply(self, state, links):
        pass


def drive(controller, arrivals, duration_s, dt=1.0):
    """Run a controller through a sequencer; ``arrivals(t)`` gives counts per lane at tick t."""
    seq = SignalSequencer(NullHead(), TimingRules())
    state = seq.start(0.0)
    t_prev = 0.0
    for k in range(1, int(duration_s / dt) + 1):
        t = k * dt
        m = Measurements(t_s=t, since_s=t_prev, counts=arrivals(t))
        state = seq.step(t, controller.decide(t, m, state))
        t_prev = t
    return seq


def greens_of(seq):
    tr = seq.transitions
    return [
        (tr[i].state.stage, tr[i + 1].t_s - tr[i].t_s)
        for i in range(len(tr) - 1)
        if tr[i].state.interval.value == "green"
    ]


def test_fixed_time_serves_its_greens():
    seq = drive(FixedTimeController([20.0, 10.0], tick_s=1.0), lambda t: {}, 200)
    assert greens_of(seq)[:4] == [(0, 20.0), (1, 10.0), (0, 20.0), (1, 10.0)]


def test_fixed_time_rejects_bad_greens():
    with pytest.raises(ValueError, match="green time > 0"):
        FixedTimeController([20.0, 0.0])


def every(period_s, lane):
    return lambda t: {lane: 1} if t % period_s == 0 else {}


def test_webster_starts_from_initial_greens_then_plans_from_window_flows():
    # lane n: one vehicle every 4 s (900 veh/h); lane s quieter; road B: one every 10 s on e
    def arrivals(t):
        c = {}
        if t % 4 == 0:
            c["n"] = 1
        if t % 8 == 0:
            c["s"] = 1
        if t % 10 == 0:
            c["e"] = 1
        return c

    ctl = WebsterController(WebsterConfig(ROADS, (30.0, 30.0), qmax_veh_h=1800.0), tick_s=1.0)
    seq = drive(ctl, arrivals, 600)
    greens = greens_of(seq)
    # cycle 1 and road A's second green use the initial greens (no complete window of A yet)
    assert greens[:3] == [(0, 30.0), (1, 30.0), (0, 30.0)]
    first = next(h for h in ctl.history if h.plan is not None)
    # the road's flow is the larger lane's: n at 900 veh/h, e at 360 veh/h
    assert_allclose(first.flows_veh_h[0], 900.0, rtol=0.05)
    assert_allclose(first.flows_veh_h[1], 360.0, rtol=0.05)
    expected = plan_greens([900 / 1800, 360 / 1800], 12.0, formula="paper")
    assert_allclose(first.plan.greens_s, expected.greens_s, rtol=0.1)
    # the windows of one road are back to back: amber start -> next green end
    road_a = [h.window for h in ctl.history if h.road == 0]
    for a, b in itertools.pairwise(road_a):
        assert a.end_s == b.start_s


def test_webster_gives_min_green_to_an_empty_road_and_never_starves_it():
    ctl = WebsterController(WebsterConfig(ROADS, (20.0, 20.0), qmax_veh_h=1800.0), tick_s=1.0)
    seq = drive(ctl, every(3, "n"), 900)
    later = greens_of(seq)[6:]
    assert later, "expected several cycles"
    assert all(g >= TimingRules().min_green_s for _, g in later)
    assert {stage for stage, _ in later} == {0, 1}


def test_webster_config_validates():
    with pytest.raises(ValueError, match="lane group for each of >= 2 stages"):
        WebsterConfig((("n",),), (10.0,))
    with pytest.raises(ValueError, match="lane group for each of >= 2 stages"):
        WebsterConfig((("n",), ()), (10.0, 10.0))
    with pytest.raises(ValueError, match="initial greens"):
        WebsterConfig(ROADS, (10.0,))
    with pytest.raises(ValueError, match="maximum flow"):
        WebsterConfig(ROADS, (10.0, 10.0), qmax_veh_h=0.0)


# -- max-pressure ---------------------------------------------------------------------------

MOVES = ((("n", "s_out"), ("s", "n_out")), (("e", "w_out"),), (("w", "e_out"),))


@pytest.mark.parametrize(
    ("elapsed_s", "queues", "expected"),
    [
        pytest.param(2.0, {"e": 9}, Decision(False, 1), id="held-before-hold-time"),
        pytest.param(6.0, {"e": 9, "n": 2}, Decision(True, 1), id="switches-to-the-highest"),
        pytest.param(6.0, {"n": 5, "e": 3, "w": 4}, Decision(False, 2), id="keeps-a-leader"),
        pytest.param(6.0, {"e": 4, "w_out": 4, "w": 3}, Decision(True, 2), id="downstream-counts"),
        pytest.param(6.0, {}, Decision(False, 1), id="no-pressure-anywhere"),
    ],
)
def test_max_pressure_step(elapsed_s, queues, expected):
    ctl = MaxPressureController(MaxPressureConfig(MOVES, hold_s=5.0))
    state = SignalState(0, Interval.GREEN, 0.0)
    m = Measurements(elapsed_s, elapsed_s - 0.2, {}, queue_veh=queues)
    assert ctl.decide(elapsed_s, m, state) == expected
    assert ctl.decide(elapsed_s, m, SignalState(0, Interval.AMBER, 0.0)) == HOLD


def test_max_pressure_config_validates():
    with pytest.raises(ValueError, match="lanes of each of >= 2 stages"):
        MaxPressureConfig((MOVES[0],))
    with pytest.raises(ValueError, match="hold_s"):
        MaxPressureConfig(MOVES, hold_s=-1.0)


def test_sequencer_serves_the_stage_a_controller_names():
    class Skip:
        name = "skip"

        def decide(self, t_s, m, state):
            return Decision(True, 2) if state.stage == 0 else Decision(True, 0)

        def reset(self):
            pass

    from signalsight.control.guard import GuardConfig
    from signalsight.control.junction import ConflictMatrix, Junction, Stage

    three = Junction(
        tuple(Stage(s, 3.0, 1.0) for s in ("Grr", "rGr", "rrG")), ConflictMatrix.all_conflicting(3)
    )
    seq = SignalSequencer(
        NullHead(), TimingRules(amber_s=3.0, all_red_s=1.0, n_phases=3), GuardConfig(three)
    )
    state = seq.start(0.0)
    for k in range(1, 60):
        state = seq.step(float(k), Skip().decide(k, None, state))
    order = [tr.state.stage for tr in seq.transitions if tr.state.interval is Interval.GREEN]
    assert order[:5] == [0, 2, 0, 2, 0]
    assert seq.guard.violations == 0


def _drive_measured(controller, measure, duration_s, dt=1.0):
    """Like ``drive``, with ``measure(t, state)`` giving the whole Measurements."""
    seq = SignalSequencer(NullHead(), TimingRules())
    state = seq.start(0.0)
    for k in range(1, int(duration_s / dt) + 1):
        t = k * dt
        state = seq.step(t, controller.decide(t, measure(t, state), state))
    return seq


def test_smart_demand_sees_the_queue_that_the_served_flow_hides():
    """Lane n: one arrival every 2 s (1800 veh/h) but the stop line lets through one every 4 s;
    the queue grows. The paper's controller sees 900 veh/h (what was served); with ``demand``
    the growth of the vehicles in view is added back: about 1800 veh/h."""
    served, in_view = {"n": 0}, {"n": 0}

    def measure(t, state):
        in_view["n"] += 1 if t % 2 == 0 else 0
        counts = {}
        if t % 4 == 0 and in_view["n"] > 0:
            counts["n"] = 1
            in_view["n"] -= 1
            served["n"] += 1
        return Measurements(t, t - 1.0, counts=counts, queue_veh=dict(in_view))

    flows = {}
    for demand in (False, True):
        served["n"], in_view["n"] = 0, 0
        cfg = WebsterConfig(ROADS, (30.0, 30.0), qmax_veh_h=2400.0, demand=demand)
        ctl = WebsterController(cfg, tick_s=1.0)
        _drive_measured(ctl, measure, 400)
        flows[demand] = next(h for h in ctl.history if h.plan is not None).flows_veh_h[0]
    assert_allclose(flows[False], 900.0, rtol=0.1)
    assert_allclose(flows[True], 1800.0, rtol=0.1)


def test_smart_demand_measures_saturation_flow_from_queued_discharge_headways():
    from signalsight.traffic.measurements import LaneApproach

    cfg = WebsterConfig(ROADS, (30.0, 30.0), qmax_veh_h=1679.0, measure_qmax=True)
    ctl = WebsterController(cfg, tick_s=0.5)
    queue = {"n": LaneApproach(halted_veh=5)}

    def measure(t, state):
        # while road A is green, one queued vehicle crosses lane n every 2.5 s (1440 veh/h)
        green_a = state.interval is Interval.GREEN and state.stage == 0
        counts = {"n": 1} if green_a and (t * 2) % 5 == 0 else {}
        return Measurements(t, t - 0.5, counts=counts, approach=queue)

    _drive_measured(ctl, measure, 900, dt=0.5)
    assert len(ctl.headways_s) >= 30
    assert_allclose(ctl.qmax_veh_h, 1440.0, rtol=0.02)
    assert WebsterController(WebsterConfig(ROADS, (30.0, 30.0))).qmax_veh_h == 1679.0


def test_smart_demand_survives_vehicles_leaving_the_view_by_changing_lanes():
    """More vehicles leave lane n's view than cross its stop line (they change lanes): the
    window's demand would be negative. It counts as none, and the controller keeps planning
    (before: it raised, and the guard ran the fixed plan)."""
    in_view = {"n": 0}

    def measure(t, state):
        # one arrives every second for 90 s, then one leaves the view every second; none crosses
        in_view["n"] = in_view["n"] + 1 if t <= 90 else max(in_view["n"] - 1, 0)
        return Measurements(t, t - 1.0, counts={}, queue_veh=dict(in_view))

    cfg = WebsterConfig(ROADS, (30.0, 30.0), qmax_veh_h=1800.0, demand=True)
    ctl = WebsterController(cfg, tick_s=1.0)
    _drive_measured(ctl, measure, 300)
    plans = [h for h in ctl.history if h.plan is not None]
    assert plans and all(f >= 0 for h in plans for f in h.flows_veh_h if f is not None)


def test_max_pressure_as_resco_counts_the_stopped_vehicles_and_no_exit_lane():
    """RESCO's max-pressure at a single junction: each approach's stopped vehicles (queued or
    pulling away), no downstream term; a sensor that cannot tell stopped gives its halted."""
    ctl = MaxPressureController(
        MaxPressureConfig(MOVES, hold_s=5.0, queue="stopped", downstream=False)
    )
    state = SignalState(0, Interval.GREEN, 0.0)
    # e: 9 vehicles in view but 1 stopped; n: 2 stopped; the exit w_out (full) does not count
    approach = {
        "e": LaneApproach(halted_veh=1, stopped_veh=1),
        "n": LaneApproach(halted_veh=0, stopped_veh=2),
        "w": LaneApproach(halted_veh=3),  # no stopped count: its halted vehicles
    }
    m = Measurements(
        6.0, 5.8, {}, queue_veh={"e": 9, "n": 2, "w": 3, "e_out": 7}, approach=approach
    )
    assert ctl.decide(6.0, m, state) == Decision(True, 2)  # w (3) > n (2) > e (1)
    varaiya = MaxPressureController(MaxPressureConfig(MOVES, hold_s=5.0))
    assert varaiya.decide(6.0, m, state) == Decision(True, 1)  # e's 9 in view lead there
    with pytest.raises(ValueError, match="queue must be one of vehicles, stopped"):
        MaxPressureConfig(MOVES, queue="waiting")
