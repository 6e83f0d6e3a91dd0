"""Where a traffic camera stands: a lamppost beyond the stop line, looking up the approach.

The paper (Sec. III-C) puts four cameras on lampposts near the junction, each watching the approach
on the opposite side; :func:`place_cameras` does this from lane geometry alone (no SUMO here), so
it works for the paper's rings and for any net.

- :class:`PlacementConfig`: the lamppost's height, setback and offset, and the view required;
- :func:`place_camera` (one lane) and :func:`place_cameras` (one camera per lane);
- :func:`check_view`: whether a camera sees a lane's stop line and its approach.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from signalsight.vision.camera.lane_geometry import LaneGeometry, lane_point_from_end
from signalsight.vision.camera.pinhole import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    check_finite,
    project_points,
)

__all__ = ["PlacementConfig", "check_view", "place_camera", "place_cameras"]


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
            check_finite(name, getattr(self, name))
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
