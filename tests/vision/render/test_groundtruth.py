import json

import pytest

from signalsight.vision.camera import place_camera
from signalsight.vision.render import (
    CrossingEvent,
    FrameTruth,
    GroundTruthLog,
    ObjectTruth,
    StopLine,
    StopLineCounter,
    VehiclePose,
    cross_junction,
    mot_line,
    stop_line_of,
)

# the north approach: southbound traffic, stop line at y = 7.2 m
LINE = StopLine("north", (-1.6, 7.2), (0.0, -1.0), 1.6)


def pose(vid, y_m, x_m=-1.6):
    return VehiclePose(vid, x_m, y_m, 180.0)


def make_object(vid, box=(10, 20, 40, 35), visibility=1.0):
    return ObjectTruth(vid, box, box, visibility, 100, 30.0)


def test_stop_line_of_the_lane_end():
    line = stop_line_of(cross_junction()[1][0])
    assert line == LINE


@pytest.mark.parametrize(
    ("steps", "expected"),
    [
        pytest.param(
            [(0.2, [pose("a", 8.0)]), (0.4, [pose("a", 6.0)])],
            [[], [CrossingEvent("north", "a", 0.28)]],
            id="crosses-once",
        ),
        pytest.param(
            [(0.2, [pose("a", 8.0)]), (0.4, [pose("a", 7.2)]), (0.6, [pose("a", 5.0)])],
            [[], [CrossingEvent("north", "a", 0.4)], []],
            id="exactly-on-the-line",
        ),
        pytest.param(
            [(0.2, [pose("a", 6.0)]), (0.4, [pose("a", 4.0)])], [[], []], id="already-past"
        ),
        pytest.param(
            [(0.2, [pose("b", 8.0, x_m=0.4)]), (0.4, [pose("b", 6.0, x_m=0.4)])],
            [[], [CrossingEvent("north", "b", 0.28)]],
            id="within-margin",
        ),
        pytest.param(
            [(0.2, [pose("c", 8.0, x_m=6.0)]), (0.4, [pose("c", 6.0, x_m=6.0)])],
            [[], []],
            id="other-road",
        ),
        pytest.param(
            [(0.2, [pose("a", 8.0)]), (0.4, []), (0.6, [pose("a", 6.0)])],
            [[], [], []],
            id="vanished-track",
        ),
        pytest.param(
            [(0.2, [pose("a", 60.0)]), (0.4, [pose("a", -40.0)])],
            [[], []],
            id="teleport-is-no-crossing",
        ),
    ],
)
def test_stop_line_counter_steps(steps, expected):
    counter = StopLineCounter(LINE)
    got = [counter.update(t, poses) for t, poses in steps]
    assert [[(e.vehicle_id, round(e.t_s, 6)) for e in events] for events in got] == [
        [(e.vehicle_id, e.t_s) for e in events] for events in expected
    ]


def test_stop_line_counter_needs_increasing_time():
    counter = StopLineCounter(LINE)
    counter.update(1.0, [])
    with pytest.raises(ValueError, match="increasing"):
        counter.update(1.0, [])


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        pytest.param((1, 4, (10, 20, 40, 35), 0.8), "1,4,10,20,30,15,1,3,0.8000", id="int-box"),
        pytest.param(
            (7, 1, (0.5, 1.0, 2.0, 3.0), 1.0), "7,1,0.50,1,1.50,2,1,3,1.0000", id="float-box"
        ),
    ],
)
def test_mot_line(args, expected):
    assert mot_line(*args) == expected


def test_mot_frames_are_one_based():
    with pytest.raises(ValueError, match="1-based"):
        mot_line(0, 1, (0, 0, 1, 1), 1.0)


def make_log():
    log = GroundTruthLog(place_camera(cross_junction()[1][0]), fps=5.0)
    log.add(FrameTruth(1, 0.2, (make_object("x"), make_object("y", visibility=0.25))))
    log.add(FrameTruth(2, 0.4, (make_object("y"),), (CrossingEvent("north", "y", 0.31),)))
    return log


def test_log_gives_mot_ids_in_order_of_appearance_and_rejects_old_frames():
    log = make_log()
    assert log.track_ids == {"x": 1, "y": 2}
    assert log.mot_lines(min_visibility=0.5) == [
        "1,1,10,20,30,15,1,3,1.0000",
        "2,2,10,20,30,15,1,3,1.0000",
    ]
    with pytest.raises(ValueError, match="frame index"):
        log.add(FrameTruth(2, 0.6, ()))


def test_exports_round_trip(tmp_path):
    log = make_log()
    rows = log.write_mot(tmp_path / "gt.txt").read_text().split()
    assert len(rows) == 3 and all(len(r.split(",")) == 9 for r in rows)
    data = json.loads(log.write_json(tmp_path / "gt.json").read_text())
    assert data["fps"] == 5.0 and data["camera"]["name"] == "north"
    assert data["crossings"] == [{"vehicle_id": "y", "track_id": 2, "t_s": 0.31, "frame_index": 2}]
    assert [len(f["objects"]) for f in data["frames"]] == [2, 1]
    assert len(data["camera"]["ground_to_image_homography"]) == 3
