"""The LineZone baseline: supervision's ``LineZone`` on the border of a lane's two sectors.

:class:`LineZoneCounter` counts the same tracks as
:class:`~signalsight.vision.count.lane_counter.LaneCounter` with supervision's line counter on the
sectors' shared border (box centres as the anchor), in the lane's direction only, and returns
them as :class:`~signalsight.vision.count.crossing.Crossing` (reason ``linezone``), for side-by-side
comparison with the paper's two-sector rule.
"""

from __future__ import annotations

import numpy as np
import supervision as sv

from signalsight.vision.count.crossing import Crossing
from signalsight.vision.count.sectors import LaneSectors, box_centres

__all__ = ["LineZoneCounter"]


class LineZoneCounter:
    """supervision's ``LineZone`` on the sectors' border, box centres as the anchor.

    Counts the crossings in the lane's direction only; ``update(detections, t_s)`` returns them
    as :class:`Crossing` like :class:`~signalsight.vision.count.lane_counter.LaneCounter` so both
    can
    be scored the same way.
    """

    def __init__(self, sectors: LaneSectors, minimum_crossing_threshold: int = 1) -> None:
        self.sectors = sectors
        self.minimum_crossing_threshold = minimum_crossing_threshold
        self.start_px, self.end_px = sectors.border_px()
        self._direction_is_in = self._probe_direction()
        self.reset()

    @property
    def name(self) -> str:
        return self.sectors.name

    @property
    def total(self) -> int:
        return self._total

    def _zone(self) -> sv.LineZone:
        return sv.LineZone(
            start=sv.Point(*self.start_px),
            end=sv.Point(*self.end_px),
            triggering_anchors=(sv.Position.CENTER,),
            minimum_crossing_threshold=self.minimum_crossing_threshold,
        )

    def _probe_direction(self) -> bool:
        """Whether the lane's direction is LineZone's 'in' (asked of LineZone itself)."""
        zone = self._zone()
        a = np.array(self.start_px)
        b = np.array(self.end_px)
        mid = (a + b) / 2
        towards = np.mean(self.sectors.exit_px, axis=0) - np.mean(self.sectors.entry_px, axis=0)
        towards = towards / max(float(np.hypot(*towards)), 1e-9) * 5.0
        for c in (mid - towards, mid + towards):
            box = np.array([[c[0] - 1, c[1] - 1, c[0] + 1, c[1] + 1]])
            zone.trigger(sv.Detections(xyxy=box, tracker_id=np.array([0])))
        if zone.in_count == zone.out_count:
            raise ValueError(
                f"lane {self.sectors.name!r}: the sectors' border {self.start_px}-{self.end_px} "
                "is not crossed by the lane's direction; expected sectors on either side of it"
            )
        return zone.in_count > zone.out_count

    def reset(self) -> None:
        self._line = self._zone()
        self._total = 0
        self._t_prev: float | None = None

    def update(self, detections: sv.Detections, t_s: float) -> list[Crossing]:
        if len(detections) and detections.tracker_id is None:
            raise ValueError("expected tracked detections (tracker_id set), got none")
        if len(detections) == 0:
            self._line.trigger(sv.Detections.empty())
            return []
        crossed_in, crossed_out = self._line.trigger(detections)
        hits = crossed_in if self._direction_is_in else crossed_out
        centres = box_centres(detections)
        out = []
        for i in np.flatnonzero(hits):
            out.append(
                Crossing(
                    self.name,
                    int(detections.tracker_id[i]),  # type: ignore[index]
                    float(t_s),
                    1,
                    "linezone",
                    (float(centres[i, 0]), float(centres[i, 1])),
                )
            )
        self._total += len(out)
        return out
