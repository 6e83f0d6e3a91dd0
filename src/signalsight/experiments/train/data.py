"""The bundled detector's training data: rendered frames, real frames, and the batches made of them.

- :func:`rendered_set`: frames of our synthetic cameras from seeded SUMO runs of the two-ring map
  (training seeds only: :data:`~signalsight.vision.render.labels.TRAIN_SEEDS`), six conditions with
  ``hard`` (camera faults), the urban vehicle mix, jittered camera poses; kept at the rendered
  size (640x360) with the renderer's truth (targets, and ignore boxes for vehicles under half
  visible or too small). Cached as one ``.npz`` under the temporary folder, never in the
  repository.
- :func:`real_set`: real camera frames with boxes (:mod:`signalsight.experiments.train.real_frames`
  gathers them and writes them in the benchmark's own COCO format).
- :class:`Sampler`: training batches at the model input: a random zoom (so a 352x288 CCTV frame
  and a 1280x720 one both appear at many scales), a random crop or pad to the input, a horizontal
  flip (left- and right-hand traffic), photometric changes; and the CenterNet targets of each
  batch at the model's stride (:func:`~signalsight.experiments.train.model.centernet_targets`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from signalsight.vision.render import TRAIN_SEEDS, is_target

__all__ = ["CONDITION_WEIGHTS", "RenderConfig", "Sampler", "SourceSet", "real_set", "rendered_set"]

CONDITION_WEIGHTS = {
    "day": 0.26,
    "dusk": 0.13,
    "night": 0.16,
    "rain": 0.15,
    "fog": 0.1,
    "hard": 0.2,  # a seeded light/weather with 2-4 camera faults (vision.faults)
}


@dataclass(frozen=True)
class RenderConfig:
    """Which rendered frames the training set holds."""

    seed: int = 0
    n_frames: int = 3000
    frames_per_camera: int = 6
    frame_gap_s: float = 2.5
    width_px: int = 640
    height_px: int = 360

    @property
    def n_scenes(self) -> int:
        return math.ceil(self.n_frames / (4 * self.frames_per_camera))


@dataclass
class SourceSet:
    """Frames of one kind (rendered or real) with their boxes.

    ``images``: list of HxWx3 uint8 BGR; ``boxes``: per image an (N, 4) float32 xyxy array;
    ``target``: per image an (N,) bool array (False: an ignore box); ``names``: per image a
    label for the record (seed and condition, or scene and file).
    """

    images: list[np.ndarray]
    boxes: list[np.ndarray]
    target: list[np.ndarray]
    names: list[str]

    def __len__(self) -> int:
        return len(self.images)

    @property
    def n_targets(self) -> int:
        return int(sum(t.sum() for t in self.target))


def _scene_choices(seed: int, k: int) -> tuple[int, str, float]:
    rng = np.random.default_rng([seed, k, 77])
    scene_seed = TRAIN_SEEDS.start + seed * 50_000 + k
    names = list(CONDITION_WEIGHTS)
    cond = names[int(rng.choice(len(names), p=list(CONDITION_WEIGHTS.values())))]
    warmup = float(rng.uniform(20.0, 240.0))
    return scene_seed, cond, warmup


def rendered_set(config: RenderConfig, cache: Path, log=print) -> SourceSet:
    """Render (or load from ``cache``) the training frames of our cameras."""
    if cache.exists():
        with np.load(cache) as z:
            n = int(z["n"])
            if n >= config.n_frames or int(z["requested"]) == config.n_frames:
                n = min(n, config.n_frames)
                images = list(z["images"][:n])
                offsets = z["offsets"]
                boxes = [z["boxes"][offsets[i] : offsets[i + 1]] for i in range(n)]
                target = [z["target"][offsets[i] : offsets[i + 1]] for i in range(n)]
                names = list(z["names"][:n])
                log(f"loaded {n} rendered frames from {cache}")
                return SourceSet(images, boxes, target, [str(x) for x in names])
    from signalsight.sim.dataset import labelled_frames

    images, boxes, target, names = [], [], [], []
    started = time.perf_counter()
    for k in range(config.n_scenes):
        scene_seed, cond, warmup = _scene_choices(config.seed, k)
        for frame in labelled_frames(
            scene_seed,
            cond,
            split="train",
            n_frames=config.frames_per_camera,
            fps=1.0 / config.frame_gap_s,
            width=config.width_px,
            height=config.height_px,
            warmup_s=warmup,
        ):
            images.append(frame.image)
            b = [o.box_xyxy for o in frame.objects]
            boxes.append(np.array(b, np.float32).reshape(-1, 4))
            target.append(
                np.array(
                    [is_target(o, image_height_px=config.height_px) for o in frame.objects], bool
                )
            )
            names.append(f"seed {scene_seed} {cond} {frame.camera} {frame.frame_index}")
            if len(images) >= config.n_frames:
                break
        if len(images) >= config.n_frames:
            break
        if k % 10 == 0:
            log(
                f"scene {k + 1}/{config.n_scenes} (seed {scene_seed}, {cond}): {len(images)} "
                f"frames, {time.perf_counter() - started:.0f} s"
            )
    offsets = np.cumsum([0] + [len(b) for b in boxes])
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        cache,
        n=len(images),
        requested=config.n_frames,  # a camera may see fewer frames than asked for
        images=np.stack(images),
        boxes=np.concatenate(boxes) if boxes else np.zeros((0, 4), np.float32),
        target=np.concatenate(target) if target else np.zeros(0, bool),
        offsets=offsets,
        names=np.array(names),
    )
    log(f"rendered {len(images)} frames in {time.perf_counter() - started:.0f} s -> {cache}")
    return SourceSet(images, boxes, target, names)


def real_set(dataset_dirs: list[Path], *, min_height_px: float = 8.0) -> SourceSet:
    """Real frames from datasets in the benchmark's COCO format (their scenes' ``split`` must be
    ``train``); vehicles under ``min_height_px``, occluded ones and crowd regions are ignore
    boxes.

    Raises:
        ValueError: a dataset with a scene not marked for training (a reported scene must never
            be trained on).
    """
    from signalsight.vision.detect import load_dataset

    images, boxes, target, names = [], [], [], []
    for d in dataset_dirs:
        ds = load_dataset(d)
        for scene in ds.scene_names:
            split = ds.scenes.get(scene, {}).get("split")
            if split != "train":
                raise ValueError(
                    f"dataset {d}: scene {scene!r} is marked split={split!r}; only scenes marked "
                    "'train' may be trained on"
                )
        for im in ds.images:
            frame = cv2.imread(str(im.path), cv2.IMREAD_COLOR)
            if frame is None:
                raise ValueError(f"{im.path}: not an image OpenCV can read")
            tall = (im.boxes[:, 3] - im.boxes[:, 1]) >= min_height_px
            images.append(frame)
            boxes.append(im.boxes.astype(np.float32))
            target.append(tall & ~im.occluded & ~im.crowd)
            names.append(f"{im.scene} {im.path.name}")
    return SourceSet(images, boxes, target, names)


def _photometric(x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Contrast, brightness, colour gains, blur and sensor noise on one float32 BGR image."""
    mean = x.mean()
    x = (x - mean) * rng.uniform(0.7, 1.3) + mean
    x = x * rng.uniform(0.6, 1.4) * rng.uniform(0.88, 1.12, size=3).astype(np.float32)
    if rng.random() < 0.3:
        x = cv2.GaussianBlur(x, (0, 0), rng.uniform(0.5, 1.4))
    if rng.random() < 0.5:
        x = x + rng.normal(0.0, rng.uniform(1.0, 7.0), x.shape).astype(np.float32)
    if rng.random() < 0.15:  # a grey picture (night IR cameras, washed-out CCTV)
        g = x.mean(axis=2, keepdims=True)
        x = np.repeat(g, 3, axis=2)
    return np.clip(x, 0.0, 255.0)


class Sampler:
    """Training batches at ``input_hw`` from several :class:`SourceSet` drawn with ``weights``.

    Each sample: the frame scaled to fit the input, times a random zoom in ``zoom``; a random
    window of the input's size (padded with grey 114 where the frame is smaller); a horizontal
    flip with probability 1/2; photometric changes. Boxes follow; a target box cut to under 60 %
    of its area, or under 6 px tall, becomes an ignore box.
    """

    def __init__(
        self,
        sets: list[SourceSet],
        weights: list[float],
        input_hw: tuple[int, int],
        *,
        zoom: tuple[float, float] = (0.55, 1.8),
        seed: int = 0,
    ) -> None:
        if len(sets) != len(weights) or not sets:
            raise ValueError("expected one weight per source set")
        keep = [(s, w) for s, w in zip(sets, weights, strict=True) if len(s) and w > 0]
        self.sets = [s for s, _ in keep]
        w = np.array([w for _, w in keep], float)
        self.p = w / w.sum()
        self.input_hw = input_hw
        self.zoom = zoom
        self.rng = np.random.default_rng(seed)

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rng = self.rng
        src = self.sets[int(rng.choice(len(self.sets), p=self.p))]
        i = int(rng.integers(len(src)))
        image, boxes, target = src.images[i], src.boxes[i].copy(), src.target[i].copy()
        ih, iw = self.input_hw
        h, w = image.shape[:2]
        s = min(iw / w, ih / h) * math.exp(
            rng.uniform(math.log(self.zoom[0]), math.log(self.zoom[1]))
        )
        nw, nh = max(1, round(w * s)), max(1, round(h * s))
        scaled = cv2.resize(
            image, (nw, nh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
        )
        boxes = boxes * s
        x0 = int(rng.integers(0, nw - iw + 1)) if nw > iw else -int(rng.integers(0, iw - nw + 1))
        y0 = int(rng.integers(0, nh - ih + 1)) if nh > ih else -int(rng.integers(0, ih - nh + 1))
        out = np.full((ih, iw, 3), 114, np.uint8)
        sx0, sy0 = max(x0, 0), max(y0, 0)
        dx0, dy0 = max(-x0, 0), max(-y0, 0)
        cw, ch = min(nw - sx0, iw - dx0), min(nh - sy0, ih - dy0)
        out[dy0 : dy0 + ch, dx0 : dx0 + cw] = scaled[sy0 : sy0 + ch, sx0 : sx0 + cw]
        boxes = boxes - np.array([x0, y0, x0, y0], np.float32)
        area0 = np.maximum((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1e-6)
        cut = boxes.copy()
        cut[:, [0, 2]] = np.clip(cut[:, [0, 2]], dx0, dx0 + cw)
        cut[:, [1, 3]] = np.clip(cut[:, [1, 3]], dy0, dy0 + ch)
        area = (cut[:, 2] - cut[:, 0]) * (cut[:, 3] - cut[:, 1])
        alive = area > 0
        target = target & (area / area0 >= 0.6) & ((cut[:, 3] - cut[:, 1]) >= 6)
        boxes, target = cut[alive], target[alive]
        if rng.random() < 0.5:
            out = out[:, ::-1]
            boxes = boxes[:, [2, 1, 0, 3]] * np.array([-1, 1, -1, 1], np.float32) + np.array(
                [iw, 0, iw, 0], np.float32
            )
        x = _photometric(out.astype(np.float32), rng)
        return x.astype(np.uint8), boxes.astype(np.float32), target

    def batch(self, n: int) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
        items = [self.sample() for _ in range(n)]
        return (
            np.stack([x for x, _, _ in items]),
            [b for _, b, _ in items],
            [t for _, _, t in items],
        )


def describe(sets: dict[str, SourceSet]) -> dict[str, Any]:
    """What the training data holds, for the model card."""
    return {
        name: {
            "frames": len(s),
            "target_boxes": s.n_targets,
            "boxes": int(sum(len(b) for b in s.boxes)),
        }
        for name, s in sets.items()
    }
