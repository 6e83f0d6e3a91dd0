"""Camera faults seen on real lampposts, applied to rendered frames: a seeded post-process.

A :class:`FaultConfig` says which faults a camera has and how strong (all off by default); it
rides on the :class:`~signalsight.vision.render.Condition` (``condition.faults``), so a condition
resolved once reaches every renderer. :class:`Faults` is one camera's state (seeded by the
camera's seed, reset with the renderer): :meth:`Faults.apply` turns a clean
:class:`~signalsight.vision.render.RenderedFrame` into what the camera delivers, moving the ground
truth where the picture moves (shake) and repeating it where the picture repeats (dropped and
duplicated frames).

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
import zlib
from dataclasses import dataclass, fields, replace
from fractions import Fraction
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

if TYPE_CHECKING:
    from signalsight.vision.camera import Camera
    from signalsight.vision.render import ObjectTruth, RenderedFrame

__all__ = ["FAULT_NAMES", "FaultConfig", "Faults", "hard_faults"]

FAULT_NAMES = ("shake", "exposure", "glare", "wet", "dirt", "blur", "lowres", "h264", "drops")


@dataclass(frozen=True)
class FaultConfig:
    """Which faults one camera has, and how strong; the defaults are all off.

    Attributes:
        shake_px: peak wind-shake translation in pixels (0 = off); the roll moves the image
            corners by about 0.4 of it.
        shake_hz: the lamppost's sway frequency.
        exposure_step: size of an auto-exposure step as a relative gain (0.3: the gain jumps by up
            to +-30 %; 0 = off).
        exposure_every_s: mean time between steps (seeded, exponential gaps).
        exposure_settle_s: time a step takes to settle (three time constants).
        glare: low-sun veil strength, 0-1 (0 = off).
        wet: wet-road gloss and reflections, 0-1 (0 = off).
        dirt: lens dirt, 0-1: the number and opacity of the blotches (0 = off).
        blur_px: defocus, the Gaussian sigma in pixels (0 = off).
        resolution: the camera's effective resolution as a fraction of the frame's (1 = off;
            0.667 is a 854x480 sensor in a 1280x720 stream, 0.5 a 320x180 one in a 640x360).
        h264_kbps: H.264 stream bitrate in kbit/s (0 = off).
        h264_fps: the camera's stream rate: each frame gets ``h264_kbps / h264_fps`` of bits.
        drop: fraction of frames dropped (0-1).
        duplicate: fraction of frames delivered twice (0-1).
        fps: frame rate assumed for the time-varying faults when the renderer is given no time.

    >>> FaultConfig().active
    ()
    >>> FaultConfig(shake_px=2.0, h264_kbps=800).active
    ('shake', 'h264')
    """

    shake_px: float = 0.0
    shake_hz: float = 1.2
    exposure_step: float = 0.0
    exposure_every_s: float = 6.0
    exposure_settle_s: float = 1.0
    glare: float = 0.0
    wet: float = 0.0
    dirt: float = 0.0
    blur_px: float = 0.0
    resolution: float = 1.0
    h264_kbps: float = 0.0
    h264_fps: float = 15.0
    drop: float = 0.0
    duplicate: float = 0.0
    fps: float = 5.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"FaultConfig.{f.name} must be a finite number >= 0, got {value!r}"
                )
        for name in ("glare", "wet", "dirt", "drop", "duplicate"):
            if getattr(self, name) > 1:
                raise ValueError(f"FaultConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.drop + self.duplicate > 1:
            raise ValueError(f"drop + duplicate must be <= 1, got {self.drop} + {self.duplicate}")
        if not 0.05 <= self.resolution <= 1:
            raise ValueError(f"resolution must be in [0.05, 1], got {self.resolution}")
        for name in ("shake_hz", "exposure_every_s", "exposure_settle_s", "h264_fps", "fps"):
            if getattr(self, name) <= 0:
                raise ValueError(f"FaultConfig.{name} must be > 0, got {getattr(self, name)}")

    @property
    def active(self) -> tuple[str, ...]:
        """The names (of :data:`FAULT_NAMES`) of the faults that are on, in order."""
        on = {
            "shake": self.shake_px > 0,
            "exposure": self.exposure_step > 0,
            "glare": self.glare > 0,
            "wet": self.wet > 0,
            "dirt": self.dirt > 0,
            "blur": self.blur_px > 0,
            "lowres": self.resolution < 1,
            "h264": self.h264_kbps > 0,
            "drops": self.drop > 0 or self.duplicate > 0,
        }
        return tuple(name for name in FAULT_NAMES if on[name])

    def describe(self) -> str:
        """The faults that are on, with their strengths, for labels and logs.

        >>> FaultConfig(shake_px=1.5, h264_kbps=700).describe()
        'shake 1.5 px, h264 700 kbit/s'
        """
        text = {
            "shake": f"shake {self.shake_px:.1f} px",
            "exposure": f"exposure +-{self.exposure_step:.0%}",
            "glare": f"glare {self.glare:.2f}",
            "wet": f"wet {self.wet:.2f}",
            "dirt": f"dirt {self.dirt:.2f}",
            "blur": f"blur {self.blur_px:.1f} px",
            "lowres": f"lowres x{self.resolution:.2f}",
            "h264": f"h264 {self.h264_kbps:.0f} kbit/s",
            "drops": f"drop {self.drop:.0%} dup {self.duplicate:.0%}",
        }
        return ", ".join(text[name] for name in self.active) or "none"


def hard_faults(seed: int, base: str) -> FaultConfig:
    """The ``hard`` condition's faults: a seeded set of 2-4 faults with seeded strengths.

    ``base`` is the light and weather they go with: glare needs the sun (day, dusk); a wet road
    comes with rain, or after it (dusk, night); rain makes a wet road likely.

    >>> hard_faults(3, "day") == hard_faults(3, "day")
    True
    >>> 2 <= len(hard_faults(3, "night").active) <= 5  # dirt may come with blur
    True
    """
    rng = np.random.default_rng([int(seed), zlib.crc32(f"hard-faults:{base}".encode())])
    pool = {"shake": 1.0, "exposure": 1.0, "dirt": 1.0, "lowres": 1.0, "h264": 1.0, "drops": 0.7}
    if base in ("day", "dusk"):
        pool["glare"] = 1.5
    if base in ("rain", "dusk", "night"):
        pool["wet"] = 3.0 if base == "rain" else 0.8
    names = list(pool)
    p = np.array([pool[n] for n in names])
    k = int(rng.integers(2, 5))
    picked = set(rng.choice(names, size=k, replace=False, p=p / p.sum()).tolist())
    u = lambda lo, hi: round(float(rng.uniform(lo, hi)), 3)  # noqa: E731
    # strengths drawn for every fault so that one fault's strength does not depend on the others
    strengths: dict[str, Any] = {
        "shake_px": u(0.6, 3.0),
        "exposure_step": u(0.2, 0.45),
        "exposure_every_s": u(3.0, 8.0),
        "glare": u(0.4, 0.85),
        "wet": u(0.5, 1.0),
        "dirt": u(0.4, 1.0),
        "blur_px": u(0.6, 1.6) if rng.random() < 0.5 else 0.0,
        "resolution": u(0.45, 0.7),
        "h264_kbps": round(float(rng.uniform(500, 1500)), -1),
        "drop": u(0.02, 0.08),
        "duplicate": u(0.02, 0.08),
    }
    groups = {
        "shake": ("shake_px",),
        "exposure": ("exposure_step", "exposure_every_s"),
        "glare": ("glare",),
        "wet": ("wet",),
        "dirt": ("dirt", "blur_px"),
        "lowres": ("resolution",),
        "h264": ("h264_kbps",),
        "drops": ("drop", "duplicate"),
    }
    chosen = {key: strengths[key] for name in picked for key in groups[name]}
    return FaultConfig(**chosen)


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
            self._glare_layers = self._build_glare()
        if config.dirt > 0:
            self._dirt_layers = self._build_dirt()
        self._encoder: _Encoder | None = None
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
        elevation = _pixel_elevation(self.camera)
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
                self._encoder = _Encoder(img.shape[1], img.shape[0], cfg)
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

    def _build_glare(self) -> tuple[np.ndarray, np.ndarray]:
        """The veil's contrast multiplier and its light, both uint8 (H, W, 3)."""
        h, w = self._shape
        rng = self._layers_rng
        s = self.config.glare
        sx = float(rng.uniform(0.12, 0.88)) * w
        sy = float(rng.uniform(-0.10, 0.02)) * h
        ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
        r = np.hypot(xs - sx, ys - sy) / w
        veil = s * (0.22 + 0.78 * np.exp(-r / 0.22))  # share of the picture lost to the veil
        veil = np.minimum(veil, 0.92)
        colour = np.array([205.0, 230.0, 250.0], np.float32)  # warm white, BGR
        light = veil[..., None] * colour
        extra = np.zeros((h, w, 3), np.float32)
        core = max(4, int(0.05 * w))
        cv2.circle(extra, (int(sx), int(sy)), core, (255, 255, 255), -1, cv2.LINE_AA)
        for _ in range(int(rng.integers(5, 9))):  # rays
            ang = float(rng.uniform(0, 2 * math.pi))
            ln = float(rng.uniform(0.15, 0.45)) * w
            end = (int(sx + ln * math.cos(ang)), int(sy + ln * math.sin(ang)))
            cv2.line(extra, (int(sx), int(sy)), end, (90, 100, 110), 2, cv2.LINE_AA)
        cx, cy = w / 2.0, h / 2.0
        for k in rng.uniform(0.5, 2.0, int(rng.integers(3, 6))):  # flare ghosts through the centre
            gx, gy = sx + (cx - sx) * k, sy + (cy - sy) * k
            rad = int(float(rng.uniform(0.015, 0.06)) * w)
            tint = [(60, 90, 40), (80, 50, 90), (50, 80, 90)][int(rng.integers(3))]
            cv2.circle(extra, (int(gx), int(gy)), max(2, rad), tint, -1, cv2.LINE_AA)
        extra = cv2.GaussianBlur(extra, (0, 0), max(1.5, 0.006 * w)) * s
        mult = np.clip(255.0 * (1.0 - veil), 0, 255).astype(np.uint8)
        add = np.clip(light + extra, 0, 255).astype(np.uint8)
        return cv2.merge([mult, mult, mult]), add

    def _build_dirt(self) -> tuple[np.ndarray, np.ndarray]:
        """Weights (uint8, H x W x 3) of the clean picture (x255) and of the smear (x128)."""
        h, w = self._shape
        rng = self._layers_rng
        d = self.config.dirt
        cover = np.zeros((h, w), np.float32)
        gain = np.full((h, w), 1.0, np.float32)
        scale = w / 640.0
        for _ in range(int(4 + 14 * d)):
            x, y = int(rng.uniform(0, w)), int(rng.uniform(0, h))
            ax = int(rng.uniform(4, 36) * scale)
            ay = int(ax * rng.uniform(0.5, 1.0))
            blob = np.zeros((h, w), np.float32)
            angle = float(rng.uniform(0, 180))
            cv2.ellipse(blob, (x, y), (max(ax, 1), max(ay, 1)), angle, 0, 360, 1.0, -1)
            blob = cv2.GaussianBlur(blob, (0, 0), max(2.0, 0.6 * ax))
            opacity = float(rng.uniform(0.35, 0.85)) * (0.4 + 0.6 * d)
            cover = np.maximum(cover, blob * opacity)
            # most dirt darkens; some (dust, backlit) scatters light and brightens
            g = 0.45 if rng.random() < 0.7 else 1.35
            gain = np.where(blob * opacity > 0.05, g, gain)
        keep = np.clip(255.0 * (1.0 - cover), 0, 255).astype(np.uint8)
        smear = np.clip(128.0 * cover * gain, 0, 255).astype(np.uint8)
        return cv2.merge([keep, keep, keep]), cv2.merge([smear, smear, smear])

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
            self._paved = (_pixel_elevation(self.camera) < -1e-4).astype(np.uint8) * 255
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


def _pixel_elevation(camera: Camera) -> np.ndarray:
    """Elevation angle (radians, up positive) of each pixel's ray: (H, W)."""
    k = camera.intrinsics
    ys, xs = np.mgrid[0 : k.height_px, 0 : k.width_px]
    u, v = xs.ravel() + 0.5, ys.ravel() + 0.5
    rays = np.stack([(u - k.cx_px) / k.fx_px, (v - k.cy_px) / k.fy_px, np.ones_like(u)], 1)
    rays = rays @ camera.rotation
    elev = np.arctan2(rays[:, 2], np.hypot(rays[:, 0], rays[:, 1]))
    return elev.reshape(k.height_px, k.width_px)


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


class _Encoder:
    """One camera's H.264 encoder and decoder (PyAV libx264), or a JPEG stand-in without PyAV."""

    def __init__(self, width: int, height: int, config: FaultConfig) -> None:
        self.width, self.height = width, height
        self.kbps = config.h264_kbps
        self.stream_fps = config.h264_fps
        self._enc: Any = None
        self._dec: Any = None
        self._n = 0
        try:
            import av

            self._av = av
            enc = av.CodecContext.create("libx264", "w")
            enc.width, enc.height = width + width % 2, height + height % 2
            enc.pix_fmt = "yuv420p"
            rate = Fraction(config.h264_fps).limit_denominator(1000)
            enc.time_base = 1 / rate
            enc.framerate = rate
            enc.bit_rate = int(config.h264_kbps * 1000)
            kbps = int(config.h264_kbps)
            # a live camera: no B-frames nor look-ahead, a 2 s GOP in delivered frames, CBR-like
            gop = max(1, round(2.0 * config.fps))
            enc.options = {
                "preset": "ultrafast",  # a camera's cheap encoder: no CABAC, few modes
                "tune": "zerolatency",
                "x264-params": (
                    f"keyint={gop}:min-keyint={gop}:scenecut=0:bframes=0:"
                    f"vbv-maxrate={kbps}:vbv-bufsize={kbps}:threads=1"
                ),
            }
            enc.open()
            self._enc = enc
            self._dec = av.CodecContext.create("h264", "r")
            self._dec.thread_count = 1
        except Exception:  # no PyAV, or no libx264 in its FFmpeg
            self._enc = None

    @property
    def uses_h264(self) -> bool:
        return self._enc is not None

    def __call__(self, img: np.ndarray) -> np.ndarray:
        if self._enc is None:
            return self._jpeg(img)
        h, w = img.shape[:2]
        src = img
        if (w, h) != (self._enc.width, self._enc.height):
            src = cv2.copyMakeBorder(
                img, 0, self._enc.height - h, 0, self._enc.width - w, cv2.BORDER_REPLICATE
            )
        vf = self._av.VideoFrame.from_ndarray(src, format="bgr24")
        vf.pts = self._n
        self._n += 1
        out = None
        for packet in self._enc.encode(vf):
            for decoded in self._dec.decode(packet):
                out = decoded.to_ndarray(format="bgr24")
        if out is None:  # the encoder held the frame back (it should not, with zerolatency)
            return img
        return np.ascontiguousarray(out[:h, :w])

    def _jpeg(self, img: np.ndarray) -> np.ndarray:
        # the same bits per frame as the stream would give, as a JPEG quality (rough)
        kbit_per_frame = self.kbps / self.stream_fps
        quality = int(np.clip(kbit_per_frame * 0.5, 5, 60))
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
        return img if out is None else np.asarray(out)

    def close(self) -> None:
        self._enc = None
        self._dec = None
