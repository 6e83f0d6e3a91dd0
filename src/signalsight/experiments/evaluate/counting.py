"""What ``signalsight count`` (any video or stream) and ``signalsight evaluate count`` (rendered
truth) do with their options: lanes from ``--lane`` specs and ``--lanes`` files, then
:func:`signalsight.vision.io.video.count_video`, or the evaluation
:func:`signalsight.experiments.evaluate.count.evaluate_counting` (its scores and results in
:mod:`signalsight.experiments.evaluate.count_scoring`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from signalsight.vision.count import LaneSectors, lane_sectors_from_mapping, parse_lane_spec

if TYPE_CHECKING:
    from signalsight.experiments.evaluate.count_scoring import CountingConfig, CountingReport
    from signalsight.vision.io import CountSummary

__all__ = ["count_from_options", "evaluate_count_from_options", "load_lanes"]


def load_lanes(path: Path) -> list[LaneSectors]:
    """Lanes from a JSON or TOML file: ``{"lanes": [{"name", "sector1", "sector2", "direction"}]}``.

    Raises:
        OSError: the file cannot be read.
        ValueError: bad content or an unknown suffix.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
    elif path.suffix.lower() == ".toml":
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from None
    else:
        raise ValueError(f"--lanes expects a .json or .toml file, got {path.name!r}")
    items = data.get("lanes") if isinstance(data, dict) else data
    if not isinstance(items, list) or not items:
        raise ValueError(f"{path}: expected a non-empty list 'lanes' of lane objects")
    return [lane_sectors_from_mapping(item, f"lane{k}") for k, item in enumerate(items)]


def count_from_options(
    source: str,
    *,
    lane: Sequence[str] | None = None,
    lanes: Path | None = None,
    backend: str = "bundled",
    fps: float | None = None,
    interval: float = 60.0,
    tracker: str = "bytetrack",
    counter: str = "robust",
    out: Path = Path("count-out"),
    no_video: bool = False,
    max_frames: int | None = None,
    on_frame: Callable[[int, int | None], None] | None = None,
    detector_options: Sequence[tuple[str, Any]] | None = None,
    calibration: Path | None = None,
) -> CountSummary:
    """Count the lanes given as ``--lane`` specs and a ``--lanes`` file in a video or stream;
    returns :class:`~signalsight.vision.io.video.CountSummary` (files written into ``out``).
    ``detector_options``: ``(key, value)`` fields of the backend's config (a model file, a
    threshold). ``calibration``: a ``camera.toml`` (``signalsight camera calibrate``) whose lanes
    are counted too, with the sectors and road-plane homography it gives them.

    Raises:
        ValueError: no lane, a bad lane, ``max_frames`` < 1, ``fps`` <= 0, a bad source.
    """
    from signalsight.vision.io import count_video

    specs = [parse_lane_spec(s, f"lane{k}") for k, s in enumerate(lane or [])]
    if lanes is not None:
        specs.extend(load_lanes(lanes))
    if calibration is not None:
        from signalsight.vision.calibration import load_calibration

        cal = load_calibration(calibration)
        if not cal.lanes:
            raise ValueError(f"--calibration {calibration}: it marks no lane ([[lanes]] tables)")
        margin = 0.6 if len(cal.lanes) == 1 else 0.0  # neighbouring lanes must not overlap
        specs.extend(cal.sectors(lane, lateral_margin_m=margin) for lane in cal.lanes)
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1, got {max_frames}")
    if not specs:
        raise ValueError(
            "expected at least one --lane, a --lanes file or a --calibration, got none"
        )
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be > 0 frames/s, got {fps}")
    detector = None
    if detector_options:
        from signalsight.experiments.detectors import build_detector

        detector = build_detector(backend, detector_options, fps_hz=fps)
    return count_video(
        source,
        specs,
        detector=detector,
        backend=backend,
        tracker=tracker,
        counter=counter,
        fps=fps,
        interval_s=interval,
        out=out,
        video=not no_video,
        max_frames=max_frames,
        on_frame=on_frame,
    )


def evaluate_count_from_options(
    config: CountingConfig,
    *,
    out: Path | None = None,
    progress: Callable[[str, float], None] | None = None,
) -> CountingReport:
    """``evaluate count``: the runs of ``config`` evaluated, the report's JSON also written to
    ``out``. ``progress(what, fraction)`` from ``("simulating", 0)`` on.

    Returns the :class:`~signalsight.experiments.evaluate.count_scoring.CountingReport`.
    """
    from signalsight.experiments.evaluate.count import evaluate_counting

    if progress is not None:
        progress("simulating", 0.0)
    report = evaluate_counting(config, progress=progress)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(report.to_dict(), indent=2), encoding="utf-8")
    return report
