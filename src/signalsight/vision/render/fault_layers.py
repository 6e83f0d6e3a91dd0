"""The fixed images the camera faults are made of, computed once per camera.

- :func:`glare_layers`: the low sun's veil (a contrast multiplier and its warm light, with a
  bright core, rays and flare ghosts through the image centre);
- :func:`dirt_layers`: lens dirt, soft dark and bright blotches (the weights of the clean picture
  and of the smeared one);
- :func:`pixel_elevation`: each pixel ray's elevation angle, which finds the road for the wet
  faults.

:class:`~signalsight.vision.render.faults.Faults` builds them (seeded by the camera) and applies
them to
every frame.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from signalsight.vision.camera import Camera

__all__ = ["dirt_layers", "glare_layers", "pixel_elevation"]


def glare_layers(
    shape: tuple[int, int], strength: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """The low-sun veil's contrast multiplier (x255) and its light, both uint8 (H, W, 3).

    ``shape`` is the frame's ``(height, width)``, ``strength`` the ``glare`` fault (0-1); ``rng``
    places the sun, its rays and the flare ghosts.
    """
    h, w = shape
    s = strength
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


def dirt_layers(
    shape: tuple[int, int], strength: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Lens dirt's weights (uint8, H x W x 3) of the clean picture (x255) and of the smear (x128).

    ``shape`` is the frame's ``(height, width)``, ``strength`` the ``dirt`` fault (0-1: the number
    and opacity of the blotches); ``rng`` places and sizes the blotches.
    """
    h, w = shape
    d = strength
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


def pixel_elevation(camera: Camera) -> np.ndarray:
    """Elevation angle (radians, up positive) of each pixel's ray: (H, W)."""
    k = camera.intrinsics
    ys, xs = np.mgrid[0 : k.height_px, 0 : k.width_px]
    u, v = xs.ravel() + 0.5, ys.ravel() + 0.5
    rays = np.stack([(u - k.cx_px) / k.fx_px, (v - k.cy_px) / k.fy_px, np.ones_like(u)], 1)
    rays = rays @ camera.rotation
    elev = np.arctan2(rays[:, 2], np.hypot(rays[:, 0], rays[:, 1]))
    return elev.reshape(k.height_px, k.width_px)
