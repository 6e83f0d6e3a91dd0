"""What ``signalsight detect`` does: the boxes, classes and scores a detector backend finds in a
photo or in each frame of a video, and an annotated copy (supervision's box and label
annotators).

:func:`detect_source` builds the detector
(:func:`signalsight.experiments.detectors.build_detector`), reads the photo or the video, runs it
and writes the annotated PNG/JPG or mp4.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.experiments.detectors import Pairs, build_detector, detector_options

__all__ = ["IMAGE_SUFFIXES", "VIDEO_SUFFIXES", "annotate", "detect_source"]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")


def annotate(image: np.ndarray, detections: Any) -> np.ndarray:
    """A copy of ``image`` with the boxes and ``class score`` labels drawn."""
    import supervision as sv

    out = image.copy()
    if len(detections) == 0:
        return out
    thick = max(1, round(min(image.shape[:2]) / 300))
    scale = max(0.35, min(image.shape[:2]) / 900)
    labels = [
        f"{n} {float(c):.2f}"
        for n, c in zip(detections.data["class_name"], detections.confidence, strict=True)
    ]
    out = sv.BoxAnnotator(thickness=thick).annotate(out, detections)
    out = sv.LabelAnnotator(text_scale=scale, text_padding=2).annotate(out, detections, labels)
    return out


def _rows(frame: int, detections: Any) -> list[dict[str, Any]]:
    conf = detections.confidence
    if conf is None:
        conf = np.ones(len(detections), np.float32)
    return [
        {
            "frame": frame,
            "class_name": str(n),
            "score": round(float(c), 4),
            "xyxy": [round(float(v), 2) for v in box],
        }
        for n, c, box in zip(detections.data["class_name"], conf, detections.xyxy, strict=True)
    ]


def _kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in IMAGE_SUFFIXES:
        return "image"
    if suffix in VIDEO_SUFFIXES:
        return "video"
    return "unknown"


def _read_image(path: Path) -> np.ndarray | None:
    import cv2

    data = np.fromfile(str(path), dtype=np.uint8)
    if data.size == 0:
        return None
    img = cv2.imdecode(data, cv2.IMREAD_COLOR)
    return img if img is not None and img.size else None


def detect_source(
    source: Path,
    backend: str,
    options: Pairs | None = None,
    conf: float | None = None,
    *,
    out: Path | None = None,
    max_frames: int = 0,
    on_frame: Callable[[int, int], None] | None = None,
) -> tuple[list[dict[str, Any]], int, Path | None]:
    """Run ``backend`` on the photo or video ``source``.

    Returns the detections (one dict per box: ``frame``, ``class_name``, ``score``, ``xyxy``),
    the number of frames read and the annotated copy written into ``out`` (``None`` without
    ``out``): ``<stem>_<backend>.png`` (``.jpg`` for a JPEG) or ``<stem>_<backend>.mp4``
    (MPEG-4 part 2, OpenCV's ``mp4v``).
    ``max_frames`` > 0 stops a video after that many frames. ``on_frame(done, total)`` reports a
    video's progress after each frame (``total`` 0 when the video does not say).
    """
    if max_frames < 0:
        raise ValueError(f"--max-frames must be >= 0, got {max_frames}")
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # FFmpeg's own lines: one error
    import cv2

    detector_options(backend, options, conf)  # bad options fail before any decoding
    if not source.exists():
        raise FileNotFoundError(f"no such file: {source}")
    if not source.is_file():
        raise ValueError(f"not a file: {source}")
    kind = _kind(source)
    image = _read_image(source) if kind in ("image", "unknown") else None
    if kind == "image" and image is None:
        raise ValueError(f"cannot read {source} as an image (empty, truncated or not a picture)")
    if image is not None:
        if backend == "bgsub":
            raise ValueError(
                "--backend bgsub learns the background from a video's frames: give it a video, "
                "not a photo"
            )
        detector = build_detector(backend, options, conf)
        d = detector.detect(image)
        written = None
        if out is not None:
            suffix = ".jpg" if source.suffix.lower() in (".jpg", ".jpeg") else ".png"
            written = _out_dir(out) / f"{source.stem}_{backend}{suffix}"
            if not cv2.imwrite(str(written), annotate(image, d)):
                raise OSError(f"cannot write {written}")
        return _rows(0, d), 1, written

    cap = cv2.VideoCapture(str(source))
    try:
        ok, frame = cap.read() if cap.isOpened() else (False, None)
        if not ok or frame is None:
            raise ValueError(
                f"cannot read {source} as an image or a video (no frame could be decoded)"
            )
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        fps = fps if 0.0 < fps < 1000.0 else 25.0
        total = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        if max_frames > 0:
            total = min(total, max_frames) if total > 0 else max_frames
        detector = build_detector(backend, options, conf, fps_hz=fps)
        writer = None
        written = None
        if out is not None:
            written = _out_dir(out) / f"{source.stem}_{backend}.mp4"
            h, w = frame.shape[:2]
            writer = cv2.VideoWriter(str(written), cv2.VideoWriter.fourcc(*"mp4v"), fps, (w, h))
            if not writer.isOpened():
                raise OSError(f"cannot open a video writer for {written}")
        rows: list[dict[str, Any]] = []
        k = 0
        try:
            while ok and frame is not None:
                d = detector.detect(frame)
                rows.extend(_rows(k, d))
                if writer is not None:
                    writer.write(annotate(frame, d))
                k += 1
                if on_frame is not None:
                    on_frame(k, total)
                if max_frames > 0 and k >= max_frames:
                    break
                ok, frame = cap.read()
        finally:
            if writer is not None:
                writer.release()
        return rows, k, written
    finally:
        cap.release()


def _out_dir(out: Path) -> Path:
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out must be a folder, {out} is a file")
    out.mkdir(parents=True, exist_ok=True)
    return out
