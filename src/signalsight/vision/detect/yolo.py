"""YOLO pre- and post-processing shared by the ``darknet`` and ``onnx`` backends.

- :func:`letterbox` resizes a frame into the network's square input (aspect kept, grey padding) or
  stretches it (``keep_aspect=False``, what Darknet itself does); :class:`LetterboxTransform` maps
  boxes back to the frame (:meth:`LetterboxTransform.to_frame`).
- :func:`decode_darknet` reads OpenCV-DNN's Darknet ``[N, 5 + C]`` outputs (centre x, centre y,
  width, height as fractions of the input, objectness, class scores already multiplied by it).
- :func:`decode_yolo_tensor` reads ONNX exports: YOLOv5-style ``[1, N, 5 + C]`` (pixels, objectness,
  class probabilities) and YOLOv8/11-style ``[1, 4 + C, N]`` (pixels, class scores, no objectness),
  told apart by the shapes (:func:`detect_layout`); anything else raises ``ValueError`` naming the
  shape.
- :func:`nms_vehicles` is the suppression :func:`postprocess` runs: class-agnostic by default (one
  vehicle is one box: COCO models often see a pickup as a car and, inside it, a truck), and a box
  nested in a higher-scoring one (``containment`` of its area inside) goes too; the kept box keeps
  its own class. :func:`nms_per_class` is the class-aware variant (``cv2.dnn.NMSBoxesBatched``).
- :func:`vehicle_class_ids` picks the vehicle classes (COCO car, bus, truck, motorbike by default)
  out of a names list or a Darknet ``.names`` file.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.detect.base import empty_detections

__all__ = [
    "COCO_NAMES",
    "NMS_CONTAINMENT",
    "VEHICLE_CLASSES",
    "LetterboxTransform",
    "check_containment",
    "config_options",
    "decode_darknet",
    "decode_yolo_tensor",
    "detect_layout",
    "letterbox",
    "letterbox_transform",
    "load_names",
    "make_detections",
    "nms_per_class",
    "nms_vehicles",
    "postprocess",
    "vehicle_class_ids",
]

# Darknet's coco.names order (80 classes); ONNX exports of Ultralytics models say "motorcycle".
COCO_NAMES: tuple[str, ...] = (
    "person", "bicycle", "car", "motorbike", "aeroplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella",
    "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
    "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "sofa", "pottedplant",
    "bed", "diningtable", "toilet", "tvmonitor", "laptop", "mouse", "remote", "keyboard",
    "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock",
    "vase", "scissors", "teddy bear", "hair drier", "toothbrush",
)  # fmt: skip
VEHICLE_CLASSES: tuple[str, ...] = ("car", "bus", "truck", "motorbike", "motorcycle")
PAD_GREY = 114  # Ultralytics' letterbox colour
NMS_CONTAINMENT = 0.9  # a box with >= 90 % of its area inside a better one is the same vehicle


def load_names(names: str | Path | Sequence[str] | None) -> tuple[str, ...]:
    """Class names: ``None`` (COCO's 80), a sequence of names, or a ``.names`` file (one a line).

    >>> load_names(["car", "bus"])
    ('car', 'bus')
    >>> len(load_names(None))
    80
    """
    if names is None:
        return COCO_NAMES
    if isinstance(names, str | Path):
        path = Path(names)
        if not path.is_file():
            raise FileNotFoundError(f"class names file not found: {path}")
        out = tuple(line.strip() for line in path.read_text().splitlines() if line.strip())
        if not out:
            raise ValueError(f"class names file {path}: expected one name a line, got none")
        return out
    out = tuple(str(n) for n in names)
    if not out:
        raise ValueError("expected at least one class name, got an empty list")
    return out


def vehicle_class_ids(names: Sequence[str], classes: Iterable[str] = VEHICLE_CLASSES) -> np.ndarray:
    """Indices into ``names`` of the wanted ``classes`` (case-insensitive); none found: ValueError.

    >>> vehicle_class_ids(load_names(None)).tolist()
    [2, 3, 5, 7]
    """
    wanted = {c.strip().lower() for c in classes}
    ids = [i for i, n in enumerate(names) if n.strip().lower() in wanted]
    if not ids:
        raise ValueError(
            f"none of the classes {sorted(wanted)} is among the model's {len(names)} class names "
            f"(first: {list(names[:5])})"
        )
    return np.array(ids, dtype=np.int64)


# --- letterbox ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class LetterboxTransform:
    """Frame -> network input: ``x_in = x_frame * scale_x + pad_x_px`` (same for y)."""

    scale_x: float
    scale_y: float
    pad_x_px: float
    pad_y_px: float
    frame_width_px: int
    frame_height_px: int

    def to_frame(self, xyxy_input: np.ndarray) -> np.ndarray:
        """Boxes in network-input pixels -> frame pixels, clipped to the frame.

        >>> t = letterbox_transform(640, 320, 416, 416)
        >>> t.to_frame(np.array([[0.0, 104.0, 416.0, 312.0]])).tolist()
        [[0.0, 0.0, 640.0, 320.0]]
        """
        b = np.asarray(xyxy_input, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = (b[:, [0, 2]] - self.pad_x_px) / self.scale_x
        b[:, [1, 3]] = (b[:, [1, 3]] - self.pad_y_px) / self.scale_y
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0, self.frame_width_px)
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0, self.frame_height_px)
        return b.astype(np.float32)


def letterbox_transform(
    frame_width_px: int,
    frame_height_px: int,
    input_width_px: int,
    input_height_px: int,
    *,
    keep_aspect: bool = True,
) -> LetterboxTransform:
    """The scale and padding that fit a frame into the input (centred, like Ultralytics)."""
    if keep_aspect:
        s = min(input_width_px / frame_width_px, input_height_px / frame_height_px)
        new_w, new_h = round(frame_width_px * s), round(frame_height_px * s)
        sx, sy = new_w / frame_width_px, new_h / frame_height_px
        return LetterboxTransform(
            sx,
            sy,
            (input_width_px - new_w) // 2,
            (input_height_px - new_h) // 2,
            frame_width_px,
            frame_height_px,
        )
    return LetterboxTransform(
        input_width_px / frame_width_px,
        input_height_px / frame_height_px,
        0.0,
        0.0,
        frame_width_px,
        frame_height_px,
    )


def letterbox(
    frame: np.ndarray, input_size_px: int | tuple[int, int], *, keep_aspect: bool = True
) -> tuple[np.ndarray, LetterboxTransform]:
    """Resize ``frame`` into a ``(width, height)`` input (grey 114 padding when aspect is kept).

    >>> img, t = letterbox(np.zeros((360, 640, 3), np.uint8), 416)
    >>> img.shape, (t.pad_x_px, t.pad_y_px)
    ((416, 416, 3), (0, 91))
    """
    in_w, in_h = (input_size_px, input_size_px) if isinstance(input_size_px, int) else input_size_px
    h, w = frame.shape[:2]
    t = letterbox_transform(w, h, in_w, in_h, keep_aspect=keep_aspect)
    new_w, new_h = round(w * t.scale_x), round(h * t.scale_y)
    resized = cv2.resize(frame, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    if (new_w, new_h) == (in_w, in_h):
        return resized, t
    out = np.full((in_h, in_w, 3), PAD_GREY, dtype=np.uint8)
    px, py = int(t.pad_x_px), int(t.pad_y_px)
    out[py : py + new_h, px : px + new_w] = resized
    return out, t


# --- decoding ----------------------------------------------------------------------------------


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


# --- NMS and packaging -------------------------------------------------------------------------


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


def config_options(options: Mapping[str, object], *, path_keys: Sequence[str]) -> dict[str, object]:
    """Keyword options (from the CLI or JSON) made fit for a frozen YOLO config: ``names`` and
    ``classes`` lists become tuples, a ``classes`` string ``"car,bus"`` is split, paths become
    strings.

    >>> config_options({"classes": "car,bus", "model": Path("m.onnx")}, path_keys=("model",))
    {'classes': ('car', 'bus'), 'model': 'm.onnx'}
    """
    opts = dict(options)
    for key in ("names", "classes"):
        value = opts.get(key)
        if isinstance(value, list):
            opts[key] = tuple(value)
        elif key == "classes" and isinstance(value, str):
            opts[key] = tuple(value.split(","))
    for key in path_keys:
        if key in opts:
            opts[key] = str(opts[key])
    return opts
