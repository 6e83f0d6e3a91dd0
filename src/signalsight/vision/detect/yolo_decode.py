"""Decoding raw YOLO outputs into boxes, confidences and classes (in network-input pixels).

- :func:`decode_darknet` reads OpenCV-DNN's Darknet ``[N, 5 + C]`` outputs (centre x, centre y,
  width, height as fractions of the input, objectness, class scores already multiplied by it).
- :func:`decode_yolo_tensor` reads ONNX exports: YOLOv5-style ``[1, N, 5 + C]`` (pixels, objectness,
  class probabilities) and YOLOv8/11-style ``[1, 4 + C, N]`` (pixels, class scores, no objectness),
  told apart by the shapes (:func:`detect_layout`); anything else raises ``ValueError`` naming the
  shape.

Both keep the best of the wanted classes per row and the rows over the confidence threshold;
suppression of duplicate boxes follows (:mod:`signalsight.vision.detect.nms`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["decode_darknet", "decode_yolo_tensor", "detect_layout"]


def _cxcywh_to_xyxy(b: np.ndarray) -> np.ndarray:
    out = np.empty_like(b)
    out[:, 0] = b[:, 0] - b[:, 2] / 2
    out[:, 1] = b[:, 1] - b[:, 3] / 2
    out[:, 2] = b[:, 0] + b[:, 2] / 2
    out[:, 3] = b[:, 1] + b[:, 3] / 2
    return out


def _best_class(
    scores: np.ndarray, keep_ids: np.ndarray | None, conf_threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row: best class among ``keep_ids`` (all if ``None``), its score, rows over threshold."""
    if keep_ids is not None:
        scores = scores[:, keep_ids]
    if scores.shape[1] == 0 or scores.shape[0] == 0:
        empty = np.zeros(0, np.int64)
        return empty, np.zeros(0, np.float32), empty
    best = np.argmax(scores, axis=1)
    conf = scores[np.arange(scores.shape[0]), best]
    rows = np.flatnonzero(conf >= conf_threshold)
    cls = best[rows] if keep_ids is None else keep_ids[best[rows]]
    return cls.astype(np.int64), conf[rows].astype(np.float32), rows


def decode_darknet(
    outputs: Sequence[np.ndarray],
    input_size_px: tuple[int, int],
    *,
    n_classes: int,
    conf_threshold: float,
    keep_ids: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OpenCV-DNN Darknet outputs of ONE image -> ``(xyxy in input px, confidence, class_id)``.

    Each output is ``[N, 5 + C]``: centre x, centre y, width, height as fractions of the input,
    objectness, then the class scores (OpenCV already multiplies them by the objectness). The
    confidence is the best kept class's score.
    """
    in_w, in_h = input_size_px
    rows = []
    for out in outputs:
        a = np.asarray(out, dtype=np.float32)
        if a.ndim != 2 or a.shape[1] != 5 + n_classes:
            raise ValueError(
                f"Darknet output: expected shape [N, {5 + n_classes}] (5 + {n_classes} classes), "
                f"got {list(a.shape)}; do the cfg's classes match the names list?"
            )
        rows.append(a)
    a = np.concatenate(rows, axis=0) if rows else np.zeros((0, 5 + n_classes), np.float32)
    cls, conf, idx = _best_class(a[:, 5:], keep_ids, conf_threshold)
    boxes = a[idx, :4] * np.array([in_w, in_h, in_w, in_h], np.float32)
    return _cxcywh_to_xyxy(boxes), conf, cls


def detect_layout(shape: Sequence[int], n_classes: int) -> str:
    """``"v5"`` for ``[1, N, 5 + C]``, ``"v8"`` for ``[1, 4 + C, N]`` (or ``[1, N, 4 + C]``).

    Raises ``ValueError`` naming the shape when neither fits ``n_classes``.

    >>> detect_layout([1, 25200, 85], 80), detect_layout([1, 84, 8400], 80)
    ('v5', 'v8')
    """
    s = list(shape)
    if len(s) == 2:
        s = [1, *s]
    if len(s) != 3 or any(not isinstance(d, int) or d <= 0 for d in s):
        raise ValueError(
            f"unknown YOLO output layout {list(shape)}: expected [1, N, 5+C] (YOLOv5) or "
            f"[1, 4+C, N] (YOLOv8/11) with C = {n_classes} classes"
        )
    _, a, b = s
    candidates = []
    if b == 5 + n_classes:
        candidates.append(("v5", b))
    if a == 4 + n_classes:
        candidates.append(("v8", a))
    if b == 4 + n_classes:
        candidates.append(("v8t", b))
    if len(candidates) > 1:  # attributes are the short axis (N is thousands in real models)
        short = min(a, b)
        candidates = [c for c in candidates if c[1] == short] or candidates[:1]
    if not candidates:
        raise ValueError(
            f"unknown YOLO output layout {list(shape)}: expected [1, N, {5 + n_classes}] (YOLOv5) "
            f"or [1, {4 + n_classes}, N] (YOLOv8/11) for {n_classes} classes; give the class "
            "names that match the model"
        )
    return candidates[0][0]


def decode_yolo_tensor(
    output: np.ndarray,
    *,
    n_classes: int,
    conf_threshold: float,
    keep_ids: np.ndarray | None = None,
    layout: str = "auto",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One image's ONNX YOLO output -> ``(xyxy in input px, confidence, class_id)``.

    ``layout``: ``auto`` (from the shape), ``v5`` (``[1, N, 5+C]``: cx, cy, w, h in input pixels,
    objectness, class probabilities; confidence = objectness x probability) or ``v8``
    (``[1, 4+C, N]``: cx, cy, w, h, class scores).
    """
    a = np.asarray(output, dtype=np.float32)
    kind = detect_layout(a.shape, n_classes) if layout == "auto" else layout
    if kind not in ("v5", "v8", "v8t"):
        raise ValueError(f"layout must be 'auto', 'v5' or 'v8', got {layout!r}")
    a = a.reshape(a.shape[-2], a.shape[-1])
    if kind == "v8":
        a = a.T
    if kind == "v5":
        if a.shape[1] != 5 + n_classes:
            raise ValueError(f"YOLOv5 layout needs [1, N, {5 + n_classes}], got {list(a.shape)}")
        scores = a[:, 5:] * a[:, 4:5]
    else:
        if a.shape[1] != 4 + n_classes:
            raise ValueError(f"YOLOv8 layout needs [1, {4 + n_classes}, N], got {list(a.shape)}")
        scores = a[:, 4:]
    cls, conf, idx = _best_class(scores, keep_ids, conf_threshold)
    return _cxcywh_to_xyxy(a[idx, :4]), conf, cls
