"""Pinhole traffic cameras on lampposts: intrinsics, pose, projection, ground homography, placement.

World frame: SUMO's, metres — ``x`` east, ``y`` north, ``z`` up; headings and yaws are compass
angles (0 = north, clockwise, as SUMO's ``getAngle``). Camera frame: OpenCV's — ``x`` right,
``y`` down, ``z`` forward (the optical axis). A world point ``P`` maps to the camera frame as
``p = R (P - C)`` and to pixels as ``u = fx p_x / p_z + cx``, ``v = fy p_y / p_z + cy``
(Hartley & Zisserman 2004, eq. 6.8). On the road plane ``z = 0`` this is the homography
``H = K [r1 r2 t]`` with ``t = -R C`` (ibid., Sec. 8.1), which turns pixels back into metres on
the road — the basis of speeds and queue lengths downstream.

The paper (Sec. III-C) puts four cameras on lampposts near the junction, each watching the approach
on the opposite side; :func:`place_cameras` does this from lane geometry alone (no SUMO here), so
it works for the paper's rings and for any net.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = [
    "Camera",
    "CameraIntrinsics",
    "CameraPose",
    "LaneGeometry",
    "PlacementConfig",
    "check_view",
    "ground_to_image_homography",
    "ground_to_pixels",
    "lane_point_from_end",
    "pixels_to_ground",
    "place_camera",
    "place_cameras",
    "polyline_length_m",
    "project_points",
    "rotation_world_to_camera",
]


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics with square pixels and the principal point at the image centre.

    Attributes:
        width_px: image width in pixels (> 0).
        height_px: image height in pixels (> 0).
        hfov_deg: horizontal field of view in degrees, in (0, 180).

    >>> k = CameraIntrinsics(640, 360, 90.0)
    >>> round(k.fx_px, 6), k.cx_px, k.cy_px
    (320.0, 320.0, 180.0)
    """

    width_px: int = 640
    height_px: int = 360
    hfov_deg: float = 60.0

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        _finite("hfov_deg", self.hfov_deg)
        if not 0.0 < self.hfov_deg < 180.0:
            raise ValueError(f"hfov_deg must be in (0, 180) degrees, got {self.hfov_deg}")

    @property
    def fx_px(self) -> float:
        """Focal length in pixels: ``fx = (W / 2) / tan(hfov / 2)``."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def fy_px(self) -> float:
        return self.fx_px

    @property
    def cx_px(self) -> float:
        return self.width_px / 2.0

    @property
    def cy_px(self) -> float:
        return self.height_px / 2.0

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees: ``2 atan((H / 2) / fy)``."""
        return math.degrees(2.0 * math.atan((self.height_px / 2.0) / self.fy_px))

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 calibration matrix ``K``."""
        return np.array(
            [[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]]
        )


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is and where it looks.

    Attributes:
        x_m: east position of the optical centre in metres.
        y_m: north position in metres.
        height_m: height above the road in metres (> 0; a lamppost is 6-10 m).
        yaw_deg: compass direction of the optical axis (0 = north, clockwise).
        pitch_deg: downward tilt of the optical axis below the horizon, in (-90, 90).
    """

    x_m: float
    y_m: float
    height_m: float = 8.0
    yaw_deg: float = 0.0
    pitch_deg: float = 20.0

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "height_m", "yaw_deg", "pitch_deg"):
            _finite(name, getattr(self, name))
        if self.height_m <= 0:
            raise ValueError(f"height_m must be > 0 m above the road, got {self.height_m}")
        if not -90.0 < self.pitch_deg < 90.0:
            raise ValueError(f"pitch_deg must be in (-90, 90) degrees, got {self.pitch_deg}")

    @property
    def centre_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.height_m])


def rotation_world_to_camera(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """Rotation ``R`` (rows: camera right, down, forward in world axes) of a camera with no roll.

    Forward ``f = (sin ψ cos θ, cos ψ cos θ, -sin θ)`` for compass yaw ψ and downward pitch θ;
    right ``r = (cos ψ, -sin ψ, 0)``; down ``d = f x r``.

    >>> (np.round(rotation_world_to_camera(0.0, 0.0), 6) + 0.0).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    """
    psi, theta = math.radians(yaw_deg), math.radians(pitch_deg)
    f = np.array(
        [math.sin(psi) * math.cos(theta), math.cos(psi) * math.cos(theta), -math.sin(theta)]
    )
    r = np.array([math.cos(psi), -math.sin(psi), 0.0])
    d = np.cross(f, r)
    return np.stack([r, d, f])


@dataclass(frozen=True)
class Camera:
    """A named pinhole camera: intrinsics and pose, with its projection matrices cached.

    Attributes:
        name: the approach it watches (``north`` …) or any label.
        intrinsics: resolution and field of view.
        pose: position, height, yaw and pitch.
    """

    name: str
    intrinsics: CameraIntrinsics
    pose: CameraPose

    @cached_property
    def rotation(self) -> np.ndarray:
        return rotation_world_to_camera(self.pose.yaw_deg, self.pose.pitch_deg)

    @cached_property
    def translation(self) -> np.ndarray:
        return -self.rotation @ self.pose.centre_m

    @cached_property
    def homography(self) -> np.ndarray:
        """Road plane (x, y metres, z = 0) → pixels."""
        return ground_to_image_homography(self)

    @cached_property
    def inverse_homography(self) -> np.ndarray:
        """Pixels → road plane (x, y metres)."""
        return np.linalg.inv(self.homography)


def project_points(camera: Camera, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels.

    Args:
        camera: the camera.
        points_m: array ``(..., 3)`` of world points in metres.

    Returns:
        ``(uv_px, depth_m)``: pixels ``(..., 2)`` and the depth along the optical axis ``(...)``
        in metres; points with ``depth_m <= 0`` are behind the camera and their pixels are
        meaningless.

    >>> cam = Camera("c", CameraIntrinsics(640, 360, 90.0), CameraPose(0, 0, 10.0, 0.0, 0.0))
    >>> uv, d = project_points(cam, np.array([[0.0, 20.0, 10.0]]))
    >>> uv.round(3).tolist(), d.round(3).tolist()
    ([[320.0, 180.0]], [20.0])
    """
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.shape[-1] != 3:
        raise ValueError(f"points_m must have shape (..., 3), got {pts.shape}")
    cam = pts @ camera.rotation.T + camera.translation
    depth = cam[..., 2]
    safe = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
    k = camera.intrinsics
    u = k.fx_px * cam[..., 0] / safe + k.cx_px
    v = k.fy_px * cam[..., 1] / safe + k.cy_px
    return np.stack([u, v], axis=-1), depth


def ground_to_image_homography(camera: Camera) -> np.ndarray:
    """The 3x3 homography from road-plane metres ``(x, y, 1)`` to pixels: ``H = K [r1 r2 t]``.

    >>> cam = Camera("c", CameraIntrinsics(640, 360, 90.0), CameraPose(0, 0, 10.0, 0.0, 45.0))
    >>> ground_to_pixels(cam, np.array([[0.0, 10.0]])).round(6).tolist()
    [[320.0, 180.0]]
    """
    rot = camera.rotation
    rt = np.column_stack([rot[:, 0], rot[:, 1], camera.translation])
    h = camera.intrinsics.matrix @ rt
    return h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h


def _apply_homography(h: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(pts, dtype=np.float64)
    if p.shape[-1] != 2:
        raise ValueError(f"points must have shape (..., 2), got {p.shape}")
    w = p[..., 0] * h[2, 0] + p[..., 1] * h[2, 1] + h[2, 2]
    safe = np.where(np.abs(w) < 1e-12, 1e-12, w)
    x = (p[..., 0] * h[0, 0] + p[..., 1] * h[0, 1] + h[0, 2]) / safe
    y = (p[..., 0] * h[1, 0] + p[..., 1] * h[1, 1] + h[1, 2]) / safe
    return np.stack([x, y], axis=-1), w


def ground_to_pixels(camera: Camera, xy_m: np.ndarray) -> np.ndarray:
    """Road-plane points ``(..., 2)`` in metres → pixels ``(..., 2)`` (NaN behind the camera)."""
    uv, _ = _apply_homography(camera.homography, xy_m)
    _, depth = project_points(camera, np.concatenate([xy_m, np.zeros_like(xy_m[..., :1])], -1))
    return np.where((depth > 0)[..., None], uv, np.nan)


def pixels_to_ground(camera: Camera, uv_px: np.ndarray) -> np.ndarray:
    """Pixels ``(..., 2)`` → road-plane points ``(..., 2)`` in metres.

    Pixels at or above the horizon do not see the road; they give NaN.

    >>> cam = Camera("c", CameraIntrinsics(640, 360, 90.0), CameraPose(0, 0, 10.0, 0.0, 45.0))
    >>> pixels_to_ground(cam, np.array([[320.0, 180.0], [320.0, -400.0]])).round(6).tolist()
    [[0.0, 10.0], [nan, nan]]
    """
    uv = np.asarray(uv_px, dtype=np.float64)
    xy, _ = _apply_homography(camera.inverse_homography, uv)
    k = camera.intrinsics
    # a pixel sees the road iff its viewing ray points downwards (negative world z)
    rays = np.stack(
        [
            (uv[..., 0] - k.cx_px) / k.fx_px,
            (uv[..., 1] - k.cy_px) / k.fy_px,
            np.ones(uv.shape[:-1]),
        ],
        axis=-1,
    )
    down = rays @ camera.rotation[:, 2] < -1e-9
    return np.where(down[..., None], xy, np.nan)


# --- lanes and placement ---------------------------------------------------------------------


@dataclass(frozen=True)
class LaneGeometry:
    """An incoming lane as plain geometry: its centre polyline in driving order and width.

    The polyline's last point is the stop line (SUMO: the end of the incoming lane's shape).

    Attributes:
        name: label of the approach (``north`` = traffic from the north).
        shape_xy_m: centre-line points ``((x, y), ...)`` in metres, at least two, in driving order.
        width_m: lane width in metres (> 0).
        lane_id: the source's id of the lane, if any.
    """

    name: str
    shape_xy_m: tuple[tuple[float, float], ...]
    width_m: float = 3.2
    lane_id: str = ""

    def __post_init__(self) -> None:
        pts = tuple((float(x), float(y)) for x, y in self.shape_xy_m)
        object.__setattr__(self, "shape_xy_m", pts)
        if len(pts) < 2:
            raise ValueError(
                f"lane {self.name!r}: expected at least 2 shape points, got {len(pts)}"
            )
        if not all(math.isfinite(c) for p in pts for c in p):
            raise ValueError(f"lane {self.name!r}: shape points must be finite, got {pts}")
        _finite("width_m", self.width_m)
        if self.width_m <= 0:
            raise ValueError(f"lane {self.name!r}: width_m must be > 0, got {self.width_m}")
        if polyline_length_m(pts) <= 1e-6:
            raise ValueError(f"lane {self.name!r}: expected a lane of non-zero length, got {pts}")

    @property
    def length_m(self) -> float:
        return polyline_length_m(self.shape_xy_m)

    @property
    def stop_point_m(self) -> np.ndarray:
        return np.array(self.shape_xy_m[-1])

    @property
    def end_direction(self) -> np.ndarray:
        """Unit driving direction at the stop line (of the last non-degenerate segment)."""
        pts = np.array(self.shape_xy_m)
        for i in range(len(pts) - 1, 0, -1):
            d = pts[i] - pts[i - 1]
            n = float(np.hypot(*d))
            if n > 1e-9:
                return d / n
        raise ValueError(f"lane {self.name!r} has no segment of non-zero length")  # unreachable


def polyline_length_m(points_xy_m: Sequence[tuple[float, float]]) -> float:
    """Total length of a polyline in metres.

    >>> polyline_length_m([(0, 0), (3, 4), (3, 10)])
    11.0
    """
    pts = np.asarray(points_xy_m, dtype=np.float64)
    return float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0


def lane_point_from_end(lane: LaneGeometry, distance_m: float) -> np.ndarray:
    """The centre-line point ``distance_m`` upstream of the stop line, along the polyline.

    Raises:
        ValueError: the lane is shorter than ``distance_m``.

    >>> lane = LaneGeometry("n", ((0.0, 100.0), (0.0, 10.0)))
    >>> lane_point_from_end(lane, 30.0).tolist()
    [0.0, 40.0]
    """
    if distance_m < 0:
        raise ValueError(f"distance_m must be >= 0, got {distance_m}")
    pts = np.array(lane.shape_xy_m)[::-1]
    left = distance_m
    for a, b in itertools.pairwise(pts):
        seg = float(np.hypot(*(b - a)))
        if left <= seg:
            return a + (b - a) * (left / seg if seg > 0 else 0.0)
        left -= seg
    raise ValueError(
        f"lane {lane.name!r} is {lane.length_m:.1f} m long, shorter than the {distance_m:.1f} m "
        "the camera should see: expected a longer lane or a shorter view_length_m"
    )


@dataclass(frozen=True)
class PlacementConfig:
    """How :func:`place_camera` puts a camera on a lamppost for one approach.

    The lamppost stands ``setback_m`` beyond the stop line (across the junction, as in the paper's
    Fig. 4: each camera watches the approach on the opposite side), ``lateral_m`` to the right of
    the lane centre (the driver's right), and looks back up the approach so that the stop line and
    ``view_length_m`` of the lane are in the picture (oncoming traffic on the image's left, as in
    the paper's counting figure).

    Attributes:
        height_m: camera height on the lamppost (6-10 m).
        setback_m: distance beyond the stop line, along the driving direction.
        lateral_m: offset to the driver's right of the lane centre.
        view_length_m: length of the approach that must be in view.
        margin_px: how far inside the image border the stop line and far point must be.
    """

    height_m: float = 8.0
    setback_m: float = 16.0
    lateral_m: float = 4.0
    view_length_m: float = 80.0
    margin_px: float = 4.0

    def __post_init__(self) -> None:
        for name in ("height_m", "setback_m", "lateral_m", "view_length_m", "margin_px"):
            _finite(name, getattr(self, name))
        if self.height_m <= 0:
            raise ValueError(f"height_m must be > 0 m, got {self.height_m}")
        if self.view_length_m <= 0:
            raise ValueError(f"view_length_m must be > 0 m, got {self.view_length_m}")
        if self.setback_m < 0:
            raise ValueError(f"setback_m must be >= 0 m, got {self.setback_m}")


def place_camera(
    lane: LaneGeometry,
    intrinsics: CameraIntrinsics | None = None,
    config: PlacementConfig | None = None,
) -> Camera:
    """A lamppost camera that watches ``lane``'s stop line and ``view_length_m`` of its approach.

    The yaw aims at the lane centre halfway along the viewed stretch; the pitch puts the depression
    angles of the stop line and of the far end symmetric about the optical axis.

    Raises:
        ValueError: the lane is shorter than the view, or the view does not fit the field of view.
    """
    k = intrinsics or CameraIntrinsics()
    cfg = config or PlacementConfig()
    stop = lane.stop_point_m
    u = lane.end_direction
    right = np.array([u[1], -u[0]])
    far = lane_point_from_end(lane, cfg.view_length_m)
    mid = lane_point_from_end(lane, cfg.view_length_m / 2.0)
    cam_xy = stop + u * cfg.setback_m + right * cfg.lateral_m
    aim = mid - cam_xy
    yaw = math.degrees(math.atan2(aim[0], aim[1])) % 360.0
    dep_near = math.degrees(math.atan2(cfg.height_m, float(np.hypot(*(stop - cam_xy)))))
    dep_far = math.degrees(math.atan2(cfg.height_m, float(np.hypot(*(far - cam_xy)))))
    pitch = 0.5 * (dep_near + dep_far)
    camera = Camera(
        lane.name, k, CameraPose(float(cam_xy[0]), float(cam_xy[1]), cfg.height_m, yaw, pitch)
    )
    check_view(camera, lane, cfg.view_length_m, margin_px=cfg.margin_px)
    return camera


def check_view(
    camera: Camera, lane: LaneGeometry, view_length_m: float, *, margin_px: float = 0.0
) -> None:
    """Raise unless both ends of the stop line and the lane ``view_length_m`` upstream are in view.

    Raises:
        ValueError: a point is behind the camera (looking away from its lane) or outside the image.
    """
    stop = lane.stop_point_m
    u = lane.end_direction
    n = np.array([-u[1], u[0]]) * lane.width_m / 2.0
    points = {
        "stop line (left end)": stop + n,
        "stop line (right end)": stop - n,
        f"lane {view_length_m:.0f} m upstream": lane_point_from_end(lane, view_length_m),
    }
    k = camera.intrinsics
    for label, xy in points.items():
        uv, depth = project_points(camera, np.array([xy[0], xy[1], 0.0]))
        if depth <= 0:
            raise ValueError(
                f"camera {camera.name!r} looks away from lane {lane.name!r}: expected its {label} "
                f"in front of the camera, got it behind (yaw {camera.pose.yaw_deg:.1f} deg)"
            )
        if not (
            margin_px <= uv[0] <= k.width_px - margin_px
            and margin_px <= uv[1] <= k.height_px - margin_px
        ):
            raise ValueError(
                f"camera {camera.name!r} does not see lane {lane.name!r}: expected its {label} "
                f"inside the {k.width_px}x{k.height_px} image, got pixel "
                f"({uv[0]:.0f}, {uv[1]:.0f}) "
                f"(hfov {k.hfov_deg:.0f} deg, yaw {camera.pose.yaw_deg:.1f}, pitch "
                f"{camera.pose.pitch_deg:.1f}); widen the field of view or shorten the view"
            )


def place_cameras(
    lanes: Sequence[LaneGeometry],
    intrinsics: CameraIntrinsics | None = None,
    config: PlacementConfig | None = None,
) -> tuple[Camera, ...]:
    """One camera per incoming approach lane, named after the lane (see :func:`place_camera`).

    Raises:
        ValueError: no lanes, duplicate names, or a lane the camera cannot see.
    """
    if not lanes:
        raise ValueError("expected at least one incoming lane to place cameras for, got none")
    names = [lane.name for lane in lanes]
    if len(set(names)) != len(names):
        raise ValueError(f"expected distinct lane names, got {names}")
    return tuple(place_camera(lane, intrinsics, config) for lane in lanes)
