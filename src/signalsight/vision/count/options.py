"""The two-sector counter's parameters (:class:`CounterOptions`) and its named presets.

The paper's counter (:class:`~signalsight.vision.count.lane_counter.LaneCounter`) has two
parameters,
the grace time (``grace_s``, 1 s) and the counted-id memory (``count_memory_s``, forever); the
robustness options below are each off in the paper's preset and measured separately
(``COUNTER_PRESETS``):

* ``relink_id_switch``: the tracker gives a vehicle a new id on the line. A new id that appears in
  sector 2 close to where an uncounted sector-1 track vanished within the grace time is counted
  once, for both ids — decided one frame later (the count carries the earlier frame's time), and
  dropped if the old track reappears (it was only missed once) or the new id sits where a vehicle
  was just counted (a new id of that vehicle).
* ``merged_boxes``: two vehicles in one box. The box's extent along the lane is compared with the
  running median extent of boxes at the same place along the lane; a box about twice as long
  counts as two.
* ``hysteresis_px``: a box flickering at the sector border. Centres closer than this to the other
  sector keep their previous sector (a Schmitt trigger), so jitter never makes a transition.
* ``dedupe``: one vehicle split into two tracks (fragmented boxes): a count within ``dedupe_s``
  of another whose track is (predicted) at the same place is dropped.
* ``extrapolate``: at low frame rates a fast vehicle is seen in sector 1, then not at all (its
  box in sector 2 is too far from the last one for the tracker, and it leaves the picture before
  a new track is confirmed). A sector-1 track of at least three sightings that goes missing while
  its constant-velocity prediction has reached sector 2 is counted then.
* ``predict``: counting on the predicted track, on the road plane. At 2 frames/s a car at
  60 km/h moves 8.3 m between frames, more than the part of sector 2 the camera sees (about
  5 m past the stop line, then the car leaves the picture), and the tracker loses it near the
  camera, where its box moves more than its own size: the paper's rule, ``extrapolate`` (a
  pixel prediction, slowed by perspective) and a longer sector 2 all miss it. With ``predict``
  a sector-1 track counts, once, when its centre passes the sectors' border (within the lane)
  between two sightings (reason ``jumped``: seen in sector 1, then past sector 2), or, lost,
  when its constant-velocity prediction in metres passes it within ``predict_s`` of its last
  sector-1 sighting (reason ``predicted``) — not where its last step came from beside the lane
  (an id switch), where it moved slower than ``predict_min_speed_m_s`` towards the border (a
  queue) or less than ``predict_min_step`` of its box size in its last step (slow for the frame
  rate: the tracker would have kept it, so at 5 frames/s ``predict`` changes little), where a
  track still seen was last seen beside it at the same place along the lane (two boxes of one
  vehicle), or where a track that appeared since has come along the lane in sector 1 ahead of it
  (the same vehicle under a new id, which counts itself). It needs the road plane
  (``LaneSectors.px_to_road``, set by
  :func:`~signalsight.vision.count.lane_sectors.sectors_for_lane` from the camera): on sectors
  drawn in pixels (``signalsight count --lane``) it does nothing, so ``robust`` counts a user's
  video as before unless a ``px_to_road`` homography is given in the lanes file. Where it works
  it replaces ``extrapolate`` (a pixel prediction that over-counts spurious short tracks at
  5 frames/s). In ``robust`` and the ``predict`` preset; the ``paper`` preset is the paper's
  rule. The sectors themselves are unchanged for every preset (30 m before the stop line, 8 m
  past it): sizing sector 2 from the speed limit and the frame interval (17 m at 2 frames/s)
  changed nothing, as the camera sees only about 5 m of it.

Grace time, precisely: a sector-1 sighting at ``t1`` still allows the count when the track is next
seen in sector 2 at ``t`` as long as the box was missing for at most ``grace_s``, i.e.
``t_prev - t1 <= grace_s`` where ``t_prev`` is the counter's previous update. With ``grace_s = 0``
only a direct frame-to-frame transition counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["COUNTER_PRESETS", "CounterOptions"]


@dataclass(frozen=True)
class CounterOptions:
    """The counter's parameters (see the module docstring).

    Attributes:
        grace_s: how long a sector-1 id is kept while its box is missing (paper: 1 s).
        count_memory_s: how long a counted id is remembered (paper: forever = ``inf``; 0 = never).
        relink_id_switch: count an id switch on the line once (robustness option).
        relink_radius: how far from a vanished track's predicted centre a new id may appear, in
            multiples of the new box's larger side.
        merged_boxes: count a box about twice as long as usual there as two vehicles.
        merge_ratio: extent ratio from which a box counts as two (rounded above).
        hysteresis_px: band at the sector border inside which centres keep their sector (0 = off).
        extrapolate: count a vanished sector-1 track whose predicted centre reached sector 2.
        dedupe_s: a count within this many seconds of another whose track is (predicted) at
            the same place is one vehicle split into two tracks, and is dropped (0 = off).
        dedupe_radius: "the same place": within this many multiples of the box's larger side.
        predict: count a sector-1 track whose centre, seen or predicted on the road plane,
            passes the sectors' border between frames (needs ``LaneSectors.px_to_road``).
        predict_s: how long after its last sector-1 sighting a lost track is extrapolated.
        predict_min_speed_m_s: slowest speed towards the border (road-plane units per second)
            at which a lost track is extrapolated.
        predict_min_step: shortest last step, in box sizes (the box's larger side), of a lost
            track that is extrapolated: one that moved less between frames was not lost for
            moving too far (at 5 frames/s the losses are occlusions and spurious boxes).
    """

    grace_s: float = 1.0
    count_memory_s: float = math.inf
    relink_id_switch: bool = False
    relink_radius: float = 1.0
    merged_boxes: bool = False
    merge_ratio: float = 1.6
    hysteresis_px: float = 0.0
    extrapolate: bool = False
    dedupe_s: float = 0.0
    dedupe_radius: float = 0.75
    predict: bool = False
    predict_s: float = 2.0
    predict_min_speed_m_s: float = 2.0
    predict_min_step: float = 0.3

    def __post_init__(self) -> None:
        for name in (
            "grace_s",
            "count_memory_s",
            "relink_radius",
            "hysteresis_px",
            "dedupe_s",
            "dedupe_radius",
            "predict_s",
            "predict_min_speed_m_s",
            "predict_min_step",
        ):
            value = getattr(self, name)
            if math.isnan(value) or value < 0:
                raise ValueError(f"{name} must be >= 0, got {value}")
        if not math.isfinite(self.grace_s):
            raise ValueError(f"grace_s must be finite, got {self.grace_s}")
        if not (math.isfinite(self.merge_ratio) and self.merge_ratio > 1.0):
            raise ValueError(f"merge_ratio must be > 1, got {self.merge_ratio}")


COUNTER_PRESETS: dict[str, CounterOptions] = {
    "paper": CounterOptions(),
    "no-memory": CounterOptions(count_memory_s=0.0),
    "no-grace": CounterOptions(grace_s=0.0),
    "relink": CounterOptions(relink_id_switch=True),
    "merged": CounterOptions(merged_boxes=True),
    "hysteresis": CounterOptions(hysteresis_px=4.0),
    "extrapolate": CounterOptions(extrapolate=True),
    "dedupe": CounterOptions(dedupe_s=1.0),
    "predict": CounterOptions(predict=True),
    "robust": CounterOptions(
        relink_id_switch=True,
        merged_boxes=True,
        hysteresis_px=4.0,
        extrapolate=True,
        dedupe_s=1.0,
        predict=True,
    ),
}
