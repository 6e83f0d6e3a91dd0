"""Which camera faults there are and how strong: :class:`FaultConfig`, the names, ``hard``'s pick.

:data:`FAULT_NAMES` lists the faults in the order they act; a :class:`FaultConfig` says which of
them one camera has and how strong (all off by default) and rides on the
:class:`~signalsight.vision.render.conditions.Condition` (``condition.faults``);
:func:`hard_faults` is the
seeded set of faults of the ``hard`` condition. What each fault does to a frame is in
:mod:`signalsight.vision.render.faults`.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

__all__ = ["FAULT_NAMES", "FaultConfig", "hard_faults"]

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
