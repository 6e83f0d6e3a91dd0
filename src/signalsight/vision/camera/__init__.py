"""Pinhole traffic cameras on lampposts, in one import: the camera model, lanes and placement.

This module gathers the public names of three modules, so that
``from signalsight.vision.camera import ...`` reaches all of them:

- :mod:`signalsight.vision.camera.pinhole`: the camera itself — :class:`CameraIntrinsics`,
  :class:`CameraPose`, :class:`Camera`, :func:`rotation_world_to_camera`, projection
  (:func:`project_points`) and the road-plane homography (:func:`ground_to_image_homography`,
  :func:`ground_to_pixels`, :func:`pixels_to_ground`), with the world and camera frames and the
  equations in its docstring;
- :mod:`signalsight.vision.camera.lane_geometry`: :class:`LaneGeometry` (an incoming lane's centre
  line
  and width), :func:`polyline_length_m`, :func:`lane_point_from_end`;
- :mod:`signalsight.vision.camera.placement`: :class:`PlacementConfig`, :func:`place_camera`,
  :func:`place_cameras` (the paper's four lamppost cameras, from lane geometry alone) and
  :func:`check_view`.
"""

from __future__ import annotations

from signalsight.vision.camera.fit import (
    as_points,
    camera_from_points,
    fit_homography,
    pose_from_rotation,
)
from signalsight.vision.camera.lane_geometry import (
    LaneGeometry,
    lane_point_from_end,
    polyline_length_m,
)
from signalsight.vision.camera.pinhole import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    ground_to_image_homography,
    ground_to_pixels,
    pixels_to_ground,
    project_points,
    rotation_world_to_camera,
)
from signalsight.vision.camera.placement import (
    PlacementConfig,
    check_view,
    place_camera,
    place_cameras,
)

__all__ = [
    "Camera",
    "CameraIntrinsics",
    "CameraPose",
    "LaneGeometry",
    "PlacementConfig",
    "as_points",
    "camera_from_points",
    "check_view",
    "fit_homography",
    "ground_to_image_homography",
    "ground_to_pixels",
    "lane_point_from_end",
    "pixels_to_ground",
    "place_camera",
    "place_cameras",
    "polyline_length_m",
    "pose_from_rotation",
    "project_points",
    "rotation_world_to_camera",
]
