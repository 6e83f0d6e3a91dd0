"""Crossings to flows: vehicles counted per lane over any time window, the paper's eq. (4).

:class:`FlowEstimator` keeps the counter's crossings (time-stamped) and answers, for any window
``(start_s, end_s]``, the counts and the flows in vehicles/s per lane, as
:class:`~signalsight.traffic.flow.WindowFlow` (the same type the truth sensor's windows give).
The paper's window for a road, from the start of its amber to the end of its next green, is one
caller; fixed intervals (``signalsight count --interval``) another.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable

from signalsight.traffic.flow import WindowFlow
from signalsight.traffic.measurements import Measurements
from signalsight.vision.count.crossing import Crossing

__all__ = ["FlowEstimator"]


class FlowEstimator:
    """Counts and flows per lane over arbitrary windows, from :class:`Crossing` events.

    Args:
        lanes: the lanes reported (a lane with no crossing reports 0).
        horizon_s: crossings older than this (relative to the newest) are dropped; ``None``
            keeps everything.

    A crossing at time ``t`` belongs to the window ``(start_s, end_s]`` when
    ``start_s < t <= end_s``, like :class:`~signalsight.traffic.measurements.Measurements`;
    it weighs ``crossing.vehicles`` (2 for a merged box counted as two).
    """

    def __init__(self, lanes: Iterable[str], *, horizon_s: float | None = None) -> None:
        self.lanes = tuple(lanes)
        if not self.lanes:
            raise ValueError("a flow estimator needs at least one lane, got none")
        if len(set(self.lanes)) != len(self.lanes):
            raise ValueError(f"expected distinct lane names, got {self.lanes}")
        if horizon_s is not None and not (math.isfinite(horizon_s) and horizon_s > 0):
            raise ValueError(f"horizon_s must be > 0 s or None, got {horizon_s}")
        self.horizon_s = horizon_s
        self.reset()

    def reset(self) -> None:
        self._times: dict[str, list[float]] = {lane: [] for lane in self.lanes}
        self._cumulative: dict[str, list[int]] = {lane: [] for lane in self.lanes}
        self._dropped: dict[str, int] = dict.fromkeys(self.lanes, 0)

    def add(self, crossings: Iterable[Crossing]) -> None:
        """Record crossings (in any order within a lane; unknown lanes raise ``ValueError``)."""
        newest = -math.inf
        for c in crossings:
            if c.lane not in self._times:
                raise ValueError(f"unknown lane {c.lane!r}: expected one of {self.lanes}")
            if not math.isfinite(c.t_s):
                raise ValueError(f"expected a finite crossing time, got {c.t_s}")
            times, cum = self._times[c.lane], self._cumulative[c.lane]
            k = bisect.bisect_right(times, c.t_s)
            times.insert(k, c.t_s)
            base = cum[k - 1] if k > 0 else self._dropped[c.lane]
            cum.insert(k, base + c.vehicles)
            for j in range(k + 1, len(cum)):
                cum[j] += c.vehicles
            newest = max(newest, c.t_s)
        if self.horizon_s is not None and math.isfinite(newest):
            self._prune(newest - self.horizon_s)

    def _prune(self, before_s: float) -> None:
        for lane in self.lanes:
            times, cum = self._times[lane], self._cumulative[lane]
            k = bisect.bisect_right(times, before_s)
            if k:
                self._dropped[lane] = cum[k - 1]
                del times[:k], cum[:k]

    def _total_at(self, lane: str, t_s: float) -> int:
        times, cum = self._times[lane], self._cumulative[lane]
        k = bisect.bisect_right(times, t_s)
        return cum[k - 1] if k > 0 else self._dropped[lane]

    def counts(self, start_s: float, end_s: float) -> dict[str, int]:
        """Vehicles per lane with ``start_s < t <= end_s``.

        Raises:
            ValueError: ``end_s < start_s`` or non-finite bounds.
        """
        if not (math.isfinite(start_s) and math.isfinite(end_s)) or end_s < start_s:
            raise ValueError(f"expected a window start <= end, got ({start_s}, {end_s}]")
        return {
            lane: self._total_at(lane, end_s) - self._total_at(lane, start_s) for lane in self.lanes
        }

    def window(self, start_s: float, end_s: float) -> WindowFlow:
        """The window's counts as a :class:`WindowFlow` (its ``flows_veh_s()``: eq. 4)."""
        if not end_s > start_s:
            raise ValueError(f"a flow window must last > 0 s, got ({start_s}, {end_s}]")
        return WindowFlow(start_s, end_s, self.counts(start_s, end_s))

    def flows_veh_s(self, start_s: float, end_s: float) -> dict[str, float]:
        """Vehicles/s per lane over ``(start_s, end_s]``."""
        return self.window(start_s, end_s).flows_veh_s()

    def intervals(self, start_s: float, end_s: float, interval_s: float) -> list[WindowFlow]:
        """Back-to-back windows of ``interval_s`` from ``start_s``; the last one may be shorter.

        >>> fe = FlowEstimator(["a"])
        >>> fe.add([Crossing("a", 1, 0.5), Crossing("a", 2, 1.5)])
        >>> [w.counts["a"] for w in fe.intervals(0.0, 2.5, 1.0)]
        [1, 1, 0]
        """
        if not (math.isfinite(interval_s) and interval_s > 0):
            raise ValueError(f"interval_s must be > 0 s, got {interval_s}")
        if not end_s > start_s:
            raise ValueError(f"expected start < end, got {start_s} and {end_s}")
        out = []
        n = math.ceil((end_s - start_s) / interval_s - 1e-9)
        for k in range(n):
            a = start_s + k * interval_s
            out.append(self.window(a, min(end_s, a + interval_s)))
        return out

    def measurements(self, since_s: float, t_s: float) -> Measurements:
        """The counts of ``(since_s, t_s]`` as the ``Sensor`` contract's :class:`Measurements`."""
        return Measurements(t_s, since_s, self.counts(since_s, t_s))

    def total(self, lane: str) -> int:
        """Every vehicle recorded on ``lane`` (including pruned ones)."""
        cum = self._cumulative[lane]
        return cum[-1] if cum else self._dropped[lane]
