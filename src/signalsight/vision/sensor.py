"""The vision sensor: junction camera frames in, stop-line counts per approach lane out.

This is the paper's measurement chain (Sec. III-C) behind the :class:`~signalsight.traffic.
measurements.Sensor` contract, so the Webster controller cannot tell it from the SUMO truth
sensor: every frame goes detector → tracker → two-sector counter (one
:class:`~signalsight.vision.pipeline.JunctionPipeline` for the four cameras), and ``read(t_s)``
returns the vehicles counted since the previous read.

It sees pixels only. Its one input is :class:`CameraFrames` (timestamp, camera names, images);
it holds no simulator handle and takes no ground truth, so a run whose truth is withheld gives
the same counts (tested).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from signalsight.traffic.measurements import Measurements, PendingCounts
from signalsight.vision.approach import ApproachEstimator, LaneRuler

if TYPE_CHECKING:  # keep this module light: run configs import VisionConfig from it
    import supervision as sv

    from signalsight.vision.detect import Detector
    from signalsight.vision.pipeline import FrameResult, JunctionPipeline

__all__ = [
    "GEOMETRIES",
    "CameraFrames",
    "MissingDetector",
    "TimedDetector",
    "ViewZone",
    "VisionConfig",
    "VisionSensor",
    "VisionTimings",
]


@dataclass(frozen=True)
class CameraFrames:
    """What the junction's cameras saw at one instant: pixels and a timestamp only.

    Attributes:
        t_s: capture time (seconds; simulation or monotonic clock).
        index: frame number, 1-based, the same for every camera.
        names: camera names, in the order of ``images``.
        images: one BGR ``uint8`` ``H x W x 3`` image per camera.
    """

    t_s: float
    index: int
    names: tuple[str, ...]
    images: tuple[np.ndarray, ...]

    def __post_init__(self) -> None:
        if len(self.names) != len(self.images):
            raise ValueError(
                f"expected one image per camera name, got {len(self.images)} images "
                f"for {len(self.names)} names"
            )
        for name, image in zip(self.names, self.images, strict=True):
            if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim != 3:
                raise ValueError(f"camera {name!r}: expected an H x W x 3 uint8 image")


GEOMETRIES = ("exact", "clicked")


@dataclass(frozen=True)
class VisionConfig:
    """How the vision sensor sees: cameras, detector, tracker, counter.

    Attributes:
        backend: detector backend (``bundled``, ``bgsub``, ``darknet``, ``onnx``).
        backend_options: constructor options of the backend (paths, thresholds), as pairs.
        tracker: ``bytetrack``, ``sort``, ``ocsort`` or ``deepsort``.
        counter: counter preset (``paper``, ``robust``, ... see ``COUNTER_PRESETS``).
        condition: lighting / weather of the rendered cameras.
        fps: camera frame rate (the paper's 5 frames/s).
        width_px: rendered frame width.
        height_px: rendered frame height.
        jitter_seed: ``None`` for a steady frame rate, else a seeded irregular one (3-10
            frames/s with bursts; see :class:`~signalsight.sim.camera_feed.SumoCameraFeed`).
        miss_rate: drop each detection with this probability (seeded; a degraded detector,
            for ablations).
        latency_s: extra delay between a frame and its processing (the sensor works on frames
            this old; for ablations).
        geometry: where the cameras' measuring geometry (sectors, queue zones, rulers) comes
            from: ``exact``, the rendered cameras' true model; ``clicked``, a calibration of
            each camera from 4 clicked road points, as a real camera has
            (:func:`~signalsight.vision.calibration.from_points.clicked_calibration`).
    """

    backend: str = "bundled"
    backend_options: tuple[tuple[str, object], ...] = ()
    tracker: str = "bytetrack"
    counter: str = "paper"
    condition: str = "day"
    fps: float = 5.0
    width_px: int = 640
    height_px: int = 360
    jitter_seed: int | None = None
    miss_rate: float = 0.0
    latency_s: float = 0.0
    geometry: str = "exact"

    def __post_init__(self) -> None:
        if self.geometry not in GEOMETRIES:
            raise ValueError(
                f"geometry must be one of {', '.join(GEOMETRIES)}, got {self.geometry!r}"
            )
        if not 0.0 <= self.miss_rate < 1.0:
            raise ValueError(f"miss_rate must be in [0, 1), got {self.miss_rate!r}")
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0):
            raise ValueError(f"latency_s must be >= 0 s, got {self.latency_s!r}")
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"camera fps must be > 0 frames/s, got {self.fps}")
        for name in ("width_px", "height_px"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 32:
                raise ValueError(f"{name} must be an integer >= 32 pixels, got {v!r}")


@dataclass(frozen=True)
class ViewZone:
    """An image region of one camera that stands for a stretch of one lane.

    Attributes:
        camera: the camera's name.
        lane_id: the lane it stands for (what ``read`` reports it under).
        polygon_px: the region, in the image (box centres inside it are on the stretch).
        kind: ``"queue"`` — count the vehicles in it (``Measurements.queue_veh``); ``"loop"`` —
            a virtual induction loop: the time since a vehicle was last in it
            (``Measurements.gap_s``); ``"detector"`` — a detector channel of the hi-res log:
            on while a box centre is in it, off when none is (:meth:`VisionSensor.take_edges`).
        ruler: on a queue zone of an approach lane, the lane's distance calibration: then
            ``read`` also reports what is seen of the approach (``Measurements.approach``).
    """

    camera: str
    lane_id: str
    polygon_px: tuple[tuple[float, float], ...]
    kind: str = "queue"
    ruler: LaneRuler | None = None
    channel: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("queue", "loop", "detector"):
            raise ValueError(f"a view zone is 'queue', 'loop' or 'detector', got {self.kind!r}")
        if (self.kind == "detector") != (self.channel is not None):
            raise ValueError(
                f"zone of lane {self.lane_id!r}: a 'detector' zone (and only one) names its "
                f"channel, got kind {self.kind!r} and channel {self.channel!r}"
            )
        if len(self.polygon_px) < 3:
            raise ValueError(
                f"zone of lane {self.lane_id!r}: expected a polygon, got {self.polygon_px}"
            )


@dataclass
class VisionTimings:
    """Wall seconds per stage, summed over a run (the feed adds ``render_s``)."""

    frames: int = 0
    detect_s: float = 0.0
    track_s: float = 0.0
    count_s: float = 0.0  # the counters, the zones, the approach view: all but detect and track


FrameObserver = Callable[[CameraFrames, Mapping[str, "FrameResult"]], None]


class _Wrapper:
    """A detector around ``self.inner``: it scores below its threshold where ``inner`` can, at
    ``inner``'s threshold (imported when asked: this module stays light)."""

    inner: Any

    @property
    def scores_below_threshold(self) -> bool:
        return self.score_threshold is not None

    @property
    def score_threshold(self) -> float | None:
        from signalsight.vision.detect.base import operating_threshold

        return operating_threshold(self.inner)

    def _inner_batch(
        self, frames: Sequence[np.ndarray], min_score: float | None
    ) -> list[sv.Detections]:
        from signalsight.vision.detect.base import detect_batch_down_to

        return detect_batch_down_to(self.inner, frames, min_score)


class TimedDetector(_Wrapper):
    """A detector that adds the wall time of its calls to ``busy_s`` (for the time breakdown)."""

    def __init__(self, inner: Detector) -> None:
        self.inner = inner
        self.name = inner.name
        self.busy_s = 0.0

    @property
    def config(self) -> object:
        return self.inner.config

    def detect(self, frame: np.ndarray) -> sv.Detections:
        started = time.perf_counter()
        try:
            return self.inner.detect(frame)
        finally:
            self.busy_s += time.perf_counter() - started

    def detect_batch(
        self, frames: Sequence[np.ndarray], *, min_score: float | None = None
    ) -> list[sv.Detections]:
        started = time.perf_counter()
        try:
            return self._inner_batch(frames, min_score)
        finally:
            self.busy_s += time.perf_counter() - started

    def reset(self) -> None:
        self.inner.reset()


class MissingDetector(_Wrapper):
    """A detector that loses each of the inner detector's boxes with probability ``rate``
    (seeded): missed detections injected through the sensor, for ablations."""

    def __init__(self, inner: Any, rate: float, seed: int = 0) -> None:
        self.inner = inner
        self.name = inner.name
        self.rate = rate
        self._seed = seed
        self.reset()

    @property
    def config(self) -> object:
        return self.inner.config

    def _drop(self, d: sv.Detections) -> sv.Detections:
        if self.rate <= 0 or len(d) == 0:
            return d
        kept = self._rng.random(len(d)) >= self.rate
        return cast("sv.Detections", d[kept])

    def detect(self, frame: np.ndarray) -> sv.Detections:
        return self._drop(self.inner.detect(frame))

    def detect_batch(
        self, frames: Sequence[np.ndarray], *, min_score: float | None = None
    ) -> list[sv.Detections]:
        return [self._drop(d) for d in self._inner_batch(frames, min_score)]

    def reset(self) -> None:
        self._rng = np.random.default_rng(self._seed)
        reset = getattr(self.inner, "reset", None)
        if reset is not None:
            reset()


class VisionSensor:
    """Counts per approach lane from camera frames.

    Args:
        pipeline: the junction's :class:`~signalsight.vision.pipeline.JunctionPipeline`.
        lanes: counter (lane) name → the approach lane id it counts (what ``read`` reports); a
            camera with one counter may name it after itself (the paper's rings).
        zones: image regions whose vehicles (queues) or last vehicle (virtual loops) ``read``
            also reports.
        on_frame: optional observer called with each frame and the pipeline's per-camera results
            (the annotated-video writer); it cannot change the counts.
        latency_s: process each frame only once a frame this much later has arrived (what a
            slow link or a busy processor does; ablations).
    """

    name = "vision"

    def __init__(
        self,
        pipeline: JunctionPipeline,
        lanes: Mapping[str, str],
        *,
        zones: Sequence[ViewZone] = (),
        on_frame: FrameObserver | None = None,
        latency_s: float = 0.0,
    ) -> None:
        if not lanes:
            raise ValueError("expected at least one counter -> lane mapping, got none")
        self.pipeline = pipeline
        self.counter_lanes = dict(lanes)
        self.on_frame = on_frame
        self.latency_s = latency_s
        self.timings = VisionTimings()
        self._zones: list[tuple[ViewZone, Any]] = []
        self._approach: dict[str, ApproachEstimator] = {}
        self.add_zones(zones)
        self.reset()

    @property
    def lanes(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self.counter_lanes.values()))

    def add_zones(self, zones: Sequence[ViewZone]) -> None:
        """Watch more image regions (e.g. virtual loops placed where SUMO's detectors are)."""
        from matplotlib.path import Path as PolygonPath

        cameras = getattr(self.pipeline, "cameras", None)
        for z in zones:
            if cameras is not None and z.camera not in cameras:
                raise ValueError(f"zone of lane {z.lane_id!r} names unknown camera {z.camera!r}")
            self._zones.append((z, PolygonPath(np.asarray(z.polygon_px, dtype=float))))
            if z.ruler is not None and z.kind == "queue":
                self._approach[z.lane_id] = ApproachEstimator(z.ruler)

    @property
    def totals(self) -> dict[str, int]:
        return dict(self._pending.totals)

    def reset(self) -> None:
        reset = getattr(self.pipeline, "reset", None)
        if reset is not None:
            reset()
        self._pending = PendingCounts(self.lanes)
        self._last_frame_s: float | None = None
        self._delayed: deque[CameraFrames] = deque()
        self._queue: dict[str, int] = {}
        self._last_on_loop: dict[str, float] = {}
        self._detector_on: dict[int, bool] = {}
        self._edges: list[tuple[float, int, bool]] = []
        for estimator in getattr(self, "_approach", {}).values():
            estimator.reset()

    def push(self, frames: CameraFrames) -> None:
        """Run one instant's frames through the pipeline and add the crossings they show."""
        if not isinstance(frames, CameraFrames):
            raise TypeError(f"VisionSensor takes CameraFrames (pixels only), got {type(frames)}")
        known = getattr(self.pipeline, "cameras", None) or self.counter_lanes
        unknown = [n for n in frames.names if n not in known]
        if unknown:
            raise ValueError(f"frames from unknown camera(s) {unknown}: expected {sorted(known)}")
        if self._last_frame_s is not None and frames.t_s < self._last_frame_s:
            raise ValueError(
                f"frame timestamps must not go backwards, got {frames.t_s} s after "
                f"{self._last_frame_s} s"
            )
        self._last_frame_s = frames.t_s
        if self.latency_s > 0:
            self._delayed.append(frames)
            while self._delayed and self._delayed[0].t_s <= frames.t_s - self.latency_s + 1e-9:
                self._process(self._delayed.popleft())
            return
        self._process(frames)

    def _process(self, frames: CameraFrames) -> None:
        started = time.perf_counter()
        detect_before, track_before = self._detect_s(), self._track_s()
        results = self.pipeline.process(
            dict(zip(frames.names, frames.images, strict=True)), frames.t_s
        )
        detect = self._detect_s() - detect_before
        track = self._track_s() - track_before
        self.timings.frames += len(frames.images)
        self.timings.detect_s += detect
        self.timings.track_s += track
        for name in frames.names:  # a merged box's crossing counts its vehicles
            for counter, n in results[name].counts().items():
                lane = self.counter_lanes.get(counter)
                if lane is None:
                    raise ValueError(f"camera {name!r}: counter {counter!r} has no lane")
                self._pending.add(lane, n)
                if n and lane in self._approach:
                    self._approach[lane].crossed(frames.t_s)
        if self._zones:
            self._watch_zones(frames, results)
        self.timings.count_s += time.perf_counter() - started - detect - track
        if self.on_frame is not None:
            self.on_frame(frames, results)

    def _detect_s(self) -> float:
        return float(getattr(self.pipeline.detector, "busy_s", 0.0))

    def _track_s(self) -> float:
        cameras = getattr(self.pipeline, "cameras", None) or {}
        return float(sum(getattr(c, "track_s", 0.0) for c in cameras.values()))

    def _watch_zones(self, frames: CameraFrames, results: Mapping[str, FrameResult]) -> None:
        from signalsight.vision.count import box_centres

        centres = {n: box_centres(results[n].detections) for n in frames.names}
        queue: dict[str, int] = {}
        occupied: dict[int, bool] = {}
        for zone, path in self._zones:
            pts = centres.get(zone.camera)
            inside = int(path.contains_points(pts).sum()) if pts is not None and len(pts) else 0
            if zone.kind == "queue":
                queue[zone.lane_id] = queue.get(zone.lane_id, 0) + inside
                estimator = self._approach.get(zone.lane_id) if zone.ruler is not None else None
                if estimator is not None and pts is not None:
                    mask = path.contains_points(pts) if len(pts) else np.zeros(0, dtype=bool)
                    ids = results[zone.camera].detections.tracker_id
                    ids = np.full(len(pts), -1) if ids is None else np.asarray(ids)
                    estimator.update(frames.t_s, pts[mask], ids[mask])
            elif zone.kind == "detector":  # one channel may be seen by more than one camera
                channel = int(zone.channel or 0)
                occupied[channel] = occupied.get(channel, False) or inside > 0
            elif inside:
                self._last_on_loop[zone.lane_id] = frames.t_s
        for channel, on in occupied.items():
            if self._detector_on.get(channel, False) != on:
                self._detector_on[channel] = on
                self._edges.append((frames.t_s, channel, on))
        self._queue = queue

    def take_edges(self) -> list[tuple[float, int, bool]]:
        """The detector zones' edges since the last call: ``(t_s, channel, on)``, in time order."""
        edges, self._edges = self._edges, []
        return edges

    def read(self, t_s: float) -> Measurements:
        if not self._zones:
            return self._pending.take(t_s)
        gap = {
            z.lane_id: max(t_s - self._last_on_loop[z.lane_id], 0.0)
            if z.lane_id in self._last_on_loop
            else math.inf
            for z, _ in self._zones
            if z.kind == "loop"
        }
        approach = {lane: e.read(t_s) for lane, e in self._approach.items()}
        return self._pending.take(t_s, queue_veh=dict(self._queue), gap_s=gap, approach=approach)
