import math

import numpy as np
import pytest
import supervision as sv

from signalsight.vision.count import (
    COUNTER_PRESETS,
    CounterOptions,
    LaneCounter,
    LaneSectors,
    LineZoneCounter,
    create_counter,
    parse_lane_spec,
    sectors_for_lane,
)

# A vertical lane, traffic moving down the image: sector 1 is y in [0, 100), sector 2 [100, 160].
S1 = ((0.0, 0.0), (40.0, 0.0), (40.0, 100.0), (0.0, 100.0))
S2 = ((0.0, 100.0), (40.0, 100.0), (40.0, 160.0), (0.0, 160.0))
FPS = 5.0


def lane(name="a", direction="forward", dx=0.0):
    shift = lambda poly: tuple((x + dx, y) for x, y in poly)  # noqa: E731
    return LaneSectors(name, shift(S1), shift(S2), direction)


def make_detections(items):
    """items: [(tracker_id, centre_x, centre_y), ...] -> 10x10 boxes around the centres."""
    if not items:
        d = sv.Detections.empty()
        d.tracker_id = np.zeros(0, dtype=int)
        return d
    xyxy = np.array([[x - 5, y - 5, x + 5, y + 5] for _, x, y in items], dtype=np.float32)
    return sv.Detections(xyxy=xyxy, tracker_id=np.array([i for i, _, _ in items]))


def run(counter, steps):
    """steps: one entry per frame at FPS: a list of (id, x, y); returns counts per frame."""
    out = []
    for k, items in enumerate(steps):
        out.append(sum(c.vehicles for c in counter.update(make_detections(items), k / FPS)))
    return out


def path(tid, ys, x=20.0):
    return [[(tid, x, y)] if y is not None else [] for y in ys]


CLEAN = path(1, [20, 50, 80, 110, 140])
GAP3 = path(1, [40, 70, 90, None, None, None, 130, 150])  # 3 frames missing = 0.6 s
GAP6 = path(1, [40, 70, 90, None, None, None, None, None, None, 130, 150])  # 1.2 s
SWITCH = [[(1, 20, 40)], [(1, 20, 60)], [(1, 20, 85)], [(2, 20, 115)], [(2, 20, 140)]]
JITTER = path(1, [60, 90, 98, 103, 97, 102, 97, 120, 150])
REVERSE = path(1, [150, 120, 90, 60])


@pytest.mark.parametrize(
    ("preset", "steps", "expected"),
    [
        pytest.param("paper", CLEAN, [0, 0, 0, 1, 0], id="clean-pass"),
        pytest.param("paper", GAP3, [0, 0, 0, 0, 0, 0, 1, 0], id="missing-3-frames-within-grace"),
        pytest.param("paper", GAP6, [0] * 11, id="missing-1.2s-beyond-grace"),
        pytest.param("no-grace", GAP3, [0] * 8, id="missing-3-frames-no-grace"),
        pytest.param("paper", SWITCH, [0, 0, 0, 0, 0], id="id-switch-on-line-paper-misses"),
        pytest.param("relink", SWITCH, [0, 0, 0, 0, 1], id="id-switch-on-line-relinked"),
        pytest.param("paper", JITTER, [0, 0, 0, 1, 0, 0, 0, 0, 0], id="jitter-counted-once"),
        pytest.param("no-memory", JITTER, [0, 0, 0, 1, 0, 1, 0, 1, 0], id="jitter-no-memory"),
        pytest.param("hysteresis", JITTER, [0, 0, 0, 0, 0, 0, 0, 1, 0], id="jitter-hysteresis"),
        pytest.param("paper", REVERSE, [0, 0, 0, 0], id="wrong-direction-not-counted"),
    ],
)
def test_step_sequences(preset, steps, expected):
    assert run(create_counter(lane(), preset), steps) == expected


def test_grace_time_boundary_is_inclusive():
    # missing for exactly grace_s (5 frames at 5 fps = 1.0 s) still counts
    steps = path(1, [40, 70, 90, None, None, None, None, None, 130])
    assert sum(run(create_counter(lane(), "paper"), steps)) == 1
    assert sum(run(LaneCounter(lane(), CounterOptions(grace_s=0.8)), steps)) == 0


def test_no_memory_without_jitter_still_counts_once():
    assert sum(run(create_counter(lane(), "no-memory"), CLEAN)) == 1


def test_relink_needs_a_nearby_vanished_track():
    far = [[(1, 20, 40)], [(1, 20, 60)], [(1, 20, 85)], [(2, 200, 115)], [(2, 200, 140)]]
    wide = LaneSectors(
        "a", ((0, 0), (300, 0), (300, 100), (0, 100)), ((0, 100), (300, 100), (300, 160), (0, 160))
    )
    assert sum(run(create_counter(wide, "relink"), far)) == 0
    # and a track that is still visible is not "vanished"
    both = [
        [(1, 20, 40)],
        [(1, 20, 60)],
        [(1, 20, 85)],
        [(1, 20, 95), (2, 20, 115)],
        [(1, 20, 98), (2, 20, 140)],
    ]
    assert sum(run(create_counter(lane(), "relink"), both)) == 0


def test_reverse_direction_counts_sector2_to_sector1():
    assert run(create_counter(lane(direction="reverse"), "paper"), REVERSE) == [0, 0, 1, 0]
    assert sum(run(create_counter(lane(direction="reverse"), "paper"), CLEAN)) == 0


def test_two_lanes_count_their_own_vehicles():
    a, b = create_counter(lane("a"), "paper"), create_counter(lane("b", dx=50.0), "paper")
    steps = [
        [(1, 20, 80), (2, 70, 60)],
        [(1, 20, 110), (2, 70, 90)],
        [(1, 20, 140), (2, 70, 120)],
        [(3, 70, 40)],
        [(3, 70, 105)],
    ]
    got = {"a": 0, "b": 0}
    for k, items in enumerate(steps):
        for counter in (a, b):
            for c in counter.update(make_detections(items), k / FPS):
                got[c.lane] += c.vehicles
    assert got == {"a": 1, "b": 2}
    assert (a.total, b.total) == (1, 2)


def test_unconfirmed_tracks_are_ignored():
    counter = create_counter(lane(), "paper")
    assert sum(run(counter, path(-1, [20, 50, 80, 110, 140]))) == 0


def test_extrapolate_counts_a_fast_vehicle_that_vanishes_before_sector2():
    steps = path(1, [10, 40, 75, None, None])  # 35 px/frame: predicted at 110 in frame 3
    assert sum(run(create_counter(lane(), "paper"), steps)) == 0
    assert run(create_counter(lane(), "extrapolate"), steps) == [0, 0, 0, 1, 0]
    # it does not count again when the same id reappears in sector 2
    assert sum(run(create_counter(lane(), "extrapolate"), [*steps[:4], [(1, 20, 130)]])) == 1


def test_merged_box_counts_two_once_single_boxes_are_known():
    counter = create_counter(lane(), "merged")
    t = 0.0
    # twelve single 10x10 vehicles pass, then one box twice as long
    for tid in range(12):
        for y in (80, 96, 112):
            counter.update(make_detections([(tid, 20, y)]), t)
            t += 0.2
    before = counter.total
    big = sv.Detections(xyxy=np.array([[15, 75, 25, 95], [15, 95, 25, 115]], np.float32)[:1])
    big.tracker_id = np.array([99])
    counter.update(big, t)
    moved = sv.Detections(xyxy=np.array([[15, 92, 25, 112]], np.float32), tracker_id=np.array([99]))
    got = counter.update(moved, t + 0.2)
    assert before == 12
    assert [c.vehicles for c in got] == [2]


def test_counter_refuses_untracked_detections_and_time_going_back():
    counter = create_counter(lane(), "paper")
    with pytest.raises(ValueError, match="tracker_id"):
        counter.update(sv.Detections(xyxy=np.array([[0, 0, 5, 5]], np.float32)), 0.0)
    counter.update(make_detections([]), 1.0)
    with pytest.raises(ValueError, match="increase"):
        counter.update(make_detections([]), 1.0)


def test_reset_forgets_counted_ids():
    counter = create_counter(lane(), "paper")
    run(counter, CLEAN)
    counter.reset()
    assert sum(run(counter, CLEAN)) == 1 and counter.total == 1


@pytest.mark.parametrize(
    ("s1", "s2", "match"),
    [
        pytest.param(((0, 0), (10, 0)), S2, "at least 3", id="two-points"),
        pytest.param(((0, 0), (10, 0), (20, 0)), S2, "area", id="collinear"),
        pytest.param(((0, 0), (10, 10), (10, 0), (0, 10)), S2, "edges cross", id="bow-tie"),
        pytest.param(((0, 0), (1, 0), (math.nan, 1)), S2, "finite", id="nan"),
        pytest.param(((0, 0), (40, 0), (40, 120), (0, 120)), S2, "overlap", id="overlapping"),
    ],
)
def test_bad_sectors(s1, s2, match):
    with pytest.raises(ValueError, match=match):
        LaneSectors("bad", s1, s2)


def test_bad_direction_and_options():
    with pytest.raises(ValueError, match="direction"):
        LaneSectors("a", S1, S2, "sideways")
    with pytest.raises(ValueError, match="grace_s"):
        CounterOptions(grace_s=-1.0)
    with pytest.raises(ValueError, match="unknown counter preset"):
        create_counter(lane(), "nope")


def test_presets_differ_only_in_their_option():
    assert COUNTER_PRESETS["paper"] == CounterOptions()
    assert COUNTER_PRESETS["paper"].grace_s == 1.0
    assert math.isinf(COUNTER_PRESETS["paper"].count_memory_s)


def test_border_is_the_shared_edge():
    (a, b) = lane().border_px()
    assert sorted([a, b]) == [(0.0, 100.0), (40.0, 100.0)]


@pytest.mark.parametrize(
    ("steps", "expected"),
    [
        pytest.param(CLEAN, 1, id="clean"),
        pytest.param(REVERSE, 0, id="reverse-not-counted"),
        pytest.param(SWITCH, 0, id="id-switch-missed"),
    ],
)
def test_linezone_adapter(steps, expected):
    counter = LineZoneCounter(lane())
    assert sum(run(counter, steps)) == expected


def test_parse_lane_spec():
    s = parse_lane_spec("0,0 40,0 40,100 0,100;0,100 40,100 40,160 0,160", "lane0")
    assert s.name == "lane0" and s.sector2_px[2] == (40.0, 160.0)
    with pytest.raises(ValueError, match="two polygons"):
        parse_lane_spec("0,0 1,0 1,1", "x")
    with pytest.raises(ValueError, match="number pairs"):
        parse_lane_spec("0,0 1,a 1,1;0,0 1,0 1,1", "x")


def test_sectors_for_lane_from_camera_geometry():
    from signalsight.vision.camera import LaneGeometry, place_camera

    geo = LaneGeometry("north", ((0.0, 200.0), (0.0, 10.0)))
    cam = place_camera(geo)
    s = sectors_for_lane(cam, geo)
    # traffic comes towards the camera: sector 2 is lower in the image than sector 1
    assert np.mean(s.sector2_px, axis=0)[1] > np.mean(s.sector1_px, axis=0)[1]
    with pytest.raises(ValueError, match="behind"):
        sectors_for_lane(cam, geo, downstream_m=40.0)


def test_relink_ignores_a_new_id_of_the_vehicle_just_counted():
    # vehicle 1 is counted; its track breaks into id 3 in sector 2 while vehicle 2, right behind
    # it, misses a detection: id 3 is vehicle 1 again, not an id switch of vehicle 2
    steps = [
        [(1, 20, 60), (2, 20, 20)],
        [(1, 20, 80), (2, 20, 40)],
        [(1, 20, 104), (2, 20, 64)],
        [(3, 20, 126)],
        [(2, 20, 110), (3, 20, 150)],
    ]
    counter = create_counter(lane(), "relink")
    got = []
    for k, items in enumerate(steps):
        dets = make_detections(items)
        dets.xyxy = np.array([[x - 20, y - 20, x + 20, y + 20] for _, x, y in items], np.float32)
        got += [(k, c.tracker_id, c.reason) for c in counter.update(dets, k / FPS)]
    assert got == [(2, 1, "transition"), (4, 2, "grace")]


def test_relink_waits_a_frame_and_drops_when_the_old_track_returns():
    # id 2 appears in sector 2 while id 1 is missed once; id 1 then comes back and counts itself
    steps = [
        [(1, 20, 40)],
        [(1, 20, 60)],
        [(1, 20, 85)],
        [(2, 20, 115)],
        [(1, 20, 112), (2, 20, 140)],
    ]
    counter = create_counter(lane(), "relink")
    got = [
        (k, c.tracker_id, c.reason)
        for k, items in enumerate(steps)
        for c in counter.update(make_detections(items), k / FPS)
    ]
    assert got == [(4, 1, "grace")]
