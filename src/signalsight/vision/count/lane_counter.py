"""The paper's two-sector counter for one lane (:class:`LaneCounter`) and its factory.

The paper (Sec. III-C, Fig. "Vehicle Counting Method") represents each tracked vehicle by the
centre of its bounding box:

1. the lane's counter increases by one when a centre moves from sector 1 to sector 2;
2. the id that increased the counter is remembered, so the same car is never counted again;
3. an id seen in sector 1 is kept for one second, in case its box vanishes for a moment and
   reappears in sector 2.

:meth:`LaneCounter.update` does exactly this per frame, with the grace time and the counted-id
memory as parameters, plus the robustness options of
:class:`~signalsight.vision.count.options.CounterOptions` (hysteresis at the border here, the
rest in :mod:`signalsight.vision.count.state` and :mod:`signalsight.vision.count.lost_tracks`).
:func:`create_counter` makes one from a named preset.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.count.crossing import Crossing
from signalsight.vision.count.lost_tracks import LostTrackRules
from signalsight.vision.count.options import COUNTER_PRESETS
from signalsight.vision.count.sectors import LaneSectors, box_centres
from signalsight.vision.count.state import TrackState

__all__ = ["LaneCounter", "create_counter"]


class LaneCounter(LostTrackRules):
    """The paper's two-sector counter for one lane (``update(detections, t_s)``, ``reset()``).

    Args:
        sectors: the lane's two sectors and direction.
        options: grace time, memory and robustness options (default: the paper's counter).

    ``update`` takes tracked detections (``tracker_id`` set; ids < 0, unconfirmed tracks, are
    ignored) and the frame's time, and returns the crossings counted in that frame.
    """

    def _zone(self, centre: np.ndarray, previous: str | None) -> str | None:
        """The sector ``centre`` is in (``entry``, ``exit`` or ``None``); within
        ``hysteresis_px`` of the other sector, the ``previous`` one."""
        p = (float(centre[0]), float(centre[1]))
        d_entry = cv2.pointPolygonTest(self._entry, p, True)  # > 0 inside
        d_exit = cv2.pointPolygonTest(self._exit, p, True)
        zone = "entry" if d_entry >= 0 else "exit" if d_exit >= 0 else None
        band = self.options.hysteresis_px
        if band > 0 and zone is not None:
            other = d_exit if zone == "entry" else d_entry
            if -other < band:  # within ``band`` of the other sector: keep the previous state
                return previous if previous is not None else zone
        return zone

    def update(self, detections: sv.Detections, t_s: float) -> list[Crossing]:
        """Count the vehicles whose centre reached the exit sector in this frame."""
        if not math.isfinite(t_s):
            raise ValueError(f"expected a finite frame time, got {t_s}")
        if self._t_prev is not None and t_s <= self._t_prev:
            raise ValueError(
                f"expected frame times to increase, got {t_s} s after {self._t_prev} s"
            )
        if len(detections) and detections.tracker_id is None:
            raise ValueError(
                "expected tracked detections (tracker_id set by a tracker), got detections "
                "without tracker_id"
            )
        opts = self.options
        t_prev = self._t_prev
        ids = (
            np.asarray(detections.tracker_id, dtype=int)
            if len(detections)
            else np.zeros(0, dtype=int)
        )
        boxes = np.asarray(detections.xyxy, dtype=np.float64).reshape(-1, 4)
        centres = box_centres(detections) if len(detections) else np.zeros((0, 2))
        roads = self.sectors.to_road(centres) if self._predicting else centres
        crossings: list[Crossing] = []
        seen: set[int] = set()
        fresh_exit: list[tuple[int, np.ndarray, np.ndarray]] = []

        for tid, box, c, road in zip(ids.tolist(), boxes, centres, roads, strict=True):
            if tid < 0 or tid in seen:
                continue
            seen.add(tid)
            tr = self._tracks.get(tid)
            previous = None
            if tr is None:
                tr = self._tracks[tid] = TrackState(
                    first_seen_s=t_s, last_seen_s=t_s, centre=c, box=box, road=road
                )
            else:
                previous = (tr.road, tr.zone)
                dt = t_s - tr.last_seen_s
                if dt > 0:
                    tr.velocity_px_s = (c - tr.centre) / dt
                    tr.road_velocity = (road - tr.road) / dt
                    tr.in_lane_step = self._border.in_lane(tr.road) and self._border.in_lane(road)
                    tr.step_px = float(np.hypot(*(c - tr.centre)))
                tr.sightings += 1
            zone = self._zone(c, tr.zone)
            if zone is not None:
                self._extent.add(box, c)
            if zone == "entry":
                tr.last_entry_s = t_s
                tr.ever_entry = True
            elif zone == "exit":
                eligible = (
                    tr.last_entry_s is not None
                    and t_prev is not None
                    and t_prev - tr.last_entry_s <= opts.grace_s + 1e-9
                )
                if eligible and not self._remembered(tid, t_s):
                    missed = (
                        t_prev is not None
                        and tr.last_entry_s is not None
                        and (tr.last_entry_s < t_prev - 1e-9)
                    )
                    tr.centre, tr.last_seen_s = c, t_s
                    got = self._count(tid, t_s, box, c, "grace" if missed else "transition")
                    if got is not None:
                        crossings.append(got)
                    tr.last_entry_s = None
                elif not tr.ever_entry and opts.relink_id_switch:
                    fresh_exit.append((tid, box, c))
            elif (
                self._predicting
                and previous is not None
                and previous[1] == "entry"
                and tr.last_entry_s is not None
                and t_prev is not None
                and t_prev - tr.last_entry_s <= opts.grace_s + 1e-9
                and not self._remembered(tid, t_s)
                and self._border.passes(previous[0], road)
            ):
                # seen in sector 1, now past sector 2 without a sighting in it: it jumped over
                got = self._count(tid, t_s, box, c, "jumped")
                if got is not None:
                    crossings.append(got)
                tr.last_entry_s = None
            tr.zone = zone
            tr.centre = c
            tr.box = box
            tr.road = road
            tr.last_seen_s = t_s

        if self._predicting:
            self._find_twins(seen)
        if self._pending:
            crossings.extend(self._resolve_pending(seen, t_s))
        if fresh_exit:
            self._relink(fresh_exit, seen, t_s)
        if opts.extrapolate and not self._predicting:  # ``predict`` does it on the road plane
            crossings.extend(self._extrapolate(seen, t_s))
        if self._predicting:
            crossings.extend(self._predict(seen, t_s))
        self._forget(t_s)
        self._t_prev = t_s
        return crossings


def create_counter(sectors: LaneSectors, preset: str = "paper", **overrides: Any) -> LaneCounter:
    """A :class:`LaneCounter` from a named preset (``COUNTER_PRESETS``) with optional overrides.

    Raises:
        ValueError: an unknown preset.
    """
    if preset not in COUNTER_PRESETS:
        raise ValueError(
            f"unknown counter preset {preset!r}: expected one of {', '.join(COUNTER_PRESETS)}"
        )
    base = COUNTER_PRESETS[preset]
    if overrides:
        base = replace(base, **overrides)
    return LaneCounter(sectors, base)
