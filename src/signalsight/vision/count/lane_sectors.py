"""Default counting sectors for a lane as a camera sees it, from the lane's geometry.

- :func:`lane_strip_px`: the image polygon of a stretch of a lane, at box-centre height.
- :func:`sectors_for_lane`: the counter's two sectors of a lane (30 m before the stop line,
  8 m past it by default), with the camera's pixels -> road-plane homography.
- :func:`road_homography`: that homography, pixels -> metres on the plane where box centres are.

Used for our rendered cameras, where the lane geometry is known; a user's video gets its sectors
drawn in pixels instead (:mod:`signalsight.vision.count.lane_spec`).
"""

from __future__ import annotations

import math

import numpy as np

from signalsight.vision.camera import Camera, LaneGeometry, lane_point_from_end, project_points
from signalsight.vision.count.sectors import LaneSectors

__all__ = ["lane_strip_px", "road_homography", "sectors_for_lane"]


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
    :func:`~signalsight.vision.camera.pinhole.ground_to_pixels`. The sectors carry the camera's
    pixels ->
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
