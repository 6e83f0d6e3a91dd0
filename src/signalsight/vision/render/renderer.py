"""The renderer: synthetic traffic-camera frames from plain vehicle poses, with exact ground truth.

This module holds :class:`Renderer`, one camera's frame maker. Its input contract is
:class:`~signalsight.vision.render.poses.VehiclePose` — a plain record (SUMO's vehicle state, a
recorded
fcd trajectory or a test factory all produce it the same way) — and a
:class:`~signalsight.vision.render.scene.RoadScene` of lane polylines, under a
:class:`~signalsight.vision.render.conditions.Condition`; its output a
:class:`~signalsight.vision.render.frame.RenderedFrame`. No SUMO here. What other rooms use of the
renderer's modules is named by the package, :mod:`signalsight.vision.render`.

How a frame is made (all in numpy + OpenCV, one core):

1. The static background — sky with a skyline, road surface with lane markings and stop lines,
   kerbs, pavements, verges, haze, street-lamp pools — is ray-cast once per camera and condition
   (2x2 supersampled, :mod:`signalsight.vision.render.background`) and copied for every frame.
2. Night / dusk / rain: the vehicles' headlight beams are added as a light layer on the road
   (:mod:`signalsight.vision.render.light`, with the vehicles' shadows).
3. Each vehicle is three convex solids (wheels-and-underbody, body, cabin with glass) plus lamps
   (:mod:`signalsight.vision.render.vehicles`); the faces that face the camera are shaded (ambient
   + sun,
   street lamps at night, haze by distance) and filled far-to-near (painter's algorithm) —
   correct occlusion for cars on a road (:mod:`signalsight.vision.render.drawing`).
4. The same faces go into an id buffer; its histogram against each vehicle's un-occluded pixel count
   gives the visibility fraction, its per-id bounding rectangle the visible box.
5. Lamp glare, rain streaks and sensor noise (a seeded bank of Gaussian noise images) come last,
   here; then the condition's camera faults (:mod:`signalsight.vision.render.faults`).

Frames are BGR ``uint8`` (OpenCV's order), ``height x width x 3``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from signalsight.vision.camera import Camera
from signalsight.vision.render.background import render_background
from signalsight.vision.render.conditions import (
    Condition,
    resolve_condition,
)
from signalsight.vision.render.drawing import VehiclePainter
from signalsight.vision.render.faults import Faults
from signalsight.vision.render.frame import RenderedFrame
from signalsight.vision.render.poses import (
    VehiclePose,
)
from signalsight.vision.render.scene import RoadScene

__all__ = ["Renderer"]


class Renderer:
    """Renders one camera's frames; holds the background, the noise bank and the seeded RNG.

    Args:
        camera: the camera.
        scene: the static road.
        condition: a :class:`Condition` or its name.
        seed: seeds the background textures, the sensor noise and rain.
        near_m: vehicles with any corner closer than this to the image plane are not drawn.
    """

    def __init__(
        self,
        camera: Camera,
        scene: RoadScene,
        condition: Condition | str = "day",
        *,
        seed: int = 0,
        near_m: float = 0.5,
    ) -> None:
        self.camera = camera
        self.scene = scene
        self.seed = int(seed)
        # a name resolves with this camera's seed (``random`` and ``hard`` differ per camera: pass
        # a resolved Condition for one pick shared by all cameras)
        self.condition = (
            resolve_condition(condition, self.seed) if isinstance(condition, str) else condition
        )
        self.near_m = near_m
        self.background = render_background(camera, scene, self.condition, seed=self.seed)
        self._faults = Faults(self.condition.faults, camera, seed=self.seed)
        self.background = self._faults.prepare_background(self.background)
        k = camera.intrinsics
        self._shape = (k.height_px, k.width_px)
        self._painter = VehiclePainter(camera, scene, self.condition, near_m)
        self._build_noise()
        self.reset()

    def reset(self) -> None:
        """Restart the per-frame random stream (frames repeat exactly after a reset)."""
        self._rng = np.random.default_rng([self.seed, 7])
        self._faults.reset()

    def _build_noise(self) -> None:
        """The seeded banks of sensor-noise images and (in rain) rain-streak layers."""
        h, w = self._shape
        rng = np.random.default_rng([self.seed, 11])
        sigma = self.condition.noise_sigma
        self._pad = 16
        self._noise: list[tuple[np.ndarray, np.ndarray]] = []
        if sigma > 0:
            for _ in range(4):
                n = rng.normal(0.0, sigma, (h + self._pad, w + self._pad, 1))
                # luminance-dominated noise with a little chroma, as from a Bayer sensor
                n = n + rng.normal(0.0, sigma * 0.35, (h + self._pad, w + self._pad, 3))
                n = np.round(n)
                self._noise.append(
                    (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))
                )
        self._rain: list[np.ndarray] = []
        if self.condition.rain:
            for _ in range(3):
                layer = np.zeros((h, w), np.uint8)
                for _ in range(int(h * w / 900)):
                    x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
                    ln = int(rng.integers(6, 16))
                    cv2.line(layer, (x0, y0), (x0 + ln // 4, y0 + ln), int(rng.integers(18, 45)))
                self._rain.append(cv2.cvtColor(layer, cv2.COLOR_GRAY2BGR))

    # -- one frame ---------------------------------------------------------------------------

    def render(self, poses: Sequence[VehiclePose], t_s: float | None = None) -> RenderedFrame:
        """The frame of ``poses`` and its ground truth, through the condition's camera faults.

        Args:
            poses: the vehicles.
            t_s: the frame's time, for the time-varying faults (shake, exposure); by default the
                frame count over ``condition.faults.fps``.
        """
        return self._faults.apply(self._render(poses), t_s)

    def _render(self, poses: Sequence[VehiclePose]) -> RenderedFrame:
        """Draw ``poses`` over the background; return the frame and its ground truth."""
        img = self.background.copy()
        objects, glow = self._painter.draw(img, poses) if poses else ([], None)
        return RenderedFrame(self._finish(img, glow), tuple(objects))

    def _finish(
        self, img: np.ndarray, glow: list[tuple[int, int, float, bool]] | None
    ) -> np.ndarray:
        """Lamp glare round ``glow``'s lamps, the lens blur, rain streaks and sensor noise."""
        h, w = self._shape
        if glow:
            # lamp glare, at half resolution (it is blurred anyway)
            layer = np.zeros((h // 2, w // 2, 3), np.uint8)
            for x, y, d, head in glow:
                r = max(1, int(130.0 / max(d, 1.0)))
                colour = (135, 150, 150) if head else (30, 30, 120)
                cv2.circle(layer, (x // 2, y // 2), r if head else max(1, r // 2), colour, -1)
            layer = cv2.GaussianBlur(layer, (0, 0), 1.5)
            cv2.add(img, cv2.resize(layer, (w, h), interpolation=cv2.INTER_LINEAR), dst=img)
        # the lens: a real camera never shows a one-pixel step (and a detector trained on photos
        # has never seen one)
        cv2.GaussianBlur(img, (3, 3), 0.45, dst=img)
        if self._rain:
            cv2.add(img, self._rain[int(self._rng.integers(len(self._rain)))], dst=img)
        if self._noise:
            pos, neg = self._noise[int(self._rng.integers(len(self._noise)))]
            oy, ox = (int(v) for v in self._rng.integers(0, self._pad, 2))
            cv2.add(img, pos[oy : oy + h, ox : ox + w], dst=img)
            oy, ox = (int(v) for v in self._rng.integers(0, self._pad, 2))
            cv2.subtract(img, neg[oy : oy + h, ox : ox + w], dst=img)
        return img
