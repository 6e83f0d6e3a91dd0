"""``bgsub``: weight-free vehicle boxes for a fixed camera, by background subtraction.

Per frame:

1. OpenCV's MOG2 (default) or KNN background model gives a foreground mask; shadow pixels (value
   127) are dropped, only confident foreground (255) is kept.
2. Morphology: an opening (salt noise, rain streaks) and a closing (glass and dark paint that
   match the road) turn the mask into solid blobs; tiny blobs (``min_area_px``) are dropped.
3. Merge: fragments of one vehicle (blobs whose boxes overlap, or sit on top of each other with a
   gap under ``merge_gap_px``) are joined.
4. Split: a queue seen from behind a lamppost is one blob of several vehicles. Row by row, the
   blob's left and right edges move smoothly within a vehicle (the cabin is ~10 % narrower each
   side) but jump where a farther, narrower vehicle starts; a jump of more than
   ``split_jump_frac`` (half) of the blob's width cuts the blob there.
5. Confidence: the foreground fill of the box (a solid vehicle is ~0.7-1, noise is sparse).

**Stopped vehicles.** With the default learning a car waiting at a red light is absorbed into the
background in ~10 s (MOG2's ``1/history`` learning). We use a *selective update*: once warmed up
(``warmup_s``), each frame is first classified with the model frozen (learning rate 0), then the
model learns from a copy of the frame in which the foreground pixels (dilated) are replaced by the
current background image. So road pixels keep adapting to light and noise at the normal rate,
while pixels under a vehicle do not learn the vehicle, however long it stands. A pixel that stays
foreground for longer than ``max_stationary_s`` (default 180 s, longer than any red of the
paper's cycles) is released and learns the live frame, so a parked car is absorbed eventually.
A "ghost" (foreground where a vehicle of the background image has left) is recognised by its
edges: the live frame is plain road there while the background image shows the vehicle's edges;
ghost pixels are dropped from the mask and learnt at once. We chose this over freezing learning in a
stop-line region (needs the camera's geometry, breaks queues longer than the region) and over a
long history (slows adaptation to light everywhere and still fades eventually).

**Warm-up.** Vehicles already queued when the camera starts would be learnt as road. During the
first ``warmup_s`` (60 s, about one signal cycle) the model learns normally and ~40 frames are
sampled; at the end the per-pixel most frequent brightness of the samples (the road: it recurs
between the different vehicles that queue on a pixel, :func:`road_estimate`) seeds a fresh
model, which then runs with the selective update.

The detector is stateful: feed one camera's frames in order; :meth:`BgSubDetector.reset` clears
the model (new camera, cut, or jump in time). Detections during the warm-up are unreliable.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.detect.base import check_frame, empty_detections, register_detector

__all__ = ["BgSubConfig", "BgSubDetector", "road_estimate", "split_blob_rows"]


@dataclass(frozen=True)
class BgSubConfig:
    """Settings of the ``bgsub`` backend.

    Attributes:
        method: ``mog2`` or ``knn``.
        fps_hz: frame rate of the camera (converts the seconds below to frames).
        history_s: background model history; the learning rate is ``1 / (history_s * fps_hz)``.
        warmup_s: seconds of plain learning before the selective update starts; at its end
            the model restarts from the median of the warm-up frames (the empty road).
        max_stationary_s: a pixel foreground for longer than this is learnt (parked cars, ghosts).
        var_threshold: MOG2's squared Mahalanobis distance threshold (KNN: ``dist2Threshold``).
        min_area_px: blobs (and split parts) smaller than this many pixels are dropped.
        open_px: opening kernel side (removes specks).
        close_px: closing kernel side (fills vehicles).
        merge_gap_px: fragments closer than this, one above the other, are one vehicle.
        split_jump_frac: an edge jump larger than this fraction of the blob width splits it
            (0.5: chosen on training seeds 1000, day and rain; 0.22 split more queues but cut
            shadows and single cars too, halving precision; 1.0 disables splitting).
        min_part_px: split parts lower than this many rows are not cut off.
        light_filter: drop foreground whose change is a locally smooth gain of the background:
            ``bright`` (headlight beams on the road), ``dark`` (cast shadows), ``both`` or
            ``none`` (default: on our renders it removes beams but also holes uniform body
            panels, and did not raise precision overall).
        light_std: the local standard deviation of the log brightness ratio below which a
            change counts as smooth.
    """

    method: str = "mog2"
    fps_hz: float = 5.0
    history_s: float = 20.0
    warmup_s: float = 60.0
    max_stationary_s: float = 180.0
    var_threshold: float = 25.0
    min_area_px: int = 60
    open_px: int = 3
    close_px: int = 7
    merge_gap_px: int = 4
    split_jump_frac: float = 0.5
    min_part_px: int = 6
    light_filter: str = "none"
    light_std: float = 0.04

    def __post_init__(self) -> None:
        if self.method not in ("mog2", "knn"):
            raise ValueError(f"method must be 'mog2' or 'knn', got {self.method!r}")
        for name in ("fps_hz", "history_s", "max_stationary_s", "var_threshold"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if not (np.isfinite(self.warmup_s) and self.warmup_s >= 0):
            raise ValueError(f"warmup_s must be >= 0, got {self.warmup_s!r}")
        for name in ("min_area_px", "open_px", "close_px", "merge_gap_px", "min_part_px"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.light_filter not in ("none", "bright", "dark", "both"):
            raise ValueError(
                f"light_filter must be none, bright, dark or both, got {self.light_filter!r}"
            )
        if not 0 < self.split_jump_frac <= 1:
            raise ValueError(f"split_jump_frac must be in (0, 1], got {self.split_jump_frac}")

    @property
    def history_frames(self) -> int:
        return max(2, round(self.history_s * self.fps_hz))

    @property
    def warmup_frames(self) -> int:
        return round(self.warmup_s * self.fps_hz)


def split_blob_rows(mask: np.ndarray, jump_frac: float, min_part_px: int) -> list[int]:
    """Rows (relative to ``mask``'s top) where a blob's left or right edge jumps by more than
    ``jump_frac`` of its width within 3 rows: the boundaries between queued vehicles.

    >>> m = np.zeros((20, 30), np.uint8); m[:10, 5:15] = 1; m[10:, 0:30] = 1
    >>> split_blob_rows(m, 0.2, 4)
    [10]
    """
    h, w = mask.shape
    rows = mask.any(axis=1)
    if h < 2 * min_part_px or rows.sum() < 2 * min_part_px:
        return []
    cols = np.arange(w)
    big = np.where(mask > 0, cols[None, :], w)
    left = big.min(axis=1).astype(float)
    right = np.where(mask > 0, cols[None, :], -1).max(axis=1).astype(float)
    left[~rows], right[~rows] = np.nan, np.nan
    width = float(np.nanmax(right - left) + 1)
    step = 3
    jump = np.zeros(h)
    for r in range(step, h):
        a, b = r - step, r
        jl, jr = abs(left[b] - left[a]), abs(right[b] - right[a])
        j = np.nanmax([jl, jr]) if np.isfinite([jl, jr]).any() else 0.0
        jump[r] = j
    cuts: list[int] = []
    last = 0
    r = min_part_px
    while r <= h - min_part_px:
        if jump[r] > jump_frac * width and r - last >= min_part_px:
            # cut at the row of the steepest change in this window
            window = jump[r : min(h, r + 2 * step)]
            plateau = np.flatnonzero(window >= 0.9 * window.max())
            best = r + round(float(plateau.mean()))
            cut = best - step // 2
            if cut - last >= min_part_px and h - cut >= min_part_px:
                cuts.append(cut)
                last = cut
            r = best + step
            continue
        r += 1
    return cuts


def road_estimate(samples: np.ndarray, bin_width: int = 12) -> np.ndarray:
    """Per pixel, the most frequent brightness over ``samples`` (``[S, H, W, 3]`` uint8; bins of
    ``bin_width`` grey levels, each bin counted with its neighbours), then the mean colour of the
    samples in that bin. At a stop line the road is what recurs between the vehicles that
    queue there (each a different colour), so it wins even where vehicles cover the pixel for
    more than half the time, where a plain median fails.

    >>> px = np.full((7, 1, 1, 3), 90, np.uint8)  # road: 90, three times of seven
    >>> px[:4, 0, 0] = [[180] * 3, [200] * 3, [220] * 3, [250] * 3]  # four different vehicles
    >>> int(np.median(px[:, 0, 0, 0])), int(road_estimate(px)[0, 0, 0])
    (180, 90)
    """
    s, h, w = samples.shape[:3]
    grey = np.stack([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in samples])
    q = (grey // bin_width).astype(np.int64)
    n_bins = 255 // bin_width + 1
    flat = q.reshape(s, -1) * (h * w) + np.arange(h * w)[None, :]
    counts = np.bincount(flat.ravel(), minlength=n_bins * h * w).reshape(n_bins, h, w)
    smooth = counts.copy()
    smooth[1:] += counts[:-1]
    smooth[:-1] += counts[1:]
    best = smooth.argmax(axis=0)
    member = (np.abs(q - best[None]) <= 1).astype(np.uint16)[..., None]
    total = (samples * member).sum(axis=0, dtype=np.uint32)
    out = total / np.maximum(member.sum(axis=0, dtype=np.uint32), 1)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _merge_boxes(boxes: list[list[int]], gap: int) -> list[list[int]]:
    """Join boxes that overlap, or that stack vertically with a gap <= ``gap`` and share most
    of the narrower one's width."""
    changed = True
    while changed and len(boxes) > 1:
        changed = False
        out: list[list[int]] = []
        for b in boxes:
            for o in out:
                ix = min(b[2], o[2]) - max(b[0], o[0])
                iy = min(b[3], o[3]) - max(b[1], o[1])
                narrow = min(b[2] - b[0], o[2] - o[0])
                if (ix > 0 and iy > 0) or (ix >= 0.6 * narrow and -gap <= iy):
                    o[:] = [min(b[0], o[0]), min(b[1], o[1]), max(b[2], o[2]), max(b[3], o[3])]
                    changed = True
                    break
            else:
                out.append(list(b))
        boxes = out
    return boxes


@register_detector("bgsub")
class BgSubDetector:
    """Background subtraction for one fixed camera (see the module docstring).

    Args: the fields of :class:`BgSubConfig` as keywords, or ``config=``.
    """

    name = "bgsub"

    def __init__(self, config: BgSubConfig | None = None, **options: object) -> None:
        if config is None:
            config = BgSubConfig(**options)  # type: ignore[arg-type]
        elif options:
            raise ValueError(f"give either config= or options, not both (got {sorted(options)})")
        self._config = config
        self.reset()

    @property
    def config(self) -> BgSubConfig:
        return self._config

    @property
    def warmed_up(self) -> bool:
        """Whether the warm-up is over (detections before it are unreliable)."""
        return self._n_frames >= self._config.warmup_frames

    def reset(self) -> None:
        """Forget the background (a new camera, a cut, a jump in time)."""
        c = self._config
        self._model: Any = self._new_model()
        self._samples: list[np.ndarray] = []
        self._sample_every = max(1, c.warmup_frames // 40)  # at most ~40 frames kept
        self._n_frames = 0
        self._shape: tuple[int, ...] | None = None
        self._fg_age: np.ndarray = np.zeros(0, np.uint16)
        k = lambda n: cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (max(1, n), max(1, n)))  # noqa: E731
        self._open_k, self._close_k, self._grow_k = k(c.open_px), k(c.close_px), k(9)

    def _new_model(self) -> Any:
        c = self._config
        if c.method == "mog2":
            return cv2.createBackgroundSubtractorMOG2(
                history=c.history_frames, varThreshold=c.var_threshold, detectShadows=True
            )
        return cv2.createBackgroundSubtractorKNN(
            history=c.history_frames, dist2Threshold=c.var_threshold * 16, detectShadows=True
        )

    def _restart_from_median(self) -> None:
        """End of warm-up: a fresh model learns the empty road, estimated per pixel from the
        sampled warm-up frames (:func:`road_estimate`), with the sensor noise kept: the samples'
        vehicle pixels are replaced by the estimate."""
        road = road_estimate(np.stack(self._samples))
        self._model = self._new_model()
        for f in self._samples[-min(len(self._samples), 30) :]:
            diff = cv2.absdiff(f, road).max(axis=2) > 25
            clean = f.copy()
            clean[diff] = road[diff]
            self._model.apply(clean, learningRate=-1)
        self._samples = []

    def foreground(self, frame: np.ndarray) -> np.ndarray:
        """Update the model with ``frame`` and return its cleaned foreground mask (0/255)."""
        frame = check_frame(frame)
        c = self._config
        if self._shape is None:
            self._shape = frame.shape
            self._fg_age = np.zeros(frame.shape[:2], np.uint16)
        elif frame.shape != self._shape:
            raise ValueError(
                f"bgsub: frame shape {tuple(frame.shape)} differs from the camera's "
                f"{tuple(self._shape)}; call reset() for a new camera"
            )
        self._n_frames += 1
        rate = 1.0 / c.history_frames
        warming = self._n_frames <= c.warmup_frames or self._n_frames == 1
        if warming:
            raw = self._model.apply(frame, learningRate=-1)
            if self._n_frames % self._sample_every == 0 or self._n_frames == c.warmup_frames:
                self._samples.append(frame.copy())
            if self._n_frames == c.warmup_frames and len(self._samples) >= 3:
                self._restart_from_median()
        else:
            raw = self._model.apply(frame, learningRate=0)
        fg = np.where(raw == 255, 255, 0).astype(np.uint8)
        if c.light_filter != "none" and self._n_frames > c.warmup_frames:
            fg[self._light_change(frame, self._model.getBackgroundImage(), c)] = 0
        if c.open_px > 1:
            fg = cv2.morphologyEx(fg, cv2.MORPH_OPEN, self._open_k)
        if c.close_px > 1:
            fg = cv2.morphologyEx(fg, cv2.MORPH_CLOSE, self._close_k)
        if self._n_frames > c.warmup_frames and self._n_frames > 1:
            background = self._model.getBackgroundImage()
            ghosts = self._ghosts(frame, background, fg)
            if ghosts.any():
                fg[ghosts] = 0
            # selective update: vehicles do not teach the background, except after a long stand
            grown = cv2.dilate(fg, self._grow_k) > 0
            self._fg_age = np.where(grown, np.minimum(self._fg_age + 1, 65000), 0).astype(np.uint16)
            hold = grown & (self._fg_age <= c.max_stationary_s * c.fps_hz)
            teach = frame.copy()
            if hold.any():
                teach[hold] = background[hold]
            self._model.apply(teach, learningRate=rate)
            if ghosts.any():  # forget the vehicle that left quickly
                self._model.apply(teach, learningRate=0.3)
        return fg

    @staticmethod
    def _light_change(frame: np.ndarray, background: np.ndarray, c: BgSubConfig) -> np.ndarray:
        """Pixels whose change is a smooth gain of the background (headlight beams on the road,
        cast shadows): the log brightness ratio is locally flat."""
        f = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(np.float32)
        b = cv2.cvtColor(background, cv2.COLOR_BGR2GRAY).astype(np.float32)
        lr = np.log((f + 4.0) / (b + 4.0))
        m = cv2.blur(lr, (7, 7))
        var = cv2.blur(lr * lr, (7, 7)) - m * m
        flat = var < c.light_std**2
        if c.light_filter == "bright":
            return flat & (lr > 0)
        if c.light_filter == "dark":
            return flat & (lr < 0)
        return flat

    @staticmethod
    def _ghosts(frame: np.ndarray, background: np.ndarray, fg: np.ndarray) -> np.ndarray:
        """Foreground blobs that are the *background's* vehicle (it left): the live frame has
        few edges there (plain road) while the background image has the vehicle's edges."""
        out = np.zeros(fg.shape, bool)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
        if n <= 1:
            return out
        e_frame = cv2.Canny(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), 40, 120) > 0
        e_bg = cv2.Canny(cv2.cvtColor(background, cv2.COLOR_BGR2GRAY), 40, 120) > 0
        for k in range(1, n):
            x, y, w, h, _ = stats[k]
            blob = labels[y : y + h, x : x + w] == k
            nf = int(np.count_nonzero(e_frame[y : y + h, x : x + w] & blob))
            nb = int(np.count_nonzero(e_bg[y : y + h, x : x + w] & blob))
            if nb >= 10 and nf < 0.5 * nb:
                out[y : y + h, x : x + w] |= blob
        return out

    def detect(self, frame: np.ndarray) -> sv.Detections:
        """Update the model with the next frame of this camera and box its moving objects."""
        fg = self.foreground(frame)
        return self._boxes(fg)

    def detect_batch(self, frames: Sequence[np.ndarray]) -> list[sv.Detections]:
        """Consecutive frames of ONE camera, in order (the model is per camera)."""
        return [self.detect(f) for f in frames]

    def _boxes(self, fg: np.ndarray) -> sv.Detections:
        c = self._config
        _, _, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
        boxes = [
            [int(x), int(y), int(x + w), int(y + h)]
            for x, y, w, h, area in stats[1:]
            if area >= max(1, c.min_area_px // 4)
        ]
        boxes = _merge_boxes(boxes, c.merge_gap_px)
        out: list[tuple[float, float, float, float, float]] = []
        for x1, y1, x2, y2 in boxes:
            sub = fg[y1:y2, x1:x2] > 0
            tops = [0, *split_blob_rows(sub, c.split_jump_frac, c.min_part_px), y2 - y1]
            for a, b in itertools.pairwise(tops):
                part = sub[a:b]
                cols = np.flatnonzero(part.any(axis=0))
                rows = np.flatnonzero(part.any(axis=1))
                if len(cols) == 0:
                    continue
                area = int(part.sum())
                if area < c.min_area_px:
                    continue
                bx1, bx2 = x1 + cols[0], x1 + cols[-1] + 1
                by1, by2 = y1 + a + rows[0], y1 + a + rows[-1] + 1
                fill = area / float((bx2 - bx1) * (by2 - by1))
                out.append((bx1, by1, bx2, by2, min(1.0, fill)))
        if not out:
            return empty_detections()
        arr = np.array(out, np.float32)
        d = sv.Detections(
            xyxy=arr[:, :4], confidence=arr[:, 4], class_id=np.zeros(len(arr), dtype=int)
        )
        d.data["class_name"] = np.array(["vehicle"] * len(arr), dtype=str)
        return d
