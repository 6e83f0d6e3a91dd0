"""``signalsight count`` (any video or stream) and ``signalsight evaluate count`` (rendered truth).

Evaluation (``evaluate_counting``): for each eval seed one SUMO run of the two-ring map (fixed-time
control, vehicle amounts from :func:`signalsight.sim.dataset.scene_spec`) is recorded once and
filmed by the four junction cameras under each condition at the highest requested frame rate;
lower rates take every k-th frame. Each (frame rate, detector, tracker) gets one tracker per camera
whose tracks feed every counter variant side by side (the paper's counter, its ablations and
robustness options, supervision's LineZone), so all counters see the same tracks.

* Tracking: HOTA, MOTA, IDF1 and id switches by ``trackers.eval`` against the renderer's MOT
  ground truth. ``trackers.eval`` scores MOT class 1 only (TrackEval's pedestrian convention)
  and treats class 8 as a distractor, so the ground truth is rewritten for it: a vehicle that is a
  detection *target* (:func:`signalsight.vision.labels.is_target`: >= 50 % visible, >= 1/45 of the
  frame tall) becomes class 1, any other visible vehicle class 8 (a track on it is no error).
* Counting: true = the renderer's stop-line crossings of the camera's lane (front bumper, every
  SUMO step). The counter fires later (when the box centre passes the sector border) so the
  comparison uses a *scoring window* per lane whose ends lie in gaps of at least ``gap_s`` between
  true crossings (red phases): no vehicle is mid-crossing at either end. Accuracy per lane
  ``1 - |counted - true| / true``; overall ``1 - sum |counted - true| / sum true`` (errors of
  different lanes do not cancel). Over- and under-counts come from matching counted to true
  crossings in time (a count may lag its crossing by up to ``lag_s``).
"""

from __future__ import annotations

import csv
import itertools
import json
import logging
import math
import sys
import tempfile
import time
import zlib
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Annotated, Any, cast

import numpy as np
import supervision as sv
import typer

from signalsight.vision.count import (
    COUNTER_PRESETS,
    Crossing,
    LaneCounter,
    LaneSectors,
    LineZoneCounter,
    lane_sectors_from_mapping,
    parse_lane_spec,
    sectors_for_lane,
)
from signalsight.vision.track import TRACKER_NAMES, TrackerConfig

log = logging.getLogger(__name__)

__all__ = [
    "CountingConfig",
    "CountingReport",
    "ResultRow",
    "annotate_frame",
    "count_video",
    "evaluate_counting",
    "load_lanes",
    "noisy_truth_detections",
    "register",
    "score_lane",
    "truth_box_detections",
]

TRUTH_BOXES = "truth-boxes"
TRUTH_NOISY = "truth-noisy"
LINEZONE = "linezone"
DEFAULT_COUNTERS = (*COUNTER_PRESETS, LINEZONE)
MOT_SCORED_CLASS = 1  # trackers.eval scores class 1 only (TrackEval's MOT convention)
MOT_DISTRACTOR_CLASS = 8  # ... and ignores tracks matched to class 8 ("distractor")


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
        seeds: eval seeds (``signalsight.vision.labels.EVAL_SEEDS``).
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
        from signalsight.vision.labels import check_split
        from signalsight.vision.render import CONDITIONS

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
            if c not in CONDITIONS:
                raise ValueError(f"condition must be one of {', '.join(CONDITIONS)}, got {c!r}")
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


# --- the evaluation -----------------------------------------------------------------------------


@dataclass
class _Combo:
    """State of one (fps, detector, tracker) over one seed and condition."""

    fps: float
    detector: str
    tracker: str
    trackers: dict[str, Any]  # camera -> Tracker
    counters: dict[str, list[tuple[str, Any]]]  # camera -> [(variant, counter)]
    mot: dict[str, list[str]] = field(default_factory=dict)
    crossings: dict[tuple[str, str], list[Crossing]] = field(default_factory=dict)


def _record_run(seed: int, duration_s: float, warmup_s: float, step_s: float):
    """One seeded SUMO run: the camera rig and the vehicle poses at every step after warm-up."""
    from signalsight.sim.cameras import build_camera_rig, vehicle_poses
    from signalsight.sim.dataset import scene_spec
    from signalsight.sim.network import JUNCTION_ID, build_two_ring_network
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario

    spec = scene_spec(seed, pose_jitter=False)
    workdir = Path(tempfile.mkdtemp(prefix="signalsight-count-"))
    network = build_two_ring_network(workdir)
    names = {a.lane_id: a.name for a in network.approaches}
    rig = build_camera_rig(network.net_file, JUNCTION_ID, lane_names=names)
    steps: list[tuple[float, list]] = []

    def on_step(t_s: float, sumo: ModuleType) -> None:
        if t_s + 1e-9 >= warmup_s:
            steps.append(
                (
                    round(t_s - warmup_s, 6),
                    vehicle_poses(sumo, seed=spec.render_seed, near_xy_m=rig.junction_xy_m),
                )
            )

    run_ring(
        RingScenario(spec.left, spec.right),
        network,
        RunConfig(
            controller="fixed", duration_s=warmup_s + duration_s + step_s, step_s=step_s, seed=seed
        ),
        workdir=workdir,
        on_step=on_step,
    )
    return rig, spec, steps


STATEFUL_DETECTORS = ("bgsub",)  # one instance per camera and frame rate


def _make_detector(name: str, fps: float) -> Any:
    if name in (TRUTH_BOXES, TRUTH_NOISY):
        return None
    from signalsight.vision.detect import create_detector

    if name == "bgsub":
        return create_detector(name, fps_hz=fps)
    return create_detector(name)


def _counters_for(sectors: LaneSectors, names: Sequence[str]) -> list[tuple[str, Any]]:
    """One counter per variant name, all on the same lane."""
    return [
        (n, LineZoneCounter(sectors) if n == LINEZONE else LaneCounter(sectors, COUNTER_PRESETS[n]))
        for n in names
    ]


class _Filming:
    """Feeds each rendered frame of one seed and condition to every (fps, detector, tracker)."""

    def __init__(
        self,
        config: CountingConfig,
        rig: Any,
        sectors: dict[str, LaneSectors],
        strides: dict[float, int],
        seed: int,
    ) -> None:
        from signalsight.vision.track import Tracker

        self.config = config
        self.seed = seed
        self.strides = strides
        self.recorder: Any = None
        base = config.base_fps
        shared = {
            d: _make_detector(d, base) for d in config.detectors if d not in STATEFUL_DETECTORS
        }
        # a stateful detector (background model) needs one instance per camera and rate
        self.detector_of = {
            (f, d, c.name): shared[d] if d in shared else _make_detector(d, f)
            for f in config.fps
            for d in config.detectors
            for c in rig.cameras
        }
        self.combos = [
            _Combo(
                f,
                d,
                trk,
                {c.name: Tracker(TrackerConfig(name=trk, fps=f)) for c in rig.cameras},
                {c.name: _counters_for(sectors[c.name], config.counters) for c in rig.cameras},
            )
            for f in config.fps
            for d in config.detectors
            for trk in config.trackers
        ]
        self.truth_mot: dict[tuple[float, str], list[str]] = {}
        self._cache: dict[tuple[int, str], tuple[int, sv.Detections]] = {}

    def on_frame(self, camera: Any, index: int, t_s: float, frame: Any) -> None:
        from signalsight.vision.labels import is_target

        log_ = self.recorder.logs[camera.name]
        truth = log_.frames[-1]
        height = frame.image.shape[0]
        for f, stride in self.strides.items():
            if (index - 1) % stride:
                continue
            sub = (index - 1) // stride + 1
            lines = self.truth_mot.setdefault((f, camera.name), [])
            for o in truth.objects:
                cls = (
                    MOT_SCORED_CLASS
                    if is_target(o, image_height_px=height)
                    else MOT_DISTRACTOR_CLASS
                )
                lines.append(_mot_row(sub, log_.track_id(o.vehicle_id), o.box_xyxy, cls))
        for combo in self.combos:
            stride = self.strides[combo.fps]
            if (index - 1) % stride:
                continue
            sub = (index - 1) // stride + 1
            det = self.detector_of[(combo.fps, combo.detector, camera.name)]
            if combo.detector == TRUTH_NOISY:
                rng = np.random.default_rng([self.seed, zlib.crc32(camera.name.encode()), index])
                dets = noisy_truth_detections(
                    truth.objects, rng, min_visibility=self.config.truth_min_visibility
                )
            elif det is None:
                dets = truth_box_detections(
                    truth.objects, min_visibility=self.config.truth_min_visibility
                )
            else:
                key = (id(det), camera.name)
                if key not in self._cache or self._cache[key][0] != index:
                    self._cache[key] = (index, det.detect(frame.image))
                dets = self._cache[key][1]
            tracked = combo.trackers[camera.name].update(dets, frame=frame.image, t_s=t_s)
            rows = combo.mot.setdefault(camera.name, [])
            if len(tracked):
                ids = np.asarray(tracked.tracker_id, dtype=int)
                for box, tid in zip(tracked.xyxy, ids, strict=True):
                    if tid >= 0:
                        rows.append(_mot_row(sub, int(tid) + 1, box, -1))
            for label, counter in combo.counters[camera.name]:
                got = counter.update(tracked, t_s)
                combo.crossings.setdefault((camera.name, label), []).extend(got)


def evaluate_counting(
    config: CountingConfig,
    *,
    progress: Callable[[str, float], None] | None = None,
) -> CountingReport:
    """Run the evaluation described in the module docstring; rows sorted as configured."""
    from signalsight.sim.cameras import CameraRecorder
    from signalsight.vision.render import resolve_condition

    t0 = time.perf_counter()
    base = config.base_fps
    step_s = round(1.0 / base, 6) if base >= 5.0 else 0.2
    if abs(round((1.0 / base) / step_s) - (1.0 / base) / step_s) > 1e-6:
        step_s = 1.0 / base
    strides = {f: round(base / f) for f in config.fps}
    # accumulated over seeds: key (fps, cond, det, trk) -> data
    lane_scores: dict[tuple, list[LaneScore]] = {}
    mot_pairs: dict[tuple, list[tuple[list[str], list[str]]]] = {}
    frames_rendered = 0
    work = len(config.seeds) * len(config.conditions)
    done = 0
    for seed in config.seeds:
        rig, spec, steps = _record_run(seed, config.duration_s, config.warmup_s, step_s)
        sectors = {
            cam.name: sectors_for_lane(cam, lane)
            for cam, lane in zip(rig.cameras, rig.lanes, strict=True)
        }
        for cond_name in config.conditions:
            cond = resolve_condition(cond_name, seed)
            film = _Filming(config, rig, sectors, strides, seed)
            recorder = CameraRecorder(
                rig, cond, fps=base, seed=spec.render_seed, on_frame=film.on_frame
            )
            film.recorder = recorder
            n_steps = len(steps)
            for k, (t_s, poses) in enumerate(steps):
                recorder.observe(t_s, poses)
                if progress is not None and k % 50 == 0:
                    progress(f"seed {seed} {cond_name}", (done + k / n_steps) / work)
            frames_rendered += recorder.frames_rendered * len(rig.cameras)
            duration = steps[-1][0] if steps else config.duration_s
            for combo in film.combos:
                key = (combo.fps, cond_name, combo.detector, combo.tracker)
                for cam in rig.cameras:
                    truth_times = [e.t_s for e in recorder.logs[cam.name].crossings]
                    for counter_name in config.counters:
                        got = combo.crossings.get((cam.name, counter_name), [])
                        lane_scores.setdefault((*key, counter_name), []).append(
                            score_lane(
                                cam.name,
                                seed,
                                truth_times,
                                got,
                                duration,
                                gap_s=config.gap_s,
                                warmup_s=config.score_from_s,
                            )
                        )
                    mot_pairs.setdefault(key, []).append(
                        (film.truth_mot.get((combo.fps, cam.name), []), combo.mot.get(cam.name, []))
                    )
            done += 1
    rows = []
    for f in config.fps:
        for cond_name in config.conditions:
            for d in config.detectors:
                for trk in config.trackers:
                    key = (f, cond_name, d, trk)
                    metrics = _tracking_metrics(mot_pairs.get(key, []))
                    for counter_name in config.counters:
                        scores = tuple(lane_scores.get((*key, counter_name), []))
                        true = sum(s.true for s in scores)
                        counted = sum(s.counted for s in scores)
                        err = sum(abs(s.counted - s.true) for s in scores)
                        rows.append(
                            ResultRow(
                                fps=f,
                                condition=cond_name,
                                detector=d,
                                tracker=trk,
                                counter=counter_name,
                                true=true,
                                counted=counted,
                                accuracy=1.0 - err / true if true else math.nan,
                                over=sum(s.over for s in scores),
                                under=sum(s.under for s in scores),
                                hota=metrics["hota"],
                                mota=metrics["mota"],
                                idf1=metrics["idf1"],
                                id_switches=metrics["id_switches"],
                                lanes=scores,
                            )
                        )
    return CountingReport(config, tuple(rows), time.perf_counter() - t0, frames_rendered)


def _mot_row(frame: int, track_id: int, box: Sequence[float], cls: int) -> str:
    x1, y1, x2, y2 = (float(v) for v in box)
    return f"{frame},{track_id},{x1:.2f},{y1:.2f},{x2 - x1:.2f},{y2 - y1:.2f},1,{cls},1"


def _tracking_metrics(pairs: Sequence[tuple[list[str], list[str]]]) -> dict[str, Any]:
    """HOTA, MOTA, IDF1 and id switches over the sequences, by ``trackers.eval``."""
    from trackers.eval import evaluate_mot_sequences

    if not pairs:
        return {"hota": math.nan, "mota": math.nan, "idf1": math.nan, "id_switches": 0}
    with tempfile.TemporaryDirectory(prefix="signalsight-mot-") as tmp:
        gt_dir, tr_dir = Path(tmp, "gt"), Path(tmp, "tr")
        gt_dir.mkdir()
        tr_dir.mkdir()
        for k, (gt, tr) in enumerate(pairs):
            if not gt:
                continue
            (gt_dir / f"seq{k:03d}.txt").write_text("\n".join(gt) + "\n", encoding="utf-8")
            # an empty tracker file is unreadable for trackers.eval: an unconfirmed (-1) row
            (tr_dir / f"seq{k:03d}.txt").write_text(
                "\n".join(tr or ["1,-1,0,0,1,1,1,-1,1"]) + "\n", encoding="utf-8"
            )
        res = evaluate_mot_sequences(gt_dir, tr_dir, metrics=["CLEAR", "HOTA", "Identity"])
    agg = res.aggregate
    return {
        "hota": float(agg.HOTA.HOTA) if agg.HOTA else math.nan,
        "mota": float(agg.CLEAR.MOTA) if agg.CLEAR else math.nan,
        "idf1": float(agg.Identity.IDF1) if agg.Identity else math.nan,
        "id_switches": int(agg.CLEAR.IDSW) if agg.CLEAR else 0,
    }


# --- signalsight count: any video or stream ----------------------------------------------------


def load_lanes(path: Path) -> list[LaneSectors]:
    """Lanes from a JSON or TOML file: ``{"lanes": [{"name", "sector1", "sector2", "direction"}]}``.

    Raises:
        OSError: the file cannot be read.
        ValueError: bad content or an unknown suffix.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
    elif path.suffix.lower() == ".toml":
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from None
    else:
        raise ValueError(f"--lanes expects a .json or .toml file, got {path.name!r}")
    items = data.get("lanes") if isinstance(data, dict) else data
    if not isinstance(items, list) or not items:
        raise ValueError(f"{path}: expected a non-empty list 'lanes' of lane objects")
    return [lane_sectors_from_mapping(item, f"lane{k}") for k, item in enumerate(items)]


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


def annotate_frame(
    image: np.ndarray, tracked: sv.Detections, lanes: Sequence[LaneSectors], totals: dict[str, int]
) -> np.ndarray:
    """A copy of ``image`` with the lanes' sectors and border, the tracked boxes with their ids
    (supervision's box and label annotators) and each lane's running count."""
    import cv2

    out = image.copy()
    colours = [(0, 200, 255), (255, 160, 0), (120, 255, 120), (255, 90, 200)]
    for k, lane in enumerate(lanes):
        colour = colours[k % len(colours)]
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
        cv2.putText(out, f"{name}: {n}", (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3)
        cv2.putText(out, f"{name}: {n}", (8, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colours[k % 4], 1)
        y += 18
    return out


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
    detector: Any = None,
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
        detector: an already built detector (overrides ``backend``).

    Raises:
        ValueError, OSError: bad input (see :class:`~signalsight.vision.stream.FrameSource`).
    """
    from signalsight.vision.flow_estimator import FlowEstimator
    from signalsight.vision.pipeline import CameraPipeline
    from signalsight.vision.stream import FrameSource, is_stream
    from signalsight.vision.track import create_tracker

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
    if counter not in DEFAULT_COUNTERS:
        raise ValueError(f"--counter must be one of {', '.join(DEFAULT_COUNTERS)}, got {counter!r}")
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
    counters = [
        LineZoneCounter(lane)
        if counter == LINEZONE
        else LaneCounter(lane, COUNTER_PRESETS[counter])
        for lane in lanes
    ]
    pipeline = CameraPipeline(detector, create_tracker(tracker, fps=rate), counters, name="video")
    flows = FlowEstimator(names)
    rows: list[Crossing] = []
    writer = None
    files: dict[str, str] = {}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
    total = None if src.stream else max(1, src.frame_count // every) if src.frame_count else None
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
            if out is not None and video:
                if writer is None:
                    from signalsight.experiments.render import VideoWriter

                    h, w = frame.image.shape[:2]
                    writer = VideoWriter(out / "annotated.mp4", rate, w, h)
                    files["video"] = str(out / "annotated.mp4")
                writer.write(annotate_frame(frame.image, result.detections, lanes, pipeline.totals))
            if on_frame is not None:
                on_frame(frames, total)
            if max_frames is not None and frames >= max_frames:
                break
    finally:
        if writer is not None:
            writer.close()
    if frames == 0:
        raise ValueError(f"no frame could be read from {source}")
    duration = last_t + 1.0 / rate
    if out is not None:
        with open(out / "counts.csv", "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["interval_start_s", "interval_end_s", "lane", "count", "flow_veh_s"])
            for win in flows.intervals(-1e-9, duration, interval_s):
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


# --- the commands ------------------------------------------------------------------------------


def _floats(text: str, option: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"{option} expects comma-separated numbers, got {text!r}") from None


def _ints(text: str, option: str) -> tuple[int, ...]:
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"{option} expects integers like '0,1,2' or '0-4', got {text!r}") from None
    return tuple(out)


def _words(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def count_command(
    source: Annotated[str, typer.Argument(help="Video file or stream URL (rtsp://, http://).")],
    backend: Annotated[
        str, typer.Option("--backend", help="Detector: bundled, bgsub, darknet or onnx.")
    ] = "bundled",
    lane: Annotated[
        list[str] | None,
        typer.Option(
            "--lane",
            help="A lane as '[NAME=]x1,y1 x2,y2 ...;x1,y1 ...': sector 1 (before the junction) "
            "and sector 2 (entering it), image pixels. Repeatable.",
        ),
    ] = None,
    lanes: Annotated[
        Path | None, typer.Option("--lanes", help="Lanes from a .json or .toml file.")
    ] = None,
    fps: Annotated[
        float | None,
        typer.Option("--fps", help="Processing rate (a faster file is subsampled to it)."),
    ] = None,
    interval: Annotated[
        float, typer.Option("--interval", help="Counting interval of counts.csv, s.")
    ] = 60.0,
    tracker: Annotated[
        str, typer.Option("--tracker", help="bytetrack, sort, ocsort or deepsort.")
    ] = "bytetrack",
    counter: Annotated[
        str,
        typer.Option(
            "--counter",
            help=f"Counter: {', '.join(DEFAULT_COUNTERS)} ('paper' is the paper's exactly; "
            "'robust' adds every robustness option).",
        ),
    ] = "robust",
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("count-out"),
    no_video: Annotated[bool, typer.Option("--no-video", help="Skip the annotated video.")] = False,
    max_frames: Annotated[
        int | None, typer.Option("--max-frames", help="Stop after this many frames.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON only.")
    ] = False,
) -> None:
    """Count vehicles per lane in a video or stream: counts.csv, crossings.csv, annotated.mp4.

    Example: signalsight count clip.mp4 --backend bgsub --lane "north=300,100 340,100 460,285
    360,288;360,288 460,285 540,360 400,360" --out counts/
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    specs = [parse_lane_spec(s, f"lane{k}") for k, s in enumerate(lane or [])]
    if lanes is not None:
        specs.extend(load_lanes(lanes))
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1, got {max_frames}")
    if not specs:
        raise ValueError("expected at least one --lane or a --lanes file, got none")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be > 0 frames/s, got {fps}")
    err = Console(stderr=True)
    # the bar starts with the first frame, so that bad input gives one line and no bar
    bar: dict[str, Any] = {}

    def on_frame(done: int, total: int | None) -> None:
        if not bar:
            bar["p"] = Progress(
                TextColumn("[bold]counting"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=err,
                transient=as_json,
            )
            bar["p"].start()
            bar["task"] = bar["p"].add_task("count", total=total)
        bar["p"].update(bar["task"], completed=done, total=total)

    try:
        summary = count_video(
            source,
            specs,
            backend=backend,
            tracker=tracker,
            counter=counter,
            fps=fps,
            interval_s=interval,
            out=out,
            video=not no_video,
            max_frames=max_frames,
            on_frame=on_frame,
        )
    finally:
        if bar:
            bar["p"].stop()
    if as_json:
        sys.stdout.write(json.dumps(summary.to_dict(), indent=2) + "\n")
        return
    for name, n in summary.totals.items():
        err.print(f"{name}: {n} vehicles")
    err.print(
        f"{summary.frames} frames at {summary.fps:g} fps ({summary.duration_s:.1f} s) in "
        f"{summary.wall_s:.1f} s; wrote {', '.join(summary.files.values())}"
    )


def evaluate_count_command(
    fps: Annotated[str, typer.Option("--fps", help="Frame rates, e.g. '2,5,10'.")] = "2,5,10",
    conditions: Annotated[
        str, typer.Option("--conditions", help="day, dusk, night, rain, fog (comma list).")
    ] = "day",
    detector: Annotated[
        str,
        typer.Option(
            "--detector",
            help="Detectors (comma list): bundled, bgsub, ..., truth-boxes (the renderer's "
            "boxes in place of detections) and truth-noisy (those boxes with seeded misses, "
            "jitter and merges).",
        ),
    ] = "truth-boxes,bundled",
    tracker: Annotated[
        str,
        typer.Option("--tracker", help="Trackers (comma list): bytetrack, sort, ocsort, deepsort."),
    ] = "bytetrack",
    counters: Annotated[
        str,
        typer.Option("--counters", help=f"Counters (comma list): {', '.join(DEFAULT_COUNTERS)}."),
    ] = ",".join(DEFAULT_COUNTERS),
    duration: Annotated[float, typer.Option("--duration", help="Filmed seconds per seed.")] = 120.0,
    seeds: Annotated[str, typer.Option("--seeds", help="Eval seeds, e.g. '0,1' or '0-4'.")] = "0",
    warmup: Annotated[float, typer.Option("--warmup", help="SUMO seconds before filming.")] = 30.0,
    out: Annotated[Path | None, typer.Option("--out", help="Also write the JSON here.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON only.")] = False,
) -> None:
    """Tracking (HOTA, MOTA, IDF1, id switches) and counting accuracy on rendered SUMO runs.

    Example: signalsight evaluate count --fps 5 --conditions day,night,rain --json
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    config = CountingConfig(
        fps=_floats(fps, "--fps"),
        conditions=_words(conditions),
        detectors=_words(detector),
        trackers=_words(tracker),
        counters=_words(counters),
        seeds=_ints(seeds, "--seeds"),
        duration_s=duration,
        warmup_s=warmup,
    )
    err = Console(stderr=True)
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=as_json,
    )
    with progress:
        task = progress.add_task("simulating", total=1.0)
        report = evaluate_counting(
            config, progress=lambda what, f: progress.update(task, completed=f, description=what)
        )
        progress.update(task, completed=1.0, description="evaluated")
    data = report.to_dict()
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(data, indent=2), encoding="utf-8")
    if as_json:
        sys.stdout.write(json.dumps(data, indent=2) + "\n")
        return
    table = Table(title="counting and tracking on rendered SUMO runs", title_justify="left")
    for col in (
        "fps",
        "condition",
        "detector",
        "tracker",
        "counter",
        "true",
        "counted",
        "accuracy",
        "over",
        "under",
        "HOTA",
        "MOTA",
        "IDF1",
        "IDSW",
    ):
        table.add_column(
            col,
            justify="right"
            if col not in ("condition", "detector", "tracker", "counter")
            else "left",
        )
    for r in report.rows:
        table.add_row(
            f"{r.fps:g}",
            r.condition,
            r.detector,
            r.tracker,
            r.counter,
            str(r.true),
            str(r.counted),
            f"{100 * r.accuracy:.1f} %" if math.isfinite(r.accuracy) else "-",
            str(r.over),
            str(r.under),
            f"{r.hota:.3f}",
            f"{r.mota:.3f}",
            f"{r.idf1:.3f}",
            str(r.id_switches),
        )
    console = Console()
    console.width = max(console.width, 130)
    console.print(table)
    console.print(
        f"seeds {list(config.seeds)}, {config.duration_s:g} s each, {report.frames} frames, "
        f"wall {report.wall_s:.0f} s. Accuracy = 1 - sum|counted - true| / sum true over lanes' "
        "scoring windows."
    )


def register(*, app: typer.Typer, evaluate_app: typer.Typer) -> None:
    """Add ``count`` and ``evaluate count``."""
    app.command("count")(count_command)
    evaluate_app.command("count")(evaluate_count_command)
