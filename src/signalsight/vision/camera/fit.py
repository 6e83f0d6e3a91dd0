"""The fitting behind a camera calibration: the road-plane homography and the pinhole camera that
explains the clicked points (:mod:`signalsight.vision.calibration.from_points` turns them into a
calibration with lanes, sectors and rulers).

1. The homography is fitted with OpenCV (:func:`cv2.findHomography`, least squares over all the
   points; Hartley & Zisserman 2004, Sec. 4.1).
2. The pinhole camera (focal length, position, height, yaw, pitch, roll; square pixels, the
   principal point at the image centre, no lens distortion) is fitted to the same points by least
   squares on their reprojection (:func:`scipy.optimize.least_squares`, started from OpenCV's
   planar pose, :func:`cv2.solvePnP` with ``SOLVEPNP_IPPE``, over a scan of focal lengths).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from signalsight.vision.camera.pinhole import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    project_points,
)

__all__ = ["as_points", "camera_from_points", "fit_homography", "pose_from_rotation"]

MIN_HFOV_DEG, MAX_HFOV_DEG = 10.0, 150.0  # the focal lengths scanned (telephoto to fisheye-ish)


def as_points(name: str, value: Any) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected points [[x, y], ...], got {value!r}")
    return a


def _check_spread(road_m: np.ndarray, image_px: np.ndarray) -> None:
    n = len(road_m)
    if n < 4:
        raise ValueError(
            f"calibration needs at least 4 road points with their image points, got {n}"
        )
    for label, pts, tol in (("road", road_m, 0.01), ("image", image_px, 0.5)):
        d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
        i, j = np.triu_indices(n, 1)
        dup = np.flatnonzero(d[i, j] < tol)
        if len(dup):
            a, b = int(i[dup[0]]), int(j[dup[0]])
            raise ValueError(
                f"calibration points {a + 1} and {b + 1} are the same {label} point "
                f"{pts[a].tolist()}: expected distinct points"
            )
    centred = road_m - road_m.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[1] < 0.02 * s[0]:
        raise ValueError(
            f"the {n} calibration road points lie on one line (spread across it "
            f"{s[1] / math.sqrt(n):.2f} m): expected points on both sides of it, e.g. both ends "
            "of a stop line and two points further up the road"
        )
    if n == 4:
        for k in range(4):
            tri = np.delete(road_m, k, axis=0)
            (ax, ay), (bx, by) = tri[1] - tri[0], tri[2] - tri[0]
            area = abs(ax * by - ay * bx) / 2
            span = max(float(np.hypot(*(tri[a] - tri[b]))) for a, b in ((0, 1), (0, 2), (1, 2)))
            if area < 0.01 * span * span:
                others = [p + 1 for p in range(4) if p != k]
                raise ValueError(
                    f"calibration points {others} lie on one line: with 4 points no three may "
                    "be collinear (the homography is then undetermined)"
                )


def fit_homography(image_px: Any, road_m: Any) -> np.ndarray:
    """The 3x3 homography from road metres ``(x, y, 1)`` to pixels, least squares over all the
    point pairs (OpenCV, no RANSAC: every point a user marks is meant).

    >>> road = [[0, 0], [3.5, 0], [3.5, 20], [0, 20]]
    >>> img = [[100, 300], [200, 300], [180, 100], [120, 100]]
    >>> h = fit_homography(img, road)
    >>> p = h @ [3.5, 20, 1]
    >>> (p[:2] / p[2]).round(3).tolist()
    [180.0, 100.0]
    """
    import cv2

    img = as_points("image points", image_px)
    road = as_points("road points", road_m)
    if len(img) != len(road):
        raise ValueError(f"expected one road point per image point, got {len(road)} for {len(img)}")
    _check_spread(road, img)
    h, _ = cv2.findHomography(road.astype(np.float64), img.astype(np.float64), 0)
    if h is None or not np.all(np.isfinite(h)) or abs(np.linalg.det(h)) < 1e-12:
        raise ValueError(
            "the calibration points give no homography: expected non-degenerate points"
        )
    return h / h[2, 2]


def pose_from_rotation(rotation: np.ndarray, centre_m: np.ndarray) -> CameraPose:
    """The :class:`CameraPose` (yaw, pitch, roll) of a world-to-camera rotation (rows: right, down,
    forward) and an optical centre; the inverse of
    :func:`~signalsight.vision.camera.pinhole.rotation_world_to_camera`.

    >>> from signalsight.vision.camera.pinhole import rotation_world_to_camera
    >>> pose = pose_from_rotation(rotation_world_to_camera(30.0, 20.0, -4.0), np.array([1, 2, 8]))
    >>> [round(v, 6) for v in (pose.yaw_deg, pose.pitch_deg, pose.roll_deg, pose.height_m)]
    [30.0, 20.0, -4.0, 8.0]
    """
    r, _, f = np.asarray(rotation, dtype=np.float64)
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, -f[2]))))
    yaw = math.degrees(math.atan2(f[0], f[1])) % 360.0
    psi = math.radians(yaw)
    r0 = np.array([math.cos(psi), -math.sin(psi), 0.0])
    d0 = np.cross(f, r0)
    roll = math.degrees(math.atan2(float(r @ d0), float(r @ r0)))
    x, y, z = (float(v) for v in centre_m)
    return CameraPose(x, y, z, yaw, pitch, roll)


def _project(params: np.ndarray, road3: np.ndarray, cx: float, cy: float) -> np.ndarray:
    import cv2

    f = math.exp(params[0])
    k = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    uv, _ = cv2.projectPoints(road3, params[1:4], params[4:7], k, None)
    return uv.reshape(-1, 2)


def camera_from_points(
    image_px: Any, road_m: Any, width_px: int, height_px: int, *, name: str = "camera"
) -> tuple[Camera, np.ndarray]:
    """The pinhole camera (square pixels, principal point at the image centre, no distortion)
    that best reprojects the road points onto their image points, and each point's reprojection
    error in pixels.

    Raises:
        ValueError: bad points (see the module docstring), mirrored road axes (the camera comes
            out under the road), or no camera in front of the points.
    """
    import cv2
    from scipy.optimize import least_squares

    img = as_points("image points", image_px)
    road = as_points("road points", road_m)
    fit_homography(img, road)  # the same checks on the points
    cx, cy = width_px / 2.0, height_px / 2.0
    road3 = np.column_stack([road, np.zeros(len(road))])
    # OpenCV's planar pose for each focal length of a scan (cheap), then least squares on the
    # reprojection from the few best of them (the costly part)
    starts: list[tuple[float, np.ndarray]] = []
    for hfov in np.geomspace(MIN_HFOV_DEG, MAX_HFOV_DEG, 48):
        f = width_px / 2.0 / math.tan(math.radians(hfov) / 2.0)
        k = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
        ok, rvec, tvec = cv2.solvePnP(road3, img, k, None, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            continue
        x0 = np.concatenate([[math.log(f)], rvec.ravel(), tvec.ravel()])
        starts.append((float(np.abs(_project(x0, road3, cx, cy) - img).max()), x0))
    best: tuple[float, np.ndarray] | None = None
    for _, x0 in sorted(starts, key=lambda s: s[0])[:3]:
        res = least_squares(lambda p: (_project(p, road3, cx, cy) - img).ravel(), x0)
        rot, _ = cv2.Rodrigues(res.x[1:4])
        # a projection cannot tell a camera from its mirror image behind the points: keep the
        # one that has them in front
        if np.any((road3 @ rot.T + res.x[4:7])[:, 2] <= 0):
            continue
        err = float(np.sqrt(np.mean(res.fun**2)))
        if best is None or err < best[0]:
            best = (err, res.x)
    if best is None:
        raise ValueError("no camera in front of the calibration points fits them: check the points")
    params = best[1]
    rot, _ = cv2.Rodrigues(params[1:4])
    t = params[4:7]
    centre = -rot.T @ t
    if centre[2] <= 0:
        raise ValueError(
            "the road axes are mirrored (the fitted camera is under the road): expected x and y "
            "that turn anticlockwise seen from above, like east and north; swap x and y, or "
            "negate one"
        )
    f = math.exp(params[0])
    hfov = math.degrees(2.0 * math.atan(width_px / 2.0 / f))
    if not MIN_HFOV_DEG / 2 < hfov < 179.0:
        raise ValueError(
            f"the fitted field of view {hfov:.1f} deg is implausible: check the points"
        )
    camera = Camera(
        name, CameraIntrinsics(width_px, height_px, hfov), pose_from_rotation(rot, centre)
    )
    uv, _ = project_points(camera, road3)
    return camera, np.hypot(*(uv - img).T)
