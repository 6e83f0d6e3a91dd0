"""Sensor health per lane: detector diagnostics in the spirit of NTCIP 1202, for count sensors.

:class:`HealthMonitor` wraps any :class:`~signalsight.traffic.measurements.Sensor` (the SUMO truth
sensor, the vision sensor) and is itself a ``Sensor``: ``read(t_s)`` returns
:class:`CheckedMeasurements` — the counts of the healthy lanes, and the set of lanes whose data is
excluded. Per lane it detects

* **no activity** — no count for ``no_activity_s`` while the other lanes counted;
* **stuck** (max presence) — the same non-zero count on every read for ``stuck_s``;
* **erratic** (chattering) — more counts over ``rate_window_s`` than saturation flow allows;
* **bad counts** — strings, ``None``, booleans, non-integer or non-finite numbers, negatives, and
  counts above saturation flow × interval: rejected (the lane's data is dropped for the read);
  integral floats (``3.0``) are taken as integers, and logged;
* **stale** / **frozen** frames — when the sensor reports frame times (``frame_status``), no frame
  for ``stale_s`` or no changed frame for ``frozen_s``; **missing** — the sensor's read failed;
* **time** — the caller's clock is the only clock: a read whose time does not move forward returns
  an empty, zero-length interval without reading the sensor (its counts stay pending: no negative
  interval, no double count); a read interval longer than ``max_interval_s`` is a gap and its lanes
  are excluded for that read; the sensor's own time stamps are only compared (a step of more than
  ``clock_jump_s`` is logged) and never used for intervals.

A fault stays reported until its condition has been clear for ``recover_s``.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.readings import check_count, sensor_view
from signalsight.traffic.measurements import Measurements

__all__ = [
    "CheckedMeasurements",
    "FrameStatus",
    "HealthConfig",
    "HealthMonitor",
    "LaneFault",
    "LaneHealth",
    "check_count",
]

log = logging.getLogger(__name__)


class LaneFault(StrEnum):
    NO_ACTIVITY = "no_activity"
    STUCK = "stuck"
    ERRATIC = "erratic"
    BAD_COUNT = "bad_count"
    STALE = "stale"
    FROZEN = "frozen"
    MISSING = "missing"


@dataclass(frozen=True)
class HealthConfig:
    """Thresholds of the lane diagnostics.

    Attributes:
        qmax_veh_h: saturation flow of one lane; the ceiling of every plausible count.
        rate_factor: counts above ``rate_factor × qmax`` (over a read or over ``rate_window_s``)
            are impossible for one lane.
        burst_veh: vehicles allowed above that ceiling (a platoon crossing at once).
        rate_window_s: window of the erratic (chattering) check.
        stuck_s: the same non-zero count on every read for this long is a stuck sensor ...
        stuck_reads: ... over at least this many reads.
        no_activity_s: a lane without a count this long, while others count, is dead ...
        others_min_veh: ... when the other lanes counted at least this many vehicles meanwhile.
        stale_s: no frame for this long: the camera's lanes are excluded.
        frozen_s: frames arrive but none changed for this long: frozen picture.
        max_interval_s: a read interval longer than this is a gap (its lanes excluded once).
        clock_jump_s: a step of the sensor's own clock against ours larger than this is logged.
        recover_s: a fault stays reported until its condition has been clear this long.
    """

    qmax_veh_h: float = 1679.0
    rate_factor: float = 1.5
    burst_veh: int = 2
    rate_window_s: float = 30.0
    stuck_s: float = 10.0
    stuck_reads: int = 10
    no_activity_s: float = 300.0
    others_min_veh: int = 10
    stale_s: float = 2.0
    frozen_s: float = 10.0
    max_interval_s: float = 5.0
    clock_jump_s: float = 5.0
    recover_s: float = 30.0

    def __post_init__(self) -> None:
        for name in (
            "qmax_veh_h",
            "rate_factor",
            "rate_window_s",
            "stuck_s",
            "no_activity_s",
            "stale_s",
            "frozen_s",
            "max_interval_s",
            "clock_jump_s",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v}")
        if self.recover_s < 0 or not math.isfinite(self.recover_s):
            raise ValueError(f"recover_s must be finite and >= 0, got {self.recover_s}")
        if self.burst_veh < 0 or self.stuck_reads < 2 or self.others_min_veh < 1:
            raise ValueError(
                f"expected burst_veh >= 0, stuck_reads >= 2, others_min_veh >= 1, got "
                f"{self.burst_veh}, {self.stuck_reads}, {self.others_min_veh}"
            )

    def max_count(self, interval_s: float) -> float:
        """Most vehicles one lane can pass in ``interval_s``: ``rate_factor × q_max × Δt + burst``.

        >>> round(HealthConfig().max_count(60.0), 3)
        43.975
        """
        return self.rate_factor * self.qmax_veh_h / 3600.0 * max(interval_s, 0.0) + self.burst_veh


@dataclass(frozen=True)
class FrameStatus:
    """Frame times of a lane's camera on the control clock (``None``: no frame yet)."""

    last_frame_s: float | None
    last_change_s: float | None = None


@dataclass(frozen=True)
class LaneHealth:
    """A lane's reported faults (empty: healthy) and since when the lane is in this condition."""

    lane: str
    faults: frozenset[LaneFault] = frozenset()
    since_s: float | None = None

    @property
    def healthy(self) -> bool:
        return not self.faults

    def to_dict(self) -> dict[str, Any]:
        return {"lane": self.lane, "faults": sorted(self.faults), "since_s": self.since_s}


@dataclass(frozen=True)
class CheckedMeasurements(Measurements):
    """Measurements after the health check: ``counts`` only of lanes whose data is good, and
    ``excluded`` — the lanes whose data was dropped for this read."""

    excluded: frozenset[str] = field(default_factory=frozenset)


class _Lane:
    """Per-lane history (nonzero counts only)."""

    def __init__(self, t_s: float) -> None:
        self.counts: deque[tuple[float, int]] = deque()  # over no_activity_s
        self.rate: deque[tuple[float, int]] = deque()  # over rate_window_s
        self.rate_sum = 0
        self.last_count_s = t_s
        self.same_since_s = t_s
        self.same_reads = 0
        self.previous = 0
        self.last_active: dict[LaneFault, float] = {}
        self.reported: frozenset[LaneFault] = frozenset()
        self.reported_since_s = t_s


class HealthMonitor:
    """Wraps a sensor and checks each lane's data (see the module docstring).

    Args:
        sensor: the wrapped sensor. It may have ``lanes`` and ``frame_status(t_s)`` returning a
            mapping lane → :class:`FrameStatus` (cameras); its ``read`` may return any object with
            ``counts`` (and ``t_s``), so raw, unvalidated counts can be checked here.
        lanes: lanes to check (default: ``sensor.lanes``).
        config: thresholds.
        log: event log for faults and lane health changes.
    """

    def __init__(
        self,
        sensor: Any,
        lanes: Iterable[str] | None = None,
        config: HealthConfig | None = None,
        *,
        log: EventLog = NULL_LOG,
    ) -> None:
        chosen = tuple(lanes if lanes is not None else getattr(sensor, "lanes", ()))
        if not chosen:
            raise ValueError("expected the lanes to check (or a sensor with .lanes), got none")
        self.sensor = sensor
        self.lanes = chosen
        self.config = config or HealthConfig()
        self._log = log
        self._frame_status: Callable[[float], Mapping[str, FrameStatus]] | None = getattr(
            sensor, "frame_status", None
        )
        self._reset_state()

    def _reset_state(self) -> None:
        self._last_t: float | None = None
        self._start_t: float | None = None
        self._lanes: dict[str, _Lane] = {}
        self._sensor_offset_s: float | None = None
        self._sensor_t: float | None = None
        self._excluded: frozenset[str] = frozenset()
        self._seen_before: set[tuple[Any, Any]] = set()
        self._seen_now: set[tuple[Any, Any]] = set()
        self.events: list[dict[str, Any]] = []

    def reset(self) -> None:
        self.sensor.reset()
        self._reset_state()

    @property
    def lane_status(self) -> dict[str, LaneHealth]:
        return {
            lane: LaneHealth(lane, st.reported, st.reported_since_s)
            for lane, st in self._lanes.items()
        } or {lane: LaneHealth(lane) for lane in self.lanes}

    @property
    def healthy_lanes(self) -> frozenset[str]:
        return frozenset(lane for lane, h in self.lane_status.items() if h.healthy)

    def _event(self, t_s: float, **fields: Any) -> None:
        key = (fields.get("lane"), fields.get("problem"))
        self._seen_now.add(key)
        if key in self._seen_before:  # the same problem as at the previous read: logged once
            return
        self.events.append({"t_s": t_s, **fields})
        self._log.write("fault", t_s, source="sensor", **fields)
        log.warning("sensor health at %.1f s: %s", t_s, fields)

    def read(self, t_s: float) -> CheckedMeasurements:
        if not math.isfinite(t_s):
            raise ValueError(f"expected a finite read time, got {t_s}")
        self._seen_before, self._seen_now = self._seen_now, set()
        if self._last_t is not None and t_s <= self._last_t:
            if t_s < self._last_t:
                self._event(
                    t_s,
                    problem="clock",
                    detail=f"read time went back from "
                    f"{self._last_t} s to {t_s} s: empty interval, counts kept pending",
                )
            # nothing is read: the sensor keeps its counts for the next forward read
            last = self._last_t
            return CheckedMeasurements(t_s=last, since_s=last, counts={}, excluded=self._excluded)
        since = t_s if self._last_t is None else self._last_t
        if self._start_t is None:
            self._start_t = t_s
            self._lanes = {lane: _Lane(t_s) for lane in self.lanes}
        self._last_t = t_s
        interval = t_s - since
        cfg = self.config

        active: dict[str, set[LaneFault]] = {lane: set() for lane in self.lanes}
        transient: set[str] = set()
        raw_counts: Mapping[str, object] = {}
        raw: object = None
        try:
            raw = self.sensor.read(t_s)
            raw_counts = getattr(raw, "counts", raw)
            if not isinstance(raw_counts, Mapping):
                raise TypeError(f"expected counts per lane, got {type(raw_counts).__name__}")
            self._check_sensor_clock(t_s, getattr(raw, "t_s", None))
        except Exception as exc:  # a failing sensor must not stop the control loop
            self._event(t_s, problem="missing", detail=f"{type(exc).__name__}: {exc}")
            for lane in self.lanes:
                active[lane].add(LaneFault.MISSING)
            raw_counts = {}
        if interval > cfg.max_interval_s:
            self._event(
                t_s,
                problem="gap",
                detail=f"read interval {interval:.3f} s > "
                f"{cfg.max_interval_s} s: this interval's data is excluded",
            )
            transient.update(self.lanes)
        unknown = set(raw_counts) - set(self.lanes)
        if unknown:
            self._event(t_s, problem="unknown_lanes", detail=f"ignored counts of {sorted(unknown)}")

        good: dict[str, int] = {}
        max_count = cfg.max_count(interval)
        for lane in self.lanes:
            value = raw_counts.get(lane, 0)
            count, why = check_count(value, max_count)
            if count is None:
                active[lane].add(LaneFault.BAD_COUNT)
                self._event(t_s, lane=lane, problem="bad_count", detail=why)
                count = 0
            elif isinstance(value, float):
                self._event(
                    t_s, lane=lane, problem="float_count", detail=f"took {value!r} as {count}"
                )
            good[lane] = count
            if LaneFault.BAD_COUNT not in active[lane]:
                self._update_history(lane, t_s, count, active[lane])
        self._check_no_activity(t_s, active)
        self._check_frames(t_s, active)

        excluded = set(transient)
        for lane in self.lanes:
            faulty = self._report(lane, t_s, active[lane])
            if faulty or active[lane] & {LaneFault.MISSING, LaneFault.BAD_COUNT}:
                excluded.add(lane)
        self._excluded = frozenset(excluded)
        counts = {lane: c for lane, c in good.items() if lane not in excluded}
        queue, gap, approach = sensor_view(raw, excluded)
        return CheckedMeasurements(
            t_s=t_s,
            since_s=since,
            counts=counts,
            queue_veh=queue,
            gap_s=gap,
            approach=approach,
            excluded=self._excluded,
        )

    def _check_sensor_clock(self, t_s: float, sensor_t: object) -> None:
        if not isinstance(sensor_t, (int, float)) or isinstance(sensor_t, bool):
            return
        s = float(sensor_t)
        if not math.isfinite(s):
            self._event(t_s, problem="clock", detail=f"sensor time stamp {s} is not finite")
            return
        offset = s - t_s
        if self._sensor_t is not None and s < self._sensor_t:
            self._event(
                t_s,
                problem="clock",
                detail=f"sensor clock went back from "
                f"{self._sensor_t} s to {s} s (ignored: intervals use the control clock)",
            )
        elif self._sensor_offset_s is not None and abs(offset - self._sensor_offset_s) > (
            self.config.clock_jump_s
        ):
            self._event(
                t_s,
                problem="clock",
                detail=f"sensor clock stepped by {offset - self._sensor_offset_s:+.1f} s (ignored)",
            )
        self._sensor_offset_s = offset
        self._sensor_t = s

    def _update_history(self, lane: str, t_s: float, count: int, active: set[LaneFault]) -> None:
        cfg = self.config
        st = self._lanes[lane]
        if count > 0:
            st.counts.append((t_s, count))
            st.rate.append((t_s, count))
            st.rate_sum += count
            st.last_count_s = t_s
        while st.counts and st.counts[0][0] <= t_s - cfg.no_activity_s:
            st.counts.popleft()
        while st.rate and st.rate[0][0] <= t_s - cfg.rate_window_s:
            st.rate_sum -= st.rate.popleft()[1]
        if count > 0 and count == st.previous:
            st.same_reads += 1
        else:
            st.same_since_s = t_s
            st.same_reads = 1 if count > 0 else 0
        st.previous = count
        if count > 0 and st.same_reads >= cfg.stuck_reads and t_s - st.same_since_s >= cfg.stuck_s:
            active.add(LaneFault.STUCK)
        if st.rate_sum > cfg.max_count(cfg.rate_window_s):
            active.add(LaneFault.ERRATIC)

    def _check_no_activity(self, t_s: float, active: dict[str, set[LaneFault]]) -> None:
        cfg = self.config
        for lane, st in self._lanes.items():
            quiet_since = st.last_count_s
            if t_s - quiet_since < cfg.no_activity_s:
                continue
            others = sum(
                c
                for other, ost in self._lanes.items()
                if other != lane
                for t, c in ost.counts
                if t > quiet_since
            )
            if others >= cfg.others_min_veh:
                active[lane].add(LaneFault.NO_ACTIVITY)

    def _check_frames(self, t_s: float, active: dict[str, set[LaneFault]]) -> None:
        if self._frame_status is None:
            return
        cfg = self.config
        try:
            status = self._frame_status(t_s)
        except Exception as exc:  # a camera that cannot say when it last saw a frame is stale
            self._event(t_s, problem="stale", detail=f"frame status failed: {exc}")
            status = {}
        started = self._start_t if self._start_t is not None else t_s
        for lane in self.lanes:
            fs = status.get(lane)
            last = None if fs is None else fs.last_frame_s
            if (last is None and t_s - started > cfg.stale_s) or (
                last is not None and t_s - last > cfg.stale_s
            ):
                active[lane].add(LaneFault.STALE)
            changed = None if fs is None or last is None else fs.last_change_s
            if changed is not None and t_s - changed > cfg.frozen_s:
                active[lane].add(LaneFault.FROZEN)

    def _report(self, lane: str, t_s: float, active: set[LaneFault]) -> bool:
        """Update the lane's reported faults (with recovery hysteresis); True when faulty."""
        st = self._lanes[lane]
        for fault in active:
            st.last_active[fault] = t_s
        reported = frozenset(
            f for f, last in st.last_active.items() if t_s - last <= self.config.recover_s
        )
        if reported != st.reported:
            st.reported = reported
            st.reported_since_s = t_s
            self._log.write("sensor", t_s, lane=lane, faults=sorted(reported), healthy=not reported)
            log.info("lane %s at %.1f s: %s", lane, t_s, sorted(reported) or "healthy")
        return bool(reported)
