"""The detector contract shared by every backend.

``Detector.detect(frame) -> supervision.Detections``: ``frame`` is one BGR ``uint8`` image
(``H x W x 3``, OpenCV's order, what the renderer and ``cv2.VideoCapture`` give). The result holds
boxes in that frame's pixel coordinates (``xyxy`` float32, ``x2, y2`` exclusive like the renderer's
ground truth), ``confidence`` (float32 in [0, 1]), ``class_id`` (int, the backend's class index) and
``data["class_name"]`` (the class names). Every backend has a frozen config dataclass with the
settings that change its output (input size, thresholds, classes), recorded in every result file.

``detect_batch(frames)`` runs several frames (the four cameras of a junction) in one call; backends
that can batch a forward pass do, the others loop.

A backend that scores its boxes may also hand over the ones under its operating threshold, for a
tracker's second stage (:mod:`signalsight.vision.track`): it sets ``scores_below_threshold =
True``, names its ``score_threshold``, and its ``detect_batch(frames, min_score=s)`` returns the
boxes scored ``>= s`` as well. :func:`operating_threshold` finds such a detector, through the
wrappers that time it or drop its boxes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
import supervision as sv

__all__ = [
    "DETECTORS",
    "Detector",
    "backend_names",
    "check_frame",
    "create_detector",
    "detect_batch_down_to",
    "empty_detections",
    "operating_threshold",
    "register_detector",
]


@runtime_checkable
class Detector(Protocol):
    """One frame in, vehicle boxes out. Stateless across frames except ``bgsub`` (``reset()``)."""

    name: str

    @property
    def config(self) -> Any:
        """The frozen settings (a dataclass) that determine this detector's output."""
        ...

    def detect(self, frame: np.ndarray) -> sv.Detections: ...

    def detect_batch(self, frames: Sequence[np.ndarray]) -> list[sv.Detections]: ...

    def reset(self) -> None: ...


def check_frame(frame: object, *, name: str = "frame") -> np.ndarray:
    """Return ``frame`` if it is a non-empty ``H x W x 3`` ``uint8`` array; else ``ValueError``."""
    if not isinstance(frame, np.ndarray):
        raise ValueError(
            f"{name}: expected a numpy array (H x W x 3 uint8), got {type(frame).__name__}"
        )
    if frame.dtype != np.uint8:
        raise ValueError(f"{name}: expected dtype uint8, got {frame.dtype}")
    if frame.ndim != 3 or frame.shape[2] != 3:
        raise ValueError(f"{name}: expected shape H x W x 3 (BGR), got {tuple(frame.shape)}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise ValueError(f"{name}: empty frame of shape {tuple(frame.shape)}")
    return frame


def operating_threshold(detector: object) -> float | None:
    """The detector's own score threshold where it can also give the boxes under it
    (``detect_batch(frames, min_score=...)``); ``None`` for one that cannot (``bgsub``, the
    evaluation's ground-truth feeders, a YOLO backend)."""
    if not getattr(detector, "scores_below_threshold", False):
        return None
    threshold = getattr(detector, "score_threshold", None)
    return None if threshold is None else float(threshold)


def detect_batch_down_to(
    detector: Any, frames: Sequence[np.ndarray], min_score: float | None
) -> list[sv.Detections]:
    """``detector.detect_batch(frames)``, asking for the boxes down to ``min_score`` where one is
    given (a detector :func:`operating_threshold` names)."""
    if min_score is None:
        return list(detector.detect_batch(frames))
    return list(detector.detect_batch(frames, min_score=min_score))


def empty_detections() -> sv.Detections:
    """No boxes, with the same fields every backend fills."""
    d = sv.Detections.empty()
    d.data["class_name"] = np.array([], dtype=str)
    return d


DETECTORS: dict[str, Callable[..., Detector]] = {}


def register_detector(name: str) -> Callable[[Callable[..., Detector]], Callable[..., Detector]]:
    """Class decorator: make a backend selectable by ``name`` in :func:`create_detector`."""

    def wrap(factory: Callable[..., Detector]) -> Callable[..., Detector]:
        DETECTORS[name] = factory
        return factory

    return wrap


_BACKEND_MODULES = {
    "darknet": "signalsight.vision.detect.darknet",
    "onnx": "signalsight.vision.detect.onnx_yolo",
    "bundled": "signalsight.vision.detect.bundled",
    "bgsub": "signalsight.vision.detect.bgsub",
}


def backend_names() -> tuple[str, ...]:
    """The names :func:`create_detector` takes.

    >>> sorted(backend_names())
    ['bgsub', 'bundled', 'darknet', 'onnx']
    """
    return tuple(_BACKEND_MODULES)


def create_detector(name: str, **options: Any) -> Detector:
    """Build the backend called ``name`` (``bundled``, ``bgsub``, ``darknet``, ``onnx``).

    ``options`` go to the backend's constructor (``cfg``/``weights`` for darknet, ``model`` for
    onnx, thresholds, ...). Raises ``ValueError`` naming the known backends for an unknown name.
    """
    import importlib

    if name not in _BACKEND_MODULES:
        known = ", ".join(sorted(_BACKEND_MODULES))
        raise ValueError(f"unknown detector backend {name!r}: expected one of {known}")
    importlib.import_module(_BACKEND_MODULES[name])
    return DETECTORS[name](**options)
