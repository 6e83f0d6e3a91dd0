"""Vehicle counting, in one import: the paper's two-sector counter, its options, the sectors.

The paper (Sec. III-C) splits the road before the junction into sector 1 (approaching) and
sector 2 (entering the junction) and counts a tracked vehicle when the centre of its box moves
from sector 1 to sector 2. This module gathers the public names of the modules that do it, so
that ``from signalsight.vision.count import ...`` reaches all of them:

- :mod:`signalsight.vision.count.sectors`: :class:`LaneSectors` (a lane's two polygons, its
  direction,
  its road-plane homography) and :func:`box_centres`;
- :mod:`signalsight.vision.count.polygons`: the checks and areas of sector polygons
  (:func:`polygon_area_px2`);
- :mod:`signalsight.vision.count.lane_sectors`: default sectors from a camera and lane geometry
  (:func:`sectors_for_lane`, :func:`lane_strip_px`, :func:`road_homography`);
- :mod:`signalsight.vision.count.lane_spec`: sectors from a user's text (:func:`parse_lane_spec`,
  :func:`lane_sectors_from_mapping`);
- :mod:`signalsight.vision.count.options`: :class:`CounterOptions` (grace time, memory and the
  robustness options, ``predict`` among them, each described there) and ``COUNTER_PRESETS``;
- :mod:`signalsight.vision.count.lane_counter`: :class:`LaneCounter`, the counter's per-frame rule,
  and :func:`create_counter`; it builds on :mod:`signalsight.vision.count.state` (what the
  counter remembers) and :mod:`signalsight.vision.count.lost_tracks` (``relink``, ``extrapolate``,
  ``predict``), with :mod:`signalsight.vision.count.road_border` for the road-plane geometry;
- :mod:`signalsight.vision.count.crossing`: :class:`Crossing`, one counted vehicle;
- :mod:`signalsight.vision.count.linezone`: :class:`LineZoneCounter`, supervision's ``LineZone`` on
  the
  sectors' border, the baseline.
"""

from __future__ import annotations

from signalsight.vision.count.crossing import Crossing
from signalsight.vision.count.flows import FlowEstimator
from signalsight.vision.count.lane_counter import LaneCounter, create_counter
from signalsight.vision.count.lane_sectors import lane_strip_px, road_homography, sectors_for_lane
from signalsight.vision.count.lane_spec import lane_sectors_from_mapping, parse_lane_spec
from signalsight.vision.count.linezone import LineZoneCounter
from signalsight.vision.count.options import COUNTER_PRESETS, CounterOptions
from signalsight.vision.count.polygons import clip_to_image, overlap_px2, polygon_area_px2
from signalsight.vision.count.sectors import DIRECTIONS, LaneSectors, box_centres

__all__ = [
    "COUNTER_PRESETS",
    "DIRECTIONS",
    "CounterOptions",
    "Crossing",
    "FlowEstimator",
    "LaneCounter",
    "LaneSectors",
    "LineZoneCounter",
    "box_centres",
    "clip_to_image",
    "create_counter",
    "lane_sectors_from_mapping",
    "lane_strip_px",
    "overlap_px2",
    "parse_lane_spec",
    "polygon_area_px2",
    "road_homography",
    "sectors_for_lane",
]
