"""Sensors read from SUMO: the ground-truth stop-line counter and what it sees of each lane.

The ground-truth sensor is the explicitly named truth sensor: it reads vehicle ids on each approach
lane from SUMO and counts a vehicle when it leaves the lane across the stop line (not when it
changes lane or ends its trip there). Where a controller needs them it also reports, per lane,
the vehicles in view (the same stretch a camera sees). The counting rule is a pure class
(:class:`LaneExitCounter`) tested with step sequences.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import ModuleType

from signalsight.traffic.measurements import (
    HALT_SPEED_M_S,
    STOP_ZONE_M,
    Approaching,
    LaneApproach,
    Measurements,
    PendingCounts,
)

__all__ = ["GroundTruthSensor", "LaneExitCounter", "LaneView", "edge_of"]


def edge_of(lane_id: str) -> str:
    """The edge id of a SUMO lane id.

    >>> edge_of("Lne_J_0"), edge_of(":J_3_1")
    ('Lne_J', ':J_3')
    """
    return lane_id.rsplit("_", 1)[0]


class LaneExitCounter:
    """Counts vehicles leaving each lane: present at the previous step, absent now.

    On the ring a vehicle comes back to the same lane after a lap; it is then a new pass and is
    counted again, once per pass. A vehicle must be seen on the lane at least once to be counted, so
    nothing is counted at the first update. ``crossed(lane, vehicle)`` may veto a departure that
    did not cross the stop line (a lane change, a trip ending on the lane).
    """

    def __init__(self, lanes: Iterable[str]) -> None:
        self.lanes = tuple(lanes)
        if not self.lanes:
            raise ValueError("expected at least one lane to count, got none")
        self.reset()

    def reset(self) -> None:
        self._present: dict[str, frozenset[str]] = {lane: frozenset() for lane in self.lanes}
        self.total: dict[str, int] = dict.fromkeys(self.lanes, 0)

    def update(
        self,
        on_lane: Mapping[str, Iterable[str]],
        crossed: Callable[[str, str], bool] | None = None,
    ) -> dict[str, int]:
        """Take the vehicle ids now on each lane; return how many left each lane since last call."""
        counts: dict[str, int] = {}
        for lane in self.lanes:
            now = frozenset(on_lane.get(lane, ()))
            gone = self._present[lane] - now
            left = len(gone) if crossed is None else sum(crossed(lane, v) for v in gone)
            counts[lane] = left
            self.total[lane] += left
            self._present[lane] = now
        return counts


@dataclass(frozen=True)
class LaneView:
    """The stretch of a lane a camera sees, in metres along the lane from its start.

    Attributes:
        lane_id: SUMO lane id.
        start_m: first position in view.
        end_m: last position in view.
    """

    lane_id: str
    start_m: float
    end_m: float


class GroundTruthSensor:
    """Stop-line counts straight from SUMO (the truth sensor).

    ``observe()`` must be called after every simulation step so that no vehicle is missed;
    ``read(t_s)`` returns what was counted since the previous read, with the queues of ``views``.

    Args:
        sumo: the libsumo module.
        lanes: the approach lanes to count.
        views: lanes whose vehicles in view to report (``Measurements.queue_veh``); on the
            counted (approach) lanes among them also what a camera sees of the approach
            (``Measurements.approach``: queue, approaching vehicles, occupancy, last crossing).
    """

    name = "truth"

    def __init__(
        self, sumo: ModuleType, lanes: Iterable[str], views: Sequence[LaneView] = ()
    ) -> None:
        self._sumo = sumo
        self._counter = LaneExitCounter(lanes)
        self._views = tuple(views)
        counted = set(self._counter.lanes)
        self._approach_views = tuple(v for v in self._views if v.lane_id in counted)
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
        self._steps = 0
        self._occupied = dict.fromkeys(self._counter.lanes, 0)
        self._last_crossing: dict[str, float] = {}
        self._lengths: dict[str, float] = {}

    def _crossed(self, lane: str, vehicle: str) -> bool:
        if vehicle in self._arrived:
            return False  # its trip ended on the lane
        try:
            now = self._sumo.vehicle.getLaneID(vehicle)
        except Exception:  # gone from the network between our reads
            return False
        return edge_of(now) != edge_of(lane)  # not a lane change on the same edge

    def observe(self) -> None:
        lane_ids = self._sumo.lane.getLastStepVehicleIDs
        self._arrived = frozenset(self._sumo.simulation.getArrivedIDList())
        counts = self._counter.update(
            {lane: lane_ids(lane) for lane in self._counter.lanes}, self._crossed
        )
        now_s: float | None = None
        for lane, c in counts.items():
            self._pending.add(lane, c)
            if c:
                now_s = self._sumo.simulation.getTime() if now_s is None else now_s
                self._last_crossing[lane] = now_s
        if self._approach_views:
            self._steps += 1
            pos = self._sumo.vehicle.getLanePosition
            for view in self._approach_views:
                near = self._length(view.lane_id) - STOP_ZONE_M
                if any(pos(v) >= near for v in lane_ids(view.lane_id)):
                    self._occupied[view.lane_id] += 1

    def _length(self, lane: str) -> float:
        length = self._lengths.get(lane)
        if length is None:
            length = self._lengths[lane] = float(self._sumo.lane.getLength(lane))
        return length

    def approach(self, t_s: float) -> dict[str, LaneApproach]:
        """What a camera sees of each counted lane in view now (the truth sensor's fields)."""
        veh = self._sumo.vehicle
        out: dict[str, LaneApproach] = {}
        steps = max(self._steps, 1)
        for view in self._approach_views:
            length = self._length(view.lane_id)
            halted, stopped, queue_m, moving = 0, 0, 0.0, []
            for v in self._sumo.lane.getLastStepVehicleIDs(view.lane_id):
                p = veh.getLanePosition(v)
                if not view.start_m <= p <= view.end_m:
                    continue
                d = max(length - p, 0.0)
                speed = veh.getSpeed(v)
                if veh.getAccumulatedWaitingTime(v) > 0:  # stopped within SUMO's 100 s memory
                    stopped += 1
                if speed < HALT_SPEED_M_S:
                    halted += 1
                    queue_m = max(queue_m, d + veh.getLength(v))
                else:
                    moving.append(Approaching(d, speed))
            last = self._last_crossing.get(view.lane_id)
            out[view.lane_id] = LaneApproach(
                halted_veh=halted,
                queue_m=queue_m,
                approaching=tuple(sorted(moving, key=lambda a: a.distance_m)),
                occupancy=min(self._occupied[view.lane_id] / steps, 1.0),
                since_crossing_s=float("inf") if last is None else max(t_s - last, 0.0),
                stopped_veh=stopped,
            )
            self._occupied[view.lane_id] = 0
        self._steps = 0
        return out

    def view(self) -> dict[str, int]:
        """Vehicles in view per lane now."""
        veh = self._sumo.vehicle
        return {
            view.lane_id: sum(
                view.start_m <= veh.getLanePosition(v) <= view.end_m
                for v in self._sumo.lane.getLastStepVehicleIDs(view.lane_id)
            )
            for view in self._views
        }

    def read(self, t_s: float) -> Measurements:
        if not self._views:
            return self._pending.take(t_s)
        return self._pending.take(t_s, queue_veh=self.view(), approach=self.approach(t_s))
