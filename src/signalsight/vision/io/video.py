"""Video in and out around the pipeline: count a video or stream, write annotated mp4s.

:func:`count_video` runs :class:`~signalsight.vision.pipeline.CameraPipeline` over a
:class:`~signalsight.vision.io.stream.FrameSource` and writes the counts; :class:`AnnotatedVideo` is
a pipeline observer that writes each camera's frames with the lanes' sectors, the tracked boxes
and the running counts (:func:`annotate_frame`) through :class:`VideoWriter`. Pixels only: the
``signalsight count`` command and the closed loop's videos use the same pieces.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.count import (
    COUNTER_PRESETS,
    Crossing,
    FlowEstimator,
    LaneCounter,
    LaneSectors,
    LineZoneCounter,
)
from signalsight.vision.detect import Detector
from signalsight.vision.io.stream import FrameSource, is_stream
from signalsight.vision.pipeline import CameraPipeline, FrameResult
from signalsight.vision.track import TRACKER_NAMES, create_tracker

__all__ = [
    "COUNTER_CHOICES",
    "LINEZONE",
    "AnnotatedVideo",
    "CountSummary",
    "VideoWriter",
    "annotate_frame",
    "count_video",
    "make_counter",
]

log = logging.getLogger(__name__)

LINEZONE = "linezone"  # supervision's LineZone on the sectors' border
COUNTER_CHOICES = (*COUNTER_PRESETS, LINEZONE)
_COLOURS = ((0, 200, 255), (255, 160, 0), (120, 255, 120), (255, 90, 200))


def make_counter(sectors: LaneSectors, name: str) -> LaneCounter | LineZoneCounter:
    """The counter ``name`` (a preset of ``COUNTER_PRESETS`` or ``linezone``) on ``sectors``.

    Raises:
        ValueError: an unknown name.
    """
    if name == LINEZONE:
        return LineZoneCounter(sectors)
    if name not in COUNTER_PRESETS:
        raise ValueError(f"counter must be one of {', '.join(COUNTER_CHOICES)}, got {name!r}")
    return LaneCounter(sectors, COUNTER_PRESETS[name])


class VideoWriter:
    """An mp4 writer for BGR frames: PyAV (H.264, plays in browsers) or OpenCV (MPEG-4 part 2)."""

    def __init__(self, path: Path, fps: float, width: int, height: int) -> None:
        self.path = Path(path)
        self._av: Any = None
        try:
            from fractions import Fraction

            import av

            self._container = av.open(str(self.path), mode="w")
            rate = Fraction(fps).limit_denominator(1000)
            self._stream = self._container.add_stream("libx264", rate=rate)
            self._stream.width, self._stream.height = width, height
            self._stream.pix_fmt = "yuv420p"
            self._stream.options = {"crf": "23", "preset": "veryfast"}
            self._av = av
        except Exception as exc:  # no PyAV, or no libx264 in its FFmpeg
            log.info("PyAV H.264 unavailable (%s); using OpenCV mp4v", exc)
            self._cv = cv2.VideoWriter(
                str(self.path), cv2.VideoWriter.fourcc(*"mp4v"), fps, (width, height)
            )
            if not self._cv.isOpened():
                raise RuntimeError(f"cannot open a video writer for {self.path}") from exc

    def write(self, frame_bgr: np.ndarray) -> None:
        if self._av is not None:
            vf = self._av.VideoFrame.from_ndarray(frame_bgr, format="bgr24")
            for packet in self._stream.encode(vf):
                self._container.mux(packet)
        else:
            self._cv.write(frame_bgr)

    def close(self) -> None:
        if self._av is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
            self._container.close()
        else:
            self._cv.release()


def annotate_frame(
    image: np.ndarray,
    tracked: sv.Detections,
    lanes: Sequence[LaneSectors],
    totals: Mapping[str, int],
) -> np.ndarray:
    """A copy of ``image`` with the lanes' sectors and border, the tracked boxes with their ids
    (supervision's box and label annotators) and each lane's running count."""
    out = image.copy()
    for k, lane in enumerate(lanes):
        colour = _COLOURS[k % len(_COLOURS)]
        for poly, thick in ((lane.sector1_px, 1), (lane.sector2_px, 2)):
            cv2.polylines(out, [np.round(np.array(poly)).astype(np.int32)], True, colour, thick)
        a, b = lane.border_px()
        cv2.line(out, (round(a[0]), round(a[1])), (round(b[0]), round(b[1])), colour, 2)
    if len(tracked):
        keep = np.asarray(tracked.tracker_id) >= 0
        shown = cast(sv.Detections, tracked[keep])
        if len(shown):
            out = sv.BoxAnnotator(thickness=1).annotate(out, shown)
            labels = [f"#{int(i)}" for i in shown.tracker_id]  # type: ignore[union-attr]
            out = sv.LabelAnnotator(text_scale=0.35, text_padding=2).annotate(out, shown, labels)
    y = 16
    for k, (name, n) in enumerate(totals.items()):
        colour = _COLOURS[k % len(_COLOURS)]
        cv2.putText(out, f"{name}: {n}", (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3)
        cv2.putText(out, f"{name}: {n}", (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1)
        y += 18
    return out


class AnnotatedVideo:
    """Pipeline observer: one annotated mp4 per camera (sectors, tracked boxes and ids, counts).

    Each camera's file is opened at its first frame (its size) and listed in ``written``;
    ``close()`` finishes them.

    Args:
        paths: camera name -> the mp4 to write.
        fps: the frame rate written into the files.
        lanes: camera name -> the sectors drawn (those of its counters).
    """

    def __init__(
        self,
        paths: Mapping[str, Path],
        fps: float,
        lanes: Mapping[str, Sequence[LaneSectors]],
    ) -> None:
        missing = sorted(set(paths) - set(lanes))
        if missing:
            raise ValueError(f"expected the lanes of every camera with a video, none for {missing}")
        self.paths = {name: Path(p) for name, p in paths.items()}
        for path in self.paths.values():
            path.parent.mkdir(parents=True, exist_ok=True)
        self.fps = fps
        self.lanes = {name: tuple(v) for name, v in lanes.items()}
        self.written: list[Path] = []
        self._writers: dict[str, VideoWriter] = {}

    def __call__(self, camera: str, frame: np.ndarray | None, result: FrameResult) -> None:
        if frame is None:
            return
        writer = self._writers.get(camera)
        if writer is None:
            if camera not in self.paths:
                raise ValueError(
                    f"no video path for camera {camera!r}: expected one of {sorted(self.paths)}"
                )
            path = self.paths[camera]
            writer = self._writers[camera] = VideoWriter(
                path, self.fps, frame.shape[1], frame.shape[0]
            )
            self.written.append(path)
        writer.write(annotate_frame(frame, result.detections, self.lanes[camera], result.totals))

    def close(self) -> None:
        for writer in self._writers.values():
            writer.close()
        self._writers.clear()


@dataclass(frozen=True)
class CountSummary:
    """What ``signalsight count`` did."""

    source: str
    backend: str
    tracker: str
    counter: str
    fps: float
    frames: int
    duration_s: float
    totals: dict[str, int]
    files: dict[str, str]
    wall_s: float
    reconnects: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "wall_s": round(self.wall_s, 2)}


def count_video(
    source: str | Path,
    lanes: Sequence[LaneSectors],
    *,
    backend: str = "bundled",
    tracker: str = "bytetrack",
    counter: str = "robust",
    fps: float | None = None,
    interval_s: float = 60.0,
    out: Path | None = None,
    video: bool = True,
    max_frames: int | None = None,
    on_frame: Callable[[int, int | None], None] | None = None,
    detector: Detector | None = None,
) -> CountSummary:
    """Count the vehicles crossing each lane's sectors in a video file or stream.

    Writes to ``out`` (when given): ``counts.csv`` (per lane per interval: count and flow),
    ``crossings.csv`` (every counted vehicle), ``annotated.mp4`` (unless ``video`` is False),
    ``summary.json``.

    Args:
        source: file path or stream URL.
        lanes: the lanes' sectors.
        backend: detector backend (``signalsight.vision.detect``).
        tracker: tracker name.
        counter: counter preset (``COUNTER_PRESETS``) or ``linezone``.
        fps: processing rate: a file with a higher rate is subsampled to about this; the rate
            to assume for a file without one.
        interval_s: length of the counting intervals in ``counts.csv``.
        max_frames: stop after this many processed frames (streams run until interrupted).
        on_frame: called with the frames processed so far and the expected total (or None).
        detector: an already built detector (overrides ``backend``).

    Raises:
        ValueError, OSError: bad input (see :class:`~signalsight.vision.io.stream.FrameSource`).
    """
    if not lanes:
        raise ValueError("expected at least one --lane or a --lanes file, got none")
    names = [lane.name for lane in lanes]
    if len(set(names)) != len(names):
        raise ValueError(f"expected distinct lane names, got {names}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be > 0 frames/s, got {fps}")
    if not (math.isfinite(interval_s) and interval_s > 0):
        raise ValueError(f"--interval must be > 0 s, got {interval_s}")
    if tracker not in TRACKER_NAMES:
        raise ValueError(f"--tracker must be one of {', '.join(TRACKER_NAMES)}, got {tracker!r}")
    if counter not in COUNTER_CHOICES:
        raise ValueError(f"--counter must be one of {', '.join(COUNTER_CHOICES)}, got {counter!r}")
    t0 = time.perf_counter()
    probe = FrameSource(source, fps=fps)
    every = 1
    if fps is not None and not probe.stream and probe.source_fps > fps * 1.01:
        every = max(1, round(probe.source_fps / fps))
    src = probe
    if every != 1:
        probe.close()
        src = FrameSource(source, fps=fps, every=every)
    rate = src.fps if math.isfinite(src.fps) else (fps or 5.0)
    if detector is None:
        from signalsight.vision.detect import create_detector

        detector = (
            create_detector(backend, fps_hz=rate)
            if backend == "bgsub"
            else create_detector(backend)
        )
    counters = [make_counter(lane, counter) for lane in lanes]
    videos = None
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        if video:
            videos = AnnotatedVideo({"video": out / "annotated.mp4"}, rate, {"video": lanes})
    pipeline = CameraPipeline(
        detector,
        create_tracker(tracker, fps=rate),
        counters,
        name="video",
        observers=[videos] if videos is not None else [],
    )
    flows = FlowEstimator(names)
    rows: list[Crossing] = []
    files: dict[str, str] = {}
    total = (
        None if src.stream else max(1, -(-src.frame_count // every)) if src.frame_count else None
    )
    if max_frames is not None:
        total = min(total, max_frames) if total else max_frames
    frames = 0
    last_t = 0.0
    try:
        for frame in src:
            result = pipeline.process(frame.image, frame.t_s)
            flows.add(result.crossings)
            rows.extend(result.crossings)
            frames += 1
            last_t = frame.t_s
            if on_frame is not None:
                on_frame(frames, total)
            if max_frames is not None and frames >= max_frames:
                break
    finally:
        if videos is not None:
            videos.close()
    if frames == 0:
        raise ValueError(f"no frame could be read from {source}")
    duration = last_t + 1.0 / rate
    if out is not None:
        if videos is not None and videos.written:
            files["video"] = str(videos.written[0])
        _write_counts(out / "counts.csv", flows, names, duration, interval_s)
        with open(out / "crossings.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["t_s", "lane", "tracker_id", "vehicles", "reason"])
            for c in rows:
                w.writerow([f"{c.t_s:.3f}", c.lane, c.tracker_id, c.vehicles, c.reason])
        files["counts"] = str(out / "counts.csv")
        files["crossings"] = str(out / "crossings.csv")
    summary = CountSummary(
        source=str(source),
        backend=getattr(detector, "name", backend),
        tracker=tracker,
        counter=counter,
        fps=rate,
        frames=frames,
        duration_s=round(duration, 3),
        totals={lane: flows.total(lane) for lane in names},
        files=files,
        wall_s=time.perf_counter() - t0,
        reconnects=src.reconnects if is_stream(source) else 0,
    )
    if out is not None:
        (out / "summary.json").write_text(json.dumps(summary.to_dict(), indent=2), encoding="utf-8")
    return summary


def _write_counts(
    path: Path, flows: FlowEstimator, names: Sequence[str], duration_s: float, interval_s: float
) -> None:
    """``counts.csv``: per interval and lane the vehicles counted and the flow (veh/s)."""
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["interval_start_s", "interval_end_s", "lane", "count", "flow_veh_s"])
        for win in flows.intervals(-1e-9, duration_s, interval_s):
            for lane_name in names:
                n = win.counts[lane_name]
                w.writerow(
                    [
                        f"{max(0.0, win.start_s):.3f}",
                        f"{win.end_s:.3f}",
                        lane_name,
                        n,
                        f"{n / win.duration_s:.5f}",
                    ]
                )
