"""The pinhole traffic camera: intrinsics, pose, projection and the road-plane homography.

World frame: SUMO's, metres — ``x`` east, ``y`` north, ``z`` up; headings and yaws are compass
angles (0 = north, clockwise, as SUMO's ``getAngle``). Camera frame: OpenCV's — ``x`` right,
``y`` down, ``z`` forward (the optical axis). A world point ``P`` maps to the camera frame as
``p = R (P - C)`` and to pixels as ``u = fx p_x / p_z + cx``, ``v = fy p_y / p_z + cy``
(Hartley & Zisserman 2004, eq. 6.8). On the road plane ``z = 0`` this is the homography
``H = K [r1 r2 t]`` with ``t = -R C`` (ibid., Sec. 8.1), which turns pixels back into metres on
the road — the basis of speeds and queue lengths downstream.

- :class:`CameraIntrinsics` (resolution, field of view, ``K``), :class:`CameraPose` (position,
  height, yaw, pitch), :func:`rotation_world_to_camera`, and :class:`Camera` (both, named);
- :func:`project_points` (world -> pixels with depth), :func:`ground_to_image_homography`,
  :func:`ground_to_pixels` and :func:`pixels_to_ground` (road plane <-> pixels).

Where a camera stands for a lane is :mod:`signalsight.vision.camera.placement`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = [
    "Camera",
    "CameraIntrinsics",
    "CameraPose",
    "check_finite",
    "ground_to_image_homography",
    "ground_to_pixels",
    "pixels_to_ground",
    "project_points",
    "rotation_world_to_camera",
]


def check_finite(name: str, value: float) -> float:
    """``value``, or ``ValueError`` naming ``name`` where it is not a finite number."""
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
        check_finite("hfov_deg", self.hfov_deg)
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
        roll_deg: rotation of the camera about its optical axis, clockwise as seen from behind
            it (the image's content turns anticlockwise); 0 for our rendered cameras, whatever
            a real camera's fit gives (:mod:`signalsight.vision.calibration.from_points`).
    """

    x_m: float
    y_m: float
    height_m: float = 8.0
    yaw_deg: float = 0.0
    pitch_deg: float = 20.0
    roll_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "height_m", "yaw_deg", "pitch_deg", "roll_deg"):
            check_finite(name, getattr(self, name))
        if self.height_m <= 0:
            raise ValueError(f"height_m must be > 0 m above the road, got {self.height_m}")
        if not -90.0 < self.pitch_deg < 90.0:
            raise ValueError(f"pitch_deg must be in (-90, 90) degrees, got {self.pitch_deg}")

    @property
    def centre_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.height_m])


def rotation_world_to_camera(yaw_deg: float, pitch_deg: float, roll_deg: float = 0.0) -> np.ndarray:
    """Rotation ``R`` (rows: camera right, down, forward in world axes).

    Forward ``f = (sin ψ cos θ, cos ψ cos θ, -sin θ)`` for compass yaw ψ and downward pitch θ;
    with no roll, right ``r0 = (cos ψ, -sin ψ, 0)`` (level) and down ``d0 = f x r0``; a roll φ
    turns both about ``f``: ``r = cos φ r0 + sin φ d0``, ``d = f x r``.

    >>> (np.round(rotation_world_to_camera(0.0, 0.0), 6) + 0.0).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    >>> (np.round(rotation_world_to_camera(0.0, 0.0, 90.0), 6) + 0.0).tolist()
    [[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
    """
    psi, theta = math.radians(yaw_deg), math.radians(pitch_deg)
    f = np.array(
        [math.sin(psi) * math.cos(theta), math.cos(psi) * math.cos(theta), -math.sin(theta)]
    )
    r = np.array([math.cos(psi), -math.sin(psi), 0.0])
    if roll_deg:
        phi = math.radians(roll_deg)
        r = math.cos(phi) * r + math.sin(phi) * np.cross(f, r)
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
        return rotation_world_to_camera(self.pose.yaw_deg, self.pose.pitch_deg, self.pose.roll_deg)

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
