"""Multi-object tracking through the ``trackers`` library, frame-rate aware.

``create_tracker(name, fps)`` gives a :class:`Tracker` whose ``update(detections)`` returns the
detections with ``tracker_id`` (``-1`` for tracks not yet confirmed) and ``reset()`` starts over:

* ``bytetrack`` (default): ``trackers.ByteTrackTracker`` (Zhang et al. 2022);
* ``sort``: ``trackers.SORTTracker`` (Bewley et al. 2016);
* ``ocsort``: ``trackers.OCSORTTracker`` (Cao et al. 2023);
* ``deepsort``: the paper's choice in spirit (Wojke et al. 2017: Kalman filter + Hungarian
  assignment + appearance). SORT's Kalman tracklets from ``trackers``, associated on a mix of IoU
  and an appearance cue: the HSV colour histogram of the box crop, no downloaded re-id weights.

All of them take ``fps`` (5 frames/s, the paper's rate) and keep a lost track for ``lost_s``
seconds whatever the rate (the library counts its buffer in 30 fps frames; we convert). Pass the
frame's time as ``t_s`` and the trackers use real elapsed time (dropped frames predict further).

**Low-score boxes (ByteTrack's second stage).** ``bytetrack`` matches the boxes under its
confidence split to the tracks the confident ones left unmatched (the library's ``ocsort`` drops
them instead: it has no such stage): a vehicle the detector
is unsure of for a frame or two keeps its track (Zhang et al. 2022, sec. 3). That only works if the
detector hands such boxes over, and a detector filtering at its own operating threshold does not. So
a pipeline asks a detector that can score below its threshold for the boxes down to
``low_confidence`` (0.1, ByteTrack's own), and calls :meth:`Tracker.split_at` with the detector's
threshold: boxes at or above it are the first stage and may start tracks, the ones below only
continue a track, and a low box that continues no confirmed track is dropped from the output, so
what the counters and the approach view see is what the detector's threshold gave plus the low
boxes that keep a known vehicle in view. As in ByteTrack's reference code (``byte_tracker.py``: the
second ``linear_assignment`` at IoU distance 0.5), a low box continues a track only at IoU >= 0.5
(``low_min_iou``) with its predicted box; the library would take the first stage's ``min_iou``
(0.1 here, for 5 frames/s), which lets a neighbour's unsure box take a track over.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any, cast

import cv2
import numpy as np
import supervision as sv
from scipy.optimize import linear_sum_assignment
from trackers import ByteTrackTracker, OCSORTTracker, SORTTracker
from trackers.core.sort.tracklet import SORTTracklet
from trackers.core.sort.utils import _get_alive_tracklets
from trackers.utils.detections import default_confidences

from signalsight.vision.track.bytetrack import SecondStageByteTrack

__all__ = [
    "TRACKER_NAMES",
    "AppearanceSORTTracker",
    "Tracker",
    "TrackerConfig",
    "colour_histograms",
    "create_tracker",
]

TRACKER_NAMES = ("bytetrack", "sort", "ocsort", "deepsort")
_LIBRARY_FPS = 30.0  # trackers counts lost_track_buffer in frames of a 30 fps video


@dataclass(frozen=True)
class TrackerConfig:
    """Settings that change a tracker's output (recorded beside every result).

    Attributes:
        name: ``bytetrack``, ``sort``, ``ocsort`` or ``deepsort``.
        fps: frame rate of the frames fed in (> 0).
        lost_s: seconds a track without detections is kept before it is dropped.
        min_iou: minimum IoU for a detection to continue a track.
        min_frames: consecutive matched frames before a track gets an id; ``None``: the frames
            in ``confirm_s`` (at least 1: 1 at 2 fps, 2 at 5 fps, 3 at 10 fps).
        confirm_s: time to confirm a track where ``min_frames`` is ``None``.
        activation_confidence: minimum detection confidence to start a track.
        high_confidence: ByteTrack / OC-SORT split between first- and second-stage detections
            (where a pipeline sets it from the detector's threshold: :meth:`Tracker.split_at`).
        low_confidence: ``bytetrack``: the lowest score a pipeline asks the detector for, for the
            second stage (``None``: only the detector's own boxes; the other trackers have no
            second stage and ignore it).
        low_min_iou: the IoU a low box needs with a track's predicted box to continue it (0.5,
            ByteTrack's reference code).
        appearance_weight: ``deepsort`` only: weight of the colour cue against IoU, in [0, 1].
        appearance_gate: ``deepsort`` only: a pair may match on appearance with little or no
            overlap if its centres are within this many box sizes and its histograms agree.
    """

    name: str = "bytetrack"
    fps: float = 5.0
    lost_s: float = 1.0
    min_iou: float = 0.1
    min_frames: int | None = None
    confirm_s: float = 0.3
    activation_confidence: float = 0.4
    high_confidence: float = 0.5
    low_confidence: float | None = 0.1
    low_min_iou: float = 0.5
    appearance_weight: float = 0.4
    appearance_gate: float = 1.0

    def __post_init__(self) -> None:
        if self.name not in TRACKER_NAMES:
            raise ValueError(
                f"unknown tracker {self.name!r}: expected one of {', '.join(TRACKER_NAMES)}"
            )
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"tracker fps must be > 0 frames/s, got {self.fps}")
        if not (math.isfinite(self.lost_s) and self.lost_s >= 0):
            raise ValueError(f"lost_s must be >= 0 s, got {self.lost_s}")
        for name in (
            "min_iou",
            "activation_confidence",
            "high_confidence",
            "appearance_weight",
            "low_min_iou",
        ):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        if self.low_confidence is not None and not 0.0 < self.low_confidence < 1.0:
            raise ValueError(f"low_confidence must be in (0, 1) or None, got {self.low_confidence}")
        if self.min_frames is not None and (
            isinstance(self.min_frames, bool) or self.min_frames < 1
        ):
            raise ValueError(f"min_frames must be an integer >= 1, got {self.min_frames!r}")
        if not (math.isfinite(self.confirm_s) and self.confirm_s >= 0):
            raise ValueError(f"confirm_s must be >= 0 s, got {self.confirm_s}")
        if not (math.isfinite(self.appearance_gate) and self.appearance_gate >= 0):
            raise ValueError(f"appearance_gate must be >= 0, got {self.appearance_gate}")

    @property
    def confirm_frames(self) -> int:
        """Matched frames before a track gets an id."""
        if self.min_frames is not None:
            return self.min_frames
        return max(1, round(self.confirm_s * self.fps + 1e-9))

    @property
    def second_stage(self) -> bool:
        """Whether low-score boxes go to a second stage (``bytetrack`` only)."""
        return self.name == "bytetrack" and self.low_confidence is not None

    @property
    def lost_track_buffer(self) -> int:
        """``lost_s`` in the library's unit (frames at 30 fps)."""
        return round(self.lost_s * _LIBRARY_FPS)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def colour_histograms(
    frame: np.ndarray, xyxy: np.ndarray, bins: tuple[int, int] = (16, 8)
) -> np.ndarray:
    """L1-normalised hue-saturation histograms ``(N, bins[0] * bins[1])`` of the box crops.

    The inner 80 % of each box is used (less road at the corners). Empty crops give zeros.
    """
    boxes = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    out = np.zeros((len(boxes), bins[0] * bins[1]), np.float32)
    if len(boxes) == 0:
        return out
    h, w = frame.shape[:2]
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        dx, dy = 0.1 * (x2 - x1), 0.1 * (y2 - y1)
        a, b = int(max(0, x1 + dx)), int(min(w, x2 - dx))
        c, d = int(max(0, y1 + dy)), int(min(h, y2 - dy))
        if b <= a or d <= c:
            continue
        hsv = cv2.cvtColor(frame[c:d, a:b], cv2.COLOR_BGR2HSV)
        hist = cv2.calcHist([hsv], [0, 1], None, list(bins), [0, 180, 0, 256]).ravel()
        total = float(hist.sum())
        if total > 0:
            out[i] = hist / total
    return out


def _histogram_similarity(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Bhattacharyya coefficient between L1-normalised histograms: 1 = identical, 0 = disjoint."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    return np.sqrt(a) @ np.sqrt(b).T


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if len(a) == 0 or len(b) == 0:
        return np.zeros((len(a), len(b)))
    return sv.box_iou_batch(a, b)


class AppearanceSORTTracker(SORTTracker):
    """SORT's Kalman tracklets associated on IoU mixed with a colour-histogram cue (DeepSORT-like).

    Similarity of track ``i`` and detection ``j``:
    ``s = (1 - w) IoU_ij + w B_ij`` where ``B`` is the Bhattacharyya coefficient between the
    track's running histogram (exponential average) and the detection's. A pair is admissible when
    ``IoU >= min_iou``, or when the detection's centre is within ``appearance_gate`` box sizes of
    the track's predicted centre and ``B >= 0.8`` (recovers fast vehicles whose boxes no longer
    overlap at low frame rates). Hungarian assignment maximises ``s`` over admissible pairs.
    """

    tracker_id = None  # type: ignore[assignment]  # not in the library's own registry
    search_space = None  # type: ignore[assignment]  # not tunable by the library's CLI

    def __init__(self, config: TrackerConfig) -> None:
        super().__init__(
            lost_track_buffer=config.lost_track_buffer,
            frame_rate=config.fps,
            track_activation_threshold=config.activation_confidence,
            minimum_consecutive_frames=config.confirm_frames,
            minimum_iou_threshold=config.min_iou,
        )
        self.config = config
        self._features: dict[int, np.ndarray] = {}  # id(tracklet) -> histogram

    def update(
        self,
        detections: sv.Detections,
        frame: np.ndarray | None = None,
        timestamp: float | None = None,
    ) -> sv.Detections:
        if frame is None:
            raise ValueError(
                "the deepsort tracker needs the frame for its appearance cue, got None"
            )
        timing = self._predict_timing(timestamp)
        if timing.skip_update:
            return self._detections_for_skipped_update(detections)
        boxes = (
            np.asarray(detections.xyxy, dtype=np.float64).reshape(-1, 4)
            if len(detections)
            else np.zeros((0, 4))
        )
        self._predict_tracklets(self.tracks, timing)
        budget = self._lost_track_time_budget(timing, self.maximum_time_without_update)
        self._prune_lost_tracks(timing)
        feats = colour_histograms(frame, boxes)
        predicted = (
            np.array([t.get_state_bbox() for t in self.tracks]) if self.tracks else np.zeros((0, 4))
        )
        track_feats = (
            np.array([self._features.get(id(t), np.zeros(feats.shape[1])) for t in self.tracks])
            if self.tracks
            else np.zeros((0, feats.shape[1]))
        )
        iou = _iou(predicted, boxes)
        app = _histogram_similarity(track_feats, feats)
        w = self.config.appearance_weight
        sim = (1.0 - w) * iou + w * app
        if len(predicted) and len(boxes):
            pc = (predicted[:, :2] + predicted[:, 2:]) / 2.0
            dc = (boxes[:, :2] + boxes[:, 2:]) / 2.0
            size = np.maximum(predicted[:, 2:] - predicted[:, :2], 1.0).max(axis=1)
            dist = np.hypot(*(pc[:, None, :] - dc[None, :, :]).transpose(2, 0, 1))
            near = dist <= self.config.appearance_gate * size[:, None]
            admissible = (iou >= self.minimum_iou_threshold) | (near & (app >= 0.8))
        else:
            admissible = np.zeros_like(iou, dtype=bool)
        matched: list[tuple[int, int]] = []
        if admissible.any():
            rows, cols = linear_sum_assignment(np.where(admissible, sim, -1.0), maximize=True)
            matched = [(r, c) for r, c in zip(rows, cols, strict=True) if admissible[r, c]]
        det_track: dict[int, SORTTracklet] = {}
        for r, c in matched:
            t = self.tracks[r]
            t.update(boxes[c])
            old = self._features.get(id(t))
            self._features[id(t)] = feats[c] if old is None else 0.7 * old + 0.3 * feats[c]
            det_track[c] = t
        unmatched = sorted(set(range(len(boxes))) - {c for _, c in matched})
        confidences = default_confidences(detections)
        n_before = len(self.tracks)
        self._spawn_new_tracklets(confidences, boxes, unmatched)
        spawned = [k for k in unmatched if confidences[k] >= self.track_activation_threshold]
        for t, k in zip(self.tracks[n_before:], spawned, strict=True):
            self._features[id(t)] = feats[k]
        self.tracks = _get_alive_tracklets(
            self.tracks, self.minimum_consecutive_frames, self.maximum_frames_without_update, budget
        )
        alive = {id(t) for t in self.tracks}
        self._features = {k: v for k, v in self._features.items() if k in alive}
        ids = np.full(len(boxes), -1, dtype=int)
        for c, t in det_track.items():
            if t.number_of_successful_updates >= self.minimum_consecutive_frames:
                if t.tracker_id == -1:
                    t.tracker_id = self._allocate_tracker_id()
                ids[c] = t.tracker_id
        result = (
            sv.Detections.empty()
            if len(detections) == 0
            else cast(sv.Detections, detections[np.arange(len(boxes))])
        )
        result.tracker_id = ids
        return result

    def reset(self) -> None:
        super().reset()
        self._features = {}


def _library_tracker(config: TrackerConfig, *, second_stage: bool = False) -> Any:
    buffer, rate = config.lost_track_buffer, config.fps
    if config.name == "bytetrack":
        kwargs: dict[str, Any] = {
            "lost_track_buffer": buffer,
            "frame_rate": rate,
            "track_activation_threshold": config.activation_confidence,
            "minimum_consecutive_frames": config.confirm_frames,
            "minimum_iou_threshold": config.min_iou,
            "high_conf_det_threshold": config.high_confidence,
        }
        if second_stage:
            return SecondStageByteTrack(low_min_iou=config.low_min_iou, **kwargs)
        return ByteTrackTracker(**kwargs)
    if config.name == "sort":
        return SORTTracker(
            lost_track_buffer=buffer,
            frame_rate=rate,
            track_activation_threshold=config.activation_confidence,
            minimum_consecutive_frames=config.confirm_frames,
            minimum_iou_threshold=config.min_iou,
        )
    if config.name == "ocsort":
        return OCSORTTracker(
            lost_track_buffer=buffer,
            frame_rate=rate,
            minimum_consecutive_frames=config.confirm_frames,
            minimum_iou_threshold=config.min_iou,
            high_conf_det_threshold=config.high_confidence,
        )
    return AppearanceSORTTracker(config)


class Tracker:
    """One camera's tracker: ``update(detections, frame=..., t_s=...)`` and ``reset()``."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self._impl = _library_tracker(self.config)
        self._t_prev: float | None = None
        self._split: float | None = None

    def split_at(self, threshold: float) -> None:
        """Take the detector's operating threshold as the split between the first and second
        stage (and as the score a box needs to start a track); boxes under it that continue no
        confirmed track are then left out of :meth:`update`'s output (see the module).

        Raises:
            ValueError: a threshold outside (0, 1], or a tracker without a second stage.
        """
        if not self.config.second_stage:
            raise ValueError(f"tracker {self.config.name!r} has no second stage to split for")
        if not 0.0 < threshold <= 1.0:
            raise ValueError(f"expected a detector threshold in (0, 1], got {threshold!r}")
        self.config = replace(
            self.config, high_confidence=threshold, activation_confidence=threshold
        )
        self._impl = _library_tracker(self.config, second_stage=True)
        self._split = threshold

    @property
    def name(self) -> str:
        return self.config.name

    def update(
        self,
        detections: sv.Detections,
        *,
        frame: np.ndarray | None = None,
        t_s: float | None = None,
    ) -> sv.Detections:
        """Tracked copy of ``detections`` (never mutated) with ``tracker_id`` (``-1``: unconfirmed).

        Args:
            detections: this frame's boxes.
            frame: the image (needed by ``deepsort`` only).
            t_s: the frame's time; with it lost-track budgets and predictions use real time.

        Raises:
            ValueError: times that do not increase.
        """
        if t_s is not None:
            if not math.isfinite(t_s):
                raise ValueError(f"expected a finite frame time, got {t_s}")
            if self._t_prev is not None and t_s <= self._t_prev:
                raise ValueError(
                    f"expected frame times to increase, got {t_s} s after {self._t_prev} s"
                )
            self._t_prev = t_s
        if self.config.name == "deepsort":
            out = self._impl.update(detections, frame=frame, timestamp=t_s)
        else:
            out = self._impl.update(detections, timestamp=t_s)
        if out.tracker_id is None:
            out.tracker_id = np.full(len(out), -1, dtype=int)
        if self._split is not None and len(out):
            keep = (out.tracker_id >= 0) | (default_confidences(out) >= self._split)
            if not keep.all():
                out = cast("sv.Detections", out[keep])
        return out

    def reset(self) -> None:
        self._impl.reset()
        self._t_prev = None


def create_tracker(name: str = "bytetrack", fps: float = 5.0, **options: Any) -> Tracker:
    """A :class:`Tracker` by name (``bytetrack``, ``sort``, ``ocsort``, ``deepsort``).

    ``options`` are :class:`TrackerConfig` fields (``lost_s``, ``min_iou``, ...).

    >>> create_tracker("sort", fps=10).config.lost_track_buffer
    30
    """
    return Tracker(TrackerConfig(name=name, fps=fps, **options))
