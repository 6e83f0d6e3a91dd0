"""One vehicle, one box: suppressing duplicate YOLO boxes, and packaging the rest.

- :func:`nms_vehicles` is the suppression :func:`postprocess` runs: class-agnostic by default (one
  vehicle is one box: COCO models often see a pickup as a car and, inside it, a truck), and a box
  nested in a higher-scoring one (``containment`` of its area inside, ``NMS_CONTAINMENT`` by
  default) goes too; the kept box keeps its own class. :func:`nms_per_class` is the class-aware
  variant (``cv2.dnn.NMSBoxesBatched``).
- :func:`make_detections` packages boxes into ``supervision.Detections`` with class names.
- :func:`postprocess`: NMS in network-input pixels, boxes back to the frame, ``Detections``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.detect.base import empty_detections
from signalsight.vision.detect.letterboxing import LetterboxTransform

__all__ = [
    "NMS_CONTAINMENT",
    "check_containment",
    "make_detections",
    "nms_per_class",
    "nms_vehicles",
    "postprocess",
]

NMS_CONTAINMENT = 0.9  # a box with >= 90 % of its area inside a better one is the same vehicle


def nms_per_class(
    xyxy: np.ndarray, confidence: np.ndarray, class_id: np.ndarray, iou_threshold: float
) -> np.ndarray:
    """Indices kept by class-aware NMS (boxes of different classes never suppress each other),
    highest confidence first.

    >>> b = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10]], float)
    >>> nms_per_class(b, np.array([0.9, 0.8, 0.7]), np.array([2, 2, 7]), 0.5).tolist()
    [0, 2]
    """
    n = len(xyxy)
    if n == 0:
        return np.zeros(0, np.int64)
    b = np.asarray(xyxy, np.float64)
    xywh = np.stack([b[:, 0], b[:, 1], b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]], axis=1)
    kept = cv2.dnn.NMSBoxesBatched(
        xywh.tolist(),
        np.asarray(confidence, np.float64).tolist(),
        np.asarray(class_id, np.int64).astype(int).tolist(),
        0.0,
        float(iou_threshold),
    )
    keep = np.asarray(kept, np.int64).reshape(-1)
    return keep[np.argsort(-np.asarray(confidence)[keep], kind="stable")]


def make_detections(
    xyxy: np.ndarray,
    confidence: np.ndarray,
    class_id: np.ndarray,
    names: Sequence[str],
    *,
    min_size_px: float = 1.0,
) -> sv.Detections:
    """A ``supervision.Detections`` with ``data["class_name"]``; boxes under ``min_size_px``
    wide or high (after clipping to the frame) are dropped."""
    if len(xyxy) == 0:
        return empty_detections()
    xyxy = np.asarray(xyxy, np.float32).reshape(-1, 4)
    ok = ((xyxy[:, 2] - xyxy[:, 0]) >= min_size_px) & ((xyxy[:, 3] - xyxy[:, 1]) >= min_size_px)
    if not ok.any():
        return empty_detections()
    cls = np.asarray(class_id, np.int64)[ok]
    d = sv.Detections(
        xyxy=xyxy[ok],
        confidence=np.asarray(confidence, np.float32)[ok],
        class_id=cls.astype(int),
    )
    d.data["class_name"] = np.array([str(names[int(c)]) for c in cls], dtype=str)
    return d


def check_containment(value: object) -> None:
    """``ValueError`` unless ``value`` is ``None`` or a number in (0, 1] (``nms_containment``)."""
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value <= 1.0:
        raise ValueError(f"nms_containment must be in (0, 1] or null, got {value!r}")


def nms_vehicles(
    xyxy: np.ndarray,
    confidence: np.ndarray,
    class_id: np.ndarray,
    iou_threshold: float,
    *,
    class_agnostic: bool = True,
    containment: float | None = NMS_CONTAINMENT,
) -> np.ndarray:
    """Indices kept by greedy NMS, highest confidence first.

    A box is dropped when a kept, higher-scoring box overlaps it with IoU above
    ``iou_threshold``, or (``containment`` not ``None``) when at least ``containment`` of the
    smaller box's area lies inside the other: a second box for the same vehicle (YOLOv3-Tiny
    gives a parked pickup a car box and, inside it, a truck box: IoU 0.34, but all of the truck
    box is inside). ``class_agnostic``: boxes of different classes suppress each other (the kept
    box keeps its own class); ``False``: only boxes of the same class do. ``class_agnostic=False,
    containment=None`` is :func:`nms_per_class`.

    >>> b = np.array([[0, 0, 100, 50], [30, 10, 70, 40], [200, 0, 260, 40]], float)
    >>> nms_vehicles(b, np.array([0.73, 0.58, 0.4]), np.array([2, 7, 2]), 0.45).tolist()
    [0, 2]
    >>> nms_vehicles(b, np.array([0.73, 0.58, 0.4]), np.array([2, 7, 2]), 0.45,
    ...              class_agnostic=False).tolist()
    [0, 1, 2]
    """
    check_containment(containment)
    n = len(xyxy)
    if n == 0:
        return np.zeros(0, np.int64)
    b = np.asarray(xyxy, np.float64).reshape(-1, 4)
    conf = np.asarray(confidence, np.float64).reshape(-1)
    groups = np.zeros(n, np.int64) if class_agnostic else np.asarray(class_id, np.int64)
    area = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    order = np.argsort(-conf, kind="stable")
    alive = np.ones(n, bool)
    keep: list[int] = []
    for i in order:
        if not alive[i]:
            continue
        keep.append(int(i))
        alive[i] = False
        rest = np.flatnonzero(alive & (groups == groups[i]))
        if len(rest) == 0:
            continue
        iw = np.minimum(b[rest, 2], b[i, 2]) - np.maximum(b[rest, 0], b[i, 0])
        ih = np.minimum(b[rest, 3], b[i, 3]) - np.maximum(b[rest, 1], b[i, 1])
        inter = np.clip(iw, 0, None) * np.clip(ih, 0, None)
        union = area[rest] + area[i] - inter
        drop = inter > iou_threshold * np.where(union > 0, union, np.inf)
        if containment is not None:
            smaller = np.minimum(area[rest], area[i])
            drop |= (smaller > 0) & (inter >= containment * smaller)
        alive[rest[drop]] = False
    return np.asarray(keep, np.int64)


def postprocess(
    xyxy_input: np.ndarray,
    confidence: np.ndarray,
    class_id: np.ndarray,
    transform: LetterboxTransform,
    names: Sequence[str],
    iou_threshold: float,
    *,
    class_agnostic: bool = True,
    containment: float | None = NMS_CONTAINMENT,
) -> sv.Detections:
    """NMS in input pixels (:func:`nms_vehicles`), then boxes back to the frame, then
    ``Detections``."""
    keep = nms_vehicles(
        xyxy_input,
        confidence,
        class_id,
        iou_threshold,
        class_agnostic=class_agnostic,
        containment=containment,
    )
    return make_detections(
        transform.to_frame(xyxy_input[keep]), confidence[keep], class_id[keep], names
    )
