"""A labelled detection dataset on disk: COCO JSON with scenes, ignore regions and video frames.

The format (``DIR/annotations.json``, images under ``DIR``) is COCO's object-detection format
(https://cocodataset.org/#format-data) with a few fields of our own, all optional for other tools:

- ``images[]``: ``id``, ``file_name`` (relative to ``DIR``), ``width``, ``height``, and ours:
  ``scene`` (the camera it comes from: datasets are split by scene, never by frame), ``video``
  (the clip the frame was taken from, relative to ``DIR``) and ``frame_index`` (its index in it),
  so that a stateful detector (background subtraction) can watch the frames before it;
- ``annotations[]``: ``id``, ``image_id``, ``category_id``, ``bbox`` ``[x, y, w, h]`` in pixels,
  ``area``, ``iscrowd`` (1: an *ignore region* — far or dense vehicles not labelled one by one;
  detections inside count neither way), and ours: ``occluded`` (``true``: less than half of the
  vehicle is visible, or the image edge cuts it; ignored in scoring, never missed);
- ``categories[]``: the vehicle classes (``car``, ``van``, ``truck``, ``bus``, ``motorbike``);
- ``scenes[]`` (ours): ``name``, ``split`` (``test``: reported, never trained on), ``source``,
  ``licence``, a description.

:func:`load_dataset` reads and checks it; :meth:`LabelledImage.split` turns an image's labels into
the targets and ignore boxes that :func:`~signalsight.vision.detect.evaluate.match_frame` takes.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.vision.detect.evaluate import MetricsAccumulator, match_frame

__all__ = ["DetectionDataset", "LabelledImage", "load_dataset"]

ANNOTATIONS = "annotations.json"


@dataclass(frozen=True)
class LabelledImage:
    """One labelled frame: its file, scene, and boxes (``xyxy`` pixels, ``x2``/``y2`` exclusive)."""

    image_id: int
    path: Path
    scene: str
    width: int
    height: int
    boxes: np.ndarray
    kinds: tuple[str, ...]
    occluded: np.ndarray
    crowd: np.ndarray
    video: Path | None = None
    frame_index: int | None = None

    def split(self, min_height_px: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(targets, target_index, ignores)``: the boxes scored (not occluded, not a crowd
        region, at least ``min_height_px`` tall), their indices into :attr:`boxes`, and every
        other box as an ignore region."""
        tall = (self.boxes[:, 3] - self.boxes[:, 1]) >= min_height_px
        is_target = tall & ~self.occluded & ~self.crowd
        index = np.flatnonzero(is_target)
        return self.boxes[is_target], index, self.boxes[~is_target]

    def read(self) -> np.ndarray:
        """The frame, BGR (ValueError naming the file where OpenCV cannot read it)."""
        import cv2

        frame = cv2.imread(str(self.path), cv2.IMREAD_COLOR)
        if frame is None:
            raise ValueError(f"{self.path}: not an image OpenCV can read")
        return frame


@dataclass(frozen=True)
class DetectionDataset:
    """A loaded dataset: its folder, images (in file order) and scene descriptions."""

    root: Path
    images: tuple[LabelledImage, ...]
    scenes: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def scene_names(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(im.scene for im in self.images))

    def pooled_matches(
        self,
        detect: Callable[[np.ndarray], Any],
        min_height_px: float = 0.0,
        into: MetricsAccumulator | None = None,
    ) -> MetricsAccumulator:
        """``detect`` (a frame -> ``supervision.Detections``) run on every image and matched at
        IoU 0.5 to its targets at least ``min_height_px`` tall, pooled (into ``into`` where given,
        for several datasets): from a low threshold, one run gives every higher threshold's
        figures (:func:`~signalsight.vision.detect.evaluate.precision_recall_curve`)."""
        acc = MetricsAccumulator() if into is None else into
        for image in self.images:
            det = detect(image.read())
            targets, _, ignores = image.split(min_height_px)
            acc.add(match_frame(det.xyxy, det.confidence, targets, ignores))
        return acc

    def select(self, scenes: tuple[str, ...]) -> DetectionDataset:
        """The images of ``scenes`` only (ValueError naming an unknown one)."""
        unknown = [s for s in scenes if s not in self.scene_names]
        if unknown:
            raise ValueError(
                f"--scenes: expected some of {', '.join(self.scene_names)}, got {unknown[0]!r}"
            )
        keep = tuple(im for im in self.images if im.scene in scenes)
        return DetectionDataset(self.root, keep, {k: self.scenes.get(k, {}) for k in scenes})


def _fail(root: Path, what: str) -> ValueError:
    return ValueError(f"dataset {root}: {what}")


def load_dataset(root: Path | str) -> DetectionDataset:
    """Read ``root/annotations.json`` (see the module docstring) and check it.

    Raises:
        ValueError: a missing folder or file, JSON that is not this format, an image file that is
            not there, or a box that is not ``[x, y, w, h]`` with positive size inside its image.
    """
    root = Path(root)
    path = root / ANNOTATIONS
    if not path.is_file():
        raise _fail(root, f"expected a folder with {ANNOTATIONS} (COCO JSON), found none")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise _fail(root, f"{ANNOTATIONS} is not JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("images"), list):
        raise _fail(root, f"{ANNOTATIONS}: expected a COCO object with 'images' and 'annotations'")
    cats = {c["id"]: c["name"] for c in data.get("categories", []) if "id" in c and "name" in c}
    by_image: dict[int, list[dict[str, Any]]] = {}
    for k, a in enumerate(data.get("annotations", [])):
        try:
            by_image.setdefault(int(a["image_id"]), []).append(a)
        except (KeyError, TypeError, ValueError):
            raise _fail(root, f"annotations[{k}]: expected an image_id") from None
    images = []
    for k, im in enumerate(data["images"]):
        try:
            image_id, name = int(im["id"]), str(im["file_name"])
            w, h = int(im["width"]), int(im["height"])
        except (KeyError, TypeError, ValueError):
            raise _fail(root, f"images[{k}]: expected id, file_name, width and height") from None
        file = root / name
        if not file.is_file():
            raise _fail(root, f"images[{k}]: {name} is not there")
        boxes, kinds, occluded, crowd = [], [], [], []
        for a in by_image.get(image_id, []):
            bbox = a.get("bbox")
            if (
                not isinstance(bbox, list)
                or len(bbox) != 4
                or not all(isinstance(v, int | float) for v in bbox)
                or bbox[2] <= 0
                or bbox[3] <= 0
                or bbox[0] < -1
                or bbox[1] < -1
                or bbox[0] + bbox[2] > w + 1
                or bbox[1] + bbox[3] > h + 1
            ):
                raise _fail(
                    root,
                    f"annotation {a.get('id')} of {name}: expected bbox [x, y, w, h] with w, h > 0 "
                    f"inside the {w}x{h} image, got {bbox!r}",
                )
            x, y, bw, bh = (float(v) for v in bbox)
            boxes.append((x, y, x + bw, y + bh))
            kinds.append(cats.get(a.get("category_id"), "vehicle"))
            occluded.append(bool(a.get("occluded", False)))
            crowd.append(bool(a.get("iscrowd", 0)))
        video = im.get("video")
        images.append(
            LabelledImage(
                image_id,
                file,
                str(im.get("scene", "default")),
                w,
                h,
                np.array(boxes, dtype=np.float64).reshape(-1, 4),
                tuple(kinds),
                np.array(occluded, dtype=bool),
                np.array(crowd, dtype=bool),
                None if video is None else root / str(video),
                None if im.get("frame_index") is None else int(im["frame_index"]),
            )
        )
    if not images:
        raise _fail(root, f"{ANNOTATIONS} has no images")
    scenes = {str(s["name"]): dict(s) for s in data.get("scenes", []) if "name" in s}
    return DetectionDataset(root, tuple(images), scenes)
