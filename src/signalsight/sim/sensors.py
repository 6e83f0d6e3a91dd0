"""Sensors read from SUMO: the ground-truth stop-line counter.

The ground-truth sensor is the explicitly named truth sensor: it reads vehicle ids on each approach
lane from SUMO and counts a vehicle when it leaves the lane across the stop line. The counting rule
is a pure class (:class:`LaneExitCounter`) tested with step sequences.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import ModuleType

from signalsight.traffic.measurements import Measurements, PendingCounts

__all__ = ["GroundTruthSensor", "LaneExitCounter"]


class LaneExitCounter:
    """Counts vehicles leaving each lane: present at the previous step, absent now.

    On the ring a vehicle comes back to the same lane after a lap; it is then a new pass and is
    counted again, once per pass. A vehicle must be seen on the lane at least once to be counted, so
    nothing is counted at the first update.
    """

    def __init__(self, lanes: Iterable[str]) -> None:
        self.lanes = tuple(lanes)
        if not self.lanes:
            raise ValueError("expected at least one lane to count, got none")
        self.reset()

    def reset(self) -> None:
        self._present: dict[str, frozenset[str]] = {lane: frozenset() for lane in self.lanes}
        self.total: dict[str, int] = dict.fromkeys(self.lanes, 0)

    def update(self, on_lane: Mapping[str, Iterable[str]]) -> dict[str, int]:
        """Take the vehicle ids now on each lane; return how many left each lane since last call."""
        counts: dict[str, int] = {}
        for lane in self.lanes:
            now = frozenset(on_lane.get(lane, ()))
            left = len(self._present[lane] - now)
            counts[lane] = left
            self.total[lane] += left
            self._present[lane] = now
        return counts


class GroundTruthSensor:
    """Stop-line counts straight from SUMO (the truth sensor).

    ``observe()`` must be called after every simulation step so that no vehicle is missed;
    ``read(t_s)`` returns what was counted since the previous read.
    """

    name = "truth"

    def __init__(self, sumo: ModuleType, lanes: Iterable[str]) -> None:
        self._sumo = sumo
        self._counter = LaneExitCounter(lanes)
        self.reset()

    @property
    def lanes(self) -> tuple[str, ...]:
        return self._counter.lanes

    @property
    def totals(self) -> dict[str, int]:
        return dict(self._counter.total)

    def reset(self) -> None:
        self._counter.reset()
        self._pending = PendingCounts(self._counter.lanes)

    def observe(self) -> None:
        lane_ids = self._sumo.lane.getLastStepVehicleIDs
        counts = self._counter.update({lane: lane_ids(lane) for lane in self._counter.lanes})
        for lane, c in counts.items():
            self._pending.add(lane, c)

    def read(self, t_s: float) -> Measurements:
        return self._pending.take(t_s)
