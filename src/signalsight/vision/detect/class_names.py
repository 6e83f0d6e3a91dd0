"""The classes a YOLO model knows, and the vehicle classes among them.

- ``COCO_NAMES``: Darknet's ``coco.names`` (80 classes, in order); ``VEHICLE_CLASSES``: the
  vehicle classes kept by default (COCO car, bus, truck, motorbike; ``motorcycle`` as ONNX
  exports of Ultralytics models spell it);
- :func:`load_names`: class names from ``None`` (COCO's), a list, or a ``.names`` file;
- :func:`vehicle_class_ids`: the indices of the wanted classes in a names list.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

__all__ = ["COCO_NAMES", "VEHICLE_CLASSES", "load_names", "vehicle_class_ids"]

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
