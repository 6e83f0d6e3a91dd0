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
from dataclasses import dataclass, replace

import cv2
import numpy as np

from signalsight.vision.camera import Camera, LaneGeometry, project_points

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
    """

    vehicle_id: str
    x_m: float
    y_m: float
    heading_deg: float
    length_m: float = DEFAULT_LENGTH_M
    width_m: float = DEFAULT_WIDTH_M
    height_m: float = DEFAULT_HEIGHT_M
    color_rgb: tuple[int, int, int] = (200, 200, 200)

    def __post_init__(self) -> None:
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
CONDITION_NAMES = (*CONDITIONS, "random")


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
    """``name`` or ``random`` (a seeded pick of the five) to a :class:`Condition`.

    Args:
        name: a condition name or ``random``.
        seed: seed of the pick and of the jitter.
        randomize: also jitter the light levels (always done for ``random``).

    >>> resolve_condition("random", 3).name in CONDITIONS
    True
    """
    if name == "random":
        names = list(CONDITIONS)
        pick = names[int(np.random.default_rng(seed).integers(len(names)))]
        return jitter_condition(CONDITIONS[pick], seed)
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
    """

    vehicle_id: str
    box_xyxy: tuple[int, int, int, int]
    full_box_xyxy: tuple[int, int, int, int]
    visibility: float
    visible_px: int
    distance_m: float

    def to_dict(self) -> dict[str, object]:
        return {
            "vehicle_id": self.vehicle_id,
            "box_xyxy": list(self.box_xyxy),
            "full_box_xyxy": list(self.full_box_xyxy),
            "visibility": round(self.visibility, 4),
            "visible_px": self.visible_px,
            "distance_m": round(self.distance_m, 3),
        }


@dataclass(frozen=True)
class RenderedFrame:
    """A frame and, beside it, the ground truth of every vehicle with at least one visible pixel."""

    image: np.ndarray
    objects: tuple[ObjectTruth, ...]


# --- colours -----------------------------------------------------------------------------------

_ASPHALT = np.array([86, 87, 92], float)
_ASPHALT_WET = np.array([58, 60, 64], float)
_PAVEMENT = np.array([150, 147, 140], float)
_KERB = np.array([188, 186, 180], float)
_GRASS = np.array([80, 108, 60], float)
_YELLOW = np.array([224, 184, 44], float)
_WHITE = np.array([236, 236, 232], float)
_LAMP_RGB = np.array([1.0, 0.82, 0.58])  # sodium-ish street lamps
_GLASS = np.array([36, 44, 54], float)
_TYRE = np.array([24, 24, 26], float)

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
            rel = xy - a
            t = rel @ d
            s = rel @ np.array([-d[1], d[0]])
            along = (t >= -0.02) & (t <= length + 0.02)
            inside = along & (np.abs(s) <= half)
            kerb = along & (s < -half) & (s >= -half - 0.25)
            pave = along & (s < -half - 0.25) & (s >= -half - 2.8)
            layer = np.where(pave & (layer < 1), 1, layer)
            layer = np.where(kerb & (layer < 2), 2, layer)
            layer = np.where(inside, 3, layer)
            # double yellow centre line: each direction paints its half
            yellow = along & (np.abs(s - (half - 0.10)) <= 0.055)
            white = along & (s >= -half + 0.06) & (s <= -half + 0.2)
            if last and has_stop:
                white |= (t >= length - 0.45) & (t <= length - 0.02) & (np.abs(s) <= half - 0.1)
            marking = np.where(yellow, 2, marking)
            marking = np.where(white, 1, marking)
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


# --- the vehicle model -------------------------------------------------------------------------

# Faces of a hexahedron whose corners are 0-3 the bottom (rear-right, front-right, front-left,
# rear-left) and 4-7 the top in the same order. Order: rear, front, right, left, top.
_FACES = np.array([[0, 3, 7, 4], [1, 5, 6, 2], [0, 4, 5, 1], [3, 2, 6, 7], [4, 5, 6, 7]])
_FACE_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, 1]], float)


def _solid(x_rear, x_front, y_half, z0, z1, top_rear=None, top_front=None, top_y=None):
    """Corners (8, 3) in units of (length, width, height) with the front bumper at x = 0."""
    tr = x_rear if top_rear is None else top_rear
    tf = x_front if top_front is None else top_front
    ty = y_half if top_y is None else top_y
    return np.array(
        [
            [x_rear, -y_half, z0],
            [x_front, -y_half, z0],
            [x_front, y_half, z0],
            [x_rear, y_half, z0],
            [tr, -ty, z1],
            [tf, -ty, z1],
            [tf, ty, z1],
            [tr, ty, z1],
        ]
    )


# wheels and underbody, body, cabin (a frustum: raked windscreen and rear window)
_SOLIDS = (
    _solid(-0.90, -0.08, 0.47, 0.0, 0.26),
    _solid(-1.0, 0.0, 0.5, 0.17, 0.55, top_rear=-0.99, top_front=-0.02),
    _solid(-0.84, -0.33, 0.47, 0.55, 1.0, top_rear=-0.76, top_front=-0.50, top_y=0.40),
)
# material per solid and face: 0 tyre, 1 body, 2 glass
_MATERIALS = np.array([[0, 0, 0, 0, 0], [1, 1, 1, 1, 1], [2, 2, 2, 2, 1]])
# lamps: quads on the front (head) and rear (tail) faces: (x, y0, y1, z0, z1)
_LAMPS = (
    (0.004, -0.44, -0.26, 0.36, 0.47),
    (0.004, 0.26, 0.44, 0.36, 0.47),
    (-1.004, -0.46, -0.30, 0.40, 0.50),
    (-1.004, 0.30, 0.46, 0.40, 0.50),
)


def _solid_normals_local() -> np.ndarray:
    """Outward normals (3 solids, 5 faces, 3) from the corner geometry (units of L, W, H)."""
    out = np.zeros((len(_SOLIDS), len(_FACES), 3))
    for i, corners in enumerate(_SOLIDS):
        centre = corners.mean(axis=0)
        for j, face in enumerate(_FACES):
            p = corners[face] * np.array([4.6, 1.9, 1.5])  # typical car, for the slopes
            n = np.cross(p[1] - p[0], p[3] - p[0])
            n /= np.linalg.norm(n)
            if np.dot(n, p.mean(0) - centre * np.array([4.6, 1.9, 1.5])) < 0:
                n = -n
            out[i, j] = n
    return out


_NORMALS_LOCAL = _solid_normals_local()
_N_CORNERS = 8 * len(_SOLIDS)
_LAMP_CORNERS = np.array(
    [[[x, y0, z0], [x, y1, z0], [x, y1, z1], [x, y0, z1]] for x, y0, y1, z0, z1 in _LAMPS]
).reshape(-1, 3)
_LOCAL_POINTS = np.concatenate([np.concatenate(_SOLIDS), _LAMP_CORNERS])


def _vehicle_points_world(poses: Sequence[VehiclePose]) -> tuple[np.ndarray, np.ndarray]:
    """World corners (N, P, 3) of every vehicle and its forward/left unit vectors (N, 2, 2)."""
    arr = np.array(
        [(p.x_m, p.y_m, p.heading_deg, p.length_m, p.width_m, p.height_m) for p in poses]
    )
    hd = np.radians(arr[:, 2])
    fwd = np.stack([np.sin(hd), np.cos(hd)], 1)
    left = np.stack([-np.cos(hd), np.sin(hd)], 1)
    lx = _LOCAL_POINTS[None, :, 0] * arr[:, 3:4]
    ly = _LOCAL_POINTS[None, :, 1] * arr[:, 4:5]
    z = _LOCAL_POINTS[None, :, 2] * arr[:, 5:6]
    x = arr[:, 0:1] + lx * fwd[:, 0:1] + ly * left[:, 0:1]
    y = arr[:, 1:2] + lx * fwd[:, 1:2] + ly * left[:, 1:2]
    return np.stack([x, y, z], -1), np.stack([fwd, left], 1)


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
        self.condition = get_condition(condition) if isinstance(condition, str) else condition
        self.seed = int(seed)
        self.near_m = near_m
        self.background = render_background(camera, scene, self.condition, seed=self.seed)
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

    def _face_colours(
        self,
        poses: Sequence[VehiclePose],
        frames: np.ndarray,
        dist_m: np.ndarray,
        centres_xy: np.ndarray,
    ) -> np.ndarray:
        """Shaded BGR colour per vehicle, solid and face: (N, 3, 5, 3) float."""
        c = self.condition
        fwd, left = frames[:, 0], frames[:, 1]
        nl = _NORMALS_LOCAL  # (S, F, 3)
        nx = nl[None, ..., 0] * fwd[:, None, None, 0] + nl[None, ..., 1] * left[:, None, None, 0]
        ny = nl[None, ..., 0] * fwd[:, None, None, 1] + nl[None, ..., 1] * left[:, None, None, 1]
        nz = np.broadcast_to(nl[None, ..., 2], nx.shape)
        sun = np.maximum(0.0, nx * self._sun[0] + ny * self._sun[1] + nz * self._sun[2])
        lamp = _lamp_light(centres_xy, self.scene, c.lamps)[:, None, None]
        light = c.ambient * (0.62 + 0.38 * nz) + c.sun * sun + lamp * (0.55 + 0.45 * nz)
        body = np.array([p.color_rgb for p in poses], float)[:, None, None, :]
        albedo = np.where(
            (_MATERIALS == 1)[None, ..., None],
            body,
            np.where((_MATERIALS == 2)[None, ..., None], _GLASS, _TYRE),
        )
        rgb = albedo * light[..., None]
        # glass mirrors the sky: a sky-coloured sheen, stronger on the raked screens
        glass = (_MATERIALS == 2)[None, ..., None]
        sheen = (0.10 + 0.25 * nz[..., None]) * self._sky_glint * (c.ambient + c.sun)
        rgb = np.where(glass, rgb + sheen, rgb)
        fog = np.exp(-dist_m / c.visibility_m)[:, None, None, None]
        rgb = rgb * fog + self._haze * (1 - fog)
        return np.clip(rgb, 0, 255)[..., ::-1]

    # -- one frame ---------------------------------------------------------------------------

    def render(self, poses: Sequence[VehiclePose]) -> RenderedFrame:
        """Draw ``poses`` over the background; return the frame and its ground truth."""
        img = self.background.copy()
        cam = self.camera
        h, w = self._shape
        c = self.condition
        objects: list[ObjectTruth] = []
        visible_idx: list[int] = []
        if poses:
            pts, frames = _vehicle_points_world(poses)
            uv, depth = project_points(cam, pts)
            centre = pts[:, :_N_CORNERS].mean(axis=1)
            rel = centre - cam.pose.centre_m
            dist = np.linalg.norm(rel, axis=1)
            umin, vmin = uv[..., 0].min(1), uv[..., 1].min(1)
            umax, vmax = uv[..., 0].max(1), uv[..., 1].max(1)
            keep = (
                (depth.min(1) > self.near_m) & (umax >= 0) & (umin < w) & (vmax >= 0) & (vmin < h)
            )
            visible_idx = [int(i) for i in np.argsort(-dist) if keep[i]]
        if not visible_idx:
            return RenderedFrame(self._finish(img, None), ())

        sel = np.array(visible_idx)
        sel_poses = [poses[i] for i in sel]
        pts_s, uv_s, frames_s, dist_s = pts[sel], uv[sel], frames[sel], dist[sel]
        colours = self._face_colours(sel_poses, frames_s, dist_s, centre[sel, :2]).tolist()
        # face visibility: outward normal towards the camera (exact for convex solids)
        corners = pts_s[:, :_N_CORNERS].reshape(len(sel), len(_SOLIDS), 8, 3)
        face_pts = corners[:, :, _FACES]  # (N, S, F, 4, 3)
        face_centre = face_pts.mean(axis=3)
        a = face_pts[:, :, :, 1] - face_pts[:, :, :, 0]
        b = face_pts[:, :, :, 3] - face_pts[:, :, :, 0]
        normal = np.cross(a, b)
        to_cam = cam.pose.centre_m - face_centre
        solid_centre = corners.mean(axis=2, keepdims=True)
        outward = np.sign(np.einsum("nsfk,nsfk->nsf", normal, face_centre - solid_centre))
        facing = np.einsum("nsfk,nsfk->nsf", normal, to_cam) * outward > 0
        px = np.clip(np.round(uv_s * 4.0), -(1 << 24), 1 << 24).astype(np.int32)  # shift=2
        face_px = np.ascontiguousarray(
            px[:, :_N_CORNERS].reshape(len(sel), len(_SOLIDS), 8, 2)[:, :, _FACES]
        )
        lamp_px = np.ascontiguousarray(px[:, _N_CORNERS:].reshape(len(sel), len(_LAMPS), 4, 2))
        facing_l = facing.tolist()
        front_visible = facing[:, 1, 1].tolist()
        rear_visible = facing[:, 1, 0].tolist()

        if c.headlights:
            self._draw_beams(img, frames_s, sel_poses, dist_s)
        if c.shadows and c.sun > 0:
            self._draw_shadows(img, sel_poses, frames_s)

        ids = self._ids
        ids.fill(0)
        if len(sel) > 254:
            ids = np.zeros(self._shape, np.uint16)
        # per-vehicle region of interest in whole pixels (px is in quarter pixels)
        lo = np.floor(px.min(axis=1) / 4.0).astype(int) - 1
        hi = np.floor(px.max(axis=1) / 4.0).astype(int) + 2
        rx1 = np.clip(lo[:, 0], 0, w).tolist()
        ry1 = np.clip(lo[:, 1], 0, h).tolist()
        rx2 = np.clip(hi[:, 0], 0, w).tolist()
        ry2 = np.clip(hi[:, 1], 0, h).tolist()
        head = (235, 250, 255) if c.headlights else (205, 210, 214)
        tail = (40, 40, 255) if c.headlights else (30, 28, 150)
        glow: list[tuple[int, int, float, bool]] = []
        full: list[tuple[int, tuple[int, int, int, int]]] = []
        n_solids, n_faces = len(_SOLIDS), len(_FACES)
        for n in range(len(sel)):
            fid = n + 1
            for s in range(n_solids):
                fs = facing_l[n][s]
                cs = colours[n][s]
                for f in range(n_faces):
                    if fs[f]:
                        poly = face_px[n, s, f]
                        cv2.fillConvexPoly(img, poly, cs[f], cv2.LINE_8, 2)
                        cv2.fillConvexPoly(ids, poly, fid, cv2.LINE_8, 2)
            for lamp, visible, colour, is_head in (
                (0, front_visible[n], head, True),
                (1, front_visible[n], head, True),
                (2, rear_visible[n], tail, False),
                (3, rear_visible[n], tail, False),
            ):
                if visible:
                    cv2.fillConvexPoly(img, lamp_px[n, lamp], colour, cv2.LINE_8, 2)
                    if c.headlights:
                        glow.append((*_centre_px(lamp_px[n, lamp]), float(dist_s[n]), is_head))
            # right after drawing, the vehicle's id covers its whole (un-occluded) silhouette
            full.append(_id_pixels(ids, fid, rx1[n], ry1[n], rx2[n], ry2[n]))

        for n in range(len(sel)):
            area, full_box = full[n]
            if area == 0:
                continue
            count, box = _id_pixels(ids, n + 1, rx1[n], ry1[n], rx2[n], ry2[n])
            if count == 0:
                continue
            objects.append(
                ObjectTruth(
                    vehicle_id=sel_poses[n].vehicle_id,
                    box_xyxy=box,
                    full_box_xyxy=full_box,
                    visibility=min(1.0, count / area),
                    visible_px=count,
                    distance_m=float(dist_s[n]),
                )
            )
        objects.reverse()  # nearest first
        return RenderedFrame(self._finish(img, glow), tuple(objects))

    def _ground_quads(self, quads_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project road-plane polygons (N, K, 2) to quarter pixels; mask of those in front."""
        pts = np.concatenate([quads_xy, np.zeros((*quads_xy.shape[:-1], 1))], axis=-1)
        uv, depth = project_points(self.camera, pts)
        ok = depth.min(axis=1) > self.near_m
        return np.clip(np.round(uv * 4.0), -(1 << 24), 1 << 24).astype(np.int32), ok

    def _draw_shadows(self, img: np.ndarray, poses: Sequence[VehiclePose], frames) -> None:
        el = math.radians(max(self.condition.sun_elevation_deg, 5.0))
        off = -self._sun[:2] / max(np.hypot(*self._sun[:2]), 1e-9) / math.tan(el)
        colour = tuple(float(x) for x in (_ASPHALT * 0.45 * (self.condition.ambient + 0.2))[::-1])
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
        if self._rain:
            cv2.add(img, self._rain[int(self._rng.integers(len(self._rain)))], dst=img)
        if self._noise:
            pos, neg = self._noise[int(self._rng.integers(len(self._noise)))]
            oy, ox = (int(v) for v in self._rng.integers(0, self._pad, 2))
            cv2.add(img, pos[oy : oy + h, ox : ox + w], dst=img)
            oy, ox = (int(v) for v in self._rng.integers(0, self._pad, 2))
            cv2.subtract(img, neg[oy : oy + h, ox : ox + w], dst=img)
        return img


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
