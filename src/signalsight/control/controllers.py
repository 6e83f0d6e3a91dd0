"""Controllers: fixed-time and the paper's smart (Webster) controller, behind one interface.

``Controller.decide(t_s, measurements, state) -> Decision`` is called at every control tick; a
controller only says whether the current green ends now. Clearance timing and green bounds belong to
the :class:`~signalsight.control.signal.SignalSequencer`.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.health import CheckedMeasurements
from signalsight.control.signal import END_GREEN, HOLD, Decision, Interval, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.flow import LaneWindow, WindowFlow
from signalsight.traffic.measurements import Measurements
from signalsight.traffic.webster import CYCLE_FORMULAS, WebsterPlan, flow_ratio, plan_greens

__all__ = [
    "Controller",
    "FixedTimeController",
    "PlanRecord",
    "WebsterConfig",
    "WebsterController",
]

log = logging.getLogger(__name__)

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
        roads: approach lane ids of each road, in phase order.
        initial_greens_s: greens used until every road has one complete flow window (the paper
            starts from the fixed-time greens).
        qmax_veh_h: maximum (saturation) flow of one lane, the denominator of every flow ratio.
        formula: ``"paper"`` (eq. 7, the default, as the paper's adaptive text) or ``"webster"``.
        rules: clearance and green bounds; their lost time feeds the cycle formula.
        fallback_greens_s: the fixed plan used while a road has no healthy lane (default: the
            initial greens).
        resume_after_windows: healthy flow windows in a row (and a fresh one of every road)
            before adaptive control resumes after a sensor fault — the K of issue 8.
    """

    roads: tuple[tuple[str, ...], ...]
    initial_greens_s: tuple[float, ...]
    qmax_veh_h: float = 1679.0
    formula: str = "paper"
    rules: TimingRules = field(default_factory=TimingRules)
    fallback_greens_s: tuple[float, ...] | None = None
    resume_after_windows: int = 4

    def __post_init__(self) -> None:
        if len(self.roads) != self.rules.n_phases:
            raise ValueError(
                f"expected one lane group per phase ({self.rules.n_phases}), got {len(self.roads)}"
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

    @property
    def next_greens_s(self) -> tuple[float, ...]:
        return tuple(self._next_greens_s)

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        if isinstance(measurements, CheckedMeasurements):
            self._excluded = measurements.excluded
        if state.interval is Interval.AMBER and self._closed_at[state.stage] != state.since_s:
            self._close_window(state.stage, state.since_s)
        for w, tainted, lanes in zip(self._windows, self._tainted, self.config.roads, strict=True):
            w.add(measurements.counts)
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
        healthy = [lane for lane in lanes if lane not in tainted]
        note = ""
        if healthy:
            flows = window.flows_veh_s()
            self._flows_veh_h[road] = max(flows[lane] for lane in healthy) * 3600.0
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
                    flow_ratio(f, self.config.qmax_veh_h)
                    for f in self._flows_veh_h
                    if f is not None
                ]
                plan = plan_greens(
                    ratios,
                    self.config.rules.lost_time_s,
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
