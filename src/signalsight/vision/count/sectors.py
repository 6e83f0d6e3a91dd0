"""A lane's two counting sectors (:class:`LaneSectors`) and the point of a box tested in them.

The paper (Sec. III-C) splits the road before the junction into sector 1 (approaching) and
sector 2 (entering the junction); :class:`LaneSectors` holds both polygons in image pixels, the
counted direction and, where known, the pixels -> road-plane homography the ``predict`` option
uses. A tracked vehicle is represented by the centre of its box (:func:`box_centres`).

Sectors come from a camera and lane geometry (:mod:`signalsight.vision.count.lane_sectors`) or from
a
user's text (:mod:`signalsight.vision.count.lane_spec`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.count.polygons import check_polygon, overlap_px2

__all__ = ["DIRECTIONS", "LaneSectors", "box_centres"]

DIRECTIONS = ("forward", "reverse")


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
            :func:`~signalsight.vision.count.lane_sectors.sectors_for_lane`) the ``predict``
            option extrapolates tracks in metres, else in pixels (where perspective makes a
            vehicle approaching the camera speed up).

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
        s1 = check_polygon(f"lane {self.name!r} sector 1", self.sector1_px)
        s2 = check_polygon(f"lane {self.name!r} sector 2", self.sector2_px)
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
        overlap = overlap_px2(s1, s2)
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
        """The sector a counted vehicle goes to."""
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
        """The mapping :func:`~signalsight.vision.count.lane_spec.lane_sectors_from_mapping`
        reads."""
        d: dict[str, Any] = {
            "name": self.name,
            "sector1": [list(p) for p in self.sector1_px],
            "sector2": [list(p) for p in self.sector2_px],
            "direction": self.direction,
        }
        if self.px_to_road is not None:
            d["px_to_road"] = [list(r) for r in self.px_to_road]
        return d


def box_centres(detections: sv.Detections) -> np.ndarray:
    """Centres ``(N, 2)`` of the boxes, in pixels."""
    xyxy = np.asarray(detections.xyxy, dtype=np.float64).reshape(-1, 4)
    return np.stack([(xyxy[:, 0] + xyxy[:, 2]) / 2.0, (xyxy[:, 1] + xyxy[:, 3]) / 2.0], axis=1)
