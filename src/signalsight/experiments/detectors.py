"""A detector from a backend name, its ``--detector-option`` pairs (parsed by the CLI) and
``--conf``, checked, into :func:`signalsight.vision.detect.create_detector` (what ``detect`` and
``count`` share), and the vision sensor's config from the same."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

__all__ = ["Pairs", "build_detector", "detector_options", "vision_config"]

_THRESHOLD_KEY = {
    "bundled": "score_threshold",
    "darknet": "conf_threshold",
    "onnx": "conf_threshold",
}
_NEEDS = {
    "darknet": ("weights", "weights=FILE.weights (and cfg=FILE.cfg, names=FILE.names for a "
                "model other than the shipped YOLOv4-Tiny cfg)"),
    "onnx": ("model", "model=FILE.onnx"),
}  # fmt: skip


Pairs = Iterable[tuple[str, Any]]


def detector_options(
    backend: str, options: Pairs | None = None, conf: float | None = None
) -> dict[str, Any]:
    """The keyword options for ``create_detector(backend, ...)``: ``options`` (``(key, value)``
    pairs) and ``conf`` as the backend's threshold. Raises ``ValueError`` on a missing
    weights/model option or a bad ``conf``."""
    opts: dict[str, Any] = dict(options or ())
    if backend in _NEEDS and _NEEDS[backend][0] not in opts:
        raise ValueError(f"--backend {backend} needs --detector-option {_NEEDS[backend][1]}")
    if conf is not None:
        if backend == "bgsub":
            raise ValueError("--conf does not apply to --backend bgsub (it has no scores)")
        if not 0.0 < conf < 1.0:
            raise ValueError(f"--conf must be in (0, 1), got {conf}")
        key = _THRESHOLD_KEY.get(backend)
        if key is not None:
            if key in opts:
                raise ValueError(f"give either --conf or --detector-option {key}=..., not both")
            opts[key] = conf
    return opts


def build_detector(
    backend: str,
    options: Pairs | None = None,
    conf: float | None = None,
    *,
    fps_hz: float | None = None,
) -> Any:
    """The detector ``backend`` with :func:`detector_options`; ``fps_hz`` (a video's frame rate)
    goes to ``bgsub`` unless an option sets it. Bad input raises ``ValueError``/``OSError``."""
    from signalsight.vision.detect import create_detector

    opts = detector_options(backend, options, conf)
    if backend == "bgsub" and fps_hz is not None and "fps_hz" not in opts:
        opts["fps_hz"] = fps_hz
    try:
        return create_detector(backend, **opts)
    except TypeError as exc:  # an option the backend's config does not have
        raise ValueError(f"--detector-option: {exc}") from None


def vision_config(
    backend: str,
    options: Pairs | None,
    condition: str,
    tracker: str = "bytetrack",
    **more: Any,
) -> Any:
    """The vision sensor's :class:`~signalsight.vision.sensor.VisionConfig` from ``--backend``,
    its ``--detector-option`` pairs, ``--condition`` and ``more`` fields (``miss_rate``, ...)."""
    from dataclasses import replace

    from signalsight.vision.render import CONDITION_NAMES
    from signalsight.vision.sensor import VisionConfig

    if condition not in CONDITION_NAMES:
        raise ValueError(
            f"--condition must be one of {', '.join(CONDITION_NAMES)}, got {condition!r}"
        )
    config = VisionConfig(
        backend=backend, backend_options=tuple(options or ()), condition=condition,
        tracker=tracker,
    )  # fmt: skip
    return replace(config, **more) if more else config
