"""What the vehicles put on the road round them: contact shadows, sun shadows, headlight beams.

:class:`RoadLight` draws them into a frame before the vehicles themselves (so the vehicles cover
them): the dark patch under every vehicle in every light, the shadow the sun casts (conditions with
``shadows`` and a sun) and, with ``headlights``, the beams on the road ahead. ``frames`` is each
vehicle's ``(forward, left)`` unit vectors on the road plane, shape ``(N, 2, 2)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from signalsight.vision.camera import Camera, project_points
from signalsight.vision.render.background import ASPHALT_RGB
from signalsight.vision.render.conditions import Condition
from signalsight.vision.render.poses import VehiclePose

__all__ = ["RoadLight"]


class RoadLight:
    """Draws the vehicles' shadows and beams on one camera's road.

    Args:
        camera: the camera.
        condition: the light (ambient level, sun elevation, lamps, visibility).
        sun: unit vector towards the sun in world axes (east, north, up).
        near_m: road polygons with a corner closer than this to the image plane are not drawn.
    """

    def __init__(
        self, camera: Camera, condition: Condition, sun: np.ndarray, near_m: float
    ) -> None:
        self.camera = camera
        self.condition = condition
        self.near_m = near_m
        self._sun = sun
        k = camera.intrinsics
        self._shape = (k.height_px, k.width_px)

    def _ground_quads(self, quads_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project road-plane polygons (N, K, 2) to quarter pixels; mask of those in front."""
        pts = np.concatenate([quads_xy, np.zeros((*quads_xy.shape[:-1], 1))], axis=-1)
        uv, depth = project_points(self.camera, pts)
        ok = depth.min(axis=1) > self.near_m
        return np.clip(np.round(uv * 4.0), -(1 << 24), 1 << 24).astype(np.int32), ok

    def contact_shadows(
        self, img: np.ndarray, poses: Sequence[VehiclePose], frames: np.ndarray
    ) -> None:
        """The dark patch right under every vehicle (ambient occlusion), in every light."""
        shade = ASPHALT_RGB * 0.22 * (self.condition.ambient + 0.3)
        colour = tuple(float(x) for x in shade[::-1])
        arr = np.array([(p.x_m, p.y_m, p.length_m, p.width_m) for p in poses])
        front = arr[:, None, 0:2]
        hw = (arr[:, 3:4] * 0.5 + 0.08)[..., None]
        back = (arr[:, 2:3] - 0.05)[..., None]
        f_, l_ = frames[:, 0][:, None, :], frames[:, 1][:, None, :]
        quad = np.concatenate(
            [
                front - f_ * 0.1 + l_ * hw,
                front - f_ * 0.1 - l_ * hw,
                front - f_ * back - l_ * hw,
                front - f_ * back + l_ * hw,
            ],
            axis=1,
        )
        px, ok = self._ground_quads(quad)
        for n in np.flatnonzero(ok):
            cv2.fillConvexPoly(img, px[n], colour, cv2.LINE_AA, 2)

    def sun_shadows(
        self, img: np.ndarray, poses: Sequence[VehiclePose], frames: np.ndarray
    ) -> None:
        """Each vehicle's shadow cast by the sun: its footprint and the footprint moved away from
        the sun by its height, joined into one convex patch."""
        el = math.radians(max(self.condition.sun_elevation_deg, 5.0))
        off = -self._sun[:2] / max(np.hypot(*self._sun[:2]), 1e-9) / math.tan(el)
        shade = ASPHALT_RGB * 0.62 * (self.condition.ambient + 0.2)
        colour = tuple(float(x) for x in shade[::-1])
        arr = np.array([(p.x_m, p.y_m, p.length_m, p.width_m, p.height_m) for p in poses])
        fwd, left = frames[:, 0], frames[:, 1]
        front = arr[:, None, 0:2]
        hw = (arr[:, 3:4] * 0.5 + 0.05)[..., None]
        back = (arr[:, 2:3] + 0.05)[..., None]
        f_, l_ = fwd[:, None, :], left[:, None, :]
        fp = np.concatenate(
            [
                front + f_ * 0.05 + l_ * hw,
                front + f_ * 0.05 - l_ * hw,
                front - f_ * back - l_ * hw,
                front - f_ * back + l_ * hw,
            ],
            axis=1,
        )
        shifted = fp + off[None, None, :] * (arr[:, 4:5, None] * 0.8)
        px, ok = self._ground_quads(np.concatenate([fp, shifted], axis=1))
        for n in np.flatnonzero(ok):
            cv2.fillConvexPoly(img, cv2.convexHull(px[n]), colour, cv2.LINE_8, 2)

    def beams(
        self,
        img: np.ndarray,
        frames: np.ndarray,
        poses: Sequence[VehiclePose],
        dist: Sequence[float],
    ) -> None:
        """The headlight beams on the road in front of each vehicle, a soft light added to
        ``img``, fading with the vehicle's distance ``dist`` (metres) through the haze."""
        h, w = self._shape
        # drawn at half resolution: the beams are soft, and this halves the blur's cost
        light = np.zeros((h // 2, w // 2), np.uint8)
        strength = 70 if self.condition.lamps >= 0.9 else 40
        front = np.array([(p.x_m, p.y_m) for p in poses])[:, None, :]
        f_, l_ = frames[:, 0][:, None, :], frames[:, 1][:, None, :]
        quads = np.concatenate(
            [
                front + l_ * 0.8,
                front - l_ * 0.8,
                front + f_ * 22 - l_ * 3.5,
                front + f_ * 22 + l_ * 3.5,
            ],
            axis=1,
        )
        px, ok = self._ground_quads(quads)
        fade = (strength * np.exp(-np.asarray(dist) / self.condition.visibility_m)).astype(int)
        for n in np.flatnonzero(ok):
            cv2.fillConvexPoly(light, px[n] // 2, int(fade[n]), cv2.LINE_8, 2)
        light = cv2.resize(cv2.blur(light, (7, 7)), (w, h), interpolation=cv2.INTER_LINEAR)
        tint = cv2.merge([light, cv2.multiply(light, 0.95), cv2.multiply(light, 0.85)])
        cv2.add(img, tint, dst=img)
