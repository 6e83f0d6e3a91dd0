"""What the YOLO backends (``darknet``, ``onnx``) share around their configs: keyword options in,
the threshold checks, and the post-processing their NMS settings ask for.

- :func:`config_options`: keyword options (from the CLI or JSON) made fit for a frozen config;
- :func:`resolve_config`: a backend's config from ``config=`` or from keyword options, not both;
- :func:`check_score_thresholds`: ``conf_threshold`` in [0, 1] and ``nms_iou`` in (0, 1];
- :func:`postprocess_with`: :func:`~signalsight.vision.detect.nms.postprocess` with a config's
  ``nms_iou``, ``class_agnostic_nms`` and ``nms_containment``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, TypeVar

import numpy as np
import supervision as sv

from signalsight.vision.detect.letterboxing import LetterboxTransform
from signalsight.vision.detect.nms import postprocess

__all__ = [
    "NmsSettings",
    "check_score_thresholds",
    "config_options",
    "postprocess_with",
    "resolve_config",
]

ConfigT = TypeVar("ConfigT")


class NmsSettings(Protocol):
    """The NMS fields of a YOLO backend's config (``DarknetConfig``, ``OnnxYoloConfig``)."""

    @property
    def nms_iou(self) -> float: ...

    @property
    def class_agnostic_nms(self) -> bool: ...

    @property
    def nms_containment(self) -> float | None: ...


def config_options(options: Mapping[str, object], *, path_keys: Sequence[str]) -> dict[str, object]:
    """Keyword options (from the CLI or JSON) made fit for a frozen YOLO config: ``names`` and
    ``classes`` lists become tuples, a ``classes`` string ``"car,bus"`` is split, paths become
    strings.

    >>> from pathlib import Path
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


def resolve_config(
    config_type: type[ConfigT],
    config: ConfigT | None,
    options: Mapping[str, object],
    *,
    required: str,
    missing: str,
    path_keys: Sequence[str],
) -> ConfigT:
    """``config``, or (``None``) a ``config_type`` from the keyword ``options``.

    Raises:
        ValueError: ``missing`` where ``options`` lack the ``required`` key; both ``config``
            and ``options`` given.

    >>> from dataclasses import dataclass
    >>> from pathlib import Path
    >>> @dataclass(frozen=True)
    ... class Cfg:
    ...     model: str
    ...     classes: tuple[str, ...] = ()
    >>> resolve_config(Cfg, None, {"model": Path("m.onnx"), "classes": "car,bus"},
    ...                required="model", missing="expected model=PATH", path_keys=("model",))
    Cfg(model='m.onnx', classes=('car', 'bus'))
    """
    if config is None:
        if required not in options:
            raise ValueError(missing)
        opts: dict[str, Any] = config_options(options, path_keys=path_keys)
        return config_type(**opts)
    if options:
        raise ValueError(f"give either config= or options, not both (got {sorted(options)})")
    return config


def check_score_thresholds(conf_threshold: float, nms_iou: float) -> None:
    """``ValueError`` unless ``conf_threshold`` is in [0, 1] and ``nms_iou`` in (0, 1]."""
    if not 0.0 <= conf_threshold <= 1.0:
        raise ValueError(f"conf_threshold must be in [0, 1], got {conf_threshold}")
    if not 0.0 < nms_iou <= 1.0:
        raise ValueError(f"nms_iou must be in (0, 1], got {nms_iou}")


def postprocess_with(
    config: NmsSettings,
    xyxy_input: np.ndarray,
    confidence: np.ndarray,
    class_id: np.ndarray,
    transform: LetterboxTransform,
    names: Sequence[str],
) -> sv.Detections:
    """:func:`~signalsight.vision.detect.nms.postprocess` with ``config``'s NMS settings."""
    return postprocess(
        xyxy_input,
        confidence,
        class_id,
        transform,
        names,
        config.nms_iou,
        class_agnostic=config.class_agnostic_nms,
        containment=config.nms_containment,
    )
