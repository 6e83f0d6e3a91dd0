"""A real site's camera inputs: a reader per camera (a thread on a stream or a file paced at the
service's speed, or a file read in lockstep with the control clock), and the frame times per lane
that the health monitor reads (stale and frozen cameras)."""

from __future__ import annotations

import logging
import math
import threading
import time
from typing import Any

import numpy as np

from signalsight.control.health import FrameStatus
from signalsight.vision.sensor import VisionSensor

__all__ = ["CameraReader", "FrameTimes"]

log = logging.getLogger(__name__)


class CameraReader:
    """One camera's frames, read in a thread and kept newest-only (a slow consumer skips)."""

    def __init__(self, name: str, source: str, fps: float, speed: float) -> None:
        self.name, self.source, self.fps, self.speed = name, source, fps, speed
        self.latest: tuple[int, np.ndarray] | None = None
        self.frames = 0
        self.error: str | None = None
        self.ended = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"camera-{name}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    # -- lockstep (a file at speed 0): the engine pulls frames up to its control time -----------
    def open_sync(self) -> None:
        from signalsight.vision.io import FrameSource

        try:
            self._source: Any = FrameSource(self.source, fps=self.fps)
            self._every = max(1, round(self._source.fps / self.fps))
            self._iter: Any = iter(self._source)
            self._pending: Any = None
        except (OSError, ValueError) as exc:
            self.error = str(exc).splitlines()[0][:200]
            self._iter = None

    def pull(self, t_s: float) -> None:
        """Take the frames of the file up to ``t_s`` (the newest is kept)."""
        while self._iter is not None:
            frame = self._pending
            if frame is None:
                frame = next(self._iter, None)
                if frame is None:
                    self._iter = None
                    self.ended = True
                    self.error = "the video file ended"
                    return
            if frame.t_s > t_s + 1e-9:
                self._pending = frame
                return
            self._pending = None
            if frame.index % self._every == 0:
                self.frames += 1
                self.latest = (self.frames, frame.image)

    def stop(self) -> None:
        self._stop.set()

    def _run(self) -> None:
        from signalsight.vision.io import FrameSource

        while not self._stop.is_set():
            try:
                source = FrameSource(self.source, fps=self.fps, max_retries=2, backoff_s=0.5)
                every = max(1, round(source.fps / self.fps)) if math.isfinite(source.fps) else 1
                started = time.monotonic()
                self.error = None
                for frame in source:
                    if self._stop.is_set():
                        break
                    if not source.stream:
                        if frame.index % every:
                            continue
                        wait = started + frame.t_s / self.speed - time.monotonic()
                        if wait > 0:
                            self._stop.wait(wait)
                    self.frames += 1
                    self.latest = (self.frames, frame.image)
                source.close()
                if not source.stream:
                    self.ended = True
                    self.error = "the video file ended"
                    return
            except (OSError, ValueError) as exc:
                self.error = str(exc).splitlines()[0][:200]
                log.warning("camera %s: %s", self.name, self.error)
                self._stop.wait(2.0)  # try again: a camera may come back


class FrameTimes:
    """The vision sensor with its cameras' frame times per lane (read by the health monitor)."""

    def __init__(self, sensor: VisionSensor, lane_camera: dict[str, str]) -> None:
        self.sensor = sensor
        self.lane_camera = lane_camera
        self.last_frame_s: dict[str, float] = {}
        self.name = "vision"

    @property
    def lanes(self) -> tuple[str, ...]:
        return self.sensor.lanes

    def read(self, t_s: float) -> Any:
        return self.sensor.read(t_s)

    def frame_status(self, t_s: float) -> dict[str, FrameStatus]:
        out = {}
        for lane, cam in self.lane_camera.items():
            last = self.last_frame_s.get(cam)
            out[lane] = FrameStatus(last, last)
        return out
