"""A camera calibration on disk, and its check image.

- :func:`read_points_file`: the user's marks — a TOML file (``[[points]]`` with ``px = [u, v]``
  and ``m = [x, y]``; optional ``[camera] name`` and ``[[lanes]]``) or a CSV
  (``u_px,v_px,x_m,y_m``, points only);
- :func:`calibration_toml` / :func:`load_calibration`: the calibrated camera as TOML
  (``camera.toml``): the fitted camera, every point with its error, each lane in road metres,
  and, for display and other tools, the fitted homography, each lane's stop line, polygon and
  sectors in pixels (written, never read back: they follow from the camera and the lanes);
- :func:`draw_calibration`: the frame with a metre grid on the road, the lanes, stop lines and
  sectors, and each point as marked (circle) and as the camera reprojects it (cross); the dashboard
  draws the same layer over the live picture (:func:`calibration_overlay`).

Example of a points file::

    [camera]
    name = "north"

    [[points]]          # at least 4 road points, not on one line
    px = [412, 655]     # where it is in the frame, pixels
    m = [0.0, 0.0]      # where it is on the road, metres (x, y anticlockwise seen from above)

    [[lanes]]           # optional: the lanes the camera counts
    name = "north_0"
    centre_px = [[600, 250], [560, 700]]   # or centre_m; driving order, last point on the stop line
    width_m = 3.5
"""

from __future__ import annotations

import csv
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from signalsight.vision.calibration.from_points import (
    DEFAULT_MAX_ERROR_PX,
    CalibratedLane,
    CameraCalibration,
    calibrate_camera,
)
from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    LaneGeometry,
    fit_homography,
    project_points,
)
from signalsight.vision.count import lane_strip_px

__all__ = [
    "calibrate_from_files",
    "calibration_overlay",
    "calibration_toml",
    "draw_calibration",
    "load_calibration",
    "read_points_file",
]

MIN_GRID_GAP_PX = 5.0  # grid lines closer than this in the image are left out (far away)
_CAMERA_KEYS = ("hfov_deg", "x_m", "y_m", "height_m", "yaw_deg", "pitch_deg", "roll_deg")


def read_points_file(path: Path) -> dict[str, Any]:
    """The marks in a points file: ``{"name", "image_px", "road_m", "lanes"}``.

    Raises:
        ValueError: a missing or unreadable file, or points not of the form described above.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"points file {path}: no such file")
    if path.suffix.lower() == ".csv":
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
        need = ("u_px", "v_px", "x_m", "y_m")
        if not rows or any(k not in rows[0] for k in need):
            raise ValueError(f"points file {path}: expected a CSV with columns {', '.join(need)}")
        try:
            pts = [[float(r[k]) for k in need] for r in rows]
        except ValueError as exc:
            raise ValueError(f"points file {path}: {exc}") from None
        a = np.array(pts)
        return {"name": path.stem, "image_px": a[:, :2], "road_m": a[:, 2:], "lanes": []}
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"points file {path}: not TOML ({exc})") from None
    unknown = set(data) - {"camera", "points", "lanes"}
    if unknown:
        raise ValueError(f"points file {path}: unknown tables {sorted(unknown)}")
    points = data.get("points")
    if not isinstance(points, list) or not all(isinstance(p, dict) for p in points):
        raise ValueError(f"points file {path}: expected [[points]] tables with px and m")
    image_px, road_m = [], []
    for k, p in enumerate(points):
        px, m = p.get("px"), p.get("m")
        if not (_pair(px) and _pair(m)):
            raise ValueError(
                f"points file {path}: points[{k}]: expected px = [u, v] and m = [x, y] numbers, "
                f"got px={px!r} m={m!r}"
            )
        image_px.append([float(v) for v in px])
        road_m.append([float(v) for v in m])
    lanes = data.get("lanes", [])
    if not isinstance(lanes, list) or not all(isinstance(x, dict) for x in lanes):
        raise ValueError(f"points file {path}: expected [[lanes]] tables, got {lanes!r}")
    name = data.get("camera", {}).get("name", path.stem)
    return {
        "name": str(name),
        "image_px": np.array(image_px).reshape(-1, 2),
        "road_m": np.array(road_m).reshape(-1, 2),
        "lanes": lanes,
    }


def _pair(v: Any) -> bool:
    return (
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    )


def _fmt(v: float) -> str:
    return f"{v:.6g}" if abs(v) < 1e6 else f"{v:.6e}"


def _pts(points: Any, digits: int = 3) -> str:
    return "[" + ", ".join(f"[{x:.{digits}f}, {y:.{digits}f}]" for x, y in points) + "]"


def calibration_toml(cal: CameraCalibration, *, header: Sequence[str] = ()) -> str:
    """``cal`` as the TOML :func:`load_calibration` reads (see the module docstring)."""
    cam = cal.camera
    pose = cam.pose
    worst = int(np.argmax(cal.errors_px)) if len(cal.errors_px) else 0
    lines = [f"# {h}" for h in header]
    lines += [
        f"# reprojection error: rms {cal.rms_error_px:.2f} px, worst {cal.errors_px.max():.2f} px "
        f"(point {worst + 1}), limit {cal.max_error_px:g} px",
        "# (a pinhole camera: square pixels, principal point at the image centre, no distortion)",
        "",
        "[camera]",
        f'name = "{cam.name}"',
        f'image = "{cal.image}"',
        f"width_px = {cam.intrinsics.width_px}",
        f"height_px = {cam.intrinsics.height_px}",
    ]
    values = {
        "hfov_deg": cam.intrinsics.hfov_deg,
        "x_m": pose.x_m,
        "y_m": pose.y_m,
        "height_m": pose.height_m,
        "yaw_deg": pose.yaw_deg,
        "pitch_deg": pose.pitch_deg,
        "roll_deg": pose.roll_deg,
    }
    lines += [f"{k} = {float(values[k])!r}" for k in _CAMERA_KEYS]  # exact: read back
    lines += [f"rms_error_px = {cal.rms_error_px:.3f}", f"max_error_px = {cal.max_error_px:g}"]
    h = fit_homography(cal.image_px, cal.road_m)
    lines.append(
        "road_to_px = [" + ", ".join("[" + ", ".join(_fmt(v) for v in r) + "]" for r in h) + "]"
    )
    for p, m, e in zip(cal.image_px, cal.road_m, cal.errors_px, strict=True):
        lines += [
            "",
            "[[points]]",
            f"px = [{p[0]:.2f}, {p[1]:.2f}]",
            f"m = [{m[0]:.3f}, {m[1]:.3f}]",
        ]
        lines.append(f"error_px = {e:.2f}")
    for lane in cal.lanes:
        g = lane.geometry
        lines += ["", "[[lanes]]", f'name = "{lane.name}"']
        if g.lane_id:
            lines.append(f'lane = "{g.lane_id}"')
        lines += [
            "centre_m = [" + ", ".join(f"[{x!r}, {y!r}]" for x, y in g.shape_xy_m) + "]",
            f"width_m = {g.width_m:g}",
            f"upstream_m = {lane.upstream_m:.3f}",
            f"downstream_m = {lane.downstream_m:g}",
            f'direction = "{lane.direction}"',
            "# derived (not read back): stop line, polygon and sectors in pixels",
            f"stop_line_px = {_pts(_stop_line_px(cam, g), 1)}",
            f"polygon_px = {_pts(_polygon_px(cam, g), 1)}",
        ]
        s = cal.sectors(lane)
        lines += [f"sector1_px = {_pts(s.sector1_px, 1)}", f"sector2_px = {_pts(s.sector2_px, 1)}"]
    return "\n".join(lines) + "\n"


def load_calibration(path: Path) -> CameraCalibration:
    """A ``camera.toml`` written by :func:`calibration_toml` (``signalsight camera calibrate``).

    Raises:
        ValueError: a missing file, or one that is not such a calibration (naming the key).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"camera calibration {path}: no such file")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"camera calibration {path}: not TOML ({exc})") from None
    cam = data.get("camera")
    if not isinstance(cam, dict):
        raise ValueError(f"camera calibration {path}: no [camera] table")
    try:
        intr = CameraIntrinsics(int(cam["width_px"]), int(cam["height_px"]), float(cam["hfov_deg"]))
        pose = CameraPose(*(float(cam[k]) for k in _CAMERA_KEYS[1:]))
        camera = Camera(str(cam.get("name", path.stem)), intr, pose)
        points = data.get("points", [])
        image_px = np.array([p["px"] for p in points], float).reshape(-1, 2)
        road_m = np.array([p["m"] for p in points], float).reshape(-1, 2)
        uv, _ = project_points(camera, np.column_stack([road_m, np.zeros(len(road_m))]))
        lanes = []
        for lane in data.get("lanes", []):
            g = LaneGeometry(
                str(lane["name"]),
                tuple(tuple(p) for p in lane["centre_m"]),
                float(lane.get("width_m", 3.5)),
                str(lane.get("lane", "")),
            )
            lanes.append(
                CalibratedLane(
                    g,
                    float(lane.get("upstream_m", min(30.0, g.length_m * (1 - 1e-6)))),
                    float(lane.get("downstream_m", 8.0)),
                    str(lane.get("direction", "forward")),
                )
            )
    except KeyError as exc:
        raise ValueError(f"camera calibration {path}: missing key {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f"camera calibration {path}: {exc}") from None
    return CameraCalibration(
        camera,
        image_px,
        road_m,
        np.hypot(*(uv - image_px).T) if len(image_px) else np.zeros(0),
        tuple(lanes),
        float(cam.get("max_error_px", DEFAULT_MAX_ERROR_PX)),
        str(cam.get("image", "")),
    )


def calibrate_from_files(
    frame: Path,
    points: Path,
    *,
    max_error_px: float = DEFAULT_MAX_ERROR_PX,
    name: str | None = None,
) -> tuple[CameraCalibration, np.ndarray]:
    """Read a frame and a points file and calibrate (``signalsight camera calibrate``)."""
    image = cv2.imread(str(frame), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"frame {frame}: not an image OpenCV can read (expected a PNG or JPEG)")
    marks = read_points_file(points)
    h, w = image.shape[:2]
    cal = calibrate_camera(
        marks["image_px"],
        marks["road_m"],
        w,
        h,
        name=name or marks["name"],
        lanes=marks["lanes"],
        max_error_px=max_error_px,
        image=Path(frame).name,
    )
    return cal, image


def _stop_line_px(camera: Camera, g: LaneGeometry) -> np.ndarray:
    p, u = g.stop_point_m, g.end_direction
    n = np.array([-u[1], u[0]]) * g.width_m / 2
    uv, _ = project_points(camera, np.array([[*(p + n), 0.0], [*(p - n), 0.0]]))
    return uv


def _polygon_px(camera: Camera, g: LaneGeometry) -> list[tuple[float, float]]:
    return lane_strip_px(camera, g, -g.length_m * (1 - 1e-6), 0.0, n=9, centre_height_m=0.0)


def _grid_segments(cal: CameraCalibration, step_m: float) -> list[tuple[np.ndarray, bool]]:
    """Metre-grid lines on the road near the points and lanes, as image polylines (with whether
    each is a major line, every 5 steps), cut where the road leaves the picture and, far away,
    where neighbouring lines would come closer than ``MIN_GRID_GAP_PX``."""
    pts = [cal.road_m]
    pts += [np.array(lane.geometry.shape_xy_m) for lane in cal.lanes]
    allp = np.concatenate(pts)
    lo = np.floor((allp.min(axis=0) - 5.0) / step_m) * step_m
    hi = np.ceil((allp.max(axis=0) + 5.0) / step_m) * step_m
    k = cal.camera.intrinsics

    def image(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return project_points(cal.camera, np.column_stack([xy, np.zeros(len(xy))]))

    out: list[tuple[np.ndarray, bool]] = []
    for axis in (0, 1):
        for value in np.arange(lo[axis], hi[axis] + step_m / 2, step_m):
            major = math.isclose(value / (5 * step_m), round(value / (5 * step_m)), abs_tol=1e-6)
            ts = np.linspace(lo[1 - axis], hi[1 - axis], 200)
            xy = np.zeros((len(ts), 2))
            xy[:, axis], xy[:, 1 - axis] = value, ts
            uv, depth = image(xy)
            beside = xy.copy()
            beside[:, axis] += step_m * (5 if major else 1)
            gap = np.hypot(*(image(beside)[0] - uv).T)
            ok = (
                (depth > 0.5)
                & (np.abs(uv[:, 0]) < 4 * k.width_px)
                & (np.abs(uv[:, 1]) < 4 * k.height_px)
                & (gap >= MIN_GRID_GAP_PX)
            )
            run: list[np.ndarray] = []
            for good, p in zip(ok, uv, strict=True):
                if good:
                    run.append(p)
                    continue
                if len(run) > 1:
                    out.append((np.array(run), major))
                run = []
            if len(run) > 1:
                out.append((np.array(run), major))
    return out


def calibration_overlay(
    cal: CameraCalibration, *, grid_m: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The calibration drawn once as a layer (BGR image, alpha mask), for the dashboard to blend
    over every live picture at no per-frame drawing cost."""
    k = cal.camera.intrinsics
    layer = np.zeros((k.height_px, k.width_px, 3), np.uint8)
    _draw(layer, cal, grid_m=grid_m, points=False)
    alpha = (layer.max(axis=2) > 0).astype(np.float32) * 0.7
    return layer, alpha


def draw_calibration(
    image: np.ndarray, cal: CameraCalibration, *, grid_m: float = 1.0
) -> np.ndarray:
    """A copy of ``image`` with the metre grid, lanes, stop lines, sectors and points drawn."""
    out = image.copy()
    layer, alpha = calibration_overlay(cal, grid_m=grid_m)
    out = (out * (1 - alpha[..., None]) + layer * alpha[..., None]).astype(np.uint8)
    _draw(out, cal, grid_m=grid_m, points=True, grid=False)
    lines = (
        f"{cal.name}: {len(cal.road_m)} points, reprojection rms {cal.rms_error_px:.2f} px, "
        f"worst {cal.errors_px.max():.2f} px",
        f"grid {grid_m:g} m (bold every {5 * grid_m:g} m); camera {cal.camera.pose.height_m:.1f} m "
        f"up, field of view {cal.camera.intrinsics.hfov_deg:.0f} deg",
    )
    scale = max(0.4, image.shape[1] / 1800)
    for k, text in enumerate(lines):
        y = int((k + 1) * 20 * scale / 0.4 * 0.8 + 4)
        for colour, thick in (((0, 0, 0), 3), ((255, 255, 255), 1)):
            cv2.putText(out, text, (8, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, thick)
    return out


def _draw(
    out: np.ndarray, cal: CameraCalibration, *, grid_m: float, points: bool, grid: bool = True
) -> None:
    thick = max(1, round(out.shape[1] / 900))
    if grid:
        for line, major in _grid_segments(cal, grid_m):
            colour = (0, 220, 255) if major else (0, 150, 190)
            cv2.polylines(
                out,
                [np.round(line).astype(np.int32)],
                False,
                colour,
                thick + int(major),
                cv2.LINE_AA,
            )
        for lane in cal.lanes:
            poly = np.round(np.array(_polygon_px(cal.camera, lane.geometry))).astype(np.int32)
            cv2.polylines(out, [poly], True, (255, 160, 0), thick + 1, cv2.LINE_AA)
            stop = np.round(_stop_line_px(cal.camera, lane.geometry)).astype(np.int32)
            cv2.line(out, tuple(stop[0]), tuple(stop[1]), (0, 0, 255), thick + 2, cv2.LINE_AA)
            s = cal.sectors(lane)
            for poly2, t in ((s.sector1_px, thick), (s.sector2_px, thick + 1)):
                p2 = np.round(np.array(poly2)).astype(np.int32)
                cv2.polylines(out, [p2], True, (60, 255, 60), t, cv2.LINE_AA)
            p = np.round(np.array(lane_strip_px(cal.camera, lane.geometry, -1.0, 0.0, n=2)))
            c = p.mean(axis=0).astype(int)
            cv2.putText(
                out,
                lane.name,
                (int(c[0]) + 6, int(c[1]) - 6),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.5,
                (60, 255, 60),
                1,
                cv2.LINE_AA,
            )
    if points:
        uv, _ = project_points(cal.camera, np.column_stack([cal.road_m, np.zeros(len(cal.road_m))]))
        r = max(4, 3 * thick)
        for k, (p, q) in enumerate(zip(cal.image_px, uv, strict=True)):
            pi, qi = tuple(round(float(v)) for v in p), tuple(round(float(v)) for v in q)
            cv2.circle(out, pi, r, (255, 0, 255), thick, cv2.LINE_AA)
            cv2.drawMarker(out, qi, (0, 255, 255), cv2.MARKER_CROSS, 2 * r, thick)
            label = f"{k + 1}"
            cv2.putText(
                out,
                label,
                (pi[0] + r + 2, pi[1] - r),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (0, 0, 0),
                3,
                cv2.LINE_AA,
            )
            cv2.putText(
                out,
                label,
                (pi[0] + r + 2, pi[1] - r),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (255, 0, 255),
                1,
                cv2.LINE_AA,
            )
