"""The static background of one camera: sky, skyline, road, markings, verges, ray-cast once.

:func:`render_background` casts a ray per subpixel (2x2 supersampled by default) into the
:class:`~signalsight.vision.render.scene.RoadScene` under a
:class:`~signalsight.vision.render.conditions.Condition`: sky gradient, a skyline of buildings and
trees
at :data:`SKYLINE_DISTANCE_M`, road surface with lane markings and stop lines, kerbs, pavements,
grass verges, haze by distance and the pools of the street lamps (:func:`lamp_light`, also used to
light the vehicles). The renderer copies the result for every frame. Also here: the road's
albedo (:data:`ASPHALT_RGB`, the colour of the vehicles' shadows).
"""

from __future__ import annotations

import math

import numpy as np

from signalsight.vision.camera import Camera, LaneGeometry
from signalsight.vision.render.conditions import Condition
from signalsight.vision.render.scene import RoadScene

__all__ = ["ASPHALT_RGB", "SKYLINE_DISTANCE_M", "lamp_light", "render_background"]

ASPHALT_RGB = np.array([86, 87, 92], float)
_ASPHALT_WET = np.array([58, 60, 64], float)
_PAVEMENT = np.array([150, 147, 140], float)
_KERB = np.array([188, 186, 180], float)
_GRASS = np.array([80, 108, 60], float)
_YELLOW = np.array([224, 184, 44], float)
_WHITE = np.array([236, 236, 232], float)
_LAMP_RGB = np.array([1.0, 0.82, 0.58])  # sodium-ish street lamps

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
    road_albedo = _ASPHALT_WET if condition.rain else ASPHALT_RGB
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


def lamp_light(xy: np.ndarray, scene: RoadScene, strength: float) -> np.ndarray:
    """The street lamps' light (0-0.9 x ``strength``) on road-plane points ``xy`` (N, 2)."""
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
    light = condition.ambient + condition.sun * sun_up + lamp_light(gxy, scene, condition.lamps)
    lit = albedo * light[:, None]
    if condition.lamps > 0:
        lit = lit * (1 - 0.35 * np.minimum(lamp_light(gxy, scene, condition.lamps), 1))[:, None] + (
            albedo * lamp_light(gxy, scene, condition.lamps)[:, None] * 0.35 * _LAMP_RGB
        )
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
