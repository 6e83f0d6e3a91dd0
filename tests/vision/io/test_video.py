import cv2
import numpy as np
import pytest
import supervision as sv

from signalsight.vision.count import LaneSectors
from signalsight.vision.io import (
    COUNTER_CHOICES,
    LINEZONE,
    AnnotatedVideo,
    annotate_frame,
    make_counter,
)
from signalsight.vision.pipeline import FrameResult

S1 = ((0.0, 0.0), (40.0, 0.0), (40.0, 30.0), (0.0, 30.0))
S2 = ((0.0, 30.0), (40.0, 30.0), (40.0, 48.0), (0.0, 48.0))
LANE = LaneSectors("north", S1, S2)


def make_tracked(boxes, ids):
    return sv.Detections(
        xyxy=np.array(boxes, np.float32).reshape(-1, 4),
        confidence=np.ones(len(boxes), np.float32),
        class_id=np.zeros(len(boxes), int),
        tracker_id=np.array(ids, int),
    )


@pytest.mark.parametrize(
    ("name", "kind"),
    [
        pytest.param("paper", "LaneCounter", id="paper"),
        pytest.param("robust", "LaneCounter", id="robust"),
        pytest.param(LINEZONE, "LineZoneCounter", id="linezone"),
    ],
)
def test_make_counter_builds_each_choice(name, kind):
    counter = make_counter(LANE, name)
    assert type(counter).__name__ == kind and counter.name == "north"
    assert name in COUNTER_CHOICES


def test_make_counter_refuses_an_unknown_name():
    with pytest.raises(ValueError, match="counter must be one of"):
        make_counter(LANE, "magic")


@pytest.mark.parametrize(
    ("tracked", "changed"),
    [
        pytest.param(sv.Detections.empty(), False, id="no-boxes"),
        pytest.param(make_tracked([(5, 5, 20, 20)], [-1]), False, id="unconfirmed-only"),
        pytest.param(make_tracked([(5, 5, 20, 20)], [3]), True, id="confirmed"),
    ],
)
def test_annotate_frame_draws_on_a_copy(tracked, changed):
    image = np.zeros((48, 64, 3), np.uint8)
    plain = annotate_frame(image, sv.Detections.empty(), [LANE], {"north": 2})
    out = annotate_frame(image, tracked, [LANE], {"north": 2})
    assert not image.any() and out.shape == image.shape and out.any()
    assert (not np.array_equal(out, plain)) is changed


def test_annotated_video_writes_one_file_per_camera(tmp_path):
    paths = {"north": tmp_path / "a" / "n.mp4", "south": tmp_path / "s.mp4"}
    video = AnnotatedVideo(paths, 5.0, {"north": [LANE], "south": [LANE]})
    assert (tmp_path / "a").is_dir()
    result = FrameResult(0.0, make_tracked([(5, 5, 20, 20)], [1]), (), {"north": 0})
    for k in range(3):
        video("north", np.full((48, 64, 3), 40 * k, np.uint8), result)
    video("south", None, result)  # no pixels (detections fed in): nothing to draw
    video.close()
    assert video.written == [paths["north"]] and not paths["south"].exists()
    cap = cv2.VideoCapture(str(paths["north"]))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == 3


def test_annotated_video_bad_input(tmp_path):
    with pytest.raises(ValueError, match="lanes of every camera"):
        AnnotatedVideo({"north": tmp_path / "n.mp4"}, 5.0, {})
    video = AnnotatedVideo({"north": tmp_path / "n.mp4"}, 5.0, {"north": [LANE]})
    result = FrameResult(0.0, sv.Detections.empty())
    with pytest.raises(ValueError, match="no video path for camera 'east'"):
        video("east", np.zeros((48, 64, 3), np.uint8), result)
