"""An incoming lane as plain geometry, and distances along it.

- :class:`LaneGeometry`: a lane's centre polyline in driving order (its last point is the stop
  line), its width, its length and driving direction at the stop line;
- :func:`polyline_length_m` and :func:`lane_point_from_end` (the point a distance upstream of
  the stop line, along the polyline).

No SUMO here: the simulation builds these from its net, and the cameras, sectors and renderer
take them as they are. Metres in SUMO's world frame (``x`` east, ``y`` north).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from signalsight.vision.camera.pinhole import check_finite

__all__ = ["LaneGeometry", "lane_point_from_end", "polyline_length_m"]


@dataclass(frozen=True)
class LaneGeometry:
    """An incoming lane as plain geometry: its centre polyline in driving order and width.

    The polyline's last point is the stop line (SUMO: the end of the incoming lane's shape).

    Attributes:
        name: label of the approach (``north`` = traffic from the north).
        shape_xy_m: centre-line points ``((x, y), ...)`` in metres, at least two, in driving order.
        width_m: lane width in metres (> 0).
        lane_id: the source's id of the lane, if any.
    """

    name: str
    shape_xy_m: tuple[tuple[float, float], ...]
    width_m: float = 3.2
    lane_id: str = ""

    def __post_init__(self) -> None:
        pts = tuple((float(x), float(y)) for x, y in self.shape_xy_m)
        object.__setattr__(self, "shape_xy_m", pts)
        if len(pts) < 2:
            raise ValueError(
                f"lane {self.name!r}: expected at least 2 shape points, got {len(pts)}"
            )
        if not all(math.isfinite(c) for p in pts for c in p):
            raise ValueError(f"lane {self.name!r}: shape points must be finite, got {pts}")
        check_finite("width_m", self.width_m)
        if self.width_m <= 0:
            raise ValueError(f"lane {self.name!r}: width_m must be > 0, got {self.width_m}")
        if polyline_length_m(pts) <= 1e-6:
            raise ValueError(f"lane {self.name!r}: expected a lane of non-zero length, got {pts}")

    @property
    def length_m(self) -> float:
        return polyline_length_m(self.shape_xy_m)

    @property
    def stop_point_m(self) -> np.ndarray:
        return np.array(self.shape_xy_m[-1])

    @property
    def end_direction(self) -> np.ndarray:
        """Unit driving direction at the stop line (of the last non-degenerate segment)."""
        pts = np.array(self.shape_xy_m)
        for i in range(len(pts) - 1, 0, -1):
            d = pts[i] - pts[i - 1]
            n = float(np.hypot(*d))
            if n > 1e-9:
                return d / n
        raise ValueError(f"lane {self.name!r} has no segment of non-zero length")  # unreachable


def polyline_length_m(points_xy_m: Sequence[tuple[float, float]]) -> float:
    """Total length of a polyline in metres.

    >>> polyline_length_m([(0, 0), (3, 4), (3, 10)])
    11.0
    """
    pts = np.asarray(points_xy_m, dtype=np.float64)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


def lane_point_from_end(lane: LaneGeometry, distance_m: float) -> np.ndarray:
    """The centre-line point ``distance_m`` upstream of the stop line, along the polyline.

    Raises:
        ValueError: the lane is shorter than ``distance_m``.

    >>> lane = LaneGeometry("n", ((0.0, 100.0), (0.0, 10.0)))
    >>> lane_point_from_end(lane, 30.0).tolist()
    [0.0, 40.0]
    """
    if distance_m < 0:
        raise ValueError(f"distance_m must be >= 0, got {distance_m}")
    pts = np.array(lane.shape_xy_m)[::-1]
    left = distance_m
    for a, b in itertools.pairwise(pts):
        seg = float(np.hypot(*(b - a)))
        if left <= seg:
            return a + (b - a) * (left / seg if seg > 0 else 0.0)
        left -= seg
    raise ValueError(
        f"lane {lane.name!r} is {lane.length_m:.1f} m long, shorter than the {distance_m:.1f} m "
        "the camera should see: expected a longer lane or a shorter view_length_m"
    )
