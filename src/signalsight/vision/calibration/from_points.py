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
   :class:`~signalsight.vision.camera.lane_geometry.LaneGeometry` in the same metres, so that every
   lane
   gets what a rendered camera's lanes get from their exact model: the counter's sectors and the
   ``px_to_road`` homography at box-centre height
   (:func:`~signalsight.vision.count.lane_sectors.sectors_for_lane`), and the approach view's ruler
   (:func:`~signalsight.vision.approach.view.lane_ruler`): queues, distances, speeds, arrivals and
   occupancy come from the same code on renders and on real footage.

Bad points give a :class:`ValueError` naming what was expected: fewer than four, duplicates,
collinear (or three of four on one line), outside the image, a fit whose worst point reprojects
more than ``max_error_px`` from where it was clicked, mirrored road axes, a camera under the road.

``signalsight camera calibrate FRAME --points FILE --out camera.toml`` writes the result
(:mod:`signalsight.vision.calibration.files`) and a check image with a metre grid on the road.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from signalsight.vision.approach import LaneRuler, lane_ruler
from signalsight.vision.camera import (
    Camera,
    LaneGeometry,
    as_points,
    camera_from_points,
    fit_homography,
    lane_point_from_end,
    pixels_to_ground,
    pose_from_rotation,
    project_points,
)
from signalsight.vision.count import LaneSectors, lane_strip_px, sectors_for_lane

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
        return pixels_to_ground(self.camera, as_points("image points", uv_px))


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
        pts = as_points(f"{where}.centre_px", spec["centre_px"])
        xy = pixels_to_ground(camera, pts)
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"{where}.centre_px: a point lies above the horizon, not on the road")
    else:
        xy = as_points(f"{where}.centre_m", spec["centre_m"])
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
    img = as_points("image points", image_px)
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
        camera, img, as_points("road points", road_m), errors, placed, max_error_px, image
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
