import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    LaneGeometry,
    PlacementConfig,
    check_view,
    ground_to_pixels,
    lane_point_from_end,
    pixels_to_ground,
    place_camera,
    place_cameras,
    project_points,
)
from signalsight.vision.render import cross_junction


def make_camera(yaw_deg=0.0, pitch_deg=0.0, height_m=10.0, hfov_deg=90.0, w=640, h=360):
    return Camera(
        "c", CameraIntrinsics(w, h, hfov_deg), CameraPose(0.0, 0.0, height_m, yaw_deg, pitch_deg)
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"width_px": 0}, "width_px", id="zero-width"),
        pytest.param({"height_px": -360}, "height_px", id="negative-height"),
        pytest.param({"hfov_deg": 0.0}, "hfov_deg", id="zero-fov"),
        pytest.param({"hfov_deg": -30.0}, "hfov_deg", id="negative-fov"),
        pytest.param({"hfov_deg": 180.0}, "hfov_deg", id="fov-180"),
        pytest.param({"hfov_deg": math.nan}, "hfov_deg", id="nan-fov"),
        pytest.param({"width_px": 64.5}, "width_px", id="fractional-width"),
    ],
)
def test_bad_intrinsics_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CameraIntrinsics(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        pytest.param({"height_m": 0.0}, "height_m", id="zero-height"),
        pytest.param({"pitch_deg": 90.0}, "pitch_deg", id="pitch-90"),
        pytest.param({"x_m": math.inf}, "x_m", id="infinite-x"),
    ],
)
def test_bad_pose_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CameraPose(**{"x_m": 0.0, "y_m": 0.0, **kwargs})


@pytest.mark.parametrize(
    ("camera", "point_m", "expected_px", "expected_depth_m"),
    [
        pytest.param(make_camera(), (0.0, 20.0, 10.0), (320.0, 180.0), 20.0, id="straight-ahead"),
        pytest.param(make_camera(), (10.0, 20.0, 10.0), (480.0, 180.0), 20.0, id="right-45-half"),
        pytest.param(make_camera(), (0.0, 20.0, 0.0), (320.0, 340.0), 20.0, id="below"),
        pytest.param(
            make_camera(yaw_deg=90.0), (20.0, 0.0, 10.0), (320.0, 180.0), 20.0, id="yaw-east"
        ),
        pytest.param(
            make_camera(pitch_deg=45.0),
            (0.0, 10.0, 0.0),
            (320.0, 180.0),
            10.0 * math.sqrt(2.0),
            id="pitched-down-45",
        ),
        pytest.param(make_camera(), (0.0, -20.0, 10.0), None, -20.0, id="behind"),
    ],
)
def test_projection_of_known_points(camera, point_m, expected_px, expected_depth_m):
    uv, depth = project_points(camera, np.array([point_m]))
    assert_allclose(depth[0], expected_depth_m, atol=1e-9)
    if expected_px is not None:
        assert_allclose(uv[0], expected_px, atol=1e-9)


def test_homography_agrees_with_projection():
    camera = place_camera(cross_junction()[1][0])
    xy = np.array([[-1.6, 20.0], [3.0, 60.0], [-5.0, 90.0]])
    uv, _ = project_points(camera, np.column_stack([xy, np.zeros(3)]))
    assert_allclose(ground_to_pixels(camera, xy), uv, atol=1e-6)


@pytest.mark.parametrize(
    "distance_m", [pytest.param(d, id=f"{d:.0f}m") for d in (0.0, 10.0, 50.0, 80.0)]
)
def test_homography_round_trip_within_1_cm(distance_m):
    lane = cross_junction()[1][0]
    camera = place_camera(lane)
    xy = lane_point_from_end(lane, distance_m)[None] + np.array([[0.0, 0.0], [1.5, 0.0]])
    back = pixels_to_ground(camera, ground_to_pixels(camera, xy))
    assert np.max(np.hypot(*(back - xy).T)) < 0.01


def test_pixel_above_horizon_has_no_ground_point():
    camera = make_camera(pitch_deg=10.0)
    assert np.isnan(pixels_to_ground(camera, np.array([[320.0, 0.0]]))).all()


def test_placed_cameras_see_their_stop_line_and_look_up_the_approach():
    _, incoming = cross_junction()
    cameras = place_cameras(incoming)
    assert [c.name for c in cameras] == ["north", "south", "east", "west"]
    for camera, lane in zip(cameras, incoming, strict=True):
        assert 6.0 <= camera.pose.height_m <= 10.0
        u = lane.end_direction
        driving_yaw = math.degrees(math.atan2(u[0], u[1]))
        opposite = (camera.pose.yaw_deg - driving_yaw) % 360.0
        assert abs(opposite - 180.0) < 20.0  # looks back up the approach, into oncoming traffic
        check_view(camera, lane, 80.0)  # does not raise
        uv = ground_to_pixels(camera, lane.stop_point_m[None])[0]
        # the oncoming lane is on the image's left half (the paper's counting figure)
        far = ground_to_pixels(camera, lane_point_from_end(lane, 60.0)[None])[0]
        assert uv[1] > far[1] and far[0] < camera.intrinsics.width_px / 2


@pytest.mark.parametrize(
    ("lane", "intrinsics", "config", "match"),
    [
        pytest.param(
            LaneGeometry("n", ((0.0, 50.0), (0.0, 0.0))),
            None,
            None,
            "shorter than",
            id="lane-shorter-than-view",
        ),
        pytest.param(
            LaneGeometry("n", ((0.0, 300.0), (0.0, 0.0))),
            CameraIntrinsics(640, 360, 5.0),
            None,
            "does not see",
            id="fov-too-narrow",
        ),
    ],
)
def test_bad_placement_raises(lane, intrinsics, config, match):
    with pytest.raises(ValueError, match=match):
        place_camera(lane, intrinsics, config)


def test_negative_view_length_raises():
    with pytest.raises(ValueError, match="view_length_m"):
        PlacementConfig(view_length_m=-5.0)


def test_camera_looking_away_from_its_lane_raises():
    lane = cross_junction()[1][0]
    good = place_camera(lane)
    p = good.pose
    away = Camera(
        "north",
        good.intrinsics,
        CameraPose(p.x_m, p.y_m, p.height_m, (p.yaw_deg + 180.0) % 360.0, p.pitch_deg),
    )
    with pytest.raises(ValueError, match="looks away"):
        check_view(away, lane, 80.0)


@pytest.mark.parametrize(
    ("shape", "width", "match"),
    [
        pytest.param(((0.0, 0.0),), 3.2, "at least 2", id="one-point"),
        pytest.param(((0.0, 0.0), (0.0, 0.0)), 3.2, "non-zero length", id="zero-length"),
        pytest.param(((0.0, 0.0), (0.0, 10.0)), 0.0, "width_m", id="zero-width"),
    ],
)
def test_bad_lane_raises(shape, width, match):
    with pytest.raises(ValueError, match=match):
        LaneGeometry("n", shape, width)


def test_place_cameras_rejects_empty_and_duplicates():
    lane = cross_junction()[1][0]
    with pytest.raises(ValueError, match="at least one"):
        place_cameras([])
    with pytest.raises(ValueError, match="distinct"):
        place_cameras([lane, lane])
