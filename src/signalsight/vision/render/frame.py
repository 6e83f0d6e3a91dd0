"""The renderer's output: a :class:`RenderedFrame` and each vehicle's :class:`ObjectTruth` in it.

The truth is computed from the world and the renderer's id buffer, never from the pixels; the
camera faults (:mod:`signalsight.vision.render.faults`) move it where they move the picture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ObjectTruth", "RenderedFrame"]


@dataclass(frozen=True)
class ObjectTruth:
    """What one vehicle looks like in one frame (never derived from the pixels).

    Boxes are ``(x1, y1, x2, y2)`` in pixels, ``x1, y1`` inclusive and ``x2, y2`` exclusive, so
    ``width = x2 - x1``.

    Attributes:
        vehicle_id: the pose's id.
        box_xyxy: box of the vehicle's visible pixels (occlusion and image border applied).
        full_box_xyxy: box of the whole vehicle as if nothing hid it, clipped to the image.
        visibility: visible pixels / pixels the vehicle would cover un-occluded inside the image.
        visible_px: number of visible pixels.
        distance_m: distance from the camera to the vehicle's centre.
        kind: the vehicle's class (``car``, ``van``, ``truck``, ``bus``, ``motorbike``).
        in_frame: the share of the whole silhouette inside the image (a vehicle cut by the
            frame edge shows a fraction; detection ignores those under half).
    """

    vehicle_id: str
    box_xyxy: tuple[int, int, int, int]
    full_box_xyxy: tuple[int, int, int, int]
    visibility: float
    visible_px: int
    distance_m: float
    kind: str = "car"
    in_frame: float = 1.0

    def to_dict(self) -> dict[str, object]:
        return {
            "vehicle_id": self.vehicle_id,
            "box_xyxy": list(self.box_xyxy),
            "full_box_xyxy": list(self.full_box_xyxy),
            "visibility": round(self.visibility, 4),
            "visible_px": self.visible_px,
            "distance_m": round(self.distance_m, 3),
            "kind": self.kind,
            "in_frame": round(self.in_frame, 4),
        }


@dataclass(frozen=True)
class RenderedFrame:
    """A frame and, beside it, the ground truth of every vehicle with at least one visible pixel.

    ``dropped``: the camera lost this frame (a fault, :mod:`signalsight.vision.render.faults`);
    skip it.
    It still holds the previous frame's picture and truth, for consumers that do not look.
    """

    image: np.ndarray
    objects: tuple[ObjectTruth, ...]
    dropped: bool = False
