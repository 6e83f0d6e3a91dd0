"""The renderer's input contract: :class:`VehiclePose`, one vehicle at one instant, as plain data.

SUMO's vehicle state, a recorded fcd trajectory or a test factory all produce poses the same way;
nothing here reads SUMO. Also here: the default vehicle size (the paper's Alfa Romeo Giulia),
:func:`seeded_color_rgb` (a realistic body colour per vehicle id, stable across processes) and
:func:`queue_poses` (a queue of cars behind a stop line, for tests, benchmarks and demos).
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np

from signalsight.vision.camera import LaneGeometry, lane_point_from_end
from signalsight.vision.render.vehicles import VEHICLE_KINDS

__all__ = [
    "DEFAULT_HEIGHT_M",
    "DEFAULT_LENGTH_M",
    "DEFAULT_WIDTH_M",
    "VehiclePose",
    "queue_poses",
    "seeded_color_rgb",
]

DEFAULT_LENGTH_M = 4.643  # paper Sec. IV-A, Alfa Romeo Giulia
DEFAULT_WIDTH_M = 1.87  # Giulia's body width without mirrors
DEFAULT_HEIGHT_M = 1.45  # Giulia's height


@dataclass(frozen=True)
class VehiclePose:
    """One vehicle at one instant, as plain data (the renderer's input contract).

    Attributes:
        vehicle_id: any stable id (SUMO's vehicle id).
        x_m: east position of the FRONT bumper centre in metres (SUMO's ``getPosition``).
        y_m: north position of the front bumper centre in metres.
        heading_deg: compass heading (0 = north, clockwise; SUMO's ``getAngle``).
        length_m: bumper-to-bumper length (> 0).
        width_m: body width (> 0).
        height_m: height (> 0).
        color_rgb: body colour, 0-255 each.
        kind: ``car``, ``van``, ``truck``, ``bus`` or ``motorbike`` (the mesh drawn; see
            :mod:`signalsight.vision.render.vehicles`).
    """

    vehicle_id: str
    x_m: float
    y_m: float
    heading_deg: float
    length_m: float = DEFAULT_LENGTH_M
    width_m: float = DEFAULT_WIDTH_M
    height_m: float = DEFAULT_HEIGHT_M
    color_rgb: tuple[int, int, int] = (200, 200, 200)
    kind: str = "car"

    def __post_init__(self) -> None:
        if self.kind not in VEHICLE_KINDS:
            raise ValueError(
                f"vehicle {self.vehicle_id!r}: kind must be one of {', '.join(VEHICLE_KINDS)}, "
                f"got {self.kind!r}"
            )
        for name in ("x_m", "y_m", "heading_deg"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(
                    f"vehicle {self.vehicle_id!r}: {name} must be finite, "
                    f"got {getattr(self, name)!r}"
                )
        for name in ("length_m", "width_m", "height_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"vehicle {self.vehicle_id!r}: {name} must be > 0, got {value!r}")
        if len(self.color_rgb) != 3 or not all(0 <= c <= 255 for c in self.color_rgb):
            raise ValueError(
                f"vehicle {self.vehicle_id!r}: color_rgb must be 3 values in "
                f"0..255, got {self.color_rgb!r}"
            )


# Common body colours and rough shares (white, black, grey and silver dominate real fleets).
_PALETTE_RGB = (
    ((236, 236, 232), 22),
    ((22, 22, 24), 18),
    ((120, 122, 126), 14),
    ((175, 178, 182), 13),
    ((150, 20, 24), 7),
    ((24, 48, 120), 7),
    ((60, 90, 150), 4),
    ((30, 70, 45), 3),
    ((200, 185, 150), 3),
    ((220, 180, 30), 2),
    ((210, 90, 20), 2),
    ((90, 60, 40), 2),
    ((70, 20, 40), 2),
    ((110, 150, 170), 1),
)
_PALETTE_CUM = np.cumsum([w for _, w in _PALETTE_RGB])


def seeded_color_rgb(vehicle_id: str, seed: int = 0) -> tuple[int, int, int]:
    """A realistic body colour for ``vehicle_id``, the same in every process for the same seed.

    >>> seeded_color_rgb("car7") == seeded_color_rgb("car7")
    True
    >>> all(0 <= c <= 255 for c in seeded_color_rgb("car7", seed=3))
    True
    """
    h = zlib.crc32(f"{seed}:{vehicle_id}".encode())
    pick = int(np.searchsorted(_PALETTE_CUM, h % int(_PALETTE_CUM[-1]), side="right"))
    base = _PALETTE_RGB[pick][0]
    jitter = ((h >> 8) % 21) - 10  # +-10 levels of brightness so equal colours still differ
    return tuple(int(min(255, max(0, c + jitter))) for c in base)  # type: ignore[return-value]


def queue_poses(
    lane: LaneGeometry,
    n: int,
    *,
    gap_m: float = 2.5,
    first_m: float = 0.5,
    prefix: str = "",
    seed: int = 0,
) -> list[VehiclePose]:
    """``n`` cars queued bumper to bumper (``gap_m`` apart) behind ``lane``'s stop line.

    >>> from signalsight.vision.render.scene import cross_junction
    >>> scene, incoming = cross_junction()
    >>> [p.vehicle_id for p in queue_poses(incoming[0], 2, prefix="n")]
    ['n0', 'n1']
    """
    u = lane.end_direction
    heading = math.degrees(math.atan2(u[0], u[1])) % 360.0
    out = []
    for k in range(n):
        xy = lane_point_from_end(lane, first_m + k * (DEFAULT_LENGTH_M + gap_m))
        vid = f"{prefix}{k}"
        out.append(
            VehiclePose(
                vid, float(xy[0]), float(xy[1]), heading, color_rgb=seeded_color_rgb(vid, seed)
            )
        )
    return out
