"""``signalsight evaluate count``: tracking and counting measured on rendered SUMO runs.

Evaluation (``evaluate_counting``): for each eval seed one SUMO run of the two-ring map (fixed-time
control, vehicle amounts from :func:`signalsight.sim.dataset.scene_spec`) is recorded once and
filmed by the four junction cameras under each condition at the highest requested frame rate;
lower rates take every k-th frame. Each (frame rate, detector, tracker) gets one
:class:`~signalsight.vision.pipeline.CameraPipeline` per camera (the same detect -> track path as
the closed loop and ``signalsight count``; ``truth-boxes`` and ``truth-noisy`` enter it as a
:class:`~signalsight.experiments.evaluate.count_scoring.TruthDetector`); its observers feed the
tracks to
every counter variant side by side (the paper's counter, its ablations and robustness options,
supervision's LineZone), so all counters see the same tracks, and write the MOT export.

* Tracking: HOTA, MOTA, IDF1 and id switches by ``trackers.eval`` against the renderer's MOT
  ground truth. ``trackers.eval`` scores MOT class 1 only (TrackEval's pedestrian convention)
  and treats class 8 as a distractor, so the ground truth is rewritten for it: a vehicle that is a
  detection *target* (:func:`signalsight.vision.render.labels.is_target`: >= 50 % visible, >= 1/45
  of the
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

import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import supervision as sv

from signalsight.experiments.evaluate.count_scoring import (
    TRUTH_DETECTORS,
    CountingConfig,
    CountingReport,
    LaneScore,
    ResultRow,
    TruthDetector,
    score_lane,
)
from signalsight.vision.count import Crossing, LaneSectors, sectors_for_lane
from signalsight.vision.io import make_counter
from signalsight.vision.pipeline import CameraPipeline, FrameResult
from signalsight.vision.track import Tracker, TrackerConfig

__all__ = ["evaluate_counting"]

MOT_SCORED_CLASS = 1  # trackers.eval scores class 1 only (TrackEval's MOT convention)
MOT_DISTRACTOR_CLASS = 8  # ... and ignores tracks matched to class 8 ("distractor")
STATEFUL_DETECTORS = ("bgsub",)  # one instance per camera and frame rate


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


class _OncePerFrame:
    """A detector run once per camera frame, whichever pipelines process that frame: the rates
    and trackers sharing a frame share its detections (and a stateful detector sees each of its
    frames once)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.name = inner.name
        self._dets: sv.Detections | None = None

    @property
    def config(self) -> Any:
        return self.inner.config

    def show(self, objects: Sequence[Any], index: int) -> None:
        """A new frame is due: forget the last one's detections."""
        self._dets = None

    def detect(self, frame: np.ndarray) -> sv.Detections:
        if self._dets is None:
            self._dets = self.inner.detect(frame)
        return self._dets

    def detect_batch(self, frames: Sequence[np.ndarray]) -> list[sv.Detections]:
        return [self.detect(f) for f in frames]

    def reset(self) -> None:
        self._dets = None
        self.inner.reset()


def _make_detector(name: str, fps: float) -> Any:
    from signalsight.vision.detect import create_detector

    if name == "bgsub":
        return create_detector(name, fps_hz=fps)
    return create_detector(name)


class _CounterVariants:
    """Pipeline observer: every counter variant of every camera fed the same tracks."""

    def __init__(self, sectors: dict[str, LaneSectors], names: Sequence[str]) -> None:
        self.counters = {
            camera: [(n, make_counter(lane, n)) for n in names] for camera, lane in sectors.items()
        }
        self.crossings: dict[tuple[str, str], list[Crossing]] = {}

    def __call__(self, camera: str, frame: np.ndarray | None, result: FrameResult) -> None:
        for label, counter in self.counters[camera]:
            got = counter.update(result.detections, result.t_s)
            self.crossings.setdefault((camera, label), []).extend(got)


class _MotExport:
    """Pipeline observer: each camera's confirmed tracks as MOT rows (frames numbered from 1 in
    the processed sequence, ids from 1)."""

    def __init__(self) -> None:
        self.rows: dict[str, list[str]] = {}
        self._frames: dict[str, int] = {}

    def __call__(self, camera: str, frame: np.ndarray | None, result: FrameResult) -> None:
        sub = self._frames[camera] = self._frames.get(camera, 0) + 1
        rows = self.rows.setdefault(camera, [])
        tracked = result.detections
        if len(tracked):
            ids = np.asarray(tracked.tracker_id, dtype=int)
            for box, tid in zip(tracked.xyxy, ids, strict=True):
                if tid >= 0:
                    rows.append(_mot_row(sub, int(tid) + 1, box, -1))


@dataclass
class _Combo:
    """One (fps, detector, tracker) over one seed and condition: a pipeline per camera."""

    fps: float
    detector: str
    tracker: str
    pipelines: dict[str, CameraPipeline]
    counts: _CounterVariants
    mot: _MotExport = field(default_factory=_MotExport)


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
        self.config = config
        self.strides = strides
        self.recorder: Any = None
        cameras = [c.name for c in rig.cameras]
        shared = {
            d: _make_detector(d, config.base_fps)
            for d in config.detectors
            if d not in STATEFUL_DETECTORS and d not in TRUTH_DETECTORS
        }
        per_camera: dict[tuple[str, str], Any] = {}  # (detector, camera) -> shared wrapper
        self.detector_of: dict[tuple[float, str, str], Any] = {}
        for f in config.fps:
            for d in config.detectors:
                for cam in cameras:
                    if d in STATEFUL_DETECTORS:  # a background model: one per camera and rate
                        self.detector_of[(f, d, cam)] = _OncePerFrame(_make_detector(d, f))
                        continue
                    if (d, cam) not in per_camera:
                        per_camera[(d, cam)] = (
                            TruthDetector(
                                d, cam, seed=seed, min_visibility=config.truth_min_visibility
                            )
                            if d in TRUTH_DETECTORS
                            else _OncePerFrame(shared[d])
                        )
                    self.detector_of[(f, d, cam)] = per_camera[(d, cam)]
        self.combos = []
        for f in config.fps:
            for d in config.detectors:
                for trk in config.trackers:
                    counts = _CounterVariants(sectors, config.counters)
                    mot = _MotExport()
                    pipelines = {
                        cam: CameraPipeline(
                            self.detector_of[(f, d, cam)],
                            Tracker(TrackerConfig(name=trk, fps=f)),
                            (),
                            name=cam,
                            observers=(counts, mot),
                        )
                        for cam in cameras
                    }
                    self.combos.append(_Combo(f, d, trk, pipelines, counts, mot))
        self._detectors_of_camera = {
            cam: list({id(v): v for k, v in self.detector_of.items() if k[2] == cam}.values())
            for cam in cameras
        }
        self.truth_mot: dict[tuple[float, str], list[str]] = {}

    def on_frame(self, camera: Any, index: int, t_s: float, frame: Any) -> None:
        from signalsight.vision.render import is_target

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
        for det in self._detectors_of_camera[camera.name]:
            det.show(truth.objects, index)
        for combo in self.combos:
            if (index - 1) % self.strides[combo.fps]:
                continue
            combo.pipelines[camera.name].process(frame.image, t_s)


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
                        got = combo.counts.crossings.get((cam.name, counter_name), [])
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
                        (
                            film.truth_mot.get((combo.fps, cam.name), []),
                            combo.mot.rows.get(cam.name, []),
                        )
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
