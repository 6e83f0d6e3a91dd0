"""``signalsight evaluate detect``: a detector backend scored per condition on unseen frames.

The backend runs on labelled frames from seeded SUMO runs of the two-ring map
(:func:`signalsight.sim.dataset.labelled_frames`, ``split="eval"``: seeds, poses, colours never
used in training) and is scored per condition against the renderer's ground truth
(:mod:`signalsight.vision.detect.evaluate`: greedy matching at ``--iou``, vehicles under 50 %
visible or tiny are ignore regions). ``bgsub`` is stateful: each camera gets its own model, fed
its frames in time order, starting ``warmup_s`` (its config, 10 s = 50 frames) before the
evaluated frames; the warm-up frames are not scored. The other backends see the same evaluated
frames in batches of the four cameras.

``bench detect`` (each backend timed on one core) is
:mod:`signalsight.experiments.evaluate.bench_detect`.
"""

from __future__ import annotations

import functools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.experiments.names import check_names

__all__ = [
    "CAMERAS",
    "EVAL_CONDITIONS",
    "EVAL_CONDITION_CHOICES",
    "DetectEvalOptions",
    "config_dict",
    "evaluate_backend",
    "evaluate_detect_from_options",
]

EVAL_CONDITIONS = ("day", "dusk", "night", "rain")  # the default
EVAL_CONDITION_CHOICES = ("day", "dusk", "night", "rain", "fog", "hard")
CAMERAS = ("north", "south", "east", "west")


def config_dict(config: Any) -> dict[str, Any]:
    if is_dataclass(config) and not isinstance(config, type):
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
    return {"repr": repr(config)}


def _backend_options(
    backend: str,
    cfg: Path | None,
    weights: Path | None,
    model: Path | None,
    names: Path | None,
    conf: float | None,
) -> dict[str, Any]:
    options: dict[str, Any] = {}
    if backend == "darknet":
        if weights is None:
            raise ValueError(
                "--backend darknet needs --weights FILE (and --cfg FILE, default: "
                "the shipped YOLOv4-Tiny cfg)"
            )
        options["weights"] = str(weights)
        if cfg is not None:
            options["cfg"] = str(cfg)
    elif backend == "onnx":
        if model is None:
            raise ValueError("--backend onnx needs --model FILE.onnx")
        options["model"] = str(model)
    elif cfg is not None or weights is not None or model is not None:
        raise ValueError(f"--cfg/--weights/--model do not apply to --backend {backend}")
    if names is not None:
        if backend not in ("darknet", "onnx"):
            raise ValueError(f"--names does not apply to --backend {backend}")
        options["names"] = str(names)
    if conf is not None:
        if backend == "bgsub":
            raise ValueError(
                "--conf does not apply to --backend bgsub (it has no confidence threshold)"
            )
        if not 0.0 <= conf <= 1.0:
            raise ValueError(f"--conf must be in [0, 1], got {conf}")
        options["score_threshold" if backend == "bundled" else "conf_threshold"] = conf
    return options


# --- evaluation --------------------------------------------------------------------------------


HEIGHT_BANDS_PX = ((8, 16), (16, 24), (24, 48), (48, 10_000))


def _band_name(lo: int, hi: int) -> str:
    return f"{lo}+" if hi >= 10_000 else f"{lo}-{hi}"


class _Breakdown:
    """Recall at IoU 0.5 per target height band and per vehicle class (targets: >= 50 % visible
    and >= 8 px tall, whatever --min-height-px says, so the small cars are always reported)."""

    def __init__(self) -> None:
        self.bands = {_band_name(*b): [0, 0] for b in HEIGHT_BANDS_PX}
        self.kinds: dict[str, list[int]] = {}

    def add(self, lf: Any, det: Any) -> None:
        from signalsight.vision.detect import match_frame

        tgt = [o for o in lf.objects if _counts(o, 8)]
        ign = [o.box_xyxy for o in lf.objects if o not in tgt]
        m = match_frame(det.xyxy, det.confidence, [o.box_xyxy for o in tgt], ign)
        found = m.target_found if m.target_found is not None else np.zeros(len(tgt), bool)
        for o, hit in zip(tgt, found, strict=True):
            h = o.box_xyxy[3] - o.box_xyxy[1]
            for lo, hi in HEIGHT_BANDS_PX:
                if lo <= h < hi:
                    cell = self.bands[_band_name(lo, hi)]
                    cell[0] += 1
                    cell[1] += int(hit)
            kind = self.kinds.setdefault(getattr(o, "kind", "car"), [0, 0])
            kind[0] += 1
            kind[1] += int(hit)

    def to_dict(self) -> dict[str, Any]:
        def table(cells: dict[str, list[int]]) -> dict[str, Any]:
            return {
                k: {"targets": n, "recall": round(hit / n, 4) if n else None}
                for k, (n, hit) in cells.items()
            }

        return {"recall_by_height_px": table(self.bands), "recall_by_kind": table(self.kinds)}


def _counts(o: Any, min_height_px: float) -> bool:
    """A target: >= 50 % visible, >= 50 % inside the frame, >= ``min_height_px`` tall."""
    return (
        o.visibility >= 0.5
        and getattr(o, "in_frame", 1.0) >= 0.5
        and o.box_xyxy[3] - o.box_xyxy[1] >= min_height_px
    )


def _split_targets(lf: Any, min_height_px: float | None) -> tuple[list[Any], list[Any]]:
    """Targets and ignore boxes of a frame (``min_height_px`` None: the default 1/45 rule)."""
    if min_height_px is None:
        return [o.box_xyxy for o in lf.targets], [o.box_xyxy for o in lf.ignored]
    tgt: list[Any] = []
    ign: list[Any] = []
    for o in lf.objects:
        (tgt if _counts(o, min_height_px) else ign).append(o.box_xyxy)
    return tgt, ign


def _score(
    frames: Sequence[Any],
    dets: Sequence[Any],
    accs: Sequence[Any],
    on_frames: Callable[[int], None] | None,
    min_height_px: float | None = None,
    breakdown: _Breakdown | None = None,
) -> None:
    from signalsight.vision.detect import match_frame

    for lf, d in zip(frames, dets, strict=True):
        tgt, ign = _split_targets(lf, min_height_px)
        for a in accs:
            a.add(match_frame(d.xyxy, d.confidence, tgt, ign, iou_threshold=a.iou_threshold))
        if breakdown is not None:
            breakdown.add(lf, d)
    if on_frames is not None:
        on_frames(len(frames))


def evaluate_backend(
    make_detector: Callable[[], Any],
    *,
    conditions: Sequence[str],
    seeds: Sequence[int],
    n_frames: int,
    iou: float,
    cameras: Sequence[str] = ("north", "south", "east", "west"),
    sumo_warmup_s: float = 60.0,
    on_frames: Callable[[int], None] | None = None,
    min_height_px: float | None = None,
) -> tuple[list[dict[str, Any]], Any]:
    """Score a backend per condition; returns the result rows and the detector's config.

    A stateful backend (one with ``warmed_up``: bgsub) gets one detector per camera and seed, fed
    ``config.warmup_frames`` extra frames before the scored ones (the scored frames are the same
    simulated instants as for the other backends).
    """
    from signalsight.sim.dataset import labelled_frames
    from signalsight.vision.detect import MetricsAccumulator

    probe = make_detector()
    stateful = hasattr(probe, "warmed_up")
    fps = 5.0
    extra = int(getattr(probe.config, "warmup_frames", 0)) if stateful else 0
    if stateful and extra / fps > sumo_warmup_s:
        raise ValueError(
            f"bgsub warm-up {extra / fps:.0f} s exceeds the {sumo_warmup_s:.0f} s SUMO warm-up"
        )
    rows = []
    for condition in conditions:
        acc = MetricsAccumulator(iou)
        acc50 = MetricsAccumulator(0.5)
        breakdown = _Breakdown()
        score = functools.partial(
            _score, on_frames=on_frames, min_height_px=min_height_px, breakdown=breakdown
        )
        for seed in seeds:
            stream = labelled_frames(
                seed,
                condition,
                split="eval",
                n_frames=n_frames + extra,
                fps=fps,
                cameras=tuple(cameras),
                warmup_s=sumo_warmup_s - extra / fps,
            )
            detectors: dict[str, Any] = {}
            batch: list[Any] = []

            for lf in stream:
                if stateful:
                    det = detectors.get(lf.camera)
                    if det is None:
                        det = detectors[lf.camera] = make_detector()
                    d = det.detect(lf.image)
                    if lf.frame_index >= extra:
                        score([lf], [d], (acc, acc50))
                    continue
                batch.append(lf)
                if len(batch) == len(cameras):
                    score(batch, probe.detect_batch([b.image for b in batch]), (acc, acc50))
                    batch = []
            if batch:
                score(batch, probe.detect_batch([b.image for b in batch]), (acc, acc50))
        m, m50 = acc.result(), acc50.result()
        row: dict[str, Any] = {"condition": condition, **m.to_dict()}
        row["ap50"] = m50.to_dict()["ap"]
        row.pop("ap")
        if iou != 0.5:
            row[f"ap{round(iou * 100)}"] = m.to_dict()["ap"]
        row.update(breakdown.to_dict())
        rows.append(row)
    return rows, probe.config


@dataclass(frozen=True)
class DetectEvalOptions:
    """The ``evaluate detect`` options (the command line's, parsed)."""

    backend: str = "bundled"
    conditions: tuple[str, ...] = EVAL_CONDITIONS
    seeds: tuple[int, ...] = (0, 1)
    frames: int = 60
    iou: float = 0.5
    min_height_px: float | None = None
    out: Path | None = None
    cfg: Path | None = None
    weights: Path | None = None
    model: Path | None = None
    names: Path | None = None
    conf: float | None = None
    settings: Mapping[str, Any] | None = None
    dataset: Path | None = None
    scenes: tuple[str, ...] | None = None


def evaluate_detect_from_options(
    o: DetectEvalOptions, progress: Callable[[int, int], None] | None = None
) -> tuple[dict[str, Any], Path | None]:
    """Check the options (before any SUMO run), score the backend per condition, write
    ``detect_<backend>.json`` into ``--out``; ``progress(frames done, total)`` from 0 on.

    Returns the result (backend, settings, rows per condition, config, wall time, provenance)
    and the file written (``None`` without ``--out``).
    """
    from signalsight.provenance import provenance
    from signalsight.vision.detect import create_detector
    from signalsight.vision.render import check_split

    if o.dataset is not None:
        return _evaluate_on_dataset(o, progress)
    if o.scenes is not None:
        raise ValueError("--scenes needs --dataset DIR (the scenes of a labelled dataset)")
    conds = check_names(o.conditions, EVAL_CONDITION_CHOICES, "--conditions")
    if not conds:
        raise ValueError("--conditions expects at least one condition, got none")
    seed_list = tuple(o.seeds)
    if not seed_list:
        raise ValueError("--seeds expects at least one seed, got none")
    for seed in seed_list:
        check_split(seed, "eval")
    if o.frames < 1:
        raise ValueError(f"--frames must be >= 1, got {o.frames}")
    if not 0.0 < o.iou <= 1.0:
        raise ValueError(f"--iou must be in (0, 1], got {o.iou}")
    low = o.min_height_px
    if low is not None and not (math.isfinite(low) and low >= 1):
        raise ValueError(f"--min-height-px must be >= 1, got {low}")
    options = _backend_options(o.backend, o.cfg, o.weights, o.model, o.names, o.conf)
    options.update(o.settings or {})
    try:
        create_detector(o.backend, **options)
    except TypeError as exc:  # an unknown config field
        raise ValueError(f"--set: {exc}") from None  # fail fast on bad files before SUMO runs

    total = len(conds) * len(seed_list) * o.frames * len(CAMERAS)
    done = [0]

    def on_frames(n: int) -> None:
        done[0] += n
        if progress is not None:
            progress(done[0], total)

    on_frames(0)
    t0 = time.perf_counter()
    rows, config = evaluate_backend(
        lambda: create_detector(o.backend, **options),
        conditions=conds,
        seeds=seed_list,
        n_frames=o.frames,
        iou=o.iou,
        on_frames=on_frames,
        min_height_px=low,
    )
    result = {
        "backend": o.backend,
        "iou": o.iou,
        "min_height_px": low,
        "results": rows,
        "seeds": list(seed_list),
        "frames_per_camera": o.frames,
        "cameras": list(CAMERAS),
        "config": config_dict(config),
        "wall_s": round(time.perf_counter() - t0, 2),
        "provenance": provenance(),
    }
    path = None
    if o.out is not None:
        o.out.mkdir(parents=True, exist_ok=True)
        path = o.out / f"detect_{o.backend}.json"
        path.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    return result, path


def _evaluate_on_dataset(
    o: DetectEvalOptions, progress: Callable[[int, int], None] | None
) -> tuple[dict[str, Any], Path | None]:
    """``evaluate detect --dataset DIR``:
    :mod:`signalsight.experiments.evaluate.detection_dataset`."""
    from signalsight.experiments.evaluate.detection_dataset import (
        check_not_trained_on,
        evaluate_dataset,
        write_result,
    )
    from signalsight.provenance import provenance
    from signalsight.vision.detect import create_detector, load_dataset

    assert o.dataset is not None
    if not 0.0 < o.iou <= 1.0:
        raise ValueError(f"--iou must be in (0, 1], got {o.iou}")
    low = 32.0 if o.min_height_px is None else o.min_height_px
    if not (math.isfinite(low) and low >= 1):
        raise ValueError(f"--min-height-px must be >= 1, got {low}")
    dataset = load_dataset(o.dataset)
    if o.scenes is not None:
        dataset = dataset.select(check_names(o.scenes, dataset.scene_names, "--scenes"))
    options = _backend_options(o.backend, o.cfg, o.weights, o.model, o.names, o.conf)
    options.update(o.settings or {})
    check_not_trained_on(o.backend, options, dataset.scene_names)
    try:
        create_detector(o.backend, **options)
    except TypeError as exc:
        raise ValueError(f"--set: {exc}") from None
    if progress is not None:
        progress(0, len(dataset.images))
    t0 = time.perf_counter()
    rows, config = evaluate_dataset(
        lambda: create_detector(o.backend, **options),
        dataset,
        min_height_px=low,
        iou=o.iou,
        on_image=progress,
    )
    result = {
        "backend": o.backend,
        "dataset": str(o.dataset),
        "iou": o.iou,
        "min_height_px": low,
        "results": rows,
        "config": config_dict(config),
        "wall_s": round(time.perf_counter() - t0, 2),
        "provenance": provenance(),
    }
    path = None if o.out is None else write_result(result, o.out, o.backend, o.dataset)
    return result, path
