"""Pixels to crossings: detector -> tracker -> lane counters, per camera and per junction.

:class:`CameraPipeline` runs one camera; :class:`JunctionPipeline` runs the junction's cameras
with one batched detector call per time step (``detector.detect_batch``). Pixels only: nothing
here imports SUMO or reads ground truth, so the same pipeline runs on rendered frames, a video
file or a live stream.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import supervision as sv

from signalsight.vision.count import Crossing, LaneCounter, LineZoneCounter
from signalsight.vision.detect.base import Detector, check_frame
from signalsight.vision.track import Tracker

__all__ = ["CameraPipeline", "FrameResult", "JunctionPipeline"]

Counter = LaneCounter | LineZoneCounter


@dataclass(frozen=True)
class FrameResult:
    """What one frame gave.

    Attributes:
        t_s: the frame's time.
        detections: the tracked detections (``tracker_id`` set, ``-1`` for unconfirmed tracks).
        crossings: vehicles counted in this frame, over all of the camera's lanes.
    """

    t_s: float
    detections: sv.Detections
    crossings: tuple[Crossing, ...] = field(default_factory=tuple)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.crossings:
            out[c.lane] = out.get(c.lane, 0) + c.vehicles
        return out


class CameraPipeline:
    """One camera: ``process(frame, t_s) -> FrameResult``; ``reset()`` starts over.

    Args:
        detector: any backend of :mod:`signalsight.vision.detect`.
        tracker: this camera's tracker (not shared with other cameras).
        counters: the lane counters of this camera's image (distinct lane names).
        name: the camera's name.
    """

    def __init__(
        self,
        detector: Detector,
        tracker: Tracker,
        counters: Sequence[Counter],
        *,
        name: str = "camera",
    ) -> None:
        names = [c.name for c in counters]
        if len(set(names)) != len(names):
            raise ValueError(f"camera {name!r}: expected distinct lane names, got {names}")
        self.detector = detector
        self.tracker = tracker
        self.counters = tuple(counters)
        self.name = name
        self._t_prev: float | None = None

    @property
    def totals(self) -> dict[str, int]:
        """Vehicles counted per lane since the last reset."""
        return {c.name: c.total for c in self.counters}

    def process(self, frame: np.ndarray, t_s: float) -> FrameResult:
        """Detect, track and count one frame taken at ``t_s`` (strictly increasing)."""
        check_frame(frame, name=f"camera {self.name!r} frame")
        self._check_time(t_s)
        return self.process_detections(self.detector.detect(frame), frame, t_s)

    def process_detections(
        self, detections: sv.Detections, frame: np.ndarray | None, t_s: float
    ) -> FrameResult:
        """Track and count detections already computed for this camera's frame."""
        self._check_time(t_s)
        self._t_prev = t_s
        tracked = self.tracker.update(detections, frame=frame, t_s=t_s)
        crossings: list[Crossing] = []
        for counter in self.counters:
            crossings.extend(counter.update(tracked, t_s))
        return FrameResult(t_s, tracked, tuple(crossings))

    def _check_time(self, t_s: float) -> None:
        if self._t_prev is not None and not t_s > self._t_prev:
            raise ValueError(
                f"camera {self.name!r}: expected frame times to increase, got {t_s} s after "
                f"{self._t_prev} s"
            )

    def reset(self) -> None:
        self.tracker.reset()
        for c in self.counters:
            c.reset()
        self._t_prev = None
        reset = getattr(self.detector, "reset", None)
        if reset is not None:
            reset()


class JunctionPipeline:
    """The junction's cameras sharing one detector: ``process(frames, t_s)`` per time step.

    Args:
        cameras: camera name -> :class:`CameraPipeline`; all must hold the same detector object
            (its ``detect_batch`` runs the cameras' frames in one call).
    """

    def __init__(self, cameras: Mapping[str, CameraPipeline]) -> None:
        if not cameras:
            raise ValueError("a junction pipeline needs at least one camera, got none")
        detectors = {id(p.detector) for p in cameras.values()}
        if len(detectors) != 1:
            raise ValueError(
                f"expected every camera to share one detector object, got {len(detectors)}"
            )
        self.cameras = dict(cameras)
        self.detector = next(iter(self.cameras.values())).detector

    def process(self, frames: Mapping[str, np.ndarray], t_s: float) -> dict[str, FrameResult]:
        """One frame per camera (same keys as ``cameras``) taken at ``t_s``.

        Raises:
            ValueError: missing or unknown cameras, bad frames, times that do not increase.
        """
        if set(frames) != set(self.cameras):
            raise ValueError(
                f"expected frames for cameras {sorted(self.cameras)}, got {sorted(frames)}"
            )
        names = list(self.cameras)
        images = [check_frame(frames[n], name=f"camera {n!r} frame") for n in names]
        for n in names:
            self.cameras[n]._check_time(t_s)
        batch = self.detector.detect_batch(images)
        if len(batch) != len(images):
            raise RuntimeError(
                f"detector {getattr(self.detector, 'name', '?')!r} returned {len(batch)} results "
                f"for {len(images)} frames"
            )
        return {
            n: self.cameras[n].process_detections(d, img, t_s)
            for n, img, d in zip(names, images, batch, strict=True)
        }

    @property
    def totals(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for p in self.cameras.values():
            out.update(p.totals)
        return out

    def reset(self) -> None:
        for p in self.cameras.values():
            p.reset()
