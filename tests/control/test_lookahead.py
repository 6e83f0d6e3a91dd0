"""The look-ahead controller, its queue model and SOTL, on hand-worked cases."""

from __future__ import annotations

import math

import pytest

from signalsight.control.lookahead import (
    LookaheadConfig,
    LookaheadController,
    starvation_bound_s,
)
from signalsight.control.schedule import UNSERVED_PENALTY_S, Window, lane_clear_s, lane_delay
from signalsight.control.sotl import SotlConfig, SotlController
from signalsight.control.state import Interval, SignalState
from signalsight.traffic.measurements import Approaching, LaneApproach, Measurements


def _m(t: float, **lanes: LaneApproach) -> Measurements:
    return Measurements(t_s=t, since_s=max(t - 0.2, 0.0), approach=lanes)


def _moving(*pairs: tuple[float, float]) -> LaneApproach:
    return LaneApproach(approaching=tuple(Approaching(d, v) for d, v in pairs))


GREEN_A = SignalState(0, Interval.GREEN, 0.0)


# --- the queue model -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("arrivals", "windows", "expected"),
    [
        # a queue of 2 discharging from a fresh green at 4 s: 6 + 8 s
        ([0.0, 0.0], [Window(4.0, 30.0)], (14.0, 2)),
        # a moving vehicle arriving during a continuing green: no delay
        ([3.0], [Window(0.0, 10.0, continuing=True)], (0.0, 1)),
        # the green ends before the second one can go: it waits for the next window
        ([0.0, 1.0], [Window(0.0, 1.5, continuing=True), Window(10.0, 30.0)], (11.0, 2)),
    ],
)
def test_lane_delay_hand_worked(arrivals, windows, expected):
    assert lane_delay(arrivals, windows, headway_s=2.0, start_lost_s=2.0, end_s=30.0) == expected


def test_unserved_jobs_pay_the_penalty_and_moving_ones_the_stop():
    delay, served = lane_delay([5.0], [], headway_s=2.0, start_lost_s=2.0, end_s=20.0, stop_s=4.0)
    assert served == 0
    assert delay == pytest.approx(15.0 + UNSERVED_PENALTY_S + 4.0)


def test_stop_cost_only_for_moving_vehicles_that_wait():
    w = [Window(6.0, 30.0)]
    queued, _ = lane_delay([0.0], w, headway_s=2.0, start_lost_s=0.0, end_s=30.0, stop_s=4.0)
    moving, _ = lane_delay([2.0], w, headway_s=2.0, start_lost_s=0.0, end_s=30.0, stop_s=4.0)
    assert queued == 6.0  # already stopped: its wait only
    assert moving == 4.0 + 4.0


def test_lane_clear_counts_every_job():
    assert lane_clear_s([], 5.0, headway_s=2.0, start_lost_s=2.0) == 5.0
    assert lane_clear_s([0.0] * 5, 0.0, headway_s=2.0, start_lost_s=2.0) == 12.0


# --- the controller --------------------------------------------------------------------------


def _controller(**kw) -> LookaheadController:
    return LookaheadController(LookaheadConfig((("a",), ("b",)), (6.0, 6.0), **kw))


def test_holds_while_its_own_queue_discharges():
    c = _controller()
    m = _m(10.0, a=LaneApproach(halted_veh=4), b=LaneApproach(halted_veh=1))
    d = c.decide(10.0, m, SignalState(0, Interval.GREEN, 4.0))
    assert not d.end_green
    assert d.next_stage == 1


def test_ends_the_green_when_only_the_other_road_waits():
    c = _controller()
    m = _m(10.0, a=LaneApproach(), b=LaneApproach(halted_veh=3))
    assert c.decide(10.0, m, SignalState(0, Interval.GREEN, 0.0)).end_green


def test_extends_for_a_platoon_about_to_arrive_rather_than_one_waiting_car():
    c = _controller()
    platoon = _moving((10.0, 13.0), (18.0, 13.0), (26.0, 13.0), (34.0, 13.0))
    m = _m(10.0, a=platoon, b=LaneApproach(halted_veh=1))
    assert not c.decide(10.0, m, SignalState(0, Interval.GREEN, 0.0)).end_green


def test_switches_for_a_long_queue_rather_than_one_car_far_away():
    c = _controller()
    m = _m(10.0, a=_moving((75.0, 13.0)), b=LaneApproach(halted_veh=8))
    assert c.decide(10.0, m, SignalState(0, Interval.GREEN, 0.0)).end_green


def test_rests_in_green_and_respects_the_minimum_green():
    c = _controller(min_green_s=5.0)
    alone = _m(3.0, a=LaneApproach(), b=LaneApproach())
    assert not c.decide(3.0, alone, GREEN_A).end_green
    early = _m(3.0, a=LaneApproach(), b=LaneApproach(halted_veh=5))
    assert not c.decide(3.0, early, GREEN_A).end_green  # 3 s < min green


def test_free_order_serves_the_heavier_stage_first_and_never_an_empty_one():
    c = LookaheadController(
        LookaheadConfig((("a",), ("b",), ("c",)), (6.0, 6.0, 6.0), order="free")
    )
    m = _m(10.0, a=LaneApproach(), b=LaneApproach(halted_veh=1), c=LaneApproach(halted_veh=9))
    d = c.decide(10.0, m, SignalState(0, Interval.GREEN, 0.0))
    assert d.end_green and d.next_stage == 2
    cyclic = LookaheadController(
        LookaheadConfig((("a",), ("b",), ("c",)), (6.0, 6.0, 6.0), order="cyclic")
    )
    skip = _m(10.0, a=LaneApproach(), b=LaneApproach(), c=LaneApproach(halted_veh=2))
    assert cyclic.decide(10.0, skip, SignalState(0, Interval.GREEN, 0.0)).next_stage == 2


def test_free_order_serves_an_overdue_stage_next_whatever_the_search_says():
    c = LookaheadController(
        LookaheadConfig((("a",), ("b",), ("c",)), (6.0, 6.0, 6.0), order="free", max_wait_s=50.0)
    )
    m = _m(0.0, a=LaneApproach(), b=LaneApproach(halted_veh=1), c=LaneApproach(halted_veh=9))
    c.decide(0.0, m, SignalState(0, Interval.GREEN, 0.0))  # both red from 0 s
    later = _m(60.0, a=LaneApproach(), b=LaneApproach(halted_veh=1), c=LaneApproach(halted_veh=9))
    assert c.decide(60.0, later, SignalState(0, Interval.GREEN, 0.0)).next_stage in (1, 2)
    # stage 1 (1 car) and 2 (9 cars) are both overdue: the first overdue in program order goes
    assert c.decide(60.0, later, SignalState(0, Interval.GREEN, 0.0)).next_stage == 1


def test_counts_only_estimates_a_queue_from_the_counted_rate():
    c = _controller(inputs="counts", rate_tau_s=10.0)
    red_b = SignalState(0, Interval.GREEN, 0.0)
    for k in range(1, 101):  # lane b counted 1 veh/2 s while green before; now red
        t = k * 0.2
        counts = {"b": 1} if k % 10 == 0 else {}
        c.decide(t, Measurements(t, t - 0.2, counts=counts), SignalState(1, Interval.GREEN, 0.0))
    jobs = c.jobs(Measurements(20.2, 20.0, counts={}), red_b)
    assert jobs["b"] and all(j >= 0 for j in jobs["b"])
    assert jobs["a"] == []


def test_starvation_bound():
    cfg = LookaheadConfig((("a",), ("b",), ("c",)), (4.0, 5.0, 6.0), max_green_s=30.0)
    assert starvation_bound_s(cfg, 0) == (30 + 5) + (30 + 6) + 4


@pytest.mark.parametrize(
    "kw",
    [
        {"stage_lanes": (("a",),), "clearance_s": (6.0,)},
        {"stage_lanes": (("a",), ()), "clearance_s": (6.0, 6.0)},
        {"stage_lanes": (("a",), ("b",)), "clearance_s": (6.0,)},
        {"stage_lanes": (("a",), ("b",)), "clearance_s": (6.0, 6.0), "order": "random"},
        {"stage_lanes": (("a",), ("b",)), "clearance_s": (6.0, 6.0), "inputs": "radar"},
        {"stage_lanes": (("a",), ("b",)), "clearance_s": (6.0, 6.0), "min_green_s": 70.0},
        {"stage_lanes": (("a",), ("b",)), "clearance_s": (6.0, 6.0), "stop_s": -1.0},
    ],
)
def test_bad_config_is_refused(kw):
    with pytest.raises(ValueError):
        LookaheadConfig(**kw)


# --- SOTL ------------------------------------------------------------------------------------


def _sotl(**kw) -> SotlController:
    return SotlController(SotlConfig((("a",), ("b",)), **kw))


def test_sotl_switches_when_red_vehicle_seconds_reach_theta():
    c = _sotl(theta=10.0, mu=0)
    state = SignalState(0, Interval.GREEN, 0.0)
    m = lambda t: _m(t, a=_moving((60.0, 13.0)), b=LaneApproach(halted_veh=2))  # noqa: E731
    decisions = [c.decide(k * 0.5, m(k * 0.5), state).end_green for k in range(0, 30)]
    first = decisions.index(True)
    assert first * 0.5 == pytest.approx(5.0)  # 2 vehicles x 5 s = theta, and min green is 5 s


def test_sotl_lets_a_short_tail_pass_and_switches_at_once_when_green_is_empty():
    c = _sotl(theta=1.0, mu=3, r_m=25.0)
    state = SignalState(0, Interval.GREEN, 0.0)
    tail = _m(10.0, a=_moving((10.0, 13.0)), b=LaneApproach(halted_veh=2))
    c.decide(9.0, tail, state)
    assert not c.decide(10.0, tail, state).end_green
    empty = _m(11.0, a=LaneApproach(), b=LaneApproach(halted_veh=1))
    assert c.decide(11.0, empty, state).end_green


def test_sotl_never_switches_to_nobody():
    c = _sotl(theta=0.1)
    m = _m(20.0, a=_moving((10.0, 13.0)), b=LaneApproach())
    assert not c.decide(20.0, m, SignalState(0, Interval.GREEN, 0.0)).end_green


def test_lane_approach_rejects_impossible_values():
    with pytest.raises(ValueError):
        LaneApproach(halted_veh=-1)
    with pytest.raises(ValueError):
        LaneApproach(occupancy=1.5)
    assert math.isinf(LaneApproach().since_crossing_s)
    assert Approaching(20.0, 0.0).eta_s == 20.0  # a crawl counts as 1 m/s


def test_with_a_decision_step_the_search_ends_greens_only_on_decisions():
    """RESCO's 10 s decision step: end now or at a later decision; a planned green ends on one."""
    c = _controller(decision_s=10.0, max_green_s=60.0)
    assert c._extensions(0, {"a": [0.0, 1.0, 2.5], "b": []}, 35.0) == [0.0, 10.0, 20.0, 30.0]
    assert c._on_decision(12.0) == 20.0 and c._on_decision(20.0) == 20.0
    free = _controller()
    assert free._on_decision(12.0) == 12.0
    with pytest.raises(ValueError, match="decision_s must be > 0 s"):
        _controller(decision_s=0.0)


def test_with_a_decision_step_a_short_queue_waits_for_the_next_decision_not_forever():
    # a long queue on b and a 3-vehicle tail on a: ending now beats holding 10 s for the tail
    c = _controller(decision_s=10.0)
    m = _m(10.0, a=_moving((8.0, 13.0)), b=LaneApproach(halted_veh=8))
    assert c.decide(10.0, m, SignalState(0, Interval.GREEN, 0.0)).end_green
