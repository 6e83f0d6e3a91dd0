"""Labelled frames: the split of seeds, the evaluation convention and the labelled frame.

Pure data and rules shared by detector training and evaluation; the frames themselves come from
seeded SUMO runs (:func:`signalsight.sim.dataset.labelled_frames`), which this module never
imports.

Seeds are split once and for all: training uses only :data:`TRAIN_SEEDS`, evaluation and tests only
:data:`EVAL_SEEDS` (:func:`check_split` raises on misuse), so no evaluated scene, pose or colour set
was ever seen in training.

Evaluation convention (shared by every backend and ``evaluate detect``):

- A vehicle is a **target** when at least 50 % of it is visible and its visible box is at least
  1/45 of the frame height tall (8 px in a 640x360 frame, 4 px at 320x180: about 70 m away for the
  default camera, :func:`is_target`); any other vehicle is **ignore**: a prediction matched to it
  is neither a true nor a false positive, and missing it is no error. (The size floor keeps the
  2-6 px specks on the horizon, on the far ring, out of the score, as KITTI's minimum height does.)
- Predictions are matched to the **visible box** (``ObjectTruth.box_xyxy``: the bounding box of
  the vehicle's visible pixels), not the un-occluded ``full_box_xyxy``, at IoU >= 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from signalsight.vision.render.frame import ObjectTruth

__all__ = [
    "CONDITIONS_EVAL",
    "CONDITIONS_TRAIN",
    "EVAL_SEEDS",
    "MIN_HEIGHT_FRACTION",
    "MIN_IN_FRAME",
    "MIN_VISIBILITY",
    "SPLITS",
    "TRAIN_SEEDS",
    "LabelledFrame",
    "check_split",
    "is_target",
]

TRAIN_SEEDS = range(1000, 1_000_000)
EVAL_SEEDS = range(0, 1000)
SPLITS = {"train": TRAIN_SEEDS, "eval": EVAL_SEEDS}
CONDITIONS_TRAIN = ("day", "dusk", "night", "rain", "fog", "hard")
CONDITIONS_EVAL = ("day", "dusk", "night", "rain", "fog", "hard")
MIN_VISIBILITY = 0.5
MIN_IN_FRAME = 0.5  # of the silhouette inside the image
MIN_HEIGHT_FRACTION = 1.0 / 45.0  # of the frame height: 8 px at 360 rows


def check_split(seed: int, split: str) -> int:
    """Return ``seed`` if it belongs to ``split`` (``train`` or ``eval``); else ``ValueError``.

    >>> check_split(3, "eval"), check_split(1000, "train")
    (3, 1000)
    """
    if split not in SPLITS:
        raise ValueError(f"split must be 'train' or 'eval', got {split!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    seeds = SPLITS[split]
    if int(seed) not in seeds:
        raise ValueError(
            f"{split} seeds are {seeds.start}..{seeds.stop - 1}, got {seed}: "
            "training and evaluation must never share a seed"
        )
    return int(seed)


def is_target(
    obj: ObjectTruth,
    min_visibility: float = MIN_VISIBILITY,
    *,
    image_height_px: int = 360,
    min_height_fraction: float = MIN_HEIGHT_FRACTION,
) -> bool:
    """Whether ``obj`` counts in precision/recall; otherwise it is *ignore*.

    A target is at least ``min_visibility`` visible, at least half inside the frame (a vehicle
    the image edge cuts to a slice of roof is no detection target), and its visible box is at
    least ``min_height_fraction * image_height_px`` pixels tall (pass the frame's height).
    """
    _, y1, _, y2 = obj.box_xyxy
    return (
        obj.visibility >= min_visibility
        and getattr(obj, "in_frame", 1.0) >= MIN_IN_FRAME
        and (y2 - y1) >= min_height_fraction * image_height_px - 1e-9
    )


@dataclass(frozen=True)
class LabelledFrame:
    """One camera frame and the renderer's truth of every vehicle with a visible pixel.

    Attributes:
        image: BGR ``uint8`` ``H x W x 3``.
        objects: per vehicle the visible box, full box and visibility (nearest first).
        condition: the condition's name (``day``, ``dusk``, ``night``, ``rain``, ``fog``).
        camera: the camera's name.
        seed: the scene seed.
        t_s: simulation time of the frame.
        frame_index: 0-based index of the frame within this call (per camera).
    """

    image: np.ndarray
    objects: tuple[ObjectTruth, ...]
    condition: str
    camera: str
    seed: int
    t_s: float
    frame_index: int

    @property
    def targets(self) -> tuple[ObjectTruth, ...]:
        """The vehicles that count (:func:`is_target` at this frame's height)."""
        h = self.image.shape[0]
        return tuple(o for o in self.objects if is_target(o, image_height_px=h))

    @property
    def ignored(self) -> tuple[ObjectTruth, ...]:
        """The vehicles that neither count as found nor as missed."""
        h = self.image.shape[0]
        return tuple(o for o in self.objects if not is_target(o, image_height_px=h))
