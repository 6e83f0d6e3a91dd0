"""The border between a lane's two sectors, on the road plane: where ``predict`` counts.

:class:`RoadBorder` holds the line between sector 1 and sector 2 mapped onto the road plane
through the sectors' ``px_to_road`` homography (metres; plain pixels where the sectors have
none) with its unit vectors along the border and across it towards the exit sector, and answers
the questions the counter's ``predict`` option asks: how far past the border a point is
(:meth:`~RoadBorder.ahead`), whether a point is beside the border within the lane
(:meth:`~RoadBorder.in_lane`), whether a step between two points crosses it within the lane
(:meth:`~RoadBorder.passes`), and where a road point is in the image (:meth:`~RoadBorder.to_px`).
"""

from __future__ import annotations

import math

import numpy as np

from signalsight.vision.count.sectors import LaneSectors

__all__ = ["RoadBorder"]


class RoadBorder:
    """The sectors' border on the road plane (see the module docstring).

    Args:
        sectors: the lane's sectors.
        entry_px: the entry sector's polygon as the counter tests points against it
            (``float32``), whose mean with ``exit_px``'s sets the counted direction.
        exit_px: the exit sector's polygon, likewise.

    Attributes:
        mid: the border's midpoint.
        half: half the border's length (at least 1e-9).
        along: unit vector along the border.
        normal: unit vector across the border, towards the exit sector.
    """

    def __init__(self, sectors: LaneSectors, entry_px: np.ndarray, exit_px: np.ndarray) -> None:
        a, b = sectors.to_road(np.array(sectors.border_px()))
        self.mid = (a + b) / 2.0
        along = b - a
        self.half = max(float(np.hypot(*along)) / 2.0, 1e-9)
        self.along = along / (2.0 * self.half)
        normal = np.array([-self.along[1], self.along[0]])
        towards = sectors.to_road(exit_px).mean(axis=0) - sectors.to_road(entry_px).mean(axis=0)
        self.normal = normal if float(normal @ towards) >= 0 else -normal
        self._road_to_px: np.ndarray | None = None
        self._front_sign = 1.0
        if sectors.px_to_road is not None:
            self._road_to_px = np.linalg.inv(np.asarray(sectors.px_to_road))
            mid = self._road_to_px @ np.array([*self.mid, 1.0])
            self._front_sign = 1.0 if mid[2] > 0 else -1.0  # the sign of points in view

    def ahead(self, p: np.ndarray) -> float:
        """How far road point ``p`` is past the border (negative: before it, in sector 1)."""
        return float((p - self.mid) @ self.normal)

    def in_lane(self, p: np.ndarray) -> bool:
        """Whether road point ``p`` is beside the border within the lane (its length, a
        quarter more either side), at any distance along it."""
        return abs(float((p - self.mid) @ self.along)) <= 1.25 * self.half

    def passes(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether a track in sector 1 at ``a`` (road plane) is past the sectors' border at
        ``b``, having crossed it within the lane (the border's length, a quarter more either
        side). ``a`` may lie just past the border already (kept in sector 1 by hysteresis)."""
        da = self.ahead(a)
        db = self.ahead(b)
        if db < 0.0 or db <= da:
            return False
        return self.in_lane(a + (b - a) * (-da / (db - da)) if da < 0.0 else a)

    def to_px(self, road: np.ndarray) -> np.ndarray:
        """Road point ``road`` in image pixels; ``(inf, inf)`` where it is behind the camera.

        Raises:
            ValueError: the sectors have no ``px_to_road`` homography.
        """
        if self._road_to_px is None:
            raise ValueError("expected sectors with a px_to_road homography, got none")
        q = self._road_to_px @ np.array([road[0], road[1], 1.0])
        if q[2] * self._front_sign <= 1e-9:
            return np.array([math.inf, math.inf])
        return q[:2] / q[2]
