"""Checks and measures of the pixel polygons that counting sectors are drawn as.

- :func:`polygon_area_px2`: the shoelace area of a polygon.
- :func:`check_polygon`: a user's points as a validated simple polygon, or a ``ValueError``
  that says what is wrong (too few points, non-finite, crossing edges, no area).
- :func:`overlap_px2`: how much two polygons overlap beyond a shared border (rasterised).
- :func:`clip_to_image`: a polygon cut to the image (a calibrated sector that reaches beyond it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

__all__ = [
    "check_polygon",
    "clip_to_image",
    "overlap_px2",
    "polygon_area_px2",
    "self_intersects",
]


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


def check_polygon(name: str, points: Sequence[Sequence[float]]) -> tuple[tuple[float, float], ...]:
    """``points`` as a tuple of ``(x, y)`` floats, checked to be a simple polygon with an area.

    Raises:
        ValueError: (naming ``name``) points that are not number pairs, fewer than 3 distinct
            points, non-finite coordinates, crossing edges, or an area under 1 px^2.

    >>> check_polygon("sector", [(0, 0), (4, 0), (4, 3)])
    ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0))
    """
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
    if self_intersects(pts):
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


def self_intersects(pts: Sequence[tuple[float, float]]) -> bool:
    """Whether two non-adjacent edges of the closed polygon ``pts`` cross.

    >>> self_intersects([(0, 0), (4, 4), (4, 0), (0, 4)]), self_intersects([(0, 0), (4, 0), (4, 4)])
    (True, False)
    """
    n = len(pts)
    edges = [(pts[i], pts[(i + 1) % n]) for i in range(n)]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if _segments_cross(*edges[i], *edges[j]):
                return True
    return False


def overlap_px2(a: Sequence[tuple[float, float]], b: Sequence[tuple[float, float]]) -> float:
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


def clip_to_image(
    polygon: Sequence[Sequence[float]], width_px: int, height_px: int
) -> tuple[tuple[float, float], ...]:
    """A sector cut to the ``width_px`` x ``height_px`` image (Sutherland & Hodgman 1974: the
    polygon clipped by each image edge in turn), points rounded to 0.1 px. Box centres never lie
    outside the image, so a sector counts the same cut or not; a configuration's sectors must lie
    in the image.

    Raises:
        ValueError: the polygon lies wholly outside the image.

    >>> clip_to_image([(-10, 0), (10, 0), (10, 10), (-10, 10)], 64, 48)
    ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
    """
    pts = [(float(x), float(y)) for x, y in polygon]
    edges = ((0, 0.0, 1.0), (0, float(width_px), -1.0), (1, 0.0, 1.0), (1, float(height_px), -1.0))
    for axis, bound, sign in edges:
        out: list[tuple[float, float]] = []
        for i, p in enumerate(pts):
            q = pts[i - 1]
            p_in, q_in = sign * (p[axis] - bound) >= 0, sign * (q[axis] - bound) >= 0
            if p_in != q_in:
                t = (bound - q[axis]) / (p[axis] - q[axis])
                out.append((q[0] + t * (p[0] - q[0]), q[1] + t * (p[1] - q[1])))
            if p_in:
                out.append(p)
        pts = out
        if not pts:
            raise ValueError(f"a sector lies wholly outside the {width_px}x{height_px} image")
    kept: list[tuple[float, float]] = []
    for x, y in pts:
        r = (round(x, 1) + 0.0, round(y, 1) + 0.0)
        if not kept or r != kept[-1]:
            kept.append(r)
    if len(kept) > 1 and kept[0] == kept[-1]:
        kept.pop()
    return tuple(kept)
