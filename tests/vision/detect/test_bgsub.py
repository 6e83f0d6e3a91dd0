import dataclasses
import math

import cv2
import numpy as np
import pytest

from signalsight.vision.camera import CameraIntrinsics, lane_point_from_end, place_camera
from signalsight.vision.detect import BgSubConfig, BgSubDetector, box_iou, create_detector
from signalsight.vision.render import Renderer, VehiclePose, cross_junction, get_condition

# No cast shadows: a sun shadow on the road is foreground too and widens the box (a known
# limitation, see the module docstring); these tests check the background logic.
DAY = dataclasses.replace(get_condition("day"), shadows=False)
FPS = 5.0


def scene(seed=0):
    sc, incoming = cross_junction()
    lane = incoming[0]
    camera = place_camera(lane, CameraIntrinsics(320, 180))  # small frames: fast tests
    return Renderer(camera, sc, DAY, seed=seed), lane


def pose(lane, distance_m, vid, color=(40, 60, 160)):
    xy = lane_point_from_end(lane, distance_m)
    u = lane.end_direction
    heading = math.degrees(math.atan2(u[0], u[1])) % 360.0
    return VehiclePose(vid, float(xy[0]), float(xy[1]), heading, color_rgb=color)


def best_iou(det, truth_box):
    if len(det) == 0:
        return 0.0
    return float(box_iou(np.array([truth_box]), det.xyxy).max())


def warm_up(det, renderer, lane, n_frames):
    """Traffic passing during the warm-up: one car every 7 s, at 10 m/s."""
    for k in range(n_frames):
        t = k / FPS
        d = 75.0 - 10.0 * (t % 7.0)
        det.detect(renderer.render([pose(lane, d, f"w{int(t // 7)}")]).image)


def test_moving_vehicles_are_found():
    renderer, lane = scene()
    det = BgSubDetector(warmup_s=6.0)
    warm_up(det, renderer, lane, 30)
    assert det.warmed_up
    ious = []
    for k in range(15):
        poses = [pose(lane, 50.0 - 2.0 * k, "a", (200, 30, 30)), pose(lane, 24.0 - 1.5 * k, "b")]
        frame = renderer.render(poses)
        d = det.detect(frame.image)
        ious += [best_iou(d, o.box_xyxy) for o in frame.objects if o.visibility >= 0.5]
    assert len(ious) == 30
    assert np.mean(np.array(ious) >= 0.5) >= 0.9
    assert d.data["class_name"].tolist() == ["vehicle"] * len(d)
    assert np.all((d.confidence > 0) & (d.confidence <= 1))


def run_stop(det, renderer, lane, n_stopped):
    warm_up(det, renderer, lane, 40)
    # a red car: a near-black one reads as a shadow to the shadow removal (a bgsub limit)
    car = [pose(lane, 0.5, "stopped", (150, 30, 30))]
    frames = [renderer.render(car) for _ in range(8)]  # the same scene, fresh sensor noise
    for k in range(n_stopped):
        d = det.detect(frames[k % 8].image)
    return best_iou(d, frames[0].objects[0].box_xyxy)


def test_a_vehicle_stopped_60_s_at_the_stop_line_is_still_detected():
    renderer, lane = scene()
    assert run_stop(BgSubDetector(warmup_s=8.0), renderer, lane, int(60 * FPS)) >= 0.7


def test_plain_mog2_learning_would_lose_it():
    """The same scene through plain MOG2 (no selective update): the stopped car fades — the
    check above is not trivially true."""
    renderer, lane = scene()
    mog = cv2.createBackgroundSubtractorMOG2(history=100, varThreshold=25, detectShadows=True)
    warm_up(type("D", (), {"detect": lambda self, f: mog.apply(f)})(), renderer, lane, 40)
    # a red car: a near-black one reads as a shadow to the shadow removal (a bgsub limit)
    car = [pose(lane, 0.5, "stopped", (150, 30, 30))]
    frames = [renderer.render(car) for _ in range(8)]
    for k in range(int(60 * FPS)):
        fg = mog.apply(frames[k % 8].image)
    x1, y1, x2, y2 = frames[0].objects[0].box_xyxy
    assert np.mean(fg[y1:y2, x1:x2] == 255) < 0.1


def test_reset_forgets_the_background():
    renderer, lane = scene()
    det = BgSubDetector(warmup_s=2.0)
    warm_up(det, renderer, lane, 12)
    assert det.warmed_up
    det.reset()
    assert not det.warmed_up
    det.detect(np.zeros((90, 160, 3), np.uint8))  # a camera of another size is fine now
    with pytest.raises(ValueError, match="call reset"):
        det.detect(np.zeros((100, 160, 3), np.uint8))


def test_config_and_bad_input():
    assert BgSubConfig(fps_hz=10.0, history_s=20.0).history_frames == 200
    assert create_detector("bgsub", method="knn").config.method == "knn"
    with pytest.raises(ValueError, match="method"):
        BgSubConfig(method="median")
    with pytest.raises(ValueError, match="fps_hz"):
        BgSubConfig(fps_hz=0.0)
    det = BgSubDetector()
    for frame, match in (
        (np.zeros((10, 10, 3), np.int16), "dtype uint8"),
        (np.zeros((10, 10), np.uint8), "H x W x 3"),
        (np.zeros((10, 0, 3), np.uint8), "empty frame"),
    ):
        with pytest.raises(ValueError, match=match):
            det.detect(frame)
