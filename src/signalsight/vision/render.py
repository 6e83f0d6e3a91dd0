"""Synthetic traffic-camera frames from plain vehicle poses, with exact per-vehicle ground truth.

The input contract is :class:`VehiclePose` — a plain record (SUMO's vehicle state, a recorded fcd
trajectory or a test factory all produce it the same way) — and a :class:`RoadScene` of lane
polylines. No SUMO here.

How a frame is made (all in numpy + OpenCV, one core):

1. The static background — sky with a skyline, road surface with lane markings and stop lines,
   kerbs, pavements, verges, haze, street-lamp pools — is ray-cast once per camera and condition
   (2x2 supersampled) and copied for every frame.
2. Night / dusk / rain: the vehicles' headlight beams are added as a light layer on the road.
3. Each vehicle is three convex solids (wheels-and-underbody, body, cabin with glass) plus lamps;
   the faces that face the camera are shaded (ambient + sun, street lamps at night, haze by
   distance) and filled far-to-near (painter's algorithm) — correct occlusion for cars on a road.
4. The same faces go into an id buffer; its histogram against each vehicle's un-occluded pixel count
   gives the visibility fraction, its per-id bounding rectangle the visible box.
5. Lamp glare, rain streaks and sensor noise (a seeded bank of Gaussian noise images) come last.

Frames are BGR ``uint8`` (OpenCV's order), ``height x width x 3``.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

from signalsight.vision.camera import Camera, LaneGeometry, project_points
from signalsight.vision.faults import FaultConfig, Faults, hard_faults
from signalsight.vision.vehicles import (
    BODY,
    HEAD,
    MATERIALS,
    TAIL,
    VEHICLE_KINDS,
    Mesh,
    mesh_for,
)

__all__ = [
    "CONDITIONS",
    "CONDITION_NAMES",
    "Condition",
    "ObjectTruth",
    "RenderedFrame",
    "Renderer",
    "RoadScene",
    "VehiclePose",
    "cross_junction",
    "get_condition",
    "jitter_condition",
    "render_background",
    "resolve_condition",
    "seeded_color_rgb",
]

DEFAULT_LENGTH_M = 4.643  # paper Sec. IV-A, Alfa Romeo Giulia
DEFAULT_WIDTH_M = 1.87  # Giulia's body width without mirrors
DEFAULT_HEIGHT_M = 1.45  # Giulia's height


# --- input contract ----------------------------------------------------------------------------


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
            :mod:`signalsight.vision.vehicles`).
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


@dataclass(frozen=True)
class RoadScene:
    """The static road around a junction, as plain geometry.

    Attributes:
        lanes: every lane to draw (incoming and outgoing), each in its own driving order.
        stop_lines: lanes whose END carries a stop line (the signalised incoming lanes).
        junction_xy_m: the junction's outline polygon (drawn as asphalt), may be empty.
        lamp_xy_m: street lamps (lit at night), e.g. the camera lampposts.
    """

    lanes: tuple[LaneGeometry, ...]
    stop_lines: tuple[LaneGeometry, ...] = ()
    junction_xy_m: tuple[tuple[float, float], ...] = ()
    lamp_xy_m: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not self.lanes:
            raise ValueError("a road scene needs at least one lane, got none")
        if self.junction_xy_m and len(self.junction_xy_m) < 3:
            raise ValueError(
                f"junction_xy_m must be a polygon of >= 3 points, got {len(self.junction_xy_m)}"
            )


def cross_junction(
    centre_xy_m: tuple[float, float] = (0.0, 0.0),
    arm_length_m: float = 380.0,
    lane_width_m: float = 3.2,
    half_size_m: float = 7.2,
) -> tuple[RoadScene, tuple[LaneGeometry, ...]]:
    """A four-arm junction, one lane each way (right-hand traffic), as plain geometry.

    The shape of the paper's junction without SUMO: for tests, benchmarks and demos.

    Returns:
        ``(scene, incoming)``: the scene and the four incoming lanes named by the side their
        traffic comes from (north, south, east, west).

    >>> scene, incoming = cross_junction()
    >>> [lane.name for lane in incoming], len(scene.lanes)
    (['north', 'south', 'east', 'west'], 8)
    """
    cx, cy = centre_xy_m
    o, e, a = lane_width_m / 2.0, half_size_m, half_size_m + arm_length_m
    incoming = (
        LaneGeometry("north", ((cx - o, cy + a), (cx - o, cy + e)), lane_width_m),
        LaneGeometry("south", ((cx + o, cy - a), (cx + o, cy - e)), lane_width_m),
        LaneGeometry("east", ((cx + a, cy + o), (cx + e, cy + o)), lane_width_m),
        LaneGeometry("west", ((cx - a, cy - o), (cx - e, cy - o)), lane_width_m),
    )
    outgoing = (
        LaneGeometry("to_north", ((cx + o, cy + e), (cx + o, cy + a)), lane_width_m),
        LaneGeometry("to_south", ((cx - o, cy - e), (cx - o, cy - a)), lane_width_m),
        LaneGeometry("to_east", ((cx + e, cy - o), (cx + a, cy - o)), lane_width_m),
        LaneGeometry("to_west", ((cx - e, cy + o), (cx - a, cy + o)), lane_width_m),
    )
    w = 2 * o
    junction = (
        (cx - w, cy + e),
        (cx + w, cy + e),
        (cx + e, cy + w),
        (cx + e, cy - w),
        (cx + w, cy - e),
        (cx - w, cy - e),
        (cx - e, cy - w),
        (cx - e, cy + w),
    )
    return RoadScene(incoming + outgoing, incoming, junction), incoming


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

    >>> scene, incoming = cross_junction()
    >>> [p.vehicle_id for p in queue_poses(incoming[0], 2, prefix="n")]
    ['n0', 'n1']
    """
    from signalsight.vision.camera import lane_point_from_end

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


# --- conditions --------------------------------------------------------------------------------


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
        faults: the camera's faults (:class:`~signalsight.vision.faults.FaultConfig`, all off by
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
    faults of seeded strengths (:func:`signalsight.vision.faults.hard_faults`: glare only with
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


# --- ground truth of one frame -----------------------------------------------------------------


@dataclass(frozen=True)
class ObjectTruth:
    """What one vehicle looks like in one frame (never derived from the pixels).

    Boxes are ``(x1, y1, x2, y2)`` in pixels, ``x1, y1`` inclusive and ``x2, y2`` exclusive, so
    ``width = x2 - x1``.

    Attributes:
        vehicle_id: the pose's id.
        box_xyxy: box of the vehicle's visible pixels (occlusion and image border applied).
        full_box_xyxy: box of the whole vehicle as if nothing hid it, clipped to the image.
        visibility: visible pixels / pixels the vehicle would cover un-occluded inside the image.
        visible_px: number of visible pixels.
        distance_m: distance from the camera to the vehicle's centre.
        kind: the vehicle's class (``car``, ``van``, ``truck``, ``bus``, ``motorbike``).
        in_frame: the share of the whole silhouette inside the image (a vehicle cut by the
            frame edge shows a fraction; detection ignores those under half).
    """

    vehicle_id: str
    box_xyxy: tuple[int, int, int, int]
    full_box_xyxy: tuple[int, int, int, int]
    visibility: float
    visible_px: int
    distance_m: float
    kind: str = "car"
    in_frame: float = 1.0

    def to_dict(self) -> dict[str, object]:
        return {
            "vehicle_id": self.vehicle_id,
            "box_xyxy": list(self.box_xyxy),
            "full_box_xyxy": list(self.full_box_xyxy),
            "visibility": round(self.visibility, 4),
            "visible_px": self.visible_px,
            "distance_m": round(self.distance_m, 3),
            "kind": self.kind,
            "in_frame": round(self.in_frame, 4),
        }


@dataclass(frozen=True)
class RenderedFrame:
    """A frame and, beside it, the ground truth of every vehicle with at least one visible pixel.

    ``dropped``: the camera lost this frame (a fault, :mod:`signalsight.vision.faults`); skip it.
    It still holds the previous frame's picture and truth, for consumers that do not look.
    """

    image: np.ndarray
    objects: tuple[ObjectTruth, ...]
    dropped: bool = False


# --- colours -----------------------------------------------------------------------------------

_ASPHALT = np.array([86, 87, 92], float)
_ASPHALT_WET = np.array([58, 60, 64], float)
_PAVEMENT = np.array([150, 147, 140], float)
_KERB = np.array([188, 186, 180], float)
_GRASS = np.array([80, 108, 60], float)
_YELLOW = np.array([224, 184, 44], float)
_WHITE = np.array([236, 236, 232], float)
_LAMP_RGB = np.array([1.0, 0.82, 0.58])  # sodium-ish street lamps
# per material: albedo (the body colour replaces row BODY) and clear-coat/glass reflectivity
_MATERIAL_RGB = np.array([m[1] or (0, 0, 0) for m in MATERIALS], float)
_MATERIAL_SPEC = np.array([m[2] for m in MATERIALS], float)

SKYLINE_DISTANCE_M = 350.0  # distant buildings and trees close the view


def _lane_frames(lane: LaneGeometry) -> list[tuple[np.ndarray, np.ndarray, float, bool]]:
    """Per segment: start point, unit direction, length, is-last-segment."""
    pts = np.array(lane.shape_xy_m)
    out = []
    for i in range(len(pts) - 1):
        d = pts[i + 1] - pts[i]
        n = float(np.hypot(*d))
        if n > 1e-9:
            out.append((pts[i], d / n, n, i == len(pts) - 2))
    return out


def _ground_colours(
    xy: np.ndarray, scene: RoadScene, condition: Condition, rng: np.random.Generator
) -> np.ndarray:
    """Unlit albedo (RGB float) of road-plane points ``xy`` (N, 2)."""
    n = len(xy)
    colour = np.empty((n, 3))
    grass_tex = rng.normal(0.0, 1.0, n)
    colour[:] = _GRASS
    colour *= (1.0 + 0.12 * grass_tex)[:, None]
    layer = np.zeros(n, np.int8)  # 0 grass, 1 pavement, 2 kerb, 3 road
    marking = np.zeros(n, np.int8)  # 0 none, 1 white, 2 yellow
    road_albedo = _ASPHALT_WET if condition.rain else _ASPHALT
    stop_ids = {id(lane) for lane in scene.stop_lines}
    stop_shapes = {lane.shape_xy_m for lane in scene.stop_lines}
    lanes = list(scene.lanes) + [
        s for s in scene.stop_lines if s.shape_xy_m not in {lane.shape_xy_m for lane in scene.lanes}
    ]
    for lane in lanes:
        half = lane.width_m / 2.0
        has_stop = id(lane) in stop_ids or lane.shape_xy_m in stop_shapes
        for a, d, length, last in _lane_frames(lane):
            # only the points near the segment can change (its box grown by the verge's width)
            end = a + d * length
            m = half + 3.0
            near = np.flatnonzero(
                (xy[:, 0] >= min(a[0], end[0]) - m)
                & (xy[:, 0] <= max(a[0], end[0]) + m)
                & (xy[:, 1] >= min(a[1], end[1]) - m)
                & (xy[:, 1] <= max(a[1], end[1]) + m)
            )
            if len(near) == 0:
                continue
            rel = xy[near] - a
            t = rel @ d
            s = rel @ np.array([-d[1], d[0]])
            along = (t >= -0.02) & (t <= length + 0.02)
            inside = along & (np.abs(s) <= half)
            kerb = along & (s < -half) & (s >= -half - 0.25)
            pave = along & (s < -half - 0.25) & (s >= -half - 2.8)
            lay = layer[near]
            lay = np.where(pave & (lay < 1), 1, lay)
            lay = np.where(kerb & (lay < 2), 2, lay)
            layer[near] = np.where(inside, 3, lay)
            # double yellow centre line: each direction paints its half
            yellow = along & (np.abs(s - (half - 0.10)) <= 0.055)
            white = along & (s >= -half + 0.06) & (s <= -half + 0.2)
            if last and has_stop:
                white |= (t >= length - 0.45) & (t <= length - 0.02) & (np.abs(s) <= half - 0.1)
            mark = marking[near]
            mark = np.where(yellow, 2, mark)
            marking[near] = np.where(white, 1, mark)
    if scene.junction_xy_m:
        from matplotlib.path import Path as MplPath

        in_junction = MplPath(np.array(scene.junction_xy_m)).contains_points(xy)
        layer = np.where(in_junction, 3, layer)
        marking = np.where(in_junction, 0, marking)
    tex = rng.normal(0.0, 1.0, n)
    colour[layer == 1] = _PAVEMENT * (1.0 + 0.05 * tex[layer == 1, None])
    colour[layer == 2] = _KERB * (1.0 + 0.04 * tex[layer == 2, None])
    road = layer == 3
    colour[road] = road_albedo * (1.0 + 0.07 * tex[road, None])
    colour[road & (marking == 1)] = _WHITE * (0.92 + 0.05 * tex[road & (marking == 1), None])
    colour[road & (marking == 2)] = _YELLOW * (0.92 + 0.05 * tex[road & (marking == 2), None])
    return colour


def _lamp_light(xy: np.ndarray, scene: RoadScene, strength: float) -> np.ndarray:
    if strength <= 0 or not scene.lamp_xy_m:
        return np.zeros(len(xy))
    light = np.zeros(len(xy))
    for lx, ly in scene.lamp_xy_m:
        d2 = (xy[:, 0] - lx) ** 2 + (xy[:, 1] - ly) ** 2
        light += 0.7 / (1.0 + d2 / 9.0**2)
    return strength * np.minimum(light, 0.9)


def render_background(
    camera: Camera, scene: RoadScene, condition: Condition, seed: int = 0, supersample: int = 2
) -> np.ndarray:
    """Ray-cast the static scene (sky, skyline, road, markings, verges) into a BGR image.

    Each pixel is the mean of ``supersample**2`` rays, which antialiases the distant markings.
    """
    k = camera.intrinsics
    s = max(1, int(supersample))
    rng = np.random.default_rng(seed)
    ys, xs = np.mgrid[0 : k.height_px * s, 0 : k.width_px * s]
    u = (xs.ravel() + 0.5) / s
    v = (ys.ravel() + 0.5) / s
    rays_cam = np.stack([(u - k.cx_px) / k.fx_px, (v - k.cy_px) / k.fy_px, np.ones_like(u)], 1)
    rays = rays_cam @ camera.rotation  # to world axes (R is orthonormal: R^T applied on the right)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    h = camera.pose.height_m
    horizontal = np.hypot(rays[:, 0], rays[:, 1])
    elevation = np.arctan2(rays[:, 2], horizontal)
    colour = np.empty((len(u), 3))

    # sky: gradient from the horizon colour up to the top colour
    top, hor = np.array(condition.sky_top_rgb, float), np.array(condition.sky_horizon_rgb, float)
    w = np.clip(elevation / math.radians(25.0), 0.0, 1.0)[:, None] ** 0.7
    colour[:] = hor * (1 - w) + top * w

    # ground: rays that go down and meet the road before the skyline
    down = rays[:, 2] < -1e-6
    dist_ground = np.where(down, h / np.maximum(-rays[:, 2], 1e-6), np.inf)
    ground_range = dist_ground * horizontal
    ground = down & (ground_range < SKYLINE_DISTANCE_M)
    gxy = camera.pose.centre_m[:2] + rays[ground, :2] * dist_ground[ground, None]
    albedo = _ground_colours(gxy, scene, condition, rng)
    sun_up = max(0.0, math.sin(math.radians(condition.sun_elevation_deg)))
    light = condition.ambient + condition.sun * sun_up + _lamp_light(gxy, scene, condition.lamps)
    lit = albedo * light[:, None]
    if condition.lamps > 0:
        lit = lit * (1 - 0.35 * np.minimum(_lamp_light(gxy, scene, condition.lamps), 1))[
            :, None
        ] + (albedo * _lamp_light(gxy, scene, condition.lamps)[:, None] * 0.35 * _LAMP_RGB)
    fog = np.exp(-dist_ground[ground] / condition.visibility_m)[:, None]
    haze = np.array(condition.haze_rgb, float)
    colour[ground] = lit * fog + haze * (1 - fog)

    # skyline: buildings and trees at SKYLINE_DISTANCE_M, height by azimuth bin
    azimuth = np.degrees(np.arctan2(rays[:, 0], rays[:, 1])) % 360.0
    bins = (azimuth / 1.2).astype(int)
    heights = rng.choice([6.0, 9.0, 12.0, 15.0, 20.0, 28.0, 35.0], size=301)
    tints = rng.uniform(0.7, 1.1, size=301)
    top_elev = np.arctan2(heights[bins] - h, SKYLINE_DISTANCE_M)
    skyline = (elevation <= top_elev) & ~ground
    fog_far = math.exp(-SKYLINE_DISTANCE_M / condition.visibility_m)
    base = np.array([70, 76, 84], float) * (condition.ambient + 0.6 * condition.sun)
    if condition.lamps > 0.5:
        windows = (rng.random(len(u)) < 0.015) & skyline & (elevation > top_elev - 0.02 * 0 - 1)
        base_arr = np.where(windows[:, None], np.array([200, 170, 90.0]), base)
    else:
        base_arr = np.broadcast_to(base, (len(u), 3))
    sky_col = base_arr[skyline] * tints[bins[skyline], None]
    colour[skyline] = sky_col * fog_far + haze * (1 - fog_far)

    img = colour.reshape(k.height_px, s, k.width_px, s, 3).mean(axis=(1, 3))
    return np.ascontiguousarray(np.clip(img, 0, 255).astype(np.uint8)[:, :, ::-1])


# --- the vehicle model (meshes in vision/vehicles.py) ---------------------------------------


def _vehicle_points_world(
    poses: Sequence[VehiclePose], mesh: Mesh
) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, P, 3) of ``mesh`` for every pose and its forward/left unit vectors."""
    arr = np.array(
        [(p.x_m, p.y_m, p.heading_deg, p.length_m, p.width_m, p.height_m) for p in poses]
    )
    hd = np.radians(arr[:, 2])
    fwd = np.stack([np.sin(hd), np.cos(hd)], 1)
    left = np.stack([-np.cos(hd), np.sin(hd)], 1)
    local = mesh.points
    lx = local[None, :, 0] * arr[:, 3:4]
    ly = local[None, :, 1] * arr[:, 4:5]
    z = local[None, :, 2] * arr[:, 5:6]
    x = arr[:, 0:1] + lx * fwd[:, 0:1] + ly * left[:, 0:1]
    y = arr[:, 1:2] + lx * fwd[:, 1:2] + ly * left[:, 1:2]
    return np.stack([x, y, z], -1), np.stack([fwd, left], 1)


@dataclass
class _Drawn:
    """One visible vehicle ready to draw (internal)."""

    index: int
    dist: float
    px: np.ndarray  # (P, 2) int32 quarter pixels
    order: list[int]  # faces to fill, back to front, decals last
    faces: np.ndarray  # (F, MAX_VERTICES) point indices
    colours: list[tuple[float, float, float]]
    lamps: list[tuple[int, bool]]  # (face, is_head) lit lamps facing the camera
    smooth: bool  # anti-aliased edges (vehicles >= 16 px tall; a small one costs less without)
    roi: tuple[int, int, int, int]  # unclipped bounding region in whole pixels, a margin round it


# --- the renderer ------------------------------------------------------------------------------


class Renderer:
    """Renders one camera's frames; holds the background, the noise bank and the seeded RNG.

    Args:
        camera: the camera.
        scene: the static road.
        condition: a :class:`Condition` or its name.
        seed: seeds the background textures, the sensor noise and rain.
        near_m: vehicles with any corner closer than this to the image plane are not drawn.
    """

    def __init__(
        self,
        camera: Camera,
        scene: RoadScene,
        condition: Condition | str = "day",
        *,
        seed: int = 0,
        near_m: float = 0.5,
    ) -> None:
        self.camera = camera
        self.scene = scene
        self.seed = int(seed)
        # a name resolves with this camera's seed (``random`` and ``hard`` differ per camera: pass
        # a resolved Condition for one pick shared by all cameras)
        self.condition = (
            resolve_condition(condition, self.seed) if isinstance(condition, str) else condition
        )
        self.near_m = near_m
        self.background = render_background(camera, scene, self.condition, seed=self.seed)
        self._faults = Faults(self.condition.faults, camera, seed=self.seed)
        self.background = self._faults.prepare_background(self.background)
        k = camera.intrinsics
        self._shape = (k.height_px, k.width_px)
        self._ids = np.zeros(self._shape, np.uint8)
        c = self.condition
        sun_az, sun_el = math.radians(c.sun_azimuth_deg), math.radians(c.sun_elevation_deg)
        self._sun = np.array(
            [
                math.sin(sun_az) * math.cos(sun_el),
                math.cos(sun_az) * math.cos(sun_el),
                math.sin(sun_el),
            ]
        )
        self._haze = np.array(c.haze_rgb, float)
        self._sky_glint = np.array(c.sky_horizon_rgb, float)
        self._build_noise()
        self.reset()

    def reset(self) -> None:
        """Restart the per-frame random stream (frames repeat exactly after a reset)."""
        self._rng = np.random.default_rng([self.seed, 7])
        self._faults.reset()

    def _build_noise(self) -> None:
        h, w = self._shape
        rng = np.random.default_rng([self.seed, 11])
        sigma = self.condition.noise_sigma
        self._pad = 16
        self._noise: list[tuple[np.ndarray, np.ndarray]] = []
        if sigma > 0:
            for _ in range(4):
                n = rng.normal(0.0, sigma, (h + self._pad, w + self._pad, 1))
                # luminance-dominated noise with a little chroma, as from a Bayer sensor
                n = n + rng.normal(0.0, sigma * 0.35, (h + self._pad, w + self._pad, 3))
                n = np.round(n)
                self._noise.append(
                    (np.clip(n, 0, 255).astype(np.uint8), np.clip(-n, 0, 255).astype(np.uint8))
                )
        self._rain: list[np.ndarray] = []
        if self.condition.rain:
            for _ in range(3):
                layer = np.zeros((h, w), np.uint8)
                for _ in range(int(h * w / 900)):
                    x0, y0 = int(rng.integers(0, w)), int(rng.integers(0, h))
                    ln = int(rng.integers(6, 16))
                    cv2.line(layer, (x0, y0), (x0 + ln // 4, y0 + ln), int(rng.integers(18, 45)))
                self._rain.append(cv2.cvtColor(layer, cv2.COLOR_GRAY2BGR))

    # -- shading -----------------------------------------------------------------------------

    def _shade(
        self,
        poses: Sequence[VehiclePose],
        mesh: Mesh,
        frames: np.ndarray,
        face_centre: np.ndarray,
        dist_m: np.ndarray,
        centres_xy: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Shaded BGR colour (N, F, 3) of every face, and which faces face the camera (N, F)."""
        c = self.condition
        fwd, left = frames[:, 0], frames[:, 1]
        nl = mesh.normal  # (F, 3)
        nx = nl[None, :, 0] * fwd[:, None, 0] + nl[None, :, 1] * left[:, None, 0]
        ny = nl[None, :, 0] * fwd[:, None, 1] + nl[None, :, 1] * left[:, None, 1]
        nz = np.broadcast_to(nl[None, :, 2], nx.shape)
        to_cam = self.camera.pose.centre_m[None, None, :] - face_centre
        view = to_cam / np.maximum(np.linalg.norm(to_cam, axis=-1, keepdims=True), 1e-9)
        n_dot_v = nx * view[..., 0] + ny * view[..., 1] + nz * view[..., 2]
        facing = n_dot_v > 0
        n_dot_s = nx * self._sun[0] + ny * self._sun[1] + nz * self._sun[2]
        sun = np.maximum(0.0, n_dot_s)
        lamp = _lamp_light(centres_xy, self.scene, c.lamps)[:, None]
        light = c.ambient * (0.62 + 0.38 * nz) + c.sun * sun + lamp * (0.55 + 0.45 * nz)
        mat = mesh.material
        albedo = np.broadcast_to(_MATERIAL_RGB[mat][None], (len(poses), len(mat), 3)).copy()
        body = np.array([p.color_rgb for p in poses], float)
        albedo[:, mat == BODY] = body[:, None, :]
        rgb = albedo * light[..., None]
        # clear coat and glass: the sky mirrored (stronger at grazing angles), a sun highlight
        k_spec = _MATERIAL_SPEC[mat][None, :]
        fresnel = 0.1 + 0.6 * (1.0 - np.clip(n_dot_v, 0.0, 1.0)) ** 3
        sky = np.where(nz[..., None] > -0.2, self._sky_glint, _ASPHALT)
        rgb += (k_spec * fresnel)[..., None] * sky * (c.ambient + c.sun)
        rx = 2 * n_dot_s * nx - self._sun[0]
        ry = 2 * n_dot_s * ny - self._sun[1]
        rz = 2 * n_dot_s * nz - self._sun[2]
        r_dot_v = np.clip(rx * view[..., 0] + ry * view[..., 1] + rz * view[..., 2], 0.0, 1.0)
        rgb += (k_spec * c.sun * 330.0 * r_dot_v**24 * (n_dot_s > 0))[..., None]
        if c.headlights:
            rgb[:, mat == HEAD] = (255.0, 250.0, 236.0)
            rgb[:, mat == TAIL] = (255.0, 42.0, 36.0)
        fog = np.exp(-dist_m / c.visibility_m)[:, None, None]
        rgb = rgb * fog + self._haze * (1 - fog)
        return np.clip(rgb, 0, 255)[..., ::-1], facing

    def _prepare(self, poses: Sequence[VehiclePose]) -> list[_Drawn]:
        """Project every vehicle; keep those in view, far to near, with their faces in order."""
        cam = self.camera
        h, w = self._shape
        groups: dict[int, tuple[Mesh, list[int]]] = {}
        for i, p in enumerate(poses):
            mesh = mesh_for(p.kind, p.vehicle_id)
            groups.setdefault(id(mesh), (mesh, []))[1].append(i)
        drawn: list[_Drawn] = []
        for mesh, idx in groups.values():
            pts, frames = _vehicle_points_world([poses[i] for i in idx], mesh)
            uv, depth = project_points(cam, pts)
            umin, vmin = uv[..., 0].min(1), uv[..., 1].min(1)
            umax, vmax = uv[..., 0].max(1), uv[..., 1].max(1)
            keep = (
                (depth.min(1) > self.near_m) & (umax >= 0) & (umin < w) & (vmax >= 0) & (vmin < h)
            )
            if not keep.any():
                continue
            k = np.flatnonzero(keep)
            sub = [poses[idx[i]] for i in k]
            pts, frames, uv = pts[k], frames[k], uv[k]
            centre = pts.mean(axis=1)
            dist = np.linalg.norm(centre - cam.pose.centre_m, axis=1)
            face_centre = np.matmul(mesh.centre_weights, pts)
            colours, facing = self._shade(sub, mesh, frames, face_centre, dist, centre[:, :2])
            face_depth = np.linalg.norm(face_centre - cam.pose.centre_m, axis=-1)
            px = np.clip(np.round(uv * 4.0), -(1 << 24), 1 << 24).astype(np.int32)  # shift=2
            # projected area of each face (quarter pixels squared), to skip sub-pixel faces
            fp = px[:, mesh.faces].astype(np.float64)  # (N, F, V, 2)
            area = 0.5 * np.abs(
                (fp[..., 0] * np.roll(fp[..., 1], -1, axis=2)).sum(2)
                - (fp[..., 1] * np.roll(fp[..., 0], -1, axis=2)).sum(2)
            )
            height_px = (vmax - vmin)[k]
            lo = (np.floor(px.min(axis=1) / 4.0).astype(int) - 1).tolist()
            hi = (np.floor(px.max(axis=1) / 4.0).astype(int) + 2).tolist()
            draw = facing & (area > 8.0)  # half a pixel
            lit, head = mesh.lit, mesh.head
            for j in range(len(sub)):
                body = np.flatnonzero(draw[j] & ~mesh.decal)
                body = body[np.argsort(-face_depth[j, body], kind="stable")]
                decals = np.flatnonzero(draw[j] & mesh.decal) if height_px[j] >= 10 else body[:0]
                lamps = (
                    [(int(f), bool(head[f])) for f in np.flatnonzero(facing[j] & lit)]
                    if self.condition.headlights
                    else []
                )
                drawn.append(
                    _Drawn(
                        idx[int(k[j])],
                        float(dist[j]),
                        px[j],
                        [*body.tolist(), *decals.tolist()],
                        mesh.faces,
                        colours[j].tolist(),
                        lamps,
                        bool(height_px[j] >= 16),
                        (lo[j][0], lo[j][1], hi[j][0], hi[j][1]),
                    )
                )
        drawn.sort(key=lambda d: -d.dist)
        return drawn

    def _draw_vehicles(
        self, img: np.ndarray, poses: Sequence[VehiclePose]
    ) -> tuple[list[ObjectTruth], list[tuple[int, int, float, bool]] | None]:
        """Draw ``poses`` into ``img``; return their truths (nearest first) and lamp glows."""
        h, w = self._shape
        c = self.condition
        drawn = self._prepare(poses)
        if not drawn:
            return [], None
        sel_poses = [poses[d.index] for d in drawn]
        hd = np.radians([p.heading_deg for p in sel_poses])
        frames = np.stack(
            [np.stack([np.sin(hd), np.cos(hd)], 1), np.stack([-np.cos(hd), np.sin(hd)], 1)], 1
        )
        if c.headlights:
            self._draw_beams(img, frames, sel_poses, [d.dist for d in drawn])
        self._draw_contact_shadows(img, sel_poses, frames)
        if c.shadows and c.sun > 0:
            self._draw_shadows(img, sel_poses, frames)
        ids = self._ids
        ids.fill(0)
        if len(drawn) > 254:
            ids = np.zeros(self._shape, np.uint16)
        glow: list[tuple[int, int, float, bool]] = []
        full: list[tuple[int, tuple[int, int, int, int]]] = []
        rois = []
        in_frame: list[float] = []
        for n, d in enumerate(drawn):
            fid = n + 1
            px = d.px
            line = cv2.LINE_AA if d.smooth else cv2.LINE_8
            for f in d.order:
                cv2.fillConvexPoly(img, px[d.faces[f]], d.colours[f], line, 2)
            hull = cv2.convexHull(px)
            cv2.fillConvexPoly(ids, hull, fid, cv2.LINE_8, 2)
            in_frame.append(_in_frame_fraction(hull, w, h))
            for f, is_head in d.lamps:
                m = px[d.faces[f]].mean(axis=0) / 4.0
                glow.append((int(m[0]), int(m[1]), d.dist, is_head))
            x1, y1, x2, y2 = d.roi  # whole pixels (px is in quarter pixels)
            roi = (min(max(x1, 0), w), min(max(y1, 0), h), min(max(x2, 0), w), min(max(y2, 0), h))
            rois.append(roi)
            # right after drawing, the vehicle's id covers its whole (un-occluded) silhouette
            full.append(_id_pixels(ids, fid, *roi))
        objects: list[ObjectTruth] = []
        for n, d in enumerate(drawn):
            area, full_box = full[n]
            if area == 0:
                continue
            count, box = _id_pixels(ids, n + 1, *rois[n])
            if count == 0:
                continue
            objects.append(
                ObjectTruth(
                    vehicle_id=sel_poses[n].vehicle_id,
                    box_xyxy=box,
                    full_box_xyxy=full_box,
                    visibility=min(1.0, count / area),
                    visible_px=count,
                    distance_m=d.dist,
                    kind=sel_poses[n].kind,
                    in_frame=in_frame[n],
                )
            )
        objects.reverse()  # nearest first
        return objects, glow

    # -- one frame ---------------------------------------------------------------------------

    def render(self, poses: Sequence[VehiclePose], t_s: float | None = None) -> RenderedFrame:
        """The frame of ``poses`` and its ground truth, through the condition's camera faults.

        Args:
            poses: the vehicles.
            t_s: the frame's time, for the time-varying faults (shake, exposure); by default the
                frame count over ``condition.faults.fps``.
        """
        return self._faults.apply(self._render(poses), t_s)

    def _render(self, poses: Sequence[VehiclePose]) -> RenderedFrame:
        """Draw ``poses`` over the background; return the frame and its ground truth."""
        img = self.background.copy()
        objects, glow = self._draw_vehicles(img, poses) if poses else ([], None)
        return RenderedFrame(self._finish(img, glow), tuple(objects))

    def _ground_quads(self, quads_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project road-plane polygons (N, K, 2) to quarter pixels; mask of those in front."""
        pts = np.concatenate([quads_xy, np.zeros((*quads_xy.shape[:-1], 1))], axis=-1)
        uv, depth = project_points(self.camera, pts)
        ok = depth.min(axis=1) > self.near_m
        return np.clip(np.round(uv * 4.0), -(1 << 24), 1 << 24).astype(np.int32), ok

    def _draw_contact_shadows(
        self, img: np.ndarray, poses: Sequence[VehiclePose], frames: np.ndarray
    ) -> None:
        """The dark patch right under every vehicle (ambient occlusion), in every light."""
        colour = tuple(float(x) for x in (_ASPHALT * 0.22 * (self.condition.ambient + 0.3))[::-1])
        arr = np.array([(p.x_m, p.y_m, p.length_m, p.width_m) for p in poses])
        front = arr[:, None, 0:2]
        hw = (arr[:, 3:4] * 0.5 + 0.08)[..., None]
        back = (arr[:, 2:3] - 0.05)[..., None]
        f_, l_ = frames[:, 0][:, None, :], frames[:, 1][:, None, :]
        quad = np.concatenate(
            [
                front - f_ * 0.1 + l_ * hw,
                front - f_ * 0.1 - l_ * hw,
                front - f_ * back - l_ * hw,
                front - f_ * back + l_ * hw,
            ],
            axis=1,
        )
        px, ok = self._ground_quads(quad)
        for n in np.flatnonzero(ok):
            cv2.fillConvexPoly(img, px[n], colour, cv2.LINE_AA, 2)

    def _draw_shadows(self, img: np.ndarray, poses: Sequence[VehiclePose], frames) -> None:
        el = math.radians(max(self.condition.sun_elevation_deg, 5.0))
        off = -self._sun[:2] / max(np.hypot(*self._sun[:2]), 1e-9) / math.tan(el)
        colour = tuple(float(x) for x in (_ASPHALT * 0.62 * (self.condition.ambient + 0.2))[::-1])
        arr = np.array([(p.x_m, p.y_m, p.length_m, p.width_m, p.height_m) for p in poses])
        fwd, left = frames[:, 0], frames[:, 1]
        front = arr[:, None, 0:2]
        hw = (arr[:, 3:4] * 0.5 + 0.05)[..., None]
        back = (arr[:, 2:3] + 0.05)[..., None]
        f_, l_ = fwd[:, None, :], left[:, None, :]
        fp = np.concatenate(
            [
                front + f_ * 0.05 + l_ * hw,
                front + f_ * 0.05 - l_ * hw,
                front - f_ * back - l_ * hw,
                front - f_ * back + l_ * hw,
            ],
            axis=1,
        )
        shifted = fp + off[None, None, :] * (arr[:, 4:5, None] * 0.8)
        px, ok = self._ground_quads(np.concatenate([fp, shifted], axis=1))
        for n in np.flatnonzero(ok):
            cv2.fillConvexPoly(img, cv2.convexHull(px[n]), colour, cv2.LINE_8, 2)

    def _draw_beams(self, img, frames, poses, dist) -> None:
        h, w = self._shape
        # drawn at half resolution: the beams are soft, and this halves the blur's cost
        light = np.zeros((h // 2, w // 2), np.uint8)
        strength = 70 if self.condition.lamps >= 0.9 else 40
        front = np.array([(p.x_m, p.y_m) for p in poses])[:, None, :]
        f_, l_ = frames[:, 0][:, None, :], frames[:, 1][:, None, :]
        quads = np.concatenate(
            [
                front + l_ * 0.8,
                front - l_ * 0.8,
                front + f_ * 22 - l_ * 3.5,
                front + f_ * 22 + l_ * 3.5,
            ],
            axis=1,
        )
        px, ok = self._ground_quads(quads)
        fade = (strength * np.exp(-np.asarray(dist) / self.condition.visibility_m)).astype(int)
        for n in np.flatnonzero(ok):
            cv2.fillConvexPoly(light, px[n] // 2, int(fade[n]), cv2.LINE_8, 2)
        light = cv2.resize(cv2.blur(light, (7, 7)), (w, h), interpolation=cv2.INTER_LINEAR)
        tint = cv2.merge([light, cv2.multiply(light, 0.95), cv2.multiply(light, 0.85)])
        cv2.add(img, tint, dst=img)

    def _finish(
        self, img: np.ndarray, glow: list[tuple[int, int, float, bool]] | None
    ) -> np.ndarray:
        h, w = self._shape
        if glow:
            # lamp glare, at half resolution (it is blurred anyway)
            layer = np.zeros((h // 2, w // 2, 3), np.uint8)
            for x, y, d, head in glow:
                r = max(1, int(130.0 / max(d, 1.0)))
                colour = (135, 150, 150) if head else (30, 30, 120)
                cv2.circle(layer, (x // 2, y // 2), r if head else max(1, r // 2), colour, -1)
            layer = cv2.GaussianBlur(layer, (0, 0), 1.5)
            cv2.add(img, cv2.resize(layer, (w, h), interpolation=cv2.INTER_LINEAR), dst=img)
        # the lens: a real camera never shows a one-pixel step (and a detector trained on photos
        # has never seen one)
        cv2.GaussianBlur(img, (3, 3), 0.45, dst=img)
        if self._rain:
            cv2.add(img, self._rain[int(self._rng.integers(len(self._rain)))], dst=img)
        if self._noise:
            pos, neg = self._noise[int(self._rng.integers(len(self._noise)))]
            oy, ox = (int(v) for v in self._rng.integers(0, self._pad, 2))
            cv2.add(img, pos[oy : oy + h, ox : ox + w], dst=img)
            oy, ox = (int(v) for v in self._rng.integers(0, self._pad, 2))
            cv2.subtract(img, neg[oy : oy + h, ox : ox + w], dst=img)
        return img


def _in_frame_fraction(hull_qpx: np.ndarray, w: int, h: int) -> float:
    """The share of a silhouette (convex hull in quarter pixels) inside the ``w x h`` image."""
    pts = hull_qpx.reshape(-1, 2).astype(np.float32) / 4.0
    total = float(cv2.contourArea(pts))
    if total <= 1e-6:
        return 1.0
    if (
        pts[:, 0].min() >= 0
        and pts[:, 1].min() >= 0
        and pts[:, 0].max() <= w
        and (pts[:, 1].max() <= h)
    ):
        return 1.0
    rect = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float32)
    inside, _ = cv2.intersectConvexConvex(pts, rect)
    return float(min(1.0, max(0.0, inside / total)))


def _centre_px(quad_px4: np.ndarray) -> tuple[int, int]:
    m = quad_px4.mean(axis=0) / 4.0
    return int(m[0]), int(m[1])


def _id_pixels(
    ids: np.ndarray, fid: int, x1: int, y1: int, x2: int, y2: int
) -> tuple[int, tuple[int, int, int, int]]:
    """How many pixels of the region hold ``fid``, and their bounding box (xyxy, end exclusive)."""
    if x2 <= x1 or y2 <= y1:
        return 0, (0, 0, 0, 0)
    roi = ids[y1:y2, x1:x2]
    mask = (
        cv2.compare(roi, fid, cv2.CMP_EQ)
        if roi.dtype == np.uint8
        else ((roi == fid).astype(np.uint8) * 255)
    )
    count = int(cv2.countNonZero(mask))
    if count == 0:
        return 0, (0, 0, 0, 0)
    bx, by, bw, bh = cv2.boundingRect(mask)
    return count, (x1 + bx, y1 + by, x1 + bx + bw, y1 + by + bh)
