"""A real camera's geometry from one frame: road points clicked in the image, with their metres.

A user marks at least four points on the road surface (lane-marking corners, stop-line ends,
kerb joints) in one frame of the camera and measures their road coordinates in metres (a tape,
a survey, a scaled plan; any metric frame whose ``x``, ``y`` turn anticlockwise seen from above,
like east and north). From them:

1. the road-plane homography is fitted with OpenCV (:func:`cv2.findHomography`, least squares
   over all the points; Hartley & Zisserman 2004, Sec. 4.1);
2. the pinhole camera behind it (focal length, position, height, yaw, pitch, roll; square pixels,
   the principal point at the image centre, no lens distortion) is fitted to the same points by
   least squares on their reprojection (:func:`scipy.optimize.least_squares`, started from
   OpenCV's planar pose, :func:`cv2.solvePnP` with ``SOLVEPNP_IPPE``, over a scan of focal
   lengths). A homography has 8 degrees of freedom and this camera 7, so even four points check
   the fit a little; more points check it more;
3. the lanes the user marks (centre lines in driving order, the last point on the stop line) become
   :class:`~signalsight.vision.lane_geometry.LaneGeometry` in the same metres, so that every lane
   gets what a rendered camera's lanes get from their exact model: the counter's sectors and the
   ``px_to_road`` homography at box-centre height
   (:func:`~signalsight.vision.camera_sectors.sectors_for_lane`), and the approach view's ruler
   (:func:`~signalsight.vision.approach.lane_ruler`): queues, distances, speeds, arrivals and
   occupancy come from the same code on renders and on real footage.

Bad points give a :class:`ValueError` naming what was expected: fewer than four, duplicates,
collinear (or three of four on one line), outside the image, a fit whose worst point reprojects
more than ``max_error_px`` from where it was clicked, mirrored road axes, a camera under the road.

``signalsight camera calibrate FRAME --points FILE --out camera.toml`` writes the result
(:mod:`signalsight.vision.camera_calibration_io`) and a check image with a metre grid on the road.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from signalsight.vision.approach import LaneRuler, lane_ruler
from signalsight.vision.camera_sectors import lane_strip_px, sectors_for_lane
from signalsight.vision.lane_geometry import LaneGeometry, lane_point_from_end
from signalsight.vision.pinhole import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    pixels_to_ground,
    project_points,
)
from signalsight.vision.sectors import LaneSectors

__all__ = [
    "DEFAULT_MAX_ERROR_PX",
    "CalibratedLane",
    "CameraCalibration",
    "calibrate_camera",
    "camera_from_points",
    "clicked_calibration",
    "fit_homography",
    "pose_from_rotation",
]

DEFAULT_MAX_ERROR_PX = 4.0  # worst clicked point's reprojection error accepted (a click is ±1-2 px)
MIN_HFOV_DEG, MAX_HFOV_DEG = 10.0, 150.0  # the focal lengths scanned (telephoto to fisheye-ish)


def _points(name: str, value: Any) -> np.ndarray:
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

    img = _points("image points", image_px)
    road = _points("road points", road_m)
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
    :func:`~signalsight.vision.pinhole.rotation_world_to_camera`.

    >>> from signalsight.vision.pinhole import rotation_world_to_camera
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

    img = _points("image points", image_px)
    road = _points("road points", road_m)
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


@dataclass(frozen=True)
class CalibratedLane:
    """A lane marked in a calibrated camera: its geometry in road metres, and the stretch of it
    the camera's counter and approach view use.

    Attributes:
        geometry: the centre line in driving order (last point on the stop line) and width.
        upstream_m: sector 1's length before the stop line (at most the marked length).
        downstream_m: sector 2's length past the stop line, into the junction.
        direction: ``forward`` (towards the stop line) as the counter counts it.
    """

    geometry: LaneGeometry
    upstream_m: float = 30.0
    downstream_m: float = 8.0
    direction: str = "forward"

    @property
    def name(self) -> str:
        return self.geometry.name


@dataclass(frozen=True)
class CameraCalibration:
    """One real camera, calibrated: the fitted camera, the points it was fitted to, its lanes.

    Attributes:
        camera: the pinhole camera (its ``name`` is the camera's).
        image_px, road_m: the clicked points and their road metres (``(N, 2)`` each).
        errors_px: each point's reprojection error through ``camera``.
        lanes: the lanes marked in it.
        max_error_px: the limit the fit was checked against.
        image: the frame it was made from (for the record).
    """

    camera: Camera
    image_px: np.ndarray
    road_m: np.ndarray
    errors_px: np.ndarray
    lanes: tuple[CalibratedLane, ...] = ()
    max_error_px: float = DEFAULT_MAX_ERROR_PX
    image: str = ""
    notes: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.camera.name

    @property
    def rms_error_px(self) -> float:
        return float(np.sqrt(np.mean(self.errors_px**2))) if len(self.errors_px) else 0.0

    def lane(self, name: str) -> CalibratedLane:
        for lane in self.lanes:
            if lane.name == name:
                return lane
        raise ValueError(
            f"camera {self.name!r} has no lane {name!r}: expected one of "
            f"{[x.name for x in self.lanes]}"
        )

    def sectors(self, lane: CalibratedLane, *, lateral_margin_m: float = 0.6) -> LaneSectors:
        """The counter's two sectors of ``lane`` (the synthetic cameras' rule, this camera)."""
        return sectors_for_lane(
            self.camera,
            lane.geometry,
            upstream_m=lane.upstream_m,
            downstream_m=lane.downstream_m,
            lateral_margin_m=lateral_margin_m,
            name=lane.name,
            direction=lane.direction,
        )

    def ruler(self, lane: CalibratedLane) -> LaneRuler:
        """The approach view's ruler of ``lane`` over its whole marked length."""
        return lane_ruler(self.camera, lane.geometry, lane.geometry.length_m * (1 - 1e-6))

    def queue_zone_px(self, lane: CalibratedLane, *, lateral_margin_m: float = 0.0) -> list:
        """The image polygon of ``lane``'s marked stretch, at box-centre height (its queue zone)."""
        return lane_strip_px(
            self.camera,
            lane.geometry,
            -lane.geometry.length_m * (1 - 1e-6),
            0.0,
            n=9,
            half_width_m=lane.geometry.width_m / 2 + lateral_margin_m,
        )

    def road_from_px(self, uv_px: Any) -> np.ndarray:
        """Pixels on the road surface to road metres (NaN above the horizon)."""
        return pixels_to_ground(self.camera, _points("image points", uv_px))


def _lane_from_spec(camera: Camera, spec: dict[str, Any], k: int) -> CalibratedLane:
    where = f"lanes[{k}]"
    name = spec.get("name")
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}.name: expected the lane's name, got {name!r}")
    has_px, has_m = "centre_px" in spec, "centre_m" in spec
    if has_px == has_m:
        raise ValueError(
            f"{where} ({name}): expected exactly one of centre_px (image points on the road) or "
            "centre_m (road metres), in driving order with the last point on the stop line"
        )
    if has_px:
        pts = _points(f"{where}.centre_px", spec["centre_px"])
        xy = pixels_to_ground(camera, pts)
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"{where}.centre_px: a point lies above the horizon, not on the road")
    else:
        xy = _points(f"{where}.centre_m", spec["centre_m"])
    width = float(spec.get("width_m", 3.5))
    geometry = LaneGeometry(name, tuple(map(tuple, xy.tolist())), width, str(spec.get("lane", "")))
    upstream = float(spec.get("upstream_m", min(30.0, geometry.length_m * (1 - 1e-6))))
    downstream = float(spec.get("downstream_m", 8.0))
    if upstream > geometry.length_m:
        raise ValueError(
            f"{where}.upstream_m: expected at most the lane's marked length "
            f"{geometry.length_m:.1f} m, got {upstream}"
        )
    return CalibratedLane(geometry, upstream, downstream, str(spec.get("direction", "forward")))


def calibrate_camera(
    image_px: Any,
    road_m: Any,
    width_px: int,
    height_px: int,
    *,
    name: str = "camera",
    lanes: list[dict[str, Any]] | tuple = (),
    max_error_px: float = DEFAULT_MAX_ERROR_PX,
    image: str = "",
) -> CameraCalibration:
    """Fit the camera to the points, check the fit, and place the lanes (see the module docstring).

    Raises:
        ValueError: bad points, a point outside the image, a worst reprojection error over
            ``max_error_px``, or a lane that does not fit the camera.
    """
    if not (max_error_px > 0):
        raise ValueError(f"max_error_px must be > 0 px, got {max_error_px}")
    img = _points("image points", image_px)
    outside = [
        i + 1
        for i, (u, v) in enumerate(img)
        if not (-0.5 <= u <= width_px + 0.5 and -0.5 <= v <= height_px + 0.5)
    ]
    if outside:
        raise ValueError(
            f"calibration point {outside[0]} {img[outside[0] - 1].tolist()} lies outside the "
            f"{width_px}x{height_px} image"
        )
    camera, errors = camera_from_points(img, road_m, width_px, height_px, name=name)
    worst = int(np.argmax(errors))
    if errors[worst] > max_error_px:
        raise ValueError(
            f"calibration point {worst + 1} reprojects {errors[worst]:.1f} px from where it was "
            f"marked (limit {max_error_px:g} px; rms {float(np.sqrt(np.mean(errors**2))):.1f} px): "
            "expected road points measured and marked consistently (check that point, or the "
            "lens: a wide-angle lens needs its distortion removed first)"
        )
    placed = tuple(_lane_from_spec(camera, dict(spec), k) for k, spec in enumerate(lanes))
    names = [lane.name for lane in placed]
    if len(set(names)) != len(names):
        raise ValueError(f"lane names must be distinct, got {names}")
    cal = CameraCalibration(
        camera, img, _points("road points", road_m), errors, placed, max_error_px, image
    )
    for lane in placed:  # every lane must give its sectors and ruler in this camera
        try:
            cal.sectors(lane)
            cal.ruler(lane)
        except ValueError as exc:
            raise ValueError(f"lane {lane.name!r}: {exc}") from None
    return cal


def clicked_calibration(
    camera: Camera,
    lanes: tuple[LaneGeometry, ...] | list[LaneGeometry],
    *,
    far_m: float = 60.0,
    noise_px: float = 0.5,
    seed: int = 0,
) -> CameraCalibration:
    """The calibration a user would make for ``camera`` (a rendered one, whose true model we
    know) by clicking four road points: the outer corners of its lanes at the stop line and
    ``far_m`` upstream (the far end of the stretch the approach view measures), each click off
    by a seeded N(0, ``noise_px``) and rounded to a whole pixel, and marking ``lanes`` in road
    metres. Four points fix the road homography exactly, so click errors go straight into it and
    grow beyond the clicked points; at 640x360, 0.5 px (a careful click, zoomed in) keeps the
    ruler's scale within about 7 % to 60 m, 1 px within about 15 % (docs/calibration.md).

    Used to measure what a real camera's calibration costs against the exact model, and by
    ``signalsight render --camera all`` to write a calibration beside each video.
    """
    if not lanes:
        raise ValueError(f"camera {camera.name!r}: expected at least one lane to click, got none")
    rng = np.random.default_rng([seed, 4242])
    road = []
    for d in (0.0, far_m):
        edge = []
        for lane in lanes:
            u = lane.end_direction
            n = np.array([-u[1], u[0]])
            c = lane_point_from_end(lane, min(d, lane.length_m * (1 - 1e-6)))
            edge += [c + n * lane.width_m / 2, c - n * lane.width_m / 2]
        across = np.array([-lanes[0].end_direction[1], lanes[0].end_direction[0]])
        side = np.array(edge) @ across
        road += [edge[int(np.argmax(side))], edge[int(np.argmin(side))]]
    road_m = np.array(road)
    uv, _ = project_points(camera, np.column_stack([road_m, np.zeros(len(road_m))]))
    clicks = np.round(uv + rng.normal(0.0, noise_px, uv.shape))
    k = camera.intrinsics
    specs = [
        {
            "name": lane.name,
            "lane": lane.lane_id,
            "centre_m": [list(p) for p in lane.shape_xy_m],
            "width_m": lane.width_m,
        }
        for lane in lanes
    ]
    return calibrate_camera(
        clicks, road_m, k.width_px, k.height_px, name=camera.name, lanes=specs,
        max_error_px=math.inf,
    )  # fmt: skip
