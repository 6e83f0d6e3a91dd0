"""The ``predict`` option: counting on the predicted track at low frame rates."""

import numpy as np
import pytest
import supervision as sv

from signalsight.vision.count import (
    COUNTER_PRESETS,
    CounterOptions,
    LaneCounter,
    LaneSectors,
    create_counter,
    lane_sectors_from_mapping,
    road_homography,
    sectors_for_lane,
)

# A vertical lane, traffic moving down the image: sector 1 is y in [0, 100), sector 2 [100, 160];
# the road plane is the image plane (identity homography: one pixel is one "metre").
S1 = ((0.0, 0.0), (40.0, 0.0), (40.0, 100.0), (0.0, 100.0))
S2 = ((0.0, 100.0), (40.0, 100.0), (40.0, 160.0), (0.0, 160.0))
IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def lane(road=IDENTITY):
    return LaneSectors("a", S1, S2, px_to_road=road)


def dets(items, half=5.0):
    if not items:
        d = sv.Detections.empty()
        d.tracker_id = np.zeros(0, dtype=int)
        return d
    xyxy = np.array([[x - half, y - half, x + half, y + half] for _, x, y in items], np.float32)
    return sv.Detections(xyxy=xyxy, tracker_id=np.array([i for i, _, _ in items]))


def run(counter, steps, fps, half=5.0):
    """steps: one entry per frame: a list of (id, x, y); returns (frame, id, reason) counted."""
    return [
        (k, c.tracker_id, c.reason)
        for k, items in enumerate(steps)
        for c in counter.update(dets(items, half), k / fps)
    ]


def path(tid, ys, x=20.0):
    return [[(tid, x, y)] if y is not None else [] for y in ys]


# 2 frames/s, 90 px per frame (sector 2 is 60 px long): sector 1 -> past sector 2
JUMP = path(1, [-80, 10, 70, 190, 280])
# ... seen in sector 1, then never again (the tracker lost it); predicted at 160 then 250
LOST = path(1, [-20, 70, None, None, None])


def test_a_fast_track_jumping_past_sector2_counts_once_at_2fps():
    assert run(create_counter(lane(), "paper"), JUMP, 2.0) == []
    assert run(create_counter(lane(), "predict"), JUMP, 2.0) == [(3, 1, "jumped")]
    assert run(create_counter(lane(), "robust"), JUMP, 2.0) == [(3, 1, "jumped")]


def test_a_lost_fast_track_counts_when_its_prediction_passes_the_border():
    assert run(create_counter(lane(), "paper"), LOST, 2.0) == []
    # predicted at 160 in frame 2, past the border at 100: counted there, once
    assert run(create_counter(lane(), "predict"), LOST, 2.0) == [(2, 1, "predicted")]
    # the same id seen again in sector 2 or beyond does not count again
    back = [*LOST[:3], [(1, 20.0, 150.0)], [(1, 20.0, 240.0)]]
    assert run(create_counter(lane(), "predict"), back, 2.0) == [(2, 1, "predicted")]


def test_a_lost_track_is_extrapolated_for_predict_s_only():
    # last seen in sector 1 at 10 px, 20 px per frame (40 px/s): its prediction passes the
    # border at 100 2.25 s later (frame 6, 2.5 s after it was last seen), beyond predict_s = 2 s
    slow = path(1, [-10, 10, None, None, None, None, None])
    assert run(create_counter(lane(), "predict"), slow, 2.0) == []
    assert run(create_counter(lane(), "predict", predict_s=3.0), slow, 2.0) == [(6, 1, "predicted")]
    # ... and a track slower than predict_min_speed_m_s is not extrapolated at all
    assert run(create_counter(lane(), "predict", predict_min_speed_m_s=200.0), LOST, 2.0) == []


def test_a_stopped_track_that_vanishes_is_not_counted_and_counts_once_when_it_leaves():
    # queue head standing at 90 (detector jitter of half a pixel), lost for a second, then it
    # drives off under the same id and later under a new one: one count
    stand = [[(1, 20.0, 90.0 + 0.5 * (k % 2))] for k in range(6)]
    steps = [*stand, [], [], [(1, 20.0, 95.0)], [(1, 20.0, 120.0)], [(2, 20.0, 150.0)]]
    assert run(create_counter(lane(), "predict"), steps, 2.0) == [(9, 1, "transition")]


def test_a_turning_track_counts_once():
    # counted on its way into sector 2, then it turns out of the lane (sideways) and back
    steps = [*path(1, [20, 60, 90]), [(1, 20.0, 130.0)], [(1, 60.0, 150.0)], [(1, 120.0, 150.0)]]
    assert run(create_counter(lane(), "predict"), steps, 2.0) == [(3, 1, "transition")]
    # predicted across the border, then seen turning: still one
    turn = [*LOST[:3], [(1, 60.0, 150.0)], [(1, 120.0, 150.0)]]
    assert run(create_counter(lane(), "predict"), turn, 2.0) == [(2, 1, "predicted")]


def test_a_track_passing_beside_the_lane_does_not_count():
    # heading across the image, it passes the border's line far to the side of the lane
    steps = [[(1, 20.0, 60.0)], [(1, 60.0, 90.0)], [(1, 140.0, 140.0)], [(1, 220.0, 190.0)]]
    assert run(create_counter(lane(), "predict"), steps, 2.0) == []
    lost = [[(1, 20.0, 60.0)], [(1, 60.0, 90.0)], [], []]  # predicted at (100, 120): beside it
    assert run(create_counter(lane(), "predict"), lost, 2.0) == []
    # an id that switched onto the lane from beside it: its velocity is not a vehicle's
    switched = [[(1, 90.0, 40.0)], [(1, 20.0, 90.0)], [], []]
    assert run(create_counter(lane(), "predict"), switched, 2.0) == []


def test_a_slow_track_at_5fps_counts_once_as_in_the_paper():
    clean = path(1, [20, 50, 80, 110, 140, None, None])
    assert run(create_counter(lane(), "paper"), clean, 5.0) == [(3, 1, "transition")]
    assert run(create_counter(lane(), "predict"), clean, 5.0) == [(3, 1, "transition")]
    # ... also when it vanishes before sector 2 after it was seen in sector 1 (slow: 30 px/frame)
    short = path(1, [20, 50, 80, None, None, None, None])
    assert run(create_counter(lane(), "predict"), short, 5.0) == [(3, 1, "predicted")]


def test_a_track_lost_while_moving_little_for_the_frame_rate_is_not_extrapolated():
    # 40 px boxes moving 10 px a frame (a quarter of their size) at 5 frames/s: a tracker keeps
    # such a box, so its loss is an occlusion or a spurious box, not a vehicle gone too fast
    steps = path(1, [60, 70, 80, 90, None, None, None, None, None])
    assert run(create_counter(lane(), "predict"), steps, 5.0, half=20.0) == []
    # the same track with 20 px boxes (half their size a frame) is extrapolated
    assert run(create_counter(lane(), "predict"), steps, 5.0, half=10.0) == [(4, 1, "predicted")]


def test_a_second_box_of_a_vehicle_that_vanishes_is_not_counted():
    # ids 1 and 2 are two boxes of one vehicle (1 px apart along the lane); id 2 vanishes
    # moving, id 1 drives on and counts: one count; a vehicle a car length ahead is not a twin
    twins = [
        [(1, 20.0, 40.0), (2, 22.0, 41.0)],
        [(1, 20.0, 70.0), (2, 22.0, 71.0)],
        [(1, 20.0, 90.0)],
        [(1, 20.0, 120.0)],
    ]
    assert run(create_counter(lane(), "predict"), twins, 2.0) == [(3, 1, "transition")]
    apart = [
        [(1, 20.0, 10.0), (2, 20.0, 41.0)],
        [(1, 20.0, 40.0), (2, 20.0, 71.0)],
        [(1, 20.0, 60.0)],
    ]
    assert run(create_counter(lane(), "predict"), apart, 2.0) == [(2, 2, "predicted")]


def test_a_new_id_in_sector1_takes_over_a_lost_track():
    # id 1 is lost, id 2 (the same vehicle, re-detected) appears behind its prediction in
    # sector 1 and counts itself on its way into sector 2: one count, not two
    steps = [[(1, 20.0, -20.0)], [(1, 20.0, 40.0)], [(2, 20.0, 80.0)], [(2, 20.0, 130.0)]]
    assert run(create_counter(lane(), "predict"), steps, 2.0) == [(3, 2, "transition")]


def test_predict_needs_the_road_plane():
    # user-drawn sectors (no px_to_road): ``predict`` and ``robust`` count as before
    plain = lane(road=None)
    assert run(create_counter(plain, "predict"), JUMP, 2.0) == []
    assert run(create_counter(plain, "predict"), LOST, 2.0) == []
    robust_before = CounterOptions(**{**vars(COUNTER_PRESETS["robust"]), "predict": False})
    for steps in (JUMP, LOST, path(1, [20, 50, 80, 110, 140])):
        assert run(create_counter(plain, "robust"), steps, 5.0) == run(
            LaneCounter(plain, robust_before), steps, 5.0
        )


def test_paper_preset_keeps_its_meaning():
    assert COUNTER_PRESETS["paper"] == CounterOptions()
    assert not COUNTER_PRESETS["paper"].predict
    assert COUNTER_PRESETS["predict"] == CounterOptions(predict=True)
    assert COUNTER_PRESETS["robust"].predict


def test_px_to_road_validation_and_round_trip():
    with pytest.raises(ValueError, match="homography"):
        LaneSectors("a", S1, S2, px_to_road=((1.0, 0.0), (0.0, 1.0)))
    with pytest.raises(ValueError, match="homography"):
        LaneSectors("a", S1, S2, px_to_road=((0.0,) * 3,) * 3)
    s = lane()
    assert lane_sectors_from_mapping(s.to_dict(), "x") == s
    assert "px_to_road" not in lane(road=None).to_dict()
    assert lane_sectors_from_mapping(lane(road=None).to_dict(), "x") == lane(road=None)


def test_sectors_for_lane_carry_the_road_plane_of_the_camera():
    from signalsight.vision.camera import LaneGeometry, place_camera, project_points

    geo = LaneGeometry("north", ((0.0, 200.0), (0.0, 10.0)))
    cam = place_camera(geo)
    s = sectors_for_lane(cam, geo)
    assert s.px_to_road == road_homography(cam)
    world = np.array([[0.0, 40.0, 0.7], [1.2, 12.0, 0.7], [-1.0, 25.0, 0.7]])
    uv, _ = project_points(cam, world)
    np.testing.assert_allclose(s.to_road(uv), world[:, :2], atol=1e-6)
