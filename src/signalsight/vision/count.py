"""The paper's two-sector vehicle counter, its robust variants, and a LineZone baseline.

The paper (Sec. III-C, Fig. "Vehicle Counting Method") splits the road before the junction into
sector 1 (approaching) and sector 2 (entering the junction) and represents each tracked vehicle by
the centre of its bounding box:

1. the lane's counter increases by one when a centre moves from sector 1 to sector 2;
2. the id that increased the counter is remembered, so the same car is never counted again;
3. an id seen in sector 1 is kept for one second, in case its box vanishes for a moment and
   reappears in sector 2.

:class:`LaneCounter` does exactly this with the grace time (``grace_s``, 1 s) and the counted-id
memory (``count_memory_s``, forever) as parameters, and adds robustness options, each off
in the paper's preset and measured separately (``COUNTER_PRESETS``):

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
* ``predict`` (issue 15): counting on the predicted track, on the road plane. At 2 frames/s a car
  at 60 km/h moves 8.3 m between frames, more than the part of sector 2 the camera sees (about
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
  (``LaneSectors.px_to_road``, set by :func:`sectors_for_lane` from the camera): on sectors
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

:class:`LineZoneCounter` counts the same tracks with supervision's ``LineZone`` on the sectors'
shared border (box centres as the anchor), for side-by-side comparison.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.camera import Camera, LaneGeometry, lane_point_from_end, project_points

__all__ = [
    "COUNTER_PRESETS",
    "CounterOptions",
    "Crossing",
    "LaneCounter",
    "LaneSectors",
    "LineZoneCounter",
    "box_centres",
    "create_counter",
    "lane_sectors_from_mapping",
    "lane_strip_px",
    "parse_lane_spec",
    "polygon_area_px2",
    "road_homography",
    "sectors_for_lane",
]

DIRECTIONS = ("forward", "reverse")


def polygon_area_px2(points: Sequence[Sequence[float]]) -> float:
    """Unsigned area of a simple polygon by the shoelace formula, in square pixels.

    >>> polygon_area_px2([(0, 0), (4, 0), (4, 3)])
    6.0
    """
    p = np.asarray(points, dtype=np.float64)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2.0)


def _check_polygon(name: str, points: Sequence[Sequence[float]]) -> tuple[tuple[float, float], ...]:
    try:
        pts = tuple((float(x), float(y)) for x, y in points)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name}: expected a polygon of (x, y) pixel pairs, got {points!r}"
        ) from None
    if len(set(pts)) < 3:
        raise ValueError(f"{name}: expected a polygon of at least 3 distinct points, got {pts}")
    if not all(math.isfinite(c) for p in pts for c in p):
        raise ValueError(f"{name}: expected finite pixel coordinates, got {pts}")
    if _self_intersects(pts):
        raise ValueError(f"{name}: expected a simple polygon, got one whose edges cross: {pts}")
    area = polygon_area_px2(pts)
    if area < 1.0:
        raise ValueError(
            f"{name}: expected a polygon with an area of at least 1 px^2, got {area:.3g} px^2 "
            f"(points {pts}: collinear or degenerate)"
        )
    return pts


def _segments_cross(a, b, c, d) -> bool:
    def orient(p, q, r) -> float:
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    d1, d2 = orient(c, d, a), orient(c, d, b)
    d3, d4 = orient(a, b, c), orient(a, b, d)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def _self_intersects(pts: Sequence[tuple[float, float]]) -> bool:
    n = len(pts)
    edges = [(pts[i], pts[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if _segments_cross(*edges[i], *edges[j]):
                return True
    return False


def _overlap_px2(a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]]) -> float:
    """Area (px^2) the two polygons share beyond a common border, by rasterising at >= 1 px."""
    pts = np.array([*a, *b])
    lo = np.floor(pts.min(axis=0)) - 2
    size = np.ceil(pts.max(axis=0) - lo) + 3
    scale = min(1.0, 2000.0 / float(max(size)))  # keep the masks small for huge coordinates
    shape = (int(size[1] * scale) + 1, int(size[0] * scale) + 1)

    def mask(poly: Sequence[tuple[float, float]]) -> np.ndarray:
        m = np.zeros(shape, np.uint8)
        cv2.fillPoly(m, [np.round((np.array(poly) - lo) * scale).astype(np.int32)], 1)
        # erosion removes the one-pixel seam two sectors share along their border
        return cv2.erode(m, np.ones((3, 3), np.uint8))

    return float(np.count_nonzero(mask(a) & mask(b))) / (scale * scale)


@dataclass(frozen=True)
class LaneSectors:
    """One lane for the counter: two sector polygons in image pixels and the counted direction.

    Attributes:
        name: the lane's label (the count's key).
        sector1_px: polygon ``((x, y), ...)`` of sector 1 (before the junction), in pixels.
        sector2_px: polygon of sector 2 (entering the junction).
        direction: ``forward`` counts sector 1 -> sector 2 (the paper), ``reverse`` counts
            sector 2 -> sector 1 (a lane seen the other way round).
        px_to_road: optional homography (3 x 3, row-major) from image pixels to metres on the
            road plane at box-centre height (any metric frame); where known (the sectors of
            :func:`sectors_for_lane`) the ``predict`` option extrapolates tracks in metres,
            else in pixels (where perspective makes a vehicle approaching the camera speed up).

    Raises:
        ValueError: a degenerate polygon (< 3 distinct points, zero area, crossing edges,
            non-finite), sectors that overlap (sharing a border is fine), an unknown direction.
    """

    name: str
    sector1_px: tuple[tuple[float, float], ...]
    sector2_px: tuple[tuple[float, float], ...]
    direction: str = "forward"
    px_to_road: tuple[tuple[float, float, float], ...] | None = None

    def __post_init__(self) -> None:
        s1 = _check_polygon(f"lane {self.name!r} sector 1", self.sector1_px)
        s2 = _check_polygon(f"lane {self.name!r} sector 2", self.sector2_px)
        object.__setattr__(self, "sector1_px", s1)
        object.__setattr__(self, "sector2_px", s2)
        if self.px_to_road is not None:
            try:
                h = np.asarray(self.px_to_road, dtype=np.float64)
            except (TypeError, ValueError):
                h = np.zeros(0)
            if h.shape != (3, 3) or not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-15:
                raise ValueError(
                    f"lane {self.name!r}: px_to_road must be an invertible 3 x 3 homography, "
                    f"got {self.px_to_road!r}"
                )
            object.__setattr__(self, "px_to_road", tuple(tuple(float(v) for v in row) for row in h))
        if self.direction not in DIRECTIONS:
            raise ValueError(
                f"lane {self.name!r}: direction must be one of {DIRECTIONS}, got {self.direction!r}"
            )
        overlap = _overlap_px2(s1, s2)
        if overlap > 0:
            raise ValueError(
                f"lane {self.name!r}: expected sectors that do not overlap (a shared border is "
                f"fine), got {overlap:.0f} px^2 in both"
            )

    @property
    def entry_px(self) -> tuple[tuple[float, float], ...]:
        """The sector a counted vehicle comes from."""
        return self.sector1_px if self.direction == "forward" else self.sector2_px

    @property
    def exit_px(self) -> tuple[tuple[float, float], ...]:
        return self.sector2_px if self.direction == "forward" else self.sector1_px

    def border_px(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """The line between the sectors: the shared edge, else a cut halfway between them.

        Used for the LineZone baseline and for drawing; ``(start, end)`` in pixels.
        """
        s1, s2 = np.array(self.sector1_px), np.array(self.sector2_px)
        c2 = cv2.convexHull(s2.astype(np.float32))
        c1 = cv2.convexHull(s1.astype(np.float32))
        shared = [
            p for p in s1 if abs(cv2.pointPolygonTest(c2, (float(p[0]), float(p[1])), True)) < 1.5
        ]
        if len(shared) >= 2:
            pts = np.array(shared)
        else:
            # no shared edge: the points of each polygon nearest the other, averaged pairwise
            near1 = sorted(
                s1, key=lambda p: -cv2.pointPolygonTest(c2, (float(p[0]), float(p[1])), True)
            )
            near2 = sorted(
                s2, key=lambda p: -cv2.pointPolygonTest(c1, (float(p[0]), float(p[1])), True)
            )
            pts = (np.array(near1[:2]) + np.array(near2[:2])) / 2.0
        axis = s2.mean(axis=0) - s1.mean(axis=0)
        across = np.array([-axis[1], axis[0]]) / max(float(np.hypot(*axis)), 1e-9)
        proj = pts @ across
        a, b = pts[int(np.argmin(proj))], pts[int(np.argmax(proj))]
        return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))

    def to_road(self, points_px: np.ndarray) -> np.ndarray:
        """Points ``(N, 2)`` from pixels to the road plane (metres) where ``px_to_road`` is
        set, else unchanged."""
        pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
        if self.px_to_road is None:
            return pts
        q = np.column_stack([pts, np.ones(len(pts))]) @ np.asarray(self.px_to_road).T
        return q[:, :2] / q[:, 2:3]

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "name": self.name,
            "sector1": [list(p) for p in self.sector1_px],
            "sector2": [list(p) for p in self.sector2_px],
            "direction": self.direction,
        }
        if self.px_to_road is not None:
            d["px_to_road"] = [list(r) for r in self.px_to_road]
        return d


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


def box_centres(detections: sv.Detections) -> np.ndarray:
    """Centres ``(N, 2)`` of the boxes, in pixels."""
    xyxy = np.asarray(detections.xyxy, dtype=np.float64).reshape(-1, 4)
    return np.stack([(xyxy[:, 0] + xyxy[:, 2]) / 2.0, (xyxy[:, 1] + xyxy[:, 3]) / 2.0], axis=1)


@dataclass
class _Track:
    first_seen_s: float
    last_seen_s: float
    centre: np.ndarray
    velocity_px_s: np.ndarray = field(default_factory=lambda: np.zeros(2))
    zone: str | None = None  # "entry", "exit" or None (outside both)
    last_entry_s: float | None = None
    ever_entry: bool = False
    sightings: int = 1
    box: np.ndarray = field(default_factory=lambda: np.zeros(4))
    road: np.ndarray = field(default_factory=lambda: np.zeros(2))  # centre on the road plane
    road_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    in_lane_step: bool = False  # the last step (road_velocity) ran along the lane
    step_px: float = 0.0  # length of the last step in pixels
    twins: frozenset[int] = frozenset()  # tracks seen with it last, at the same place


class _ExtentModel:
    """Running median of box extents along the lane, in bins along the lane's image axis."""

    def __init__(self, sectors: LaneSectors, n_bins: int = 12, per_bin: int = 64) -> None:
        pts = np.array([*sectors.sector1_px, *sectors.sector2_px])
        axis = np.mean(sectors.exit_px, axis=0) - np.mean(sectors.entry_px, axis=0)
        self.axis = axis / max(float(np.hypot(*axis)), 1e-9)
        proj = pts @ self.axis
        self.lo, self.hi = float(proj.min()), float(proj.max())
        self.n_bins = n_bins
        self.per_bin = per_bin
        self.samples: list[list[float]] = [[] for _ in range(n_bins)]

    def _bin(self, centre: np.ndarray) -> int:
        f = (float(centre @ self.axis) - self.lo) / max(self.hi - self.lo, 1e-9)
        return int(np.clip(f * self.n_bins, 0, self.n_bins - 1))

    def extent(self, box: np.ndarray) -> float:
        w, h = box[2] - box[0], box[3] - box[1]
        return float(abs(w * self.axis[0]) + abs(h * self.axis[1]))

    def add(self, box: np.ndarray, centre: np.ndarray) -> None:
        s = self.samples[self._bin(centre)]
        s.append(self.extent(box))
        if len(s) > self.per_bin:
            del s[0]

    def vehicles(self, box: np.ndarray, centre: np.ndarray, merge_ratio: float) -> int:
        s = self.samples[self._bin(centre)]
        if len(s) < 8:
            return 1  # too few boxes seen here yet to know what one vehicle looks like
        ratio = self.extent(box) / max(float(np.median(s)), 1e-9)
        if ratio < merge_ratio:
            return 1
        return int(min(3, max(2, round(ratio))))


class LaneCounter:
    """The paper's two-sector counter for one lane (``update(detections, t_s)``, ``reset()``).

    Args:
        sectors: the lane's two sectors and direction.
        options: grace time, memory and robustness options (default: the paper's counter).

    ``update`` takes tracked detections (``tracker_id`` set; ids < 0, unconfirmed tracks, are
    ignored) and the frame's time, and returns the crossings counted in that frame.
    """

    def __init__(self, sectors: LaneSectors, options: CounterOptions | None = None) -> None:
        self.sectors = sectors
        self.options = options or CounterOptions()
        self._entry = np.array(sectors.entry_px, dtype=np.float32)
        self._exit = np.array(sectors.exit_px, dtype=np.float32)
        # ``predict`` needs the road plane: user-drawn sectors without it count as before
        self._predicting = self.options.predict and sectors.px_to_road is not None
        # the border on the road plane (in pixels without ``px_to_road``), for ``predict``
        a, b = sectors.to_road(np.array(sectors.border_px()))
        self._border_mid = (a + b) / 2.0
        along = b - a
        self._border_half = max(float(np.hypot(*along)) / 2.0, 1e-9)
        self._border_t = along / (2.0 * self._border_half)
        normal = np.array([-self._border_t[1], self._border_t[0]])
        towards = sectors.to_road(self._exit).mean(axis=0) - sectors.to_road(self._entry).mean(
            axis=0
        )
        self._border_n = normal if float(normal @ towards) >= 0 else -normal
        if self._predicting:
            self._road_to_px = np.linalg.inv(np.asarray(sectors.px_to_road))
            mid = self._road_to_px @ np.array([*self._border_mid, 1.0])
            self._front_sign = 1.0 if mid[2] > 0 else -1.0  # the sign of points in view
        self.reset()

    @property
    def name(self) -> str:
        return self.sectors.name

    @property
    def total(self) -> int:
        """Vehicles counted since the last reset."""
        return self._total

    def reset(self) -> None:
        self._tracks: dict[int, _Track] = {}
        self._counted: dict[int, float] = {}  # id -> time counted (the counted-id memory)
        self._t_prev: float | None = None
        self._total = 0
        self._extent = _ExtentModel(self.sectors)
        self._recent: list[tuple[float, int]] = []  # (time counted, id), for ``dedupe``
        # id switches waiting one frame: (new id, vanished id, box, centre, time)
        self._pending: list[tuple[int, int, np.ndarray, np.ndarray, float]] = []

    # --- geometry ---------------------------------------------------------------------------

    def _zone(self, centre: np.ndarray, previous: str | None) -> str | None:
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

    # --- the counter ------------------------------------------------------------------------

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
                tr = self._tracks[tid] = _Track(
                    first_seen_s=t_s, last_seen_s=t_s, centre=c, box=box, road=road
                )
            else:
                previous = (tr.road, tr.zone)
                dt = t_s - tr.last_seen_s
                if dt > 0:
                    tr.velocity_px_s = (c - tr.centre) / dt
                    tr.road_velocity = (road - tr.road) / dt
                    tr.in_lane_step = self._in_lane(tr.road) and self._in_lane(road)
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
                and self._passes_border(previous[0], road)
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

    def _remembered(self, tid: int, t_s: float) -> bool:
        t_counted = self._counted.get(tid)
        return t_counted is not None and t_s - t_counted <= self.options.count_memory_s

    def _count(
        self,
        tid: int,
        t_s: float,
        box: np.ndarray,
        centre: np.ndarray,
        reason: str,
        *,
        merged: bool = True,
    ) -> Crossing | None:
        """Count ``tid`` now; ``None`` where ``dedupe`` finds it is a vehicle just counted."""
        if self.options.count_memory_s > 0:
            self._counted[tid] = t_s
        if self.options.dedupe_s > 0 and self._is_duplicate(tid, t_s, box, centre):
            return None
        n = 1
        if self.options.merged_boxes and merged:
            n = self._extent.vehicles(box, centre, self.options.merge_ratio)
        self._total += n
        self._recent.append((t_s, tid))
        return Crossing(
            self.name, int(tid), float(t_s), n, reason, (float(centre[0]), float(centre[1]))
        )

    def _is_duplicate(self, tid: int, t_s: float, box: np.ndarray, centre: np.ndarray) -> bool:
        """Whether a track counted within ``dedupe_s`` is (predicted) where ``centre`` is."""
        return self._near_counted(tid, t_s, box, centre, window_s=self.options.dedupe_s)

    def _where_px(self, tr: _Track, t_s: float) -> np.ndarray:
        """Where ``tr`` is (predicted) at ``t_s``, in pixels: at constant velocity on the road
        plane with ``predict``, else in the image; far away where that is behind the camera."""
        dt = t_s - tr.last_seen_s
        if not self._predicting or dt <= 0:
            return tr.centre + tr.velocity_px_s * dt
        road = tr.road + tr.road_velocity * dt
        q = self._road_to_px @ np.array([road[0], road[1], 1.0])
        if q[2] * self._front_sign <= 1e-9:
            return np.array([math.inf, math.inf])
        return q[:2] / q[2]

    def _near_counted(
        self, tid: int, t_s: float, box: np.ndarray, centre: np.ndarray, *, window_s: float
    ) -> bool:
        """Whether a track counted within ``window_s`` is (predicted) near ``centre``."""
        size = max(float(box[2] - box[0]), float(box[3] - box[1]), 1.0)
        for t_counted, other in self._recent:
            tr = self._tracks.get(other)
            if other == tid or tr is None or t_s - t_counted > window_s:
                continue
            where = self._where_px(tr, t_s)
            if float(np.hypot(*(where - centre))) <= self.options.dedupe_radius * size:
                return True
        return False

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
    ) -> list[tuple[int, _Track]]:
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
        near = self._border_half
        inside = [
            (tid, float((tr.road - self._border_mid) @ self._border_n))
            for tid in seen
            if (tr := self._tracks[tid]).zone == "entry" and self._in_lane(tr.road)
        ]
        for tid, a in inside:
            self._tracks[tid].twins = frozenset(
                other for other, b in inside if other != tid and abs(a - b) <= near
            )
        for tid in seen:
            if self._tracks[tid].zone != "entry":
                self._tracks[tid].twins = frozenset()

    def _in_lane(self, p: np.ndarray) -> bool:
        """Whether road point ``p`` is beside the border within the lane (its length, a
        quarter more either side), at any distance along it."""
        return abs(float((p - self._border_mid) @ self._border_t)) <= 1.25 * self._border_half

    def _passes_border(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether a track in sector 1 at ``a`` (road plane) is past the sectors' border at
        ``b``, having crossed it within the lane (the border's length, a quarter more either
        side). ``a`` may lie just past the border already (kept in sector 1 by hysteresis)."""
        da = float((a - self._border_mid) @ self._border_n)
        db = float((b - self._border_mid) @ self._border_n)
        if db < 0.0 or db <= da:
            return False
        return self._in_lane(a + (b - a) * (-da / (db - da)) if da < 0.0 else a)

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
            if float(tr.road_velocity @ self._border_n) < opts.predict_min_speed_m_s:
                continue  # (nearly) standing, or not heading for the border
            if not self._passes_border(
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

    def _taken_over(self, tid: int, tr: _Track, seen: set[int]) -> bool:
        """Whether a track that appeared since ``tr`` vanished is in sector 1 ahead of where
        ``tr`` was last seen, within the lane, or came that way and was counted: the same
        vehicle under a new id, which counts itself."""
        last = float((tr.road - self._border_mid) @ self._border_n)
        for other in seen:
            o = self._tracks.get(other)
            if other == tid or o is None or not o.ever_entry:
                continue
            if o.zone != "entry" and other not in self._counted:
                continue
            if o.first_seen_s <= tr.last_seen_s + 1e-9:
                continue  # already there when ``tr`` was: another vehicle
            ahead = float((o.road - self._border_mid) @ self._border_n)
            if ahead >= last and self._in_lane(o.road):
                return True
        return False

    def _forget(self, t_s: float) -> None:
        horizon = self.options.grace_s + 5.0
        keep_s = max(self.options.grace_s, self.options.dedupe_s)
        self._recent = [(t, k) for t, k in self._recent if t_s - t <= keep_s]
        for tid in [k for k, tr in self._tracks.items() if t_s - tr.last_seen_s > horizon]:
            del self._tracks[tid]
        if math.isfinite(self.options.count_memory_s):
            for tid in [
                k for k, tc in self._counted.items() if t_s - tc > self.options.count_memory_s
            ]:
                del self._counted[tid]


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
        from dataclasses import replace

        base = replace(base, **overrides)
    return LaneCounter(sectors, base)


class LineZoneCounter:
    """supervision's ``LineZone`` on the sectors' border, box centres as the anchor.

    Counts the crossings in the lane's direction only; ``update(detections, t_s)`` returns them
    as :class:`Crossing` like :class:`LaneCounter` so both can be scored the same way.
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


# --- default sectors for our rendered cameras -------------------------------------------------


def _lane_point(lane: LaneGeometry, d_m: float) -> np.ndarray:
    """Centre-line point ``d_m`` past the stop line (negative: upstream)."""
    if d_m <= 0:
        return lane_point_from_end(lane, -d_m)
    return lane.stop_point_m + lane.end_direction * d_m


def lane_strip_px(
    camera: Camera,
    lane: LaneGeometry,
    d0_m: float,
    d1_m: float,
    *,
    n: int = 5,
    half_width_m: float | None = None,
    centre_height_m: float = 0.7,
) -> list[tuple[float, float]]:
    """The image polygon of ``lane``'s strip from ``d0_m`` to ``d1_m`` past the stop line
    (negative: upstream), ``half_width_m`` either side of its centre line (default: half the
    lane), drawn ``centre_height_m`` above the road where box centres are.

    Raises:
        ValueError: a point of the strip is behind the camera.
    """
    half = lane.width_m / 2.0 if half_width_m is None else half_width_m
    ds = np.linspace(d0_m, d1_m, n)
    left, right = [], []
    for d in ds:
        p = _lane_point(lane, float(d))
        step = 0.5
        q = _lane_point(lane, float(d) + step) if d + step <= 0 or d > 0 else p
        u = q - p
        u = u / np.hypot(*u) if np.hypot(*u) > 1e-9 else lane.end_direction
        n_left = np.array([-u[1], u[0]])
        left.append(p + n_left * half)
        right.append(p - n_left * half)
    ring = np.array(left + right[::-1])
    xyz = np.column_stack([ring, np.full(len(ring), centre_height_m)])
    uv, depth = project_points(camera, xyz)
    if np.any(depth <= 0.1):
        raise ValueError(f"camera {camera.name!r}: lane {lane.name!r} strip is behind the camera")
    return [(round(float(x), 2), round(float(y), 2)) for x, y in uv]


def sectors_for_lane(
    camera: Camera,
    lane: LaneGeometry,
    *,
    upstream_m: float = 30.0,
    border_m: float = 0.0,
    downstream_m: float = 8.0,
    centre_height_m: float = 0.7,
    lateral_margin_m: float = 0.6,
    name: str | None = None,
    direction: str = "forward",
) -> LaneSectors:
    """Default sectors for ``lane`` as ``camera`` sees it, from the lane geometry.

    Sector 1 is the lane strip from ``upstream_m`` before the stop line to the border,
    ``border_m`` past the stop line; sector 2 runs from the border ``downstream_m`` on into the
    junction. Both are ``lane.width_m + 2 lateral_margin_m`` wide and drawn at
    ``centre_height_m`` above the road, where a car's box centre is (half the paper's Giulia,
    1.45 m), so that box centres fall inside them; at height 0 this is
    :func:`~signalsight.vision.camera.ground_to_pixels`. The sectors carry the camera's pixels ->
    road-plane homography at that height (``px_to_road``, for the ``predict`` option).

    Raises:
        ValueError: lengths <= 0, a lane shorter than ``upstream_m``, or sector points behind
            the camera.
    """
    for label, v in (("upstream_m", upstream_m), ("downstream_m", downstream_m)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{label} must be > 0 m, got {v}")
    if not (math.isfinite(border_m) and -upstream_m < border_m):
        raise ValueError(f"border_m must be finite and > -upstream_m, got {border_m}")
    half = lane.width_m / 2.0 + lateral_margin_m

    def strip(d0: float, d1: float, n: int) -> list[tuple[float, float]]:
        try:
            return lane_strip_px(
                camera, lane, d0, d1, n=n, half_width_m=half, centre_height_m=centre_height_m
            )
        except ValueError:
            raise ValueError(
                f"camera {camera.name!r}: expected the sectors of lane {lane.name!r} in front of "
                f"the camera, got points behind it (shorten downstream_m={downstream_m})"
            ) from None

    s1 = strip(-upstream_m, border_m, 7)
    s2 = strip(border_m, border_m + downstream_m, 3)
    return LaneSectors(
        name or lane.name,
        tuple(s1),
        tuple(s2),
        direction,
        road_homography(camera, centre_height_m=centre_height_m),
    )


def road_homography(
    camera: Camera, *, centre_height_m: float = 0.7
) -> tuple[tuple[float, float, float], ...]:
    """The homography from ``camera``'s pixels to world metres ``(x, y)`` on the plane
    ``centre_height_m`` above the road, where box centres are (``LaneSectors.px_to_road``).

    A point ``(x, y, h)`` is ``x r1 + y r2 + (h r3 + t)`` in camera coordinates, so the plane's
    image is ``K [r1 r2 h r3 + t]``; this is its inverse.
    """
    rot = camera.rotation
    rt = np.column_stack([rot[:, 0], rot[:, 1], centre_height_m * rot[:, 2] + camera.translation])
    inv = np.linalg.inv(camera.intrinsics.matrix @ rt)
    inv = inv / inv[2, 2] if abs(inv[2, 2]) > 1e-12 else inv
    return tuple((float(r[0]), float(r[1]), float(r[2])) for r in inv)


def lane_sectors_from_mapping(item: Mapping[str, Any], default_name: str) -> LaneSectors:
    """A :class:`LaneSectors` from ``{"name", "sector1": [[x, y], ...], "sector2", ...}``."""
    for key in ("sector1", "sector2"):
        if key not in item:
            raise ValueError(f"lane {item.get('name', default_name)!r}: expected a {key!r} polygon")
    return LaneSectors(
        str(item.get("name", default_name)),
        tuple(tuple(p) for p in item["sector1"]),
        tuple(tuple(p) for p in item["sector2"]),
        str(item.get("direction", "forward")),
        tuple(tuple(r) for r in item["px_to_road"]) if item.get("px_to_road") else None,
    )


def parse_lane_spec(spec: str, default_name: str) -> LaneSectors:
    """``[NAME=]x1,y1 x2,y2 ...;x1,y1 ...`` (sector 1; sector 2) into :class:`LaneSectors`.

    >>> parse_lane_spec("a=0,0 10,0 10,10 0,10;0,10 10,10 10,20 0,20", "lane0").name
    'a'
    """
    name = default_name
    text = spec.strip()
    if "=" in text:
        name, text = (s.strip() for s in text.split("=", 1))
    parts = [p.strip() for p in text.split(";")]
    if len(parts) != 2:
        raise ValueError(
            f"--lane expects two polygons 'x1,y1 x2,y2 ...;x1,y1 ...' (sector 1; sector 2), "
            f"got {spec!r}"
        )
    polys = []
    for part in parts:
        try:
            polys.append(tuple(tuple(float(v) for v in pt.split(",")) for pt in part.split()))
        except ValueError:
            raise ValueError(f"--lane: expected 'x,y' number pairs, got {part!r}") from None
        if any(len(p) != 2 for p in polys[-1]):
            raise ValueError(f"--lane: expected 'x,y' number pairs, got {part!r}")
    return LaneSectors(name, polys[0], polys[1])  # type: ignore[arg-type]
