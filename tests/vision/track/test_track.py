import numpy as np
import pytest
import supervision as sv

from signalsight.vision.track import TRACKER_NAMES, TrackerConfig, colour_histograms, create_tracker

FPS = 5.0


def make_detections(boxes, confidence=0.9):
    if not boxes:
        return sv.Detections.empty()
    xyxy = np.array(boxes, dtype=np.float32)
    return sv.Detections(xyxy=xyxy, confidence=np.full(len(xyxy), confidence, np.float32))


def frame_with(boxes_colours, shape=(120, 200)):
    img = np.zeros((*shape, 3), np.uint8)
    for (x1, y1, x2, y2), colour in boxes_colours:
        img[int(y1) : int(y2), int(x1) : int(x2)] = colour
    return img


def two_cars(k):
    """Two cars moving right at 6 px/frame, 60 px apart."""
    return [[10 + 6 * k, 20, 40 + 6 * k, 40], [10 + 6 * k, 70, 40 + 6 * k, 90]]


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_each_tracker_keeps_two_ids_apart(name):
    tracker = create_tracker(name, fps=FPS)
    ids = []
    for k in range(8):
        boxes = two_cars(k)
        frame = frame_with(zip(boxes, [(0, 0, 255), (255, 0, 0)], strict=True))
        out = tracker.update(make_detections(boxes), frame=frame, t_s=k / FPS)
        ids.append(sorted(out.tracker_id.tolist()))
    assert ids[-1] == ids[-2] and len(set(ids[-1])) == 2 and min(ids[-1]) >= 0


@pytest.mark.parametrize("name", TRACKER_NAMES)
def test_track_survives_a_gap_shorter_than_lost_s(name):
    tracker = create_tracker(name, fps=FPS, lost_s=1.0)
    seen = []
    for k in range(12):
        boxes = [] if k in (5, 6) else [[10 + 4 * k, 20, 40 + 4 * k, 40]]
        frame = frame_with([(b, (0, 200, 0)) for b in boxes])
        out = tracker.update(make_detections(boxes), frame=frame, t_s=k / FPS)
        seen.extend(int(i) for i in out.tracker_id if i >= 0)
    assert len(set(seen)) == 1


def test_reset_restarts_ids_and_input_is_not_mutated():
    tracker = create_tracker("bytetrack", fps=FPS)
    det = make_detections([[0, 0, 10, 10]])
    for k in range(3):
        out = tracker.update(det, t_s=k / FPS)
    assert det.tracker_id is None and out.tracker_id.tolist() == [0]
    tracker.reset()
    for k in range(3):
        out = tracker.update(make_detections([[50, 50, 60, 60]]), t_s=k / FPS)
    assert out.tracker_id.tolist() == [0]


def test_lost_buffer_is_seconds_whatever_the_rate():
    assert TrackerConfig(fps=5.0, lost_s=1.0).lost_track_buffer == 30
    assert TrackerConfig(fps=10.0, lost_s=2.0).lost_track_buffer == 60


@pytest.mark.parametrize(("name", "ids"), [("sort", 2), ("deepsort", 1)])
def test_appearance_bridges_a_jump_that_iou_cannot(name, ids):
    # a red car at 8 px/frame jumps 25 px ahead (a dropped frame): IoU with the prediction < 0.1
    tracker = create_tracker(name, fps=FPS)
    xs = [20 + 8 * k for k in range(6)] + [20 + 8 * 5 + 8 + 25 + 8 * k for k in range(4)]
    seen = set()
    for k, x in enumerate(xs):
        box = [x, 30, x + 30, 50]
        frame = frame_with([(box, (0, 0, 255))], shape=(100, 200))
        out = tracker.update(make_detections([box]), frame=frame, t_s=k / FPS)
        seen.update(int(i) for i in out.tracker_id if i >= 0)
    assert len(seen) == ids


def test_colour_histograms_are_normalised():
    img = frame_with([([0, 0, 20, 20], (0, 0, 255))], shape=(40, 40))
    h = colour_histograms(img, np.array([[0, 0, 20, 20], [30, 30, 30, 30]], np.float32))
    assert h[0].sum() == pytest.approx(1.0) and h[1].sum() == 0.0


@pytest.mark.parametrize(
    ("options", "match"),
    [
        pytest.param({"name": "kalman"}, "unknown tracker", id="name"),
        pytest.param({"fps": 0.0}, "fps", id="fps-zero"),
        pytest.param({"fps": -5.0}, "fps", id="fps-negative"),
        pytest.param({"lost_s": -1.0}, "lost_s", id="lost"),
        pytest.param({"min_frames": 0}, "min_frames", id="min-frames"),
    ],
)
def test_bad_config(options, match):
    with pytest.raises(ValueError, match=match):
        TrackerConfig(**options)


def test_deepsort_needs_the_frame_and_times_must_increase():
    with pytest.raises(ValueError, match="frame"):
        create_tracker("deepsort").update(make_detections([[0, 0, 5, 5]]), t_s=0.0)
    tracker = create_tracker("sort")
    tracker.update(make_detections([]), t_s=1.0)
    with pytest.raises(ValueError, match="increase"):
        tracker.update(make_detections([]), t_s=0.5)
