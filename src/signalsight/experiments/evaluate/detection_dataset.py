"""``signalsight evaluate detect --dataset DIR``: a detector backend scored on labelled real frames.

The dataset is COCO JSON with scenes (:mod:`signalsight.vision.detect.dataset`; the repository's
real-camera benchmark is ``data/real-cameras``). Targets are the labelled vehicles at least
``min_height_px`` tall (32 by default) that are not occluded; every other label and every ignore
region is an ignore box (:func:`~signalsight.vision.detect.evaluate.match_frame`). Rows: one per
scene and one for all of them, each with precision and recall at the backend's own threshold,
AP50, and the same per height band (a band's targets are the vehicles of that height; a detection
that matches nothing counts against the band of its own height).

A stateful backend (``bgsub``) needs the clip a frame comes from (the image's ``video`` and
``frame_index``): a fresh detector watches the clip at 5 frames/s up to that frame; frames
without a clip are skipped for it and counted as such.

A scene the bundled model was trained on is never scored with it (its model card lists its real
training scenes; :func:`check_not_trained_on`).
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from signalsight.vision.detect import (
    DetectionDataset,
    LabelledImage,
    MetricsAccumulator,
    match_frame,
)

__all__ = [
    "HEIGHT_BANDS_PX",
    "check_not_trained_on",
    "evaluate_dataset",
    "height_bands",
    "write_result",
]

HEIGHT_BANDS_PX = (32.0, 64.0, 128.0)  # band edges above min_height_px: 32-64, 64-128, 128+
STATEFUL_FPS = 5.0


def height_bands(min_height_px: float) -> list[tuple[float, float]]:
    """The height bands reported for targets from ``min_height_px`` up.

    >>> height_bands(32)
    [(32, 64.0), (64.0, 128.0), (128.0, inf)]
    >>> height_bands(16)[:2]
    [(16, 32.0), (32.0, 64.0)]
    """
    edges = [min_height_px, *[e for e in HEIGHT_BANDS_PX if e > min_height_px], math.inf]
    return list(itertools.pairwise(edges))


def _band_name(lo: float, hi: float) -> str:
    return f"{lo:g}+" if math.isinf(hi) else f"{lo:g}-{hi:g}"


class _Scores:
    """Accumulators for one row: overall and per height band, recall per class."""

    def __init__(self, bands: list[tuple[float, float]], iou: float) -> None:
        self.iou = iou
        self.all = MetricsAccumulator(iou)
        self.all50 = MetricsAccumulator(0.5)
        self.bands = {b: MetricsAccumulator(iou) for b in bands}
        self.bands50 = {b: MetricsAccumulator(0.5) for b in bands}
        self.kinds: dict[str, list[int]] = {}
        self.images = 0

    def add(self, image: LabelledImage, det: Any, min_height_px: float) -> None:
        self.images += 1
        targets, index, ignores = image.split(min_height_px)
        xyxy = np.asarray(det.xyxy, dtype=np.float64).reshape(-1, 4)
        conf = np.asarray(det.confidence, dtype=np.float64).reshape(-1)
        m = match_frame(xyxy, conf, targets, ignores, iou_threshold=self.iou)
        self.all.add(m)
        self.all50.add(m if self.iou == 0.5 else match_frame(xyxy, conf, targets, ignores))
        found = m.target_found if m.target_found is not None else np.zeros(len(targets), bool)
        for k, hit in zip(index, found, strict=True):
            cell = self.kinds.setdefault(image.kinds[k], [0, 0])
            cell[0] += 1
            cell[1] += int(hit)
        heights = targets[:, 3] - targets[:, 1]
        det_h = xyxy[:, 3] - xyxy[:, 1]
        for lo, hi in self.bands:
            inband = (heights >= lo) & (heights < hi)
            ign = np.concatenate([ignores, targets[~inband]])
            fp_band = (det_h >= lo) & (det_h < hi)
            for acc, thr in ((self.bands[(lo, hi)], self.iou), (self.bands50[(lo, hi)], 0.5)):
                acc.add(
                    match_frame(
                        xyxy, conf, targets[inband], ign, iou_threshold=thr, count_fp=fp_band
                    )
                )

    def row(self) -> dict[str, Any]:
        m, m50 = self.all.result().to_dict(), self.all50.result().to_dict()
        out: dict[str, Any] = {"images": self.images, **m, "ap50": m50["ap"]}
        out.pop("ap")
        if self.iou != 0.5:
            out[f"ap{round(self.iou * 100)}"] = m["ap"]
        bands = {}
        for b, acc in self.bands.items():
            r = acc.result().to_dict()
            bands[_band_name(*b)] = {
                "targets": r["n_vehicles"],
                "precision": r["precision"],
                "recall": r["recall"],
                "ap50": self.bands50[b].result().to_dict()["ap"],
            }
        out["by_height_px"] = bands
        out["recall_by_kind"] = {
            k: {"targets": n, "recall": round(hit / n, 4) if n else None}
            for k, (n, hit) in sorted(self.kinds.items())
        }
        return out


def _frames_before(image: LabelledImage, warmup_frames: int) -> list[np.ndarray]:
    """The clip's frames at ~5 frames/s up to and including the labelled one."""
    assert image.video is not None and image.frame_index is not None
    cap = cv2.VideoCapture(str(image.video))
    if not cap.isOpened():
        raise ValueError(f"{image.video}: OpenCV cannot read this clip")
    fps = cap.get(cv2.CAP_PROP_FPS) or 25.0
    step = max(1, round(fps / STATEFUL_FPS))
    first = max(0, image.frame_index - step * warmup_frames)
    wanted = set(range(image.frame_index, first - 1, -step))
    frames, k = [], 0
    while k <= image.frame_index:
        ok, frame = cap.read()
        if not ok:
            raise ValueError(f"{image.video}: ends before frame {image.frame_index}")
        if k in wanted:
            frames.append(frame)
        k += 1
    cap.release()
    return frames


def evaluate_dataset(
    make_detector: Callable[[], Any],
    dataset: DetectionDataset,
    *,
    min_height_px: float = 32.0,
    iou: float = 0.5,
    on_image: Callable[[int, int], None] | None = None,
) -> tuple[list[dict[str, Any]], Any]:
    """Score a backend on every image of ``dataset``; returns the rows (one per scene, then
    ``all``) and the detector's config."""
    probe = make_detector()
    stateful = hasattr(probe, "warmed_up")
    warmup = int(getattr(probe.config, "warmup_frames", 50)) if stateful else 0
    bands = height_bands(min_height_px)
    per_scene = {s: _Scores(bands, iou) for s in dataset.scene_names}
    overall = _Scores(bands, iou)
    skipped: dict[str, int] = {}
    for k, image in enumerate(dataset.images):
        if stateful:
            if image.video is None or image.frame_index is None:
                skipped[image.scene] = skipped.get(image.scene, 0) + 1
                continue
            detector = make_detector()
            for frame in _frames_before(image, warmup):
                det = detector.detect(frame)
        else:
            det = probe.detect(image.read())
        per_scene[image.scene].add(image, det, min_height_px)
        overall.add(image, det, min_height_px)
        if on_image is not None:
            on_image(k + 1, len(dataset.images))
    rows = []
    for name, scores in [*per_scene.items(), ("all", overall)]:
        row = {"scene": name, **scores.row()}
        n_skip = sum(skipped.values()) if name == "all" else skipped.get(name, 0)
        if n_skip:
            row["images_skipped"] = n_skip
            row["skipped_why"] = "no clip to learn the background from"
        rows.append(row)
    return rows, probe.config


def check_not_trained_on(backend: str, options: dict[str, Any], scenes: Sequence[str]) -> None:
    """Refuse to score the bundled model on a scene its model card says it was trained on.

    Raises:
        ValueError: naming the scene.
    """
    if backend != "bundled":
        return
    from signalsight.vision.detect import BundledConfig

    model = BundledConfig(**{k: v for k, v in options.items() if k == "model"}).model_path
    card = model.with_suffix(".json")
    if not card.is_file():
        return
    trained = set(json.loads(card.read_text()).get("train", {}).get("real_scenes", []))
    overlap = sorted(trained & set(scenes))
    if overlap:
        raise ValueError(
            f"scene {overlap[0]!r} was used to train {model.name} (its model card lists it): "
            "a scene used in training is never reported; pass --scenes without it"
        )


def write_result(result: dict[str, Any], out: Path, backend: str, dataset: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"detect_{backend}_{Path(dataset).name}.json"
    path.write_text(json.dumps(result, indent=2, allow_nan=False) + "\n")
    return path
