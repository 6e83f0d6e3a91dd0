"""What a counter reports: one counted vehicle (:class:`Crossing`).

Both counters (:class:`~signalsight.vision.count.lane_counter.LaneCounter` and the LineZone baseline
:class:`~signalsight.vision.count.linezone.LineZoneCounter`) return their counts as crossings, so
that
the pipeline, the flow estimator and the scoring treat them alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Crossing"]


@dataclass(frozen=True)
class Crossing:
    """One counted vehicle.

    Attributes:
        lane: the lane's name.
        tracker_id: the track that was counted (for ``relink``, the new id).
        t_s: time of the frame in which the count happened.
        vehicles: vehicles this crossing stands for (2+ for a merged box, else 1).
        reason: ``transition`` (sector 1 -> 2), ``grace`` (after a gap in the track),
            ``relink`` (id switch on the line), ``predicted`` (vanished, predicted in sector 2,
            or with ``predict`` past the border) or ``jumped`` (seen in sector 1, then past
            sector 2).
        centre_px: the box centre that was counted.
    """

    lane: str
    tracker_id: int
    t_s: float
    vehicles: int = 1
    reason: str = "transition"
    centre_px: tuple[float, float] = (math.nan, math.nan)
