"""The look-ahead controller: at every tick, the schedule of the next greens that delays the
vehicles in view least decides whether the current green goes on.

What it reads (``Measurements.approach``, from the cameras or the truth sensor): per approach lane,
the halted vehicles and the moving ones with their distance to the stop line and speed. Each is a
job with an arrival time (see :mod:`signalsight.control.schedule`).

How it decides, in the spirit of Surtrac (Xie, Smith and Barlow, ICAPS 2012), on a restricted
search space:

1. Candidate extensions of the current green: end it now, or when each of its in-view vehicles
   would have crossed (the ends of its clusters), up to the maximum green.
2. After each candidate, the other stages follow — in program order (``order="cyclic"``) or, for
   3+ stages, starting from whichever stage gives the least delay (``order="free"``) — each
   green long enough to discharge the vehicles in view that it serves (between the minimum and
   maximum green), with each stage's amber and all-red between; a stage nobody waits for is
   skipped. Then the current stage again, for what the extension left behind.
3. The schedule of least total delay wins; if it ends the green now, the green ends (towards the
   stage it serves next), otherwise it holds and the search runs again at the next tick.

Starvation bound: a stage with a vehicle in view is never skipped and every green ends by the
maximum green, so with ``order="cyclic"`` a waiting vehicle waits at most
``Σ_other stages (max green + amber + all-red) + own amber + all-red`` (the
:func:`starvation_bound_s`; 2 stages, the paper's rules: 60 + 4 + 2 + 4 + 2 = 72 s). With
``order="free"``, a stage red for longer than ``max_wait_s`` is served next, whatever the search
says, so its bound is ``max_wait_s`` plus one green and clearance.

Counts only (``inputs="counts"``, the ablation): no camera view of the approach; each lane's queue
is estimated from its counted crossings (arrival rate = smoothed count rate; the queue grows at
that rate and falls by each counted crossing) and arrivals are spread evenly at that rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from signalsight.control.schedule import Window, lane_clear_s, lane_delay
from signalsight.control.state import HOLD, Decision, Interval, SignalState
from signalsight.traffic.measurements import Measurements

__all__ = ["LookaheadConfig", "LookaheadController", "starvation_bound_s"]

INPUTS = ("cameras", "counts")
ORDERS = ("cyclic", "free")


@dataclass(frozen=True)
class LookaheadConfig:
    """Settings of the look-ahead controller.

    Attributes:
        stage_lanes: per stage, the approach lanes its green serves.
        clearance_s: per stage, its amber plus all-red.
        min_green_s: shortest green a schedule may give.
        max_green_s: longest green (the sequencer ends a green there anyway).
        headway_s: saturation headway of a lane (3600 / saturation flow).
        start_lost_s: start-up lost time of a queue.
        order: ``cyclic`` or ``free`` (see the module).
        max_wait_s: with ``order="free"``, a stage red this long with a vehicle waiting goes next.
        inputs: ``cameras`` (the approach view) or ``counts`` (stop-line counts only).
        rate_tau_s: time constant of the counts-only arrival-rate estimate.
        view_s: how far ahead the view reaches, seconds (counts only: arrivals are spread over
            it at the counted rate).
        stop_s: the cost of making a moving vehicle stop, beyond its wait (braking and pulling
            away: about ``v / 2b + v / 2a``, 4 s at 50 km/h).
        predict_s: beyond the view, arrivals at each lane's counted rate are added up to this
            many seconds ahead (0: only what is in view).
        decision_s: a green can end only every this many seconds (a rule set's decision step;
            the decisions fall on the ticks where the controller is asked at multiples of it):
            the search then ends the current green now or at a later decision, and every green
            it plans ends on one. ``None``: at any tick.
    """

    stage_lanes: tuple[tuple[str, ...], ...]
    clearance_s: tuple[float, ...]
    min_green_s: float = 5.0
    max_green_s: float = 60.0
    headway_s: float = 2.0
    start_lost_s: float = 2.0
    order: str = "free"
    max_wait_s: float = 120.0
    inputs: str = "cameras"
    rate_tau_s: float = 120.0
    view_s: float = 6.0
    predict_s: float = 0.0
    stop_s: float = 0.0
    decision_s: float | None = None

    def __post_init__(self) -> None:
        n = len(self.stage_lanes)
        if n < 2 or any(not lanes for lanes in self.stage_lanes):
            raise ValueError(
                f"look-ahead needs the approach lanes of each of >= 2 stages, got "
                f"{self.stage_lanes}"
            )
        if len(self.clearance_s) != n or any(not c >= 0 for c in self.clearance_s):
            raise ValueError(f"expected one clearance >= 0 s per stage, got {self.clearance_s}")
        if not 0 <= self.min_green_s <= self.max_green_s:
            raise ValueError(
                f"expected 0 <= min green <= max green, got {self.min_green_s} and "
                f"{self.max_green_s} s"
            )
        for name in ("headway_s", "rate_tau_s", "view_s", "max_wait_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not self.predict_s >= 0 or not self.stop_s >= 0:
            raise ValueError(
                f"predict_s and stop_s must be >= 0 s, got {self.predict_s!r}, {self.stop_s!r}"
            )
        if not self.predict_s >= 0:
            raise ValueError(f"predict_s must be >= 0 s, got {self.predict_s!r}")
        if self.decision_s is not None and not self.decision_s > 0:
            raise ValueError(f"decision_s must be > 0 s, got {self.decision_s!r}")
        if not self.start_lost_s >= 0:
            raise ValueError(f"start_lost_s must be >= 0 s, got {self.start_lost_s!r}")
        if self.order not in ORDERS:
            raise ValueError(f"order must be one of {', '.join(ORDERS)}, got {self.order!r}")
        if self.inputs not in INPUTS:
            raise ValueError(f"inputs must be one of {', '.join(INPUTS)}, got {self.inputs!r}")

    @property
    def lanes(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(lane for lanes in self.stage_lanes for lane in lanes))


def starvation_bound_s(config: LookaheadConfig, stage: int) -> float:
    """The longest a vehicle waiting on ``stage`` can wait under ``order="cyclic"``.

    >>> starvation_bound_s(LookaheadConfig((("a",), ("b",)), (6.0, 6.0)), 0)
    72.0
    """
    others = sum(config.max_green_s + c for k, c in enumerate(config.clearance_s) if k != stage)
    return others + config.clearance_s[stage]


class _CountEstimate:
    """Counts-only view of one lane: arrival rate from the counts and a queue by conservation."""

    def __init__(self, tau_s: float) -> None:
        self.tau_s = tau_s
        self.rate = 0.0
        self.queue = 0.0
        self.t: float | None = None

    def update(self, t_s: float, count: int, green: bool) -> None:
        if self.t is None:
            self.t = t_s
            return
        dt = max(t_s - self.t, 0.0)
        self.t = t_s
        if dt <= 0:
            return
        a = min(dt / self.tau_s, 1.0)
        self.rate += a * (count / dt - self.rate)
        self.queue = max(self.queue + self.rate * dt - count, 0.0)
        if green and count == 0 and self.queue < 1.0:
            self.queue = 0.0


def _stream(rate_veh_s: float, after_s: float, until_s: float) -> list[float]:
    """Arrivals at ``rate_veh_s`` from ``after_s`` (exclusive) to ``until_s``.

    >>> _stream(0.5, 2.0, 8.0)
    [4.0, 6.0, 8.0]
    """
    if rate_veh_s <= 0 or until_s <= after_s:
        return []
    step = 1.0 / rate_veh_s
    return [after_s + step * i for i in range(1, int((until_s - after_s) / step + 1e-9) + 1)]


class LookaheadController:
    """Schedule-driven control over the vehicles in view (see the module)."""

    name = "lookahead"

    def __init__(self, config: LookaheadConfig) -> None:
        self.config = config
        self._lanes = config.lanes
        self._lane_stages: dict[str, tuple[int, ...]] = {}
        for k, lanes in enumerate(config.stage_lanes):
            for lane in lanes:
                self._lane_stages[lane] = (*self._lane_stages.get(lane, ()), k)
        self.reset()

    def reset(self) -> None:
        self.plans = 0
        self._estimates = {lane: _CountEstimate(self.config.rate_tau_s) for lane in self._lanes}
        self._red_since: dict[int, float] = {}

    # --- what is in view ---------------------------------------------------------------------

    def jobs(self, measurements: Measurements, state: SignalState) -> dict[str, list[float]]:
        """Per lane, the arrival times (seconds from now, sorted) of the vehicles in view."""
        cfg = self.config
        out: dict[str, list[float]] = {}
        for lane in self._lanes:
            est = self._estimates[lane]
            green = state.interval is Interval.GREEN and state.stage in self._lane_stages[lane]
            est.update(measurements.t_s, measurements.counts.get(lane, 0), green)
            if cfg.inputs == "counts":
                jobs = [0.0] * round(est.queue) + _stream(est.rate, 0.0, cfg.view_s)
            else:
                a = measurements.approach.get(lane)
                jobs = [] if a is None else [0.0] * a.halted_veh + sorted(a.etas_s)
            if cfg.predict_s > 0:
                beyond = max(cfg.view_s, jobs[-1] if jobs else 0.0)
                jobs += _stream(est.rate, beyond, cfg.predict_s)
            out[lane] = jobs
        return out

    # --- the search --------------------------------------------------------------------------

    def _stage_clear_s(self, stage: int, jobs: dict[str, list[float]], start_s: float) -> float:
        cfg = self.config
        end = start_s
        for lane in cfg.stage_lanes[stage]:
            end = max(
                end,
                lane_clear_s(
                    jobs[lane], start_s, headway_s=cfg.headway_s, start_lost_s=cfg.start_lost_s
                ),
            )
        green = min(max(end - start_s, cfg.min_green_s), cfg.max_green_s)
        return self._on_decision(start_s + green)

    def _on_decision(self, t_s: float) -> float:
        """``t_s`` (from now, a decision) moved on to the next decision, where a green can end."""
        d = self.config.decision_s
        return t_s if d is None else math.ceil(t_s / d - 1e-9) * d

    def schedule_delay(
        self,
        current: int,
        extend_s: float,
        order: Sequence[int],
        jobs: dict[str, list[float]],
    ) -> float:
        """Total delay of the jobs in view if the current green runs ``extend_s`` more, then the
        stages of ``order`` (those with jobs), then the current stage again."""
        cfg = self.config
        windows: dict[str, list[Window]] = {lane: [] for lane in self._lanes}
        for lane in cfg.stage_lanes[current]:
            windows[lane].append(Window(0.0, extend_s, continuing=True))
        t = extend_s + cfg.clearance_s[current]
        last = current
        for k in (*order, current):
            if k == current and last == current:
                continue
            if not any(jobs[lane] for lane in cfg.stage_lanes[k]):
                continue
            end = self._stage_clear_s(k, jobs, t)  # the current stage again: what was left
            for lane in cfg.stage_lanes[k]:
                windows[lane].append(Window(t, end))
            t = end + cfg.clearance_s[k]
            last = k
        total = 0.0
        for lane, ws in windows.items():
            if jobs[lane]:
                ws.sort(key=lambda w: w.start_s)
                delay, _ = lane_delay(
                    jobs[lane],
                    ws,
                    headway_s=cfg.headway_s,
                    start_lost_s=cfg.start_lost_s,
                    end_s=t,
                    stop_s=cfg.stop_s,
                )
                total += delay
        return total

    def _extensions(
        self, current: int, jobs: dict[str, list[float]], remaining_s: float
    ) -> list[float]:
        """End now, or when each in-view vehicle of the current stage would have crossed (with a
        decision step: at each later decision up to the maximum green)."""
        cfg = self.config
        if cfg.decision_s is not None:
            k = int(remaining_s / cfg.decision_s + 1e-9)
            return [i * cfg.decision_s for i in range(k + 1)]
        ends = {0.0}
        for lane in cfg.stage_lanes[current]:
            free = 0.0
            for a in jobs[lane]:
                d = a if a > free else free
                free = d + cfg.headway_s
                if free > remaining_s:
                    break
                ends.add(round(free, 1))
        return sorted(ends)

    def _orders(self, current: int, jobs: dict[str, list[float]], t_s: float) -> list[list[int]]:
        n = len(self.config.stage_lanes)
        cyclic = [(current + i) % n for i in range(1, n)]
        if self.config.order == "cyclic" or n == 2:
            return [cyclic]
        waiting = [k for k in cyclic if any(jobs[lane] for lane in self.config.stage_lanes[k])]
        overdue = [
            k for k in waiting if t_s - self._red_since.get(k, t_s) >= self.config.max_wait_s
        ]
        first = overdue[:1] if overdue else waiting or cyclic[:1]
        return [[k, *[j for j in cyclic if j != k]] for k in first]

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        jobs = self.jobs(measurements, state)
        if state.interval is not Interval.GREEN:
            return HOLD
        cfg = self.config
        current = state.stage
        n = len(cfg.stage_lanes)
        for k in range(n):
            if k == current:
                self._red_since.pop(k, None)
            else:
                self._red_since.setdefault(k, t_s)
        elapsed = state.elapsed_s(t_s)
        orders = self._orders(current, jobs, t_s)
        nxt = self._first_served(orders[0], jobs)
        if elapsed < cfg.min_green_s:
            return Decision(False, nxt)
        remaining = max(cfg.max_green_s - elapsed, 0.0)
        waiting = any(jobs[lane] for k in range(n) if k != current for lane in cfg.stage_lanes[k])
        if not waiting:
            return Decision(False, nxt)  # nobody else in view: rest in green
        self.plans += 1
        best = (math.inf, 0.0, nxt)
        for order in orders:
            for e in self._extensions(current, jobs, remaining):
                d = self.schedule_delay(current, e, order, jobs)
                if d < best[0] - 1e-9:
                    best = (d, e, self._first_served(order, jobs))
        _, extend, nxt = best
        return Decision(extend <= 0.0, nxt)

    def _first_served(self, order: Sequence[int], jobs: dict[str, list[float]]) -> int:
        for k in order:
            if any(jobs[lane] for lane in self.config.stage_lanes[k]):
                return k
        return order[0]
