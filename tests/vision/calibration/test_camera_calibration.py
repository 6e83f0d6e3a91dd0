"""Camera calibration from road points: the fit, the checks on bad points, the file round trip,
and what a 4-click calibration costs the approach view against the exact camera."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from signalsight.vision.approach import ApproachEstimator, lane_ruler
from signalsight.vision.calibration import (
    calibrate_camera,
    calibration_toml,
    clicked_calibration,
    draw_calibration,
    load_calibration,
    read_points_file,
)
from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    CameraPose,
    LaneGeometry,
    camera_from_points,
    lane_point_from_end,
    pose_from_rotation,
    project_points,
    rotation_world_to_camera,
)

W, H = 1280, 720


def make_camera(roll_deg=3.0, yaw_deg=12.0, pitch_deg=16.0, height_m=9.0, hfov_deg=58.0):
    return Camera(
        "cam", CameraIntrinsics(W, H, hfov_deg), CameraPose(2.0, -18.0, height_m, yaw_deg,
                                                            pitch_deg, roll_deg)
    )  # fmt: skip


ROAD = np.array([[-1.75, 0.0], [1.75, 0.0], [1.75, 30.0], [-1.75, 30.0], [5.25, 0.0], [5.0, 40.0]])


def image_of(camera, road_m):
    uv, depth = project_points(camera, np.column_stack([road_m, np.zeros(len(road_m))]))
    assert np.all(depth > 0)
    return uv


@pytest.mark.parametrize("roll_deg", [0.0, 3.0, -7.5], ids=["level", "roll+3", "roll-7.5"])
def test_fit_recovers_the_camera_from_exact_points(roll_deg):
    true = make_camera(roll_deg=roll_deg)
    fitted, errors = camera_from_points(image_of(true, ROAD), ROAD, W, H)
    assert errors.max() < 1e-3
    assert_allclose(fitted.intrinsics.hfov_deg, true.intrinsics.hfov_deg, atol=1e-3)
    p, q = fitted.pose, true.pose
    assert_allclose(
        [p.x_m, p.y_m, p.height_m, p.yaw_deg, p.pitch_deg, p.roll_deg],
        [q.x_m, q.y_m, q.height_m, q.yaw_deg, q.pitch_deg, q.roll_deg],
        atol=1e-3,
    )


def test_pose_from_rotation_inverts_the_rotation():
    for yaw, pitch, roll in [(0, 10, 0), (350, 30, 5), (181, 5, -12)]:
        pose = pose_from_rotation(rotation_world_to_camera(yaw, pitch, roll), np.array([0, 0, 7]))
        assert_allclose(rotation_world_to_camera(pose.yaw_deg, pose.pitch_deg, pose.roll_deg),
                        rotation_world_to_camera(yaw, pitch, roll), atol=1e-9)  # fmt: skip


def _uv(road):
    return image_of(make_camera(), np.asarray(road, float))


@pytest.mark.parametrize(
    ("road", "image", "match"),
    [
        pytest.param(ROAD[:3], None, "at least 4", id="three-points"),
        pytest.param(np.zeros((0, 2)), np.zeros((0, 2)), "at least 4", id="no-points"),
        pytest.param([[0, 0], [0, 10], [0, 20], [0, 30]], None, "one line", id="collinear"),
        pytest.param([[0, 0], [1, 10], [2, 20], [5, 0]], None, "lie on one line", id="three-of-4"),
        pytest.param(ROAD[[0, 1, 2, 2]], None, "same road point", id="duplicate"),
        pytest.param(
            ROAD[:4],
            _uv(ROAD[:4]) + np.array([[0, 0], [0, 0], [0, 0], [3000, 0]]),
            "outside",
            id="outside-image",
        ),
        pytest.param(
            ROAD, _uv(ROAD) + np.array([[0, 0]] * 5 + [[25, -20]]), "reprojects", id="bad-point"
        ),
        pytest.param(ROAD * [1, -1], _uv(ROAD), "mirrored", id="mirrored-axes"),
    ],
)
def test_bad_points_give_one_line_errors(road, image, match):
    road = np.asarray(road, float)
    if image is None:  # where a camera would see the road points
        image = image_of(make_camera(), road) if len(road) else np.zeros((0, 2))
    with pytest.raises(ValueError, match=match) as info:
        calibrate_camera(image, road, W, H)
    assert "\n" not in str(info.value)


def test_four_points_with_click_noise_stay_within_the_limit():
    true = make_camera()
    rng = np.random.default_rng(3)
    clicks = np.round(image_of(true, ROAD[:4]) + rng.normal(0, 1.0, (4, 2)))
    cal = calibrate_camera(clicks, ROAD[:4], W, H, name="north")
    assert cal.errors_px.max() <= 4.0
    assert abs(cal.camera.pose.height_m - 9.0) < 0.8


def test_lanes_marked_in_pixels_land_on_the_road():
    true = make_camera()
    lane_m = np.array([[0.0, 45.0], [0.0, 0.0]])
    cal = calibrate_camera(
        image_of(true, ROAD), ROAD, W, H,
        lanes=[{"name": "n0", "centre_px": image_of(true, lane_m).tolist(), "width_m": 3.5}],
    )  # fmt: skip
    assert_allclose(cal.lanes[0].geometry.shape_xy_m, lane_m, atol=1e-3)
    s = cal.sectors(cal.lanes[0])
    assert s.px_to_road is not None and len(s.sector1_px) > 3
    ruler = cal.ruler(cal.lanes[0])
    assert ruler.distances_m[-1] == pytest.approx(45.0, rel=1e-3)


def test_a_lane_marked_twice_or_without_its_line_is_refused():
    true = make_camera()
    uv = image_of(true, ROAD)
    lane = {"name": "a", "centre_m": [[0, 40], [0, 0]]}
    with pytest.raises(ValueError, match="distinct"):
        calibrate_camera(uv, ROAD, W, H, lanes=[lane, lane])
    with pytest.raises(ValueError, match="exactly one of centre_px"):
        calibrate_camera(uv, ROAD, W, H, lanes=[{"name": "a"}])


def test_the_file_round_trip_keeps_camera_lanes_and_errors(tmp_path):
    true = make_camera()
    cal = calibrate_camera(
        image_of(true, ROAD), ROAD, W, H, name="north",
        lanes=[{"name": "n0", "centre_m": [[0.0, 45.0], [0.0, 0.0]], "width_m": 3.5}],
    )  # fmt: skip
    path = tmp_path / "north.toml"
    path.write_text(calibration_toml(cal, header=["test"]))
    back = load_calibration(path)
    assert back.name == "north"
    assert_allclose(back.errors_px, cal.errors_px, atol=0.02)
    assert back.sectors(back.lanes[0]) == cal.sectors(cal.lanes[0])
    assert back.ruler(back.lanes[0]) == cal.ruler(cal.lanes[0])
    image = draw_calibration(np.zeros((H, W, 3), np.uint8), back)
    assert image.shape == (H, W, 3) and image.any()


@pytest.mark.parametrize(
    ("text", "suffix", "match"),
    [
        pytest.param("points = 3", ".toml", "points", id="points-not-tables"),
        pytest.param("[[points]]\npx = [1, 2]\n", ".toml", "px = \\[u, v\\] and m", id="no-m"),
        pytest.param("[extra]\n", ".toml", "unknown tables", id="unknown-table"),
        pytest.param("a,b\n1,2\n", ".csv", "u_px", id="csv-columns"),
        pytest.param("[[points]\n", ".toml", "not TOML", id="bad-toml"),
    ],
)
def test_bad_points_files(tmp_path, text, suffix, match):
    path = tmp_path / f"p{suffix}"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        read_points_file(path)


def test_csv_points_file(tmp_path):
    path = tmp_path / "p.csv"
    rows = "\n".join(f"{u},{v},{x},{y}" for (u, v), (x, y) in zip(_uv(ROAD), ROAD, strict=True))
    path.write_text("u_px,v_px,x_m,y_m\n" + rows + "\n")
    marks = read_points_file(path)
    assert marks["image_px"].shape == (6, 2) and marks["name"] == "p"


def _drive(camera, lane, speeds, t_end=20.0, dt=0.2, stop_at_m=(4.0, 11.5, 19.0)):
    """Box centres (0.7 m up) of vehicles driving down ``lane`` at ``speeds`` (m/s), starting
    55-75 m upstream, and of a queue of halted cars at ``stop_at_m``, every ``dt``."""
    frames = []
    for k in range(int(t_end / dt)):
        t = k * dt
        pts, ids = [], []
        for i, v in enumerate(speeds):
            d = 75.0 - 7 * i - v * t
            if 22.0 < d < 78.0:
                pts.append(lane_point_from_end(lane, d))
                ids.append(i)
        for j, d in enumerate(stop_at_m):
            pts.append(lane_point_from_end(lane, d + 2.4))  # the front at d
            ids.append(100 + j)
        xyz = np.column_stack([np.array(pts), np.full(len(pts), 0.7)])
        uv, _ = project_points(camera, xyz)
        frames.append((t, uv, np.array(ids)))
    return frames


def test_four_clicked_points_keep_speeds_and_queues_of_the_exact_ruler():
    """On a camera whose true model we know, a calibration from 4 clicked points (at the stop
    line and 60 m up, each off by N(0, 0.5 px) and rounded to a pixel) reads speeds within 10 %
    and the queue within one vehicle of the exact ruler, out to 60 m."""
    lane = LaneGeometry("n", ((0.0, 120.0), (0.0, 0.0)), 3.2)
    true = Camera("n", CameraIntrinsics(640, 360, 60.0), CameraPose(4.0, -16.0, 8.0, 4.0, 15.3))
    exact = ApproachEstimator(lane_ruler(true, lane, 80.0))
    speeds = (8.0, 11.0, 13.9, 16.7)
    worst_speed, worst_queue = 0.0, 0.0
    for seed in range(5):
        fitted = clicked_calibration(true, [lane], far_m=60.0, noise_px=0.5, seed=seed).camera
        clicked = ApproachEstimator(lane_ruler(fitted, lane, 80.0))
        exact.reset()
        for t, uv, ids in _drive(true, lane, speeds):
            exact.update(t, uv, ids)
            clicked.update(t, uv, ids)
            if round(t / 0.2) % 5 == 4:  # a read a second
                a, b = exact.read(t), clicked.read(t)
                assert a.halted_veh == b.halted_veh == 3
                worst_queue = max(worst_queue, abs(a.queue_m - b.queue_m))
                assert len(a.approaching) == len(b.approaching)
                for x, y in zip(a.approaching, b.approaching, strict=True):
                    if x.speed_m_s > 2.0 and x.distance_m <= 60.0:
                        worst_speed = max(worst_speed, abs(y.speed_m_s / x.speed_m_s - 1))
    assert worst_speed <= 0.10
    assert worst_queue <= 7.0  # one car and its gap
    assert not math.isnan(worst_speed)
