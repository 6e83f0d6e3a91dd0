"""The cameras of a simulated junction as a pixel feed: SUMO state in, images out, truth withheld.

:class:`SumoCameraFeed` is an ``on_step`` callback for :func:`signalsight.sim.runner.run_ring`.
At the camera rate it takes the vehicle poses from libsumo, renders every camera, and hands the
sink a :class:`CameraFrames` — timestamp, camera names and BGR images, nothing else. The renderer's
ground truth (boxes, ids, visibility) is dropped right here, so whatever consumes the feed (the
vision sensor) cannot read it, by construction: :class:`CameraFrames` has no field that could hold
it and the sink is the feed's only output.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from types import ModuleType

import numpy as np

from signalsight.sim.cameras import CameraRig, vehicle_poses
from signalsight.vision.render import Condition, Renderer, resolve_condition
from signalsight.vision.sensor import CameraFrames

__all__ = ["SumoCameraFeed"]


FrameSink = Callable[[CameraFrames], None]


class SumoCameraFeed:
    """Renders the rig's cameras at ``fps`` from libsumo and passes pixels only to ``sink``.

    Args:
        rig: the junction's cameras and road scene.
        sink: receives every :class:`CameraFrames` (the vision sensor's ``push``).
        condition: lighting / weather: a :class:`Condition` or a name (``random`` and ``hard``
            resolved once with ``seed``, the same pick for every camera).
        fps: camera frame rate (the paper's 5 frames/s).
        seed: seeds vehicle colours, textures and sensor noise (camera ``i`` uses ``seed + i``).
        start_s: simulation time of the first frame (a SUMO net's begin time).
        jitter_seed: ``None`` for a steady rate; else a seeded irregular rate, the way a real
            network camera delivers: each interval drawn between 1/10 s and 1/3 s (10 to 3
            frames/s), with bursts of five frames at 1/10 s one interval in ten. Frames can only
            fall on simulation steps, so use a step of 0.1 s or less.

    Attributes:
        render_s: wall seconds spent taking poses and rendering (for the time breakdown).
    """

    def __init__(
        self,
        rig: CameraRig,
        sink: FrameSink,
        condition: Condition | str = "day",
        *,
        fps: float = 5.0,
        seed: int = 0,
        jitter_seed: int | None = None,
        start_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be > 0 frames/s, got {fps}")
        self.rig = rig
        self.fps = float(fps)
        self.seed = int(seed)
        self._sink = sink
        if isinstance(condition, str):  # one pick for all cameras (``random``, ``hard``)
            condition = resolve_condition(condition, self.seed)
        self._renderers = [
            Renderer(c, rig.scene, condition, seed=self.seed + i) for i, c in enumerate(rig.cameras)
        ]
        self._names = tuple(c.name for c in rig.cameras)
        self._frame = 0
        self.start_s = float(start_s)
        self._next_s = self.start_s
        self._rng = None if jitter_seed is None else np.random.default_rng([jitter_seed, 11])
        self._burst = 0
        self.render_s = 0.0

    def due(self, t_s: float) -> bool:
        """Whether a frame is due at ``t_s`` (steady: frame ``k`` at ``k / fps``; small float
        tolerance)."""
        return t_s + 1e-6 >= self._next_s

    def _advance(self, t_s: float) -> None:
        if self._rng is None:
            self._next_s = self.start_s + self._frame / self.fps
            return
        if self._burst > 0:
            self._burst -= 1
            interval = 0.1
        elif self._rng.random() < 0.1:
            self._burst = 4
            interval = 0.1
        else:
            interval = float(self._rng.uniform(0.1, 1.0 / 3.0))
        self._next_s = t_s + interval

    def __call__(self, t_s: float, sumo: ModuleType) -> None:
        if not self.due(t_s):
            return
        started = time.perf_counter()
        poses = vehicle_poses(sumo, seed=self.seed, near_xy_m=self.rig.junction_xy_m)
        # truth dropped here; a dropped frame (a camera fault) shows the camera's last picture
        images = tuple(r.render(poses, t_s).image for r in self._renderers)
        self._frame += 1
        self._advance(t_s)
        self.render_s += time.perf_counter() - started
        self._sink(CameraFrames(float(t_s), self._frame, self._names, images))
