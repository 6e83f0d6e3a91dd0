"""Pixels to crossings: detector -> tracker -> lane counters, per camera and per junction.

:class:`CameraPipeline` runs one camera; :class:`JunctionPipeline` runs the junction's cameras
with one batched detector call per time step (``detector.detect_batch``). Pixels only: nothing
here imports SUMO or reads ground truth, so the same pipeline runs on rendered frames, a video
file or a live stream. It is the only detect -> track -> count path: the closed loop, ``signalsight
count`` and ``evaluate count`` all run it.

What else a run does with each frame hangs on the pipeline as an **observer**
(:data:`PipelineObserver`: ``observer(camera, frame, result)``, called after the frame is tracked
and counted): the annotated video (:class:`~signalsight.vision.io.video.AnnotatedVideo`), the MOT
export and the extra counter variants of the evaluation. Observers see the result; they cannot
change it.

Where the tracker has a second stage (ByteTrack) and the detector can score below its own
threshold (the bundled model), the pipeline asks the detector for the boxes down to the tracker's
``low_confidence`` and tells the tracker the detector's threshold (:meth:`Tracker.split_at`): the
low boxes only keep known vehicles tracked (see :mod:`signalsight.vision.track`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import supervision as sv

from signalsight.vision.count import Crossing, LaneCounter, LineZoneCounter
from signalsight.vision.detect.base import (
    Detector,
    check_frame,
    detect_batch_down_to,
    operating_threshold,
)
from signalsight.vision.track import Tracker

__all__ = ["CameraPipeline", "FrameResult", "JunctionPipeline", "PipelineObserver"]

Counter = LaneCounter | LineZoneCounter


@dataclass(frozen=True)
class FrameResult:
    """What one frame gave.

    Attributes:
        t_s: the frame's time.
        detections: the tracked detections (``tracker_id`` set, ``-1`` for unconfirmed tracks).
        crossings: vehicles counted in this frame, over all of the camera's lanes.
        totals: vehicles counted per lane since the last reset, this frame included.
    """

    t_s: float
    detections: sv.Detections
    crossings: tuple[Crossing, ...] = field(default_factory=tuple)
    totals: Mapping[str, int] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.crossings:
            out[c.lane] = out.get(c.lane, 0) + c.vehicles
        return out


PipelineObserver = Callable[[str, np.ndarray | None, FrameResult], None]
"""``observer(camera name, frame or None, result)``, after each frame is tracked and counted."""


class CameraPipeline:
    """One camera: ``process(frame, t_s) -> FrameResult``; ``reset()`` starts over.

    Args:
        detector: any backend of :mod:`signalsight.vision.detect`, or any object with the
            :class:`~signalsight.vision.detect.base.Detector` methods (evaluation feeds the
            renderer's boxes through one).
        tracker: this camera's tracker (not shared with other cameras).
        counters: the lane counters of this camera's image (distinct lane names; none: the
            pipeline only detects and tracks).
        name: the camera's name.
        observers: called with each frame's result, in order.
    """

    def __init__(
        self,
        detector: Detector,
        tracker: Tracker,
        counters: Sequence[Counter],
        *,
        name: str = "camera",
        observers: Sequence[PipelineObserver] = (),
    ) -> None:
        names = [c.name for c in counters]
        if len(set(names)) != len(names):
            raise ValueError(f"camera {name!r}: expected distinct lane names, got {names}")
        self.detector = detector
        self.tracker = tracker
        self.counters = tuple(counters)
        self.name = name
        self.observers = tuple(observers)
        self._t_prev: float | None = None
        self.track_s = 0.0  # wall seconds in the tracker (the run's time breakdown)
        self.min_score = _second_stage(detector, tracker)

    def detect_batch(self, frames: Sequence[np.ndarray]) -> list[sv.Detections]:
        """The detector's boxes for ``frames``, down to the tracker's floor where it has one."""
        return detect_batch_down_to(self.detector, frames, self.min_score)

    @property
    def totals(self) -> dict[str, int]:
        """Vehicles counted per lane since the last reset."""
        return {c.name: c.total for c in self.counters}

    def process(self, frame: np.ndarray, t_s: float) -> FrameResult:
        """Detect, track and count one frame taken at ``t_s`` (strictly increasing)."""
        check_frame(frame, name=f"camera {self.name!r} frame")
        self._check_time(t_s)
        return self.process_detections(self.detect_batch([frame])[0], frame, t_s)

    def process_detections(
        self, detections: sv.Detections, frame: np.ndarray | None, t_s: float
    ) -> FrameResult:
        """Track and count detections already computed for this camera's frame."""
        self._check_time(t_s)
        self._t_prev = t_s
        started = time.perf_counter()
        tracked = self.tracker.update(detections, frame=frame, t_s=t_s)
        self.track_s += time.perf_counter() - started
        crossings: list[Crossing] = []
        for counter in self.counters:
            crossings.extend(counter.update(tracked, t_s))
        result = FrameResult(t_s, tracked, tuple(crossings), self.totals)
        for observer in self.observers:
            observer(self.name, frame, result)
        return result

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


def _second_stage(detector: Detector, tracker: Tracker) -> float | None:
    """The score down to which ``detector`` is asked for boxes for ``tracker``'s second stage (and
    the tracker split at the detector's threshold), or None where either cannot."""
    config, threshold = tracker.config, operating_threshold(detector)
    if not config.second_stage or threshold is None or config.low_confidence is None:
        return None
    floor = float(config.low_confidence)
    if not floor < threshold:
        return None
    tracker.split_at(threshold)
    return floor


class JunctionPipeline:
    """The junction's cameras sharing one detector: ``process(frames, t_s)`` per time step.

    Args:
        cameras: camera name -> :class:`CameraPipeline`; all must hold the same detector object
            (its ``detect_batch`` runs the cameras' frames in one call).
        observers: called with each camera's result (camera by camera, in the order of
            ``cameras``) once every camera's frame of the time step is processed; besides the
            cameras' own observers.
    """

    def __init__(
        self,
        cameras: Mapping[str, CameraPipeline],
        *,
        observers: Sequence[PipelineObserver] = (),
    ) -> None:
        if not cameras:
            raise ValueError("a junction pipeline needs at least one camera, got none")
        detectors = {id(p.detector) for p in cameras.values()}
        if len(detectors) != 1:
            raise ValueError(
                f"expected every camera to share one detector object, got {len(detectors)}"
            )
        floors = {p.min_score for p in cameras.values()}
        if len(floors) != 1:
            raise ValueError(
                f"expected every camera's tracker to ask the detector for the same lowest score, "
                f"got {sorted(floors, key=str)}"
            )
        self.cameras = dict(cameras)
        self.detector = next(iter(self.cameras.values())).detector
        self.observers = tuple(observers)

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
        batch = next(iter(self.cameras.values())).detect_batch(images)
        if len(batch) != len(images):
            raise RuntimeError(
                f"detector {getattr(self.detector, 'name', '?')!r} returned {len(batch)} results "
                f"for {len(images)} frames"
            )
        results = {
            n: self.cameras[n].process_detections(d, img, t_s)
            for n, img, d in zip(names, images, batch, strict=True)
        }
        for observer in self.observers:
            for n, img in zip(names, images, strict=True):
                observer(n, img, results[n])
        return results

    @property
    def totals(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for p in self.cameras.values():
            out.update(p.totals)
        return out

    def reset(self) -> None:
        for p in self.cameras.values():
            p.reset()
