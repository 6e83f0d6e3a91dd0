"""Camera faults seen on real lampposts, applied to rendered frames: a seeded post-process.

This module holds :class:`Faults`, one camera's fault state and the per-frame image operations.
A :class:`FaultConfig` says which faults a camera has and how strong (all off by default; it and
:func:`hard_faults` live in :mod:`signalsight.vision.render.fault_config` and are re-exported
here); it
rides on the :class:`~signalsight.vision.render.Condition` (``condition.faults``), so a condition
resolved once reaches every renderer. :class:`Faults` is seeded by the camera's seed and reset
with the renderer: :meth:`Faults.apply` turns a clean
:class:`~signalsight.vision.render.RenderedFrame` into what the camera delivers, moving the ground
truth where the picture moves (shake) and repeating it where the picture repeats (dropped and
duplicated frames). The fixed glare and dirt layers are built by
:mod:`signalsight.vision.render.fault_layers`, the H.264 stream by
:mod:`signalsight.vision.render.fault_codec`.

The faults, in the order they act (scene, mount, optics, sensor, encoder, network):

- ``wet``: a wet road — darker, with the sky's sheen at grazing angles (baked into the background
  once) and, per frame, blurred and attenuated mirror images of each vehicle below its box and
  long vertical streaks below bright lamps.
- ``shake``: wind sways the lamppost — a seeded sub-pixel to few-pixel oscillating translation and
  roll (two sway modes under a slow gust envelope); boxes move the same way.
- ``glare``: low sun near the top edge — a warm veil that takes contrast away, strongest near the
  sun, with a bright core, rays and a line of flare ghosts through the image centre.
- ``dirt`` / ``blur``: lens dirt — a fixed seeded set of soft dark and bright blotches that smear
  the picture under them — and defocus (a Gaussian blur).
- ``exposure``: auto-exposure steps — sudden global gain changes at seeded times, settling back in
  about ``exposure_settle_s``.
- ``lowres``: a cheap low-resolution camera — the frame is resampled through a smaller sensor
  (bilinear downscale, the camera's oversharpening, bilinear upscale back); the frame's size and
  the boxes stay as they were.
- ``h264``: the stream's H.264 at a realistic bitrate — encoded and decoded with PyAV's libx264
  (one encoder per camera, so the artefacts are temporal: smearing on motion, quality pulsing with
  the key frames); without PyAV, a JPEG of matching quality per frame.
- ``drops``: a seeded fraction of frames lost or repeated on the network. A duplicated frame is the
  previous frame and its truth again. A dropped frame carries ``dropped=True`` (consumers skip it)
  and, for consumers that do not look, the previous picture and truth (a frozen frame).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import cv2
import numpy as np

from signalsight.vision.render.fault_codec import StreamEncoder
from signalsight.vision.render.fault_config import FAULT_NAMES, FaultConfig, hard_faults
from signalsight.vision.render.fault_layers import dirt_layers, glare_layers, pixel_elevation

if TYPE_CHECKING:
    from signalsight.vision.camera import Camera
    from signalsight.vision.render.frame import ObjectTruth, RenderedFrame

__all__ = ["FAULT_NAMES", "FaultConfig", "Faults", "hard_faults"]

# --- one camera's fault state ---------------------------------------------------------------


class Faults:
    """One camera's faults: the fixed layers (dirt, glare), the seeded streams and the encoder.

    Args:
        config: the faults.
        camera: the camera (its size; its rays find the road for the wet faults).
        seed: the camera's seed (the renderer's).
    """

    def __init__(self, config: FaultConfig, camera: Camera, seed: int = 0) -> None:
        self.config = config
        self.camera = camera
        self.seed = int(seed)
        k = camera.intrinsics
        self._shape = (k.height_px, k.width_px)
        self.enabled = bool(config.active)
        self._layers_rng = np.random.default_rng([self.seed, 0xFA, 1])
        self._paved: np.ndarray | None = None
        self._fades: dict[int, np.ndarray] = {}
        self._buffers: dict[tuple[int, int], np.ndarray] = {}
        self._glare_layers: tuple[np.ndarray, np.ndarray] | None = None
        self._dirt_layers: tuple[np.ndarray, np.ndarray] | None = None
        if config.glare > 0:
            self._glare_layers = glare_layers(self._shape, config.glare, self._layers_rng)
        if config.dirt > 0:
            self._dirt_layers = dirt_layers(self._shape, config.dirt, self._layers_rng)
        self._encoder: StreamEncoder | None = None
        self.reset()

    def reset(self) -> None:
        """Restart the time-varying faults (frames repeat exactly after a reset)."""
        rng = lambda k: np.random.default_rng([self.seed, 0xFA, k])  # noqa: E731
        self._shake_phase = rng(2).uniform(0, 2 * math.pi, 5)
        self._exposure_rng = rng(3)
        self._transport_rng = rng(4)
        self._gain_step = 0.0
        self._t_step = -math.inf
        self._next_step_s = self._exposure_gap()
        self._n = 0
        self._last: RenderedFrame | None = None
        if self._encoder is not None:
            self._encoder.close()
        self._encoder = None

    # -- background ---------------------------------------------------------------------------

    def prepare_background(self, background: np.ndarray) -> np.ndarray:
        """The static background as this camera sees it: with a wet road, darker and glossy."""
        if self.config.wet <= 0:
            return background
        h, w = self._shape
        elevation = pixel_elevation(self.camera)
        ground = elevation < -1e-4
        bg = background.astype(np.float32)
        sat = bg.max(axis=2) - bg.min(axis=2)
        paved = ground & (sat < 24.0)
        self._paved = paved.astype(np.uint8) * 255
        sky = ~ground
        sky_rgb = (
            bg[sky & (elevation < 0.08)].mean(axis=0)
            if np.any(sky & (elevation < 0.08))
            else np.array([180.0, 180.0, 180.0])
        )
        # Fresnel reflectance of water at the incidence angle (Schlick), rough-mirror weighted
        cos_i = np.sin(np.clip(-elevation, 0.0, math.pi / 2))
        refl = (0.02 + 0.98 * (1.0 - cos_i) ** 5) * 0.75 * self.config.wet
        dark = 1.0 - 0.3 * self.config.wet
        wet = bg * (dark * (1.0 - refl))[..., None] + sky_rgb * refl[..., None]
        out = np.where(paved[..., None], wet, bg)
        return np.ascontiguousarray(np.clip(out, 0, 255).astype(np.uint8)).reshape(h, w, 3)

    # -- per frame ----------------------------------------------------------------------------

    def apply(self, frame: RenderedFrame, t_s: float | None = None) -> RenderedFrame:
        """The frame as the faulty camera delivers it (``frame``'s image is changed in place).

        Args:
            frame: the clean frame.
            t_s: its time in seconds; by default the frame count over ``config.fps``.
        """
        if not self.enabled:
            return frame
        cfg = self.config
        t = self._n / cfg.fps if t_s is None else float(t_s)
        self._n += 1
        if cfg.drop > 0 or cfg.duplicate > 0:
            u = float(self._transport_rng.random())
            last = self._last
            if last is not None and u < cfg.drop + cfg.duplicate:
                return replace(last, image=last.image.copy(), dropped=u < cfg.drop)
        img, objects = frame.image, frame.objects
        if not (img.flags.c_contiguous and img.shape == (*self._shape, 3)):
            raise ValueError(f"expected a C-contiguous {self._shape} x 3 image, got {img.shape}")
        # every fault works in place (scratch buffers are kept): no fresh frame-sized arrays
        if cfg.wet > 0:
            self._wet(img, objects)
        if cfg.shake_px > 0:
            objects = self._shake(img, objects, t)
        if self._glare_layers is not None:
            mult, add = self._glare_layers
            cv2.multiply(img, mult, dst=img, scale=1.0 / 255.0)
            cv2.add(img, add, dst=img)
        if self._dirt_layers is not None:
            self._dirt(img)
        if cfg.blur_px > 0:
            cv2.GaussianBlur(img, (0, 0), cfg.blur_px, dst=img)
        if cfg.exposure_step > 0:
            gain = self._exposure_gain(t)
            if abs(gain - 1.0) > 1e-3:
                cv2.convertScaleAbs(img, dst=img, alpha=gain)
        if cfg.resolution < 1:
            self._lowres(img)
        if cfg.h264_kbps > 0:
            if self._encoder is None:
                self._encoder = StreamEncoder(img.shape[1], img.shape[0], cfg)
            np.copyto(img, self._encoder(img))
        out = replace(frame, objects=objects) if objects is not frame.objects else frame
        if cfg.drop > 0 or cfg.duplicate > 0:  # a copy: consumers may draw on their frames
            self._last = replace(out, image=img.copy())
        return out

    def _scratch(self, k: int, channels: int = 3) -> np.ndarray:
        """Scratch buffer ``k`` (H x W x channels uint8, contents undefined)."""
        key = (k, channels)
        buf = self._buffers.get(key)
        if buf is None:
            shape = (*self._shape, channels) if channels > 1 else self._shape
            buf = self._buffers[key] = np.empty(shape, np.uint8)
        return buf

    # -- the faults ---------------------------------------------------------------------------

    def shake_matrix(self, t_s: float) -> np.ndarray:
        """The 2x3 affine map (image to shaken image) at ``t_s``."""
        cfg = self.config
        h, w = self._shape
        p = self._shake_phase
        f = cfg.shake_hz
        gust = 0.6 + 0.4 * math.sin(2 * math.pi * t_s / 9.0 + p[4])
        a = cfg.shake_px * gust
        tau = 2 * math.pi * t_s
        dx = a * (0.75 * math.sin(tau * f + p[0]) + 0.25 * math.sin(tau * 2.3 * f + p[1]))
        dy = 0.6 * a * (0.75 * math.sin(tau * 0.87 * f + p[2]) + 0.25 * math.sin(tau * 1.9 * f))
        roll = 0.4 * a * math.sin(tau * 0.93 * f + p[3]) / (0.5 * math.hypot(w, h))
        m = cv2.getRotationMatrix2D((w / 2.0 - 0.5, h / 2.0 - 0.5), math.degrees(roll), 1.0)
        m[:, 2] += (dx, dy)
        return m

    def _shake(
        self, img: np.ndarray, objects: tuple[ObjectTruth, ...], t_s: float
    ) -> tuple[ObjectTruth, ...]:
        h, w = self._shape
        m = self.shake_matrix(t_s)
        buf = self._scratch(0)
        cv2.warpAffine(
            img, m, (w, h), dst=buf, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        np.copyto(img, buf)
        if not objects:
            return objects
        boxes = _warp_boxes(m, [(*o.box_xyxy, *o.full_box_xyxy) for o in objects], w, h)
        moved = []
        for o, (bx1, by1, bx2, by2, fx1, fy1, fx2, fy2) in zip(objects, boxes, strict=True):
            if bx2 <= bx1 or by2 <= by1:  # shaken out of the picture
                continue
            full = (fx1, fy1, fx2, fy2) if fx2 > fx1 and fy2 > fy1 else (bx1, by1, bx2, by2)
            moved.append(replace(o, box_xyxy=(bx1, by1, bx2, by2), full_box_xyxy=full))
        return tuple(moved)

    def _exposure_gap(self) -> float:
        return float(self._exposure_rng.exponential(self.config.exposure_every_s))

    def _exposure_gain(self, t_s: float) -> float:
        cfg = self.config
        while t_s >= self._next_step_s:
            sign = 1.0 if self._exposure_rng.random() < 0.5 else -1.0
            self._gain_step = sign * cfg.exposure_step * float(self._exposure_rng.uniform(0.6, 1.0))
            self._t_step = self._next_step_s
            self._next_step_s += max(cfg.exposure_settle_s, self._exposure_gap())
        tau = cfg.exposure_settle_s / 3.0
        return 1.0 + self._gain_step * math.exp(-(t_s - self._t_step) / tau)

    def _dirt(self, img: np.ndarray) -> None:
        assert self._dirt_layers is not None
        keep, cover = self._dirt_layers
        h, w = self._shape
        small = cv2.resize(img, (max(1, w // 8), max(1, h // 8)), interpolation=cv2.INTER_AREA)
        smear = self._scratch(0)
        cv2.resize(small, (w, h), dst=smear, interpolation=cv2.INTER_LINEAR)
        cv2.multiply(smear, cover, dst=smear, scale=1.0 / 128.0)
        cv2.multiply(img, keep, dst=img, scale=1.0 / 255.0)
        cv2.add(img, smear, dst=img)

    def _lowres(self, img: np.ndarray) -> None:
        h, w = self._shape
        s = self.config.resolution
        size = (max(2, round(w * s)), max(2, round(h * s)))
        # bilinear sampling (no anti-aliasing filter, as on a cheap sensor: some moire)
        small = cv2.resize(img, size, interpolation=cv2.INTER_LINEAR)
        # the cheap camera's sharpening (halos at edges), done at the sensor's size
        small = cv2.addWeighted(small, 1.6, cv2.GaussianBlur(small, (0, 0), 1.0), -0.6, 0.0)
        cv2.resize(small, (w, h), dst=img, interpolation=cv2.INTER_LINEAR)

    def _wet(self, img: np.ndarray, objects: tuple[ObjectTruth, ...]) -> None:
        h = self._shape[0]
        if self._paved is None:  # the background was not prepared: find the road now
            self._paved = (pixel_elevation(self.camera) < -1e-4).astype(np.uint8) * 255
        paved = self._paved
        gain = 1.6 * self.config.wet
        spans = []
        for o in reversed(objects):  # far to near: nearer mirror images cover farther ones
            x1, y1, x2, y2 = o.box_xyxy
            bh = y2 - y1
            if bh < 3 or x2 - x1 < 2 or y2 >= h:
                continue
            # the mirror image of the vehicle's lower part (seen from above it is shorter)
            rh = min(max(2, int(bh * 0.7)), y2 // 2)  # near the top edge: what is above it
            if rh < 2:
                continue
            spans.append((x1, y2, x2, rh, min(h, y2 + rh), min(h, y2 + 2 * rh)))
        if not spans:
            return
        top = min(s[1] for s in spans)
        bottom = max(s[5] for s in spans)
        band = slice(top, bottom)
        # the mirror images into one layer with their opacity; lamps' (bright pixels') long
        # vertical streaks into another
        layer, glow, alpha = self._scratch(1)[band], self._scratch(2)[band], self._scratch(0, 1)
        alpha = alpha[band]
        layer.fill(0)
        glow.fill(0)
        alpha.fill(0)
        for x1, y2, x2, rh, y3, y4 in spans:
            r2, r3, r4 = y2 - top, y3 - top, y4 - top
            layer[r2:r3, x1:x2] = cv2.blur(img[y2 - (y3 - y2) : y2, x1:x2][::-1], (3, 7))
            alpha[r2:r3, x1:x2] = self._fade(rh)[: y3 - y2, None]
            hot = cv2.subtract(img[y2 - (y4 - y2) : y2, x1:x2][::-1], (170, 170, 170, 0))
            if cv2.countNonZero(cv2.cvtColor(hot, cv2.COLOR_BGR2GRAY)):
                streak = cv2.multiply(cv2.blur(hot, (1, 2 * (y4 - y2) // 3 + 1)), (gain,) * 3)
                np.maximum(glow[r2:r4, x1:x2], streak, out=glow[r2:r4, x1:x2])
        # reflections lie on the road only, never on the vehicles themselves
        on_road = self._scratch(1, 1)[band]
        np.copyto(on_road, paved[band])
        for o in objects:
            x1, y1, x2, y2 = o.box_xyxy
            on_road[max(0, y1 - top) : max(0, y2 - top), x1:x2] = 0
        cv2.bitwise_and(alpha, on_road, dst=alpha)
        a3 = cv2.cvtColor(alpha, cv2.COLOR_GRAY2BGR, dst=self._scratch(3)[band])
        out = img[band]
        cv2.multiply(layer, a3, dst=layer, scale=1.0 / 255.0)
        cv2.bitwise_not(a3, dst=a3)
        cv2.multiply(out, a3, dst=out, scale=1.0 / 255.0)
        cv2.add(out, layer, dst=out)
        cv2.add(out, glow, dst=out, mask=on_road)

    def _fade(self, n: int) -> np.ndarray:
        """The reflection's opacity down its ``n`` rows (uint8, x255)."""
        fade = self._fades.get(n)
        if fade is None:
            fade = np.linspace(0.55 * self.config.wet * 255.0, 0.0, n).astype(np.uint8)
            self._fades[n] = fade
        return fade


def _warp_boxes(m: np.ndarray, boxes: list[tuple[int, ...]], w: int, h: int) -> list[list[int]]:
    """Boxes (rows of xyxy pairs, ends exclusive) around the given ones moved by the affine map
    ``m``, clipped to the image (an empty box where one leaves it)."""
    b = np.asarray(boxes, float).reshape(len(boxes), -1, 4)  # (N, K, 4)
    x1, y1, x2, y2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    # the corners' pixel edges in pixel-centre coordinates (the ones warpAffine maps)
    xs = np.stack([x1, x2, x1, x2], -1) - 0.5
    ys = np.stack([y1, y1, y2, y2], -1) - 0.5
    u = m[0, 0] * xs + m[0, 1] * ys + m[0, 2] + 0.5
    v = m[1, 0] * xs + m[1, 1] * ys + m[1, 2] + 0.5
    out = np.stack(
        [
            np.clip(np.round(u.min(-1)), 0, w),
            np.clip(np.round(v.min(-1)), 0, h),
            np.clip(np.round(u.max(-1)), 0, w),
            np.clip(np.round(v.max(-1)), 0, h),
        ],
        -1,
    )
    empty = (b[..., 2] <= b[..., 0]) | (b[..., 3] <= b[..., 1])
    out[empty] = 0
    return out.reshape(len(boxes), -1).astype(int).tolist()
