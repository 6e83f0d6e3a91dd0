"""Lighting and weather: :class:`Condition`, the five named ones and how a name resolves.

:data:`CONDITIONS` holds ``day``, ``dusk``, ``night``, ``rain`` and ``fog``;
:data:`CONDITION_NAMES` adds ``random`` (a seeded pick of the five) and ``hard`` (a seeded pick
with a seeded set of camera faults, :func:`signalsight.vision.render.fault_config.hard_faults`).
:func:`get_condition` looks a name up, :func:`jitter_condition` varies the light levels by seed,
:func:`resolve_condition` turns any of :data:`CONDITION_NAMES` into a :class:`Condition`.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field, replace

import numpy as np

from signalsight.vision.render.fault_config import FaultConfig, hard_faults

__all__ = [
    "CONDITIONS",
    "CONDITION_NAMES",
    "Condition",
    "get_condition",
    "jitter_condition",
    "resolve_condition",
]


@dataclass(frozen=True)
class Condition:
    """Lighting and weather of a scene (colours RGB 0-255; all other values unitless gains).

    Attributes:
        name: ``day``, ``dusk``, ``night``, ``rain``, ``fog`` (or a custom label).
        sky_top_rgb: sky colour at the zenith side of the image.
        sky_horizon_rgb: sky colour at the horizon.
        haze_rgb: colour distant objects fade to.
        visibility_m: distance at which contrast falls to 1/e (``exp(-d / visibility_m)``).
        ambient: ambient light on surfaces (0-1).
        sun: direct sunlight strength (0-1).
        sun_azimuth_deg: compass direction towards the sun.
        sun_elevation_deg: sun elevation above the horizon.
        lamps: street-lamp strength (0 = off).
        headlights: vehicles show lit headlights, tail lights and beams.
        rain: rain streaks and a darker, wet road.
        shadows: vehicles cast a ground shadow.
        noise_sigma: sensor noise standard deviation in grey levels.
        faults: the camera's faults (:class:`~signalsight.vision.render.faults.FaultConfig`, all
        off by
            default; the ``hard`` condition turns some on).
    """

    name: str
    sky_top_rgb: tuple[int, int, int]
    sky_horizon_rgb: tuple[int, int, int]
    haze_rgb: tuple[int, int, int]
    visibility_m: float
    ambient: float
    sun: float
    sun_azimuth_deg: float = 135.0
    sun_elevation_deg: float = 45.0
    lamps: float = 0.0
    headlights: bool = False
    rain: bool = False
    shadows: bool = True
    noise_sigma: float = 2.5
    faults: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.visibility_m) and self.visibility_m > 0):
            raise ValueError(f"visibility_m must be > 0, got {self.visibility_m!r}")
        for name in ("ambient", "sun", "lamps", "noise_sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value!r}")


CONDITIONS: dict[str, Condition] = {
    "day": Condition("day", (92, 142, 212), (190, 208, 226), (196, 208, 222), 1500.0, 0.55, 0.55),
    "dusk": Condition(
        "dusk",
        (52, 62, 118),
        (236, 150, 96),
        (170, 130, 120),
        900.0,
        0.30,
        0.22,
        sun_azimuth_deg=260.0,
        sun_elevation_deg=6.0,
        lamps=0.45,
        headlights=True,
        shadows=False,
        noise_sigma=4.0,
    ),
    "night": Condition(
        "night",
        (4, 7, 16),
        (22, 26, 40),
        (14, 16, 24),
        500.0,
        0.05,
        0.0,
        lamps=1.0,
        headlights=True,
        shadows=False,
        noise_sigma=6.0,
    ),
    "rain": Condition(
        "rain",
        (112, 116, 122),
        (160, 164, 170),
        (150, 154, 160),
        220.0,
        0.50,
        0.08,
        lamps=0.2,
        headlights=True,
        rain=True,
        shadows=False,
        noise_sigma=4.0,
    ),
    "fog": Condition(
        "fog",
        (188, 190, 194),
        (200, 202, 206),
        (196, 198, 202),
        75.0,
        0.65,
        0.05,
        headlights=True,
        shadows=False,
        noise_sigma=3.0,
    ),
}
CONDITION_NAMES = (*CONDITIONS, "random", "hard")
"""Every name :func:`resolve_condition` takes: the five conditions, ``random``, ``hard``."""


def get_condition(name: str) -> Condition:
    """The named condition.

    Raises:
        ValueError: unknown name.

    >>> get_condition("night").headlights
    True
    """
    try:
        return CONDITIONS[name]
    except KeyError:
        raise ValueError(
            f"unknown condition {name!r}: expected one of {', '.join(CONDITIONS)}"
        ) from None


def jitter_condition(condition: Condition, seed: int) -> Condition:
    """A seeded variation of ``condition``: light levels +-15 %, sun direction, visibility.

    >>> jitter_condition(get_condition("day"), 1) == jitter_condition(get_condition("day"), 1)
    True
    """
    rng = np.random.default_rng([seed, zlib.crc32(condition.name.encode())])
    gain = lambda: float(rng.uniform(0.85, 1.15))  # noqa: E731
    return replace(
        condition,
        ambient=condition.ambient * gain(),
        sun=condition.sun * gain(),
        lamps=condition.lamps * gain(),
        sun_azimuth_deg=(condition.sun_azimuth_deg + float(rng.uniform(-60, 60))) % 360.0,
        sun_elevation_deg=float(np.clip(condition.sun_elevation_deg * gain(), 2.0, 80.0)),
        visibility_m=condition.visibility_m * gain(),
    )


def resolve_condition(name: str, seed: int = 0, *, randomize: bool = False) -> Condition:
    """``name``, ``random`` (a seeded pick of the five) or ``hard`` to a :class:`Condition`.

    ``hard`` is a seeded pick of the five (light levels jittered) with a seeded set of 2-4 camera
    faults of seeded strengths (:func:`signalsight.vision.render.faults.hard_faults`: glare only
    with
    the sun, and then the sun low; a wet road likely in rain); its name is ``hard``.

    Args:
        name: a condition name, ``random`` or ``hard``.
        seed: seed of the pick and of the jitter (and of the faults for ``hard``).
        randomize: also jitter the light levels (always done for ``random`` and ``hard``).

    >>> resolve_condition("random", 3).name in CONDITIONS
    True
    >>> resolve_condition("hard", 3) == resolve_condition("hard", 3)
    True
    """
    if name == "random":
        names = list(CONDITIONS)
        pick = names[int(np.random.default_rng(seed).integers(len(names)))]
        return jitter_condition(CONDITIONS[pick], seed)
    if name == "hard":
        names = list(CONDITIONS)
        rng = np.random.default_rng([seed, zlib.crc32(b"hard")])
        pick = names[int(rng.integers(len(names)))]
        faults = hard_faults(seed, pick)
        hard = replace(jitter_condition(CONDITIONS[pick], seed), name="hard", faults=faults)
        if faults.glare > 0:  # the glare of a low sun
            hard = replace(hard, sun_elevation_deg=min(hard.sun_elevation_deg, 12.0))
        return hard
    condition = get_condition(name)
    return jitter_condition(condition, seed) if randomize else condition
