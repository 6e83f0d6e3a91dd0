"""A detector from command-line words: a backend name, ``--detector-option KEY=VALUE`` pairs and
``--conf``, checked, into :func:`signalsight.vision.detect.create_detector` (what ``detect`` and
``count`` share)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["build_detector", "detector_options"]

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


def detector_options(
    backend: str, options: Sequence[str] | None = None, conf: float | None = None
) -> dict[str, Any]:
    """The keyword options for ``create_detector(backend, ...)``: ``options`` (``KEY=VALUE``
    strings, values read as JSON where they parse) and ``conf`` as the backend's threshold.
    Raises ``ValueError`` on bad syntax, a missing weights/model option or a bad ``conf``."""
    from signalsight.experiments.parsing import parse_pairs

    opts: dict[str, Any] = dict(parse_pairs(list(options or ()), "--detector-option"))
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
    options: Sequence[str] | None = None,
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
