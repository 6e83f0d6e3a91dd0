"""The two-sector counter's rules for tracks that go missing: ``relink``, ``extrapolate``,
``predict``.

A track the tracker loses near the sectors' border may still be a vehicle that crossed it:

- ``relink_id_switch`` (:meth:`~LostTrackRules._relink`, decided a frame later in
  :meth:`~LostTrackRules._resolve_pending`): a new id in sector 2 where an uncounted sector-1
  track just vanished is that vehicle under a new id, counted once for both;
- ``extrapolate`` (:meth:`~LostTrackRules._extrapolate`): a vanished sector-1 track whose
  constant-velocity prediction in pixels reached sector 2 is counted;
- ``predict`` (:meth:`~LostTrackRules._predict`): the same on the road plane, past the sectors'
  border (:class:`~signalsight.vision.count.road_border.RoadBorder`), with the checks that keep id
  switches, queues, second boxes of one vehicle and tracks taken over by a new id from counting
  (:meth:`~LostTrackRules._find_twins`, :meth:`~LostTrackRules._taken_over`).

The options themselves are described in :mod:`signalsight.vision.count.options`.
:class:`LostTrackRules` adds these rules to the counter's state
(:class:`~signalsight.vision.count.state.CounterState`);
:class:`~signalsight.vision.count.lane_counter.LaneCounter` calls them from its ``update``.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from signalsight.vision.count.crossing import Crossing
from signalsight.vision.count.state import CounterState, TrackState

__all__ = ["LostTrackRules"]


class LostTrackRules(CounterState):
    """The counter's state with the rules for tracks that go missing (see the module
    docstring)."""

    def _relink(
        self, fresh: list[tuple[int, np.ndarray, np.ndarray]], seen: set[int], t_s: float
    ) -> None:
        """New ids in the exit sector taking over uncounted sector-1 tracks that just vanished.

        Found switches wait in ``_pending`` for :meth:`_resolve_pending` in the next frame.
        """
        opts = self.options
        t_prev = self._t_prev
        lost = self._lost_candidates(seen, t_s)
        for tid, box, c in fresh:
            if t_prev is None or self._tracks[tid].first_seen_s < t_prev - 1e-9:
                continue  # only an id that appeared in this frame or the previous one
            if self._near_counted(tid, t_s, box, c, window_s=max(opts.grace_s, opts.dedupe_s)):
                continue  # more likely a new id of the vehicle just counted than a switch
            radius = opts.relink_radius * max(box[2] - box[0], box[3] - box[1], 1.0)
            best, best_d = None, math.inf
            for lost_id, tr in lost:
                predicted = tr.centre + tr.velocity_px_s * (t_s - tr.last_seen_s)
                d = min(float(np.hypot(*(c - predicted))), float(np.hypot(*(c - tr.centre))))
                if d <= radius and d < best_d:
                    best, best_d = (lost_id, tr), d
            if best is None:
                continue
            lost_id, tr = best
            lost.remove(best)
            # decided one frame later: a vanished track that reappears was only missed once
            self._pending.append((tid, lost_id, box, c, t_s))
            self._tracks[tid].ever_entry = True

    def _resolve_pending(self, seen: set[int], t_s: float) -> list[Crossing]:
        """Count the id switches found in the previous frame whose old track did not return."""
        out = []
        pending, self._pending = self._pending, []
        for new_id, lost_id, box, centre, t0 in pending:
            if lost_id in seen or self._remembered(lost_id, t_s) or self._remembered(new_id, t_s):
                continue
            got = self._count(new_id, t0, box, centre, "relink")
            if got is not None:
                out.append(got)
            old = self._tracks.get(lost_id)
            if old is not None:
                old.last_entry_s = None
            if self.options.count_memory_s > 0:
                self._counted[lost_id] = t0
        return out

    def _lost_candidates(
        self, seen: set[int], t_s: float, *, min_sightings: int = 3, within_s: float | None = None
    ) -> list[tuple[int, TrackState]]:
        """Uncounted tracks not seen now whose sector-1 sighting is within the grace time
        (by the previous frame), or within ``within_s`` of now."""
        t_prev = self._t_prev
        if t_prev is None:
            return []
        if within_s is None:
            within_s, t_prev = self.options.grace_s, t_prev
        else:
            t_prev = t_s
        reserved = {lost_id for _, lost_id, *_ in self._pending}
        return [
            (tid, tr)
            for tid, tr in self._tracks.items()
            if tid not in seen
            and tid not in reserved
            and tr.last_entry_s is not None
            and tr.sightings >= min_sightings
            and t_prev - tr.last_entry_s <= within_s + 1e-9
            and not self._remembered(tid, t_s)
        ]

    def _extrapolate(self, seen: set[int], t_s: float) -> list[Crossing]:
        """Vanished sector-1 tracks whose constant-velocity prediction has reached sector 2."""
        out = []
        for tid, tr in self._lost_candidates(seen, t_s):
            if tr.zone != "entry":
                continue  # last seen outside sector 1 (e.g. beside the lane): no prediction
            predicted = tr.centre + tr.velocity_px_s * (t_s - tr.last_seen_s)
            p = (float(predicted[0]), float(predicted[1]))
            if cv2.pointPolygonTest(self._exit, p, False) >= 0:
                box = np.array([*(predicted - 1.0), *(predicted + 1.0)])
                got = self._count(tid, t_s, box, predicted, "predicted", merged=False)
                if got is not None:
                    out.append(got)
                tr.last_entry_s = None
        return out

    def _find_twins(self, seen: set[int]) -> None:
        """Note, for each track seen in sector 1, the others seen there at the same place along
        the lane (closer than half the border's length, half a lane width or so): two boxes of
        one vehicle, as two cars' centres in one lane are a car length apart."""
        near = self._border.half
        inside = [
            (tid, self._border.ahead(tr.road))
            for tid in seen
            if (tr := self._tracks[tid]).zone == "entry" and self._border.in_lane(tr.road)
        ]
        for tid, a in inside:
            self._tracks[tid].twins = frozenset(
                other for other, b in inside if other != tid and abs(a - b) <= near
            )
        for tid in seen:
            if self._tracks[tid].zone != "entry":
                self._tracks[tid].twins = frozenset()

    def _predict(self, seen: set[int], t_s: float) -> list[Crossing]:
        """Vanished sector-1 tracks whose constant-velocity prediction passed the border."""
        out = []
        opts = self.options
        for tid, tr in self._lost_candidates(seen, t_s, min_sightings=2, within_s=opts.predict_s):
            if tr.zone != "entry":
                continue
            size = max(float(tr.box[2] - tr.box[0]), float(tr.box[3] - tr.box[1]), 1.0)
            if tr.step_px < opts.predict_min_step * size:
                continue  # slow for the frame rate: the tracker would have kept it
            if not tr.in_lane_step:
                continue  # its velocity comes from beside the lane (an id switch, a turn)
            if float(tr.road_velocity @ self._border.normal) < opts.predict_min_speed_m_s:
                continue  # (nearly) standing, or not heading for the border
            if not self._border.passes(
                tr.road, tr.road + tr.road_velocity * (t_s - tr.last_seen_s)
            ):
                continue
            if self._taken_over(tid, tr, seen):
                continue  # a new id in sector 1 on its way: that track counts itself
            if tr.twins & seen:
                continue  # a second box of a vehicle still tracked: that track counts it
            predicted = self._where_px(tr, t_s)
            box = tr.box + np.tile(predicted - tr.centre, 2)
            got = self._count(tid, t_s, box, predicted, "predicted", merged=False)
            if got is not None:
                out.append(got)
            tr.last_entry_s = None
        return out

    def _taken_over(self, tid: int, tr: TrackState, seen: set[int]) -> bool:
        """Whether a track that appeared since ``tr`` vanished is in sector 1 ahead of where
        ``tr`` was last seen, within the lane, or came that way and was counted: the same
        vehicle under a new id, which counts itself."""
        last = self._border.ahead(tr.road)
        for other in seen:
            o = self._tracks.get(other)
            if other == tid or o is None or not o.ever_entry:
                continue
            if o.zone != "entry" and other not in self._counted:
                continue
            if o.first_seen_s <= tr.last_seen_s + 1e-9:
                continue  # already there when ``tr`` was: another vehicle
            ahead = self._border.ahead(o.road)
            if ahead >= last and self._border.in_lane(o.road):
                return True
        return False
