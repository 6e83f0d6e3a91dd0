"""Fitting a frame into a YOLO network's input, and mapping boxes back to the frame.

- :func:`letterbox` resizes a frame into the network's input, aspect kept with grey padding
  (Ultralytics' convention) or stretched (``keep_aspect=False``, what Darknet itself does);
  :func:`letterbox_frames` does it for a batch of frames, checking each;
- :class:`LetterboxTransform` (from :func:`letterbox_transform`) is the scale and padding used,
  and maps boxes in network-input pixels back to the frame (:meth:`LetterboxTransform.to_frame`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from signalsight.vision.detect.base import check_frame

__all__ = [
    "PAD_GREY",
    "LetterboxTransform",
    "letterbox",
    "letterbox_frames",
    "letterbox_transform",
]

PAD_GREY = 114  # Ultralytics' letterbox colour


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


def letterbox_frames(
    frames: Sequence[np.ndarray], input_size_px: tuple[int, int], *, keep_aspect: bool = True
) -> tuple[list[np.ndarray], list[LetterboxTransform]]:
    """Each of ``frames`` checked (:func:`~signalsight.vision.detect.base.check_frame`, named
    ``frame <i>``) and letterboxed into a ``(width, height)`` input, with its transform.

    >>> imgs, ts = letterbox_frames([np.zeros((360, 640, 3), np.uint8)], (416, 416))
    >>> imgs[0].shape, ts[0].pad_y_px
    ((416, 416, 3), 91)
    """
    images, transforms = [], []
    for i, f in enumerate(frames):
        img, t = letterbox(
            check_frame(f, name=f"frame {i}"), input_size_px, keep_aspect=keep_aspect
        )
        images.append(img)
        transforms.append(t)
    return images, transforms
