"""Controllers: fixed-time and the paper's smart (Webster) controller, behind one interface.

``Controller.decide(t_s, measurements, state) -> Decision`` is called at every control tick; a
controller only says whether the current green ends now (and, optionally, which stage follows).
Clearance timing and green bounds belong to the
:class:`~signalsight.control.signal.SignalSequencer`. Every controller here works on any number of
stages.
"""

from __future__ import annotations

import logging
import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.health import CheckedMeasurements
from signalsight.control.state import END_GREEN, HOLD, Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.flow import LaneWindow, WindowFlow
from signalsight.traffic.measurements import Measurements
from signalsight.traffic.webster import CYCLE_FORMULAS, WebsterPlan, flow_ratio, plan_greens

__all__ = [
    "Controller",
    "FixedTimeController",
    "MaxPressureConfig",
    "MaxPressureController",
    "PlanRecord",
    "WebsterConfig",
    "WebsterController",
]

log = logging.getLogger(__name__)

QMAX_MIN_SAMPLES = 30
QMAX_RANGE_VEH_H = (1200.0, 2400.0)
ADAPTIVE = "adaptive"
FIXED_PLAN = "fixed_plan"


class Controller(Protocol):
    name: str

    def decide(
        self, t_s: float, measurements: Measurements, state: SignalState
    ) -> Decision:  # pragma: no cover - protocol
        ...

    def reset(self) -> None:  # pragma: no cover - protocol
        ...


def _green_done(state: SignalState, t_s: float, green_s: float, tick_s: float) -> bool:
    # end at the control tick nearest to the planned length (greens run in whole ticks)
    return state.elapsed_s(t_s) + tick_s / 2 >= green_s - 1e-9


class FixedTimeController:
    """Fixed-time control: the same green for each phase every cycle.

    Args:
        greens_s: green time of each phase, in phase order.
        tick_s: the control tick (simulation step); greens end at the nearest tick.
    """

    name = "fixed"

    def __init__(self, greens_s: Sequence[float], *, tick_s: float = 0.0) -> None:
        if len(greens_s) < 2 or any(not g > 0 for g in greens_s):
            raise ValueError(f"expected a green time > 0 s for each of >= 2 phases, got {greens_s}")
        self.greens_s = tuple(float(g) for g in greens_s)
        self.tick_s = tick_s

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        if state.interval is Interval.GREEN and _green_done(
            state, t_s, self.greens_s[state.stage], self.tick_s
        ):
            return END_GREEN
        return HOLD

    def reset(self) -> None:
        return None


@dataclass(frozen=True)
class WebsterConfig:
    """Settings of the smart controller.

    Attributes:
        roads: the lanes whose flow each stage serves, in stage order (the paper: each road's two
            approach lanes; any junction: :meth:`Junction.critical_lanes`).
        initial_greens_s: greens used until every road has one complete flow window (the paper
            starts from the fixed-time greens).
        qmax_veh_h: maximum (saturation) flow of one lane, the denominator of every flow ratio.
        formula: ``"paper"`` (eq. 7, the default, as the paper's adaptive text) or ``"webster"``.
        rules: green and cycle bounds.
        lost_time_s: lost time per cycle in the cycle formula; ``None`` takes the rules' (the
            paper's 12 s); any junction: the sum of its stages' clearances.
        lane_shares: per lane, the share of its flow a stage gets when several stages serve it
            (default 1).
        fallback_greens_s: the fixed plan used while a road has no healthy lane (default: the
            initial greens).
        resume_after_windows: healthy flow windows in a row (and a fresh one of every road)
            before adaptive control resumes after a sensor fault.
        demand: measure each window's demand instead of the flow served: the vehicles counted
            across the stop line plus the change of the vehicles in view
            (``Measurements.queue_veh``) over the window — what arrived, not what the green let
            through (``smart-demand``; the paper's ``smart`` has it off).
        smoothing: weight of a new window's flow against the road's previous one (1: none, the
            paper).
        measure_qmax: take the saturation flow from the discharge headways the cameras see (two
            crossings of a lane in one green, each with a queue still behind it) once
            ``QMAX_MIN_SAMPLES`` are in, clipped to 1200-2400 veh/h; until then ``qmax_veh_h``.
    """

    roads: tuple[tuple[str, ...], ...]
    initial_greens_s: tuple[float, ...]
    qmax_veh_h: float = 1679.0
    formula: str = "paper"
    rules: TimingRules = field(default_factory=TimingRules)
    fallback_greens_s: tuple[float, ...] | None = None
    resume_after_windows: int = 4
    lost_time_s: float | None = None
    lane_shares: Mapping[str, float] = field(default_factory=dict)
    demand: bool = False
    smoothing: float = 1.0
    measure_qmax: bool = False

    def __post_init__(self) -> None:
        if not 0.0 < self.smoothing <= 1.0:
            raise ValueError(f"smoothing must be in (0, 1], got {self.smoothing!r}")
        if len(self.roads) < 2 or any(not lanes for lanes in self.roads):
            raise ValueError(
                f"expected a non-empty lane group for each of >= 2 stages, got {self.roads}"
            )
        if len(self.initial_greens_s) != len(self.roads):
            raise ValueError(
                f"expected {len(self.roads)} initial greens, got {len(self.initial_greens_s)}"
            )
        if self.formula not in CYCLE_FORMULAS:
            raise ValueError(f"cycle formula must be one of {CYCLE_FORMULAS}, got {self.formula!r}")
        flow_ratio(0.0, self.qmax_veh_h)  # validates q_max
        if self.fallback_greens_s is not None and len(self.fallback_greens_s) != len(self.roads):
            raise ValueError(
                f"expected {len(self.roads)} fallback greens, got {len(self.fallback_greens_s)}"
            )
        if self.resume_after_windows < 1:
            raise ValueError(f"resume_after_windows must be >= 1, got {self.resume_after_windows}")

    @property
    def fixed_plan_s(self) -> tuple[float, ...]:
        return self.fallback_greens_s or self.initial_greens_s

    @property
    def cycle_lost_time_s(self) -> float:
        return self.rules.lost_time_s if self.lost_time_s is None else self.lost_time_s


@dataclass(frozen=True)
class PlanRecord:
    """One re-plan: when, which road's window had just closed, what each road measured, the plan."""

    t_s: float
    road: int
    window: WindowFlow
    flows_veh_h: tuple[float | None, ...]
    plan: WebsterPlan | None
    mode: str = ADAPTIVE
    excluded_lanes: tuple[str, ...] = ()
    note: str = ""

    def to_dict(self) -> dict[str, object]:
        return {
            "t_s": self.t_s,
            "road": self.road,
            "window_s": [self.window.start_s, self.window.end_s],
            "counts": self.window.counts,
            "flows_veh_h": list(self.flows_veh_h),
            "plan": None if self.plan is None else self.plan.to_dict(),
            "mode": self.mode,
            "excluded_lanes": list(self.excluded_lanes),
            "note": self.note,
        }

    def to_dict_without_time(self) -> dict[str, object]:
        d = self.to_dict()
        d.pop("t_s")
        return d


class WebsterController:
    """The paper's smart controller.

    Each road's flow is measured over the paper's window — from the start of its amber to the end
    of its next green — as the larger of its lanes' flows. Whenever a road's window closes (its
    green has just ended) the controller re-plans with Webster from the latest complete window of
    every road; the next green served takes its length from that plan. Until every road has a
    complete window the initial (fixed-time) greens are used.

    Sensor faults (with :class:`~signalsight.control.health.CheckedMeasurements`): a lane excluded
    at any read of a window does not count in that window; a road whose every lane is excluded
    at once switches the controller to the fixed plan — taken up at the next green start, so
    within one cycle and never inside a clearance — and adaptive control resumes only after
    ``resume_after_windows`` healthy windows in a row with a fresh flow of every road. A plan that
    cannot be computed keeps the last good one.
    """

    name = "smart"

    def __init__(
        self, config: WebsterConfig, *, tick_s: float = 0.0, log: EventLog = NULL_LOG
    ) -> None:
        self.config = config
        self.tick_s = tick_s
        self._log = log
        self._windows = [LaneWindow(lanes) for lanes in config.roads]
        self.reset()

    def reset(self) -> None:
        for w in self._windows:
            w.reset()
        self._flows_veh_h: list[float | None] = [None] * len(self._windows)
        self._next_greens_s = list(self.config.initial_greens_s)
        self._closed_at: list[float | None] = [None] * len(self._windows)
        self._green_since: float | None = None
        self._green_s = self._next_greens_s[0]
        self._excluded: frozenset[str] = frozenset()
        self._tainted: list[set[str]] = [set() for _ in self._windows]
        self.mode = ADAPTIVE
        self._good_windows = 0
        self.history: list[PlanRecord] = []
        self.mode_changes: list[tuple[float, str, str]] = []
        self._in_view: dict[str, int] = {}
        self._last_crossing: dict[str, float] = {}
        self.headways_s: list[float] = []

    @property
    def qmax_veh_h(self) -> float:
        """The saturation flow of the flow ratios: measured (``measure_qmax``) or configured."""
        h = self.headways_s
        if not self.config.measure_qmax or len(h) < QMAX_MIN_SAMPLES:
            return self.config.qmax_veh_h
        lo, hi = QMAX_RANGE_VEH_H
        return min(max(3600.0 / float(statistics.median(h[-200:])), lo), hi)

    def _demand_counts(self, m: Measurements) -> Mapping[str, int]:
        """Counts plus the change of the vehicles in view: the arrivals into the view."""
        out = dict(m.counts)
        for lane, n in m.queue_veh.items():
            before = self._in_view.get(lane)
            if before is not None:
                out[lane] = out.get(lane, 0) + n - before
            self._in_view[lane] = n
        return out

    def _measure_headways(self, t_s: float, m: Measurements, state: SignalState) -> None:
        if state.interval is not Interval.GREEN:
            return
        for lane in self.config.roads[state.stage]:
            if m.counts.get(lane, 0) != 1:
                continue
            a = m.approach.get(lane)
            queued = a is not None and a.halted_veh > 0
            last = self._last_crossing.get(lane)
            if queued and last is not None and last >= state.since_s:
                self.headways_s.append(t_s - last)
            self._last_crossing[lane] = t_s if queued else -math.inf

    @property
    def next_greens_s(self) -> tuple[float, ...]:
        return tuple(self._next_greens_s)

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        if isinstance(measurements, CheckedMeasurements):
            self._excluded = measurements.excluded
        if state.interval is Interval.AMBER and self._closed_at[state.stage] != state.since_s:
            self._close_window(state.stage, state.since_s)
        counts = self._demand_counts(measurements) if self.config.demand else measurements.counts
        if self.config.measure_qmax:
            self._measure_headways(t_s, measurements, state)
        for w, tainted, lanes in zip(self._windows, self._tainted, self.config.roads, strict=True):
            w.add(counts)
            tainted.update(self._excluded.intersection(lanes))
        blind = [r for r, lanes in enumerate(self.config.roads) if self._excluded >= set(lanes)]
        if blind:
            self._good_windows = 0
            if self.mode == ADAPTIVE:
                self._set_mode(t_s, FIXED_PLAN, f"no healthy lane on road(s) {blind}")
        if state.interval is not Interval.GREEN:
            return HOLD
        if self._green_since != state.since_s:
            # a plan or mode change takes effect here, at a green start, never mid-clearance
            self._green_since = state.since_s
            plan = self.config.fixed_plan_s if self.mode == FIXED_PLAN else self._next_greens_s
            self._green_s = plan[state.stage]
        return END_GREEN if _green_done(state, t_s, self._green_s, self.tick_s) else HOLD

    def _set_mode(self, t_s: float, mode: str, reason: str) -> None:
        self.mode_changes.append((t_s, mode, reason))
        self._log.write("mode", t_s, mode=mode, reason=reason)
        log.info("smart controller at %.1f s: %s (%s)", t_s, mode, reason)
        self.mode = mode
        if mode == FIXED_PLAN:
            # flows measured before the fault are not trusted afterwards
            self._flows_veh_h = [None] * len(self._windows)

    def _close_window(self, road: int, t_s: float) -> None:
        self._closed_at[road] = t_s
        lanes = self.config.roads[road]
        tainted = self._tainted[road]
        self._tainted[road] = set(self._excluded.intersection(lanes))
        window = self._windows[road].close(t_s)
        if window is None:  # the first green end of this road opens its first window
            return
        if self.config.demand:
            # arrivals into a lane's view cannot be negative: vehicles that left the view by
            # changing lanes (not across the stop line) would make them so
            window = replace(window, counts={k: max(c, 0) for k, c in window.counts.items()})
        healthy = [lane for lane in lanes if lane not in tainted]
        note = ""
        if healthy:
            flows = window.flows_veh_s()
            shares = self.config.lane_shares
            flow = max(max(flows[lane], 0.0) * shares.get(lane, 1.0) for lane in healthy) * 3600.0
            before = self._flows_veh_h[road]
            a = self.config.smoothing
            self._flows_veh_h[road] = flow if before is None else a * flow + (1 - a) * before
            self._good_windows += 1
        else:
            note = "no lane healthy through the window: its flow is unknown"
            self._good_windows = 0
        if (
            self.mode == FIXED_PLAN
            and self._good_windows >= self.config.resume_after_windows
            and all(f is not None for f in self._flows_veh_h)
        ):
            self._set_mode(t_s, ADAPTIVE, f"{self._good_windows} healthy windows in a row")
        plan = None
        if healthy and all(f is not None for f in self._flows_veh_h):
            try:
                ratios = [
                    flow_ratio(f, self.qmax_veh_h) for f in self._flows_veh_h if f is not None
                ]
                plan = plan_greens(
                    ratios,
                    self.config.cycle_lost_time_s,
                    formula=self.config.formula,
                    limits=self.config.rules.webster_limits(),
                )
            except ValueError as exc:
                note = f"plan rejected, last good plan kept: {exc}"
                self._log.write("fault", t_s, source="planner", detail=str(exc))
            else:
                if self.mode == ADAPTIVE:
                    self._next_greens_s = list(plan.greens_s)
        record = PlanRecord(
            t_s,
            road,
            window,
            tuple(self._flows_veh_h),
            plan,
            mode=self.mode,
            excluded_lanes=tuple(sorted(tainted)),
            note=note,
        )
        self.history.append(record)
        self._log.write("plan", t_s, **record.to_dict_without_time())


@dataclass(frozen=True)
class MaxPressureConfig:
    """Settings of the max-pressure controller.

    Attributes:
        movements: per stage, the ``(incoming lane, outgoing lane)`` pairs of its green links.
        hold_s: the shortest green before the controller looks for a stage of higher pressure
            (the sequencer's minimum green applies too).
        max_green_s: end a green here for the best other stage (``None``: the rules' maximum).
        queue: what an approach lane's queue counts: ``vehicles`` (every vehicle in view,
            Varaiya's queue) or ``stopped`` (the vehicles in view that have stopped on their
            way, still queued or pulling away, as RESCO's max-pressure counts them; a sensor that
            cannot tell gives its halted vehicles). An exit lane counts every vehicle in view.
        downstream: subtract the exit lanes' queues (Varaiya's pressure); ``False``: the
            approach queues alone, as RESCO's max-pressure does where no other signal lies
            downstream (its single junctions).
    """

    movements: tuple[tuple[tuple[str, str], ...], ...]
    hold_s: float = 5.0
    max_green_s: float | None = None
    queue: str = "vehicles"
    downstream: bool = True

    def __post_init__(self) -> None:
        if len(self.movements) < 2 or any(not m for m in self.movements):
            raise ValueError(
                f"max-pressure needs the lanes of each of >= 2 stages, got {self.movements}"
            )
        if not self.hold_s >= 0:
            raise ValueError(f"hold_s must be >= 0 s, got {self.hold_s}")
        if self.max_green_s is not None and not self.max_green_s > 0:
            raise ValueError(f"max_green_s must be > 0 s, got {self.max_green_s}")
        if not isinstance(self.downstream, bool):
            raise ValueError(f"downstream must be true or false, got {self.downstream!r}")
        if self.queue not in MAX_PRESSURE_QUEUES:
            raise ValueError(
                f"queue must be one of {', '.join(MAX_PRESSURE_QUEUES)}, got {self.queue!r}"
            )


MAX_PRESSURE_QUEUES = ("vehicles", "stopped")


def stage_pressure(movements: Sequence[tuple[str, str]], queue_veh: Mapping[str, int]) -> float:
    """Varaiya's pressure of a stage, per incoming lane: its queue minus the mean queue of the
    exit lanes its green links feed (Varaiya 2013, "Max pressure control of a network of
    signalized intersections", Transp. Res. C 36, eq. 4, with lanes for movements).

    Lane ``a`` feeds ``x`` and ``y``: 6 − (2 + 0) / 2 = 5; lane ``b`` feeds ``x``: 2 − 2 = 0.

    >>> stage_pressure([("a", "x"), ("a", "y"), ("b", "x")], {"a": 6, "b": 2, "x": 2, "y": 0})
    5.0
    """
    outs: dict[str, list[str]] = {}
    for lane_in, lane_out in movements:
        outs.setdefault(lane_in, []).append(lane_out)
    total = 0.0
    for lane_in, exits in outs.items():
        down = sum(queue_veh.get(o, 0) for o in exits) / len(exits)
        total += queue_veh.get(lane_in, 0) - down
    return total


class MaxPressureController:
    """Max-pressure control (Varaiya 2013): after ``hold_s`` of green, switch to the stage of the
    highest pressure when it beats the current one; while the current one leads, hold it (the
    sequencer ends it at the maximum green, then serves the stage of highest pressure among the
    others). Queues come from ``Measurements.queue_veh``: vehicles in view of each approach and
    exit lane — the camera's view (80 m) on both sensors.
    """

    name = "max-pressure"

    def __init__(self, config: MaxPressureConfig) -> None:
        self.config = config
        self._approach = {a for m in config.movements for a, _ in m}
        self.reset()

    def reset(self) -> None:
        self.switches = 0

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        if state.interval is not Interval.GREEN:
            return HOLD
        q = dict(measurements.queue_veh)
        if not self.config.downstream:  # the exit lanes count nothing
            q = {lane: n for lane, n in q.items() if lane in self._approach}
        if self.config.queue == "stopped":
            for lane, a in measurements.approach.items():
                q[lane] = a.halted_veh if a.stopped_veh is None else a.stopped_veh
        pressure = [stage_pressure(m, q) for m in self.config.movements]
        others = [k for k in range(len(pressure)) if k != state.stage]
        # ties go to the stage that comes first after the current one in program order
        n = len(pressure)
        others.sort(key=lambda k: (-pressure[k], (k - state.stage) % n))
        best = others[0]
        elapsed = state.elapsed_s(t_s)
        top = self.config.max_green_s
        if elapsed >= self.config.hold_s and pressure[best] > pressure[state.stage]:
            self.switches += 1
            return Decision(True, best)
        if top is not None and elapsed >= top - 1e-9:
            return Decision(True, best)
        return Decision(False, best)
