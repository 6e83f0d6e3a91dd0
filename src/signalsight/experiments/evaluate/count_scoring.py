"""``evaluate count``'s pieces that need no SUMO: truth in place of detections, scores, results.

* ``truth-boxes`` / ``truth-noisy``: the renderer's visible boxes (or those boxes with seeded
  misses, jitter and merges) fed to the vision pipeline through :class:`TruthDetector`, so that
  tracking and counting are measured apart from detection. Evaluation only, never control.
* Scoring one lane against its true stop-line crossings (:func:`score_lane`, in a scoring window
  whose ends lie in gaps between crossings: :func:`scoring_window`).
* The evaluation's configuration (:class:`CountingConfig`) and results (:class:`ResultRow`,
  :class:`CountingReport`).
"""

from __future__ import annotations

import itertools
import math
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import supervision as sv

from signalsight.vision.count import Crossing
from signalsight.vision.io import COUNTER_CHOICES
from signalsight.vision.track import TRACKER_NAMES

__all__ = [
    "DEFAULT_COUNTERS",
    "TRUTH_BOXES",
    "TRUTH_DETECTORS",
    "TRUTH_NOISY",
    "CountingConfig",
    "CountingReport",
    "LaneScore",
    "ResultRow",
    "TruthDetector",
    "noisy_truth_detections",
    "score_lane",
    "scoring_window",
    "truth_box_detections",
]

TRUTH_BOXES = "truth-boxes"
TRUTH_NOISY = "truth-noisy"
TRUTH_DETECTORS = (TRUTH_BOXES, TRUTH_NOISY)
DEFAULT_COUNTERS = COUNTER_CHOICES


# --- ground truth in place of detections (evaluation only) ------------------------------------


def truth_box_detections(objects: Sequence[Any], *, min_visibility: float = 0.3) -> sv.Detections:
    """The renderer's visible boxes as detections: the *ground-truth-box* "detector".

    Evaluation only (isolates tracking and counting from detection); never used by control.
    Vehicles less than ``min_visibility`` visible are left out, as a detector would miss them.
    """
    keep = [o for o in objects if o.visibility >= min_visibility]
    if not keep:
        d = sv.Detections.empty()
        d.data["class_name"] = np.array([], dtype=str)
        return d
    return sv.Detections(
        xyxy=np.array([o.box_xyxy for o in keep], dtype=np.float32),
        confidence=np.ones(len(keep), dtype=np.float32),
        class_id=np.zeros(len(keep), dtype=int),
        data={"class_name": np.array(["car"] * len(keep))},
    )


def noisy_truth_detections(
    objects: Sequence[Any],
    rng: np.random.Generator,
    *,
    min_visibility: float = 0.3,
    drop: float = 0.15,
    jitter: float = 0.04,
    merge: float = 0.5,
) -> sv.Detections:
    """Ground-truth boxes made imperfect in a controlled, seeded way: ``truth-noisy``.

    Each box is missed with probability ``drop``, its corners move by a normal error of
    ``jitter`` times its size, and two boxes overlapping with IoU > 0.2 are merged into one with
    probability ``merge`` (a queue seen along the lane). Evaluation only: it stresses the
    tracker and counter with the failure modes of real detectors at known rates.
    """
    keep = [o for o in objects if o.visibility >= min_visibility and rng.random() >= drop]
    boxes = [np.array(o.box_xyxy, dtype=np.float64) for o in keep]
    merged: list[np.ndarray] = []
    used = [False] * len(boxes)
    for i, a in enumerate(boxes):
        if used[i]:
            continue
        box = a.copy()
        for j in range(i + 1, len(boxes)):
            if not used[j] and _iou_pair(box, boxes[j]) > 0.2 and rng.random() < merge:
                b = boxes[j]
                box = np.array(
                    [min(box[0], b[0]), min(box[1], b[1]), max(box[2], b[2]), max(box[3], b[3])]
                )
                used[j] = True
        used[i] = True
        merged.append(box)
    if not merged:
        return truth_box_detections([])
    xyxy = np.array(merged)
    size = np.repeat(xyxy[:, 2:] - xyxy[:, :2], 2, axis=0).reshape(-1, 4)
    xyxy = xyxy + rng.normal(0.0, jitter, xyxy.shape) * size
    xyxy[:, 2:] = np.maximum(xyxy[:, 2:], xyxy[:, :2] + 1.0)
    n = len(xyxy)
    return sv.Detections(
        xyxy=xyxy.astype(np.float32),
        confidence=rng.uniform(0.5, 1.0, n).astype(np.float32),
        class_id=np.zeros(n, dtype=int),
        data={"class_name": np.array(["car"] * n)},
    )


def _iou_pair(a: np.ndarray, b: np.ndarray) -> float:
    w = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    h = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


@dataclass(frozen=True)
class TruthConfig:
    """What decides a truth "detector"'s output."""

    noisy: bool
    min_visibility: float
    seed: int


class TruthDetector:
    """The renderer's boxes of the frame about to be processed, as a detector (evaluation only).

    ``show(objects, index)`` hands it the truth of frame ``index`` (1-based) of this camera;
    ``detect(frame)`` then returns those boxes (``truth-boxes``) or, for ``truth-noisy``, those
    boxes made imperfect with a generator seeded by (seed, camera, frame index), so every
    pipeline fed the same frame gets the same boxes. The pixels are not looked at.

    Args:
        name: ``truth-boxes`` or ``truth-noisy``.
        camera: the camera whose truth it is shown.
        seed: the scene seed (``truth-noisy``).
        min_visibility: vehicles less visible are left out, as a detector would miss them.
    """

    def __init__(self, name: str, camera: str, *, seed: int, min_visibility: float) -> None:
        if name not in TRUTH_DETECTORS:
            raise ValueError(f"expected one of {', '.join(TRUTH_DETECTORS)}, got {name!r}")
        self.name = name
        self.camera = camera
        self._config = TruthConfig(name == TRUTH_NOISY, min_visibility, seed)
        self._objects: Sequence[Any] | None = None
        self._index = 0

    @property
    def config(self) -> TruthConfig:
        return self._config

    def show(self, objects: Sequence[Any], index: int) -> None:
        """The truth (``ObjectTruth``s) of this camera's frame ``index``, about to be processed."""
        self._objects = objects
        self._index = index

    def detect(self, frame: np.ndarray) -> sv.Detections:
        if self._objects is None:
            raise RuntimeError(f"{self.name} on camera {self.camera!r}: no frame truth shown yet")
        c = self._config
        if c.noisy:
            rng = np.random.default_rng([c.seed, zlib.crc32(self.camera.encode()), self._index])
            return noisy_truth_detections(self._objects, rng, min_visibility=c.min_visibility)
        return truth_box_detections(self._objects, min_visibility=c.min_visibility)

    def detect_batch(self, frames: Sequence[np.ndarray]) -> list[sv.Detections]:
        if len(frames) != 1:
            raise ValueError(f"{self.name} holds one frame's truth, got {len(frames)} frames")
        return [self.detect(frames[0])]

    def reset(self) -> None:
        self._objects = None
        self._index = 0


# --- scoring ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LaneScore:
    """Counting of one lane over its scoring window."""

    lane: str
    seed: int
    window_s: tuple[float, float]
    true: int
    counted: int
    over: int
    under: int

    @property
    def accuracy(self) -> float:
        return 1.0 - abs(self.counted - self.true) / self.true if self.true else math.nan


def scoring_window(
    truth_times_s: Sequence[float], duration_s: float, *, gap_s: float = 6.0, warmup_s: float = 3.0
) -> tuple[float, float]:
    """The lane's scoring window: first and last cut in a gap >= ``gap_s`` between crossings.

    Cuts are gap midpoints at least ``warmup_s`` from either end of the sequence. Falls back to
    the whole sequence where fewer than two such gaps exist.

    >>> scoring_window([10.0, 11.0, 30.0, 31.0, 50.0], 60.0)
    (5.0, 55.0)
    """
    bounds = [0.0, *sorted(truth_times_s), duration_s]
    cuts = [
        (a + b) / 2.0
        for a, b in itertools.pairwise(bounds)
        if b - a >= gap_s and warmup_s <= (a + b) / 2.0 <= duration_s - warmup_s
    ]
    if len(cuts) < 2:
        return 0.0, duration_s
    return cuts[0], cuts[-1]


def score_lane(
    lane: str,
    seed: int,
    truth_times_s: Sequence[float],
    counted: Sequence[Crossing],
    duration_s: float,
    *,
    gap_s: float = 6.0,
    warmup_s: float = 3.0,
    lag_s: tuple[float, float] = (-2.0, 4.0),
) -> LaneScore:
    """Score one lane's counted crossings against its true stop-line crossings.

    Over-counts: counted vehicles left after matching each to an unmatched true crossing whose
    time is within ``lag_s`` before it (greedy, in time order); under-counts: true ones left.
    """
    a, b = scoring_window(truth_times_s, duration_s, gap_s=gap_s, warmup_s=warmup_s)
    truth = sorted(t for t in truth_times_s if a < t <= b)
    units = sorted(c.t_s for c in counted if a < c.t_s <= b for _ in range(c.vehicles))
    used = [False] * len(truth)
    over = 0
    for t in units:
        match = None
        for k, tt in enumerate(truth):
            if not used[k] and lag_s[0] <= t - tt <= lag_s[1]:
                match = k
                break
        if match is None:
            over += 1
        else:
            used[match] = True
    return LaneScore(lane, seed, (a, b), len(truth), len(units), over, used.count(False))


# --- evaluation configuration and results -------------------------------------------------------


@dataclass(frozen=True)
class CountingConfig:
    """What ``evaluate count`` runs (every combination of the lists).

    Attributes:
        fps: frame rates; each must divide the highest one (frames are subsampled from it).
        conditions: renderer conditions (``day``, ``dusk``, ``night``, ``rain``, ``fog``).
        detectors: detector backends, ``truth-boxes`` (the renderer's boxes) or ``truth-noisy``
            (the renderer's boxes with seeded misses, jitter and merges).
        trackers: tracker names.
        counters: counter presets (``COUNTER_PRESETS``) and/or ``linezone``.
        seeds: eval seeds (``signalsight.vision.render.labels.EVAL_SEEDS``).
        duration_s: filmed seconds per seed (after ``warmup_s``).
        warmup_s: simulated seconds before filming starts (queues form).
        truth_min_visibility: visibility below which ``truth-boxes`` leaves a vehicle out.
        gap_s: smallest gap between true crossings where a scoring window may end.
        score_from_s: filmed seconds before a scoring window may start (trackers and the
            background model of ``bgsub`` warm up), the same for every detector.
    """

    fps: tuple[float, ...] = (2.0, 5.0, 10.0)
    conditions: tuple[str, ...] = ("day",)
    detectors: tuple[str, ...] = (TRUTH_BOXES,)
    trackers: tuple[str, ...] = ("bytetrack",)
    counters: tuple[str, ...] = DEFAULT_COUNTERS
    seeds: tuple[int, ...] = (0,)
    duration_s: float = 120.0
    warmup_s: float = 30.0
    truth_min_visibility: float = 0.3
    gap_s: float = 6.0
    score_from_s: float = 12.0

    def __post_init__(self) -> None:
        from signalsight.vision.render import CONDITION_NAMES, check_split

        if not self.fps:
            raise ValueError("expected at least one frame rate, got none")
        for f in self.fps:
            if not (math.isfinite(f) and f > 0):
                raise ValueError(f"fps must be > 0 frames/s, got {f}")
        base = max(self.fps)
        for f in self.fps:
            k = base / f
            if abs(k - round(k)) > 1e-6:
                raise ValueError(
                    f"each fps must divide the highest ({base:g}) so frames can be subsampled, "
                    f"got {f:g}"
                )
        if base > 10.0 + 1e-9:
            raise ValueError(f"fps above 10 frames/s needs SUMO steps < 0.1 s, got {base:g}")
        for c in self.conditions:
            if c not in CONDITION_NAMES:
                raise ValueError(
                    f"condition must be one of {', '.join(CONDITION_NAMES)}, got {c!r}"
                )
        for t in self.trackers:
            if t not in TRACKER_NAMES:
                raise ValueError(f"tracker must be one of {', '.join(TRACKER_NAMES)}, got {t!r}")
        for c in self.counters:
            if c not in DEFAULT_COUNTERS:
                raise ValueError(f"counter must be one of {', '.join(DEFAULT_COUNTERS)}, got {c!r}")
        for s in self.seeds:
            check_split(s, "eval")
        if not self.seeds or not self.conditions or not self.detectors or not self.trackers:
            raise ValueError("expected at least one seed, condition, detector and tracker")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration_s}")
        if not (math.isfinite(self.warmup_s) and self.warmup_s >= 0):
            raise ValueError(f"warmup must be >= 0 s, got {self.warmup_s}")

    @property
    def base_fps(self) -> float:
        return max(self.fps)


@dataclass(frozen=True)
class ResultRow:
    """One (fps, condition, detector, tracker, counter) over every seed and lane."""

    fps: float
    condition: str
    detector: str
    tracker: str
    counter: str
    true: int
    counted: int
    accuracy: float
    over: int
    under: int
    hota: float
    mota: float
    idf1: float
    id_switches: int
    lanes: tuple[LaneScore, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["lanes"] = [
            {**asdict(s), "accuracy": _round(s.accuracy), "window_s": list(s.window_s)}
            for s in self.lanes
        ]
        for k in ("accuracy", "hota", "mota", "idf1"):
            d[k] = _round(d[k])
        return d


def _round(v: float) -> float | None:
    return None if v is None or not math.isfinite(v) else round(float(v), 5)


@dataclass(frozen=True)
class CountingReport:
    config: CountingConfig
    rows: tuple[ResultRow, ...]
    wall_s: float
    frames: int = 0

    def to_dict(self) -> dict[str, Any]:
        cfg = asdict(self.config)
        return {
            "results": [r.to_dict() for r in self.rows],
            "config": cfg,
            "wall_s": round(self.wall_s, 2),
            "frames_rendered": self.frames,
            "accuracy_definition": "1 - sum_lanes |counted - true| / sum_lanes true, within each "
            "lane's scoring window",
        }
