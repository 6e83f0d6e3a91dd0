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


def _scored(boxes_scores):
    """Detections with a score per box: ``[(box, score), ...]``."""
    if not boxes_scores:
        return sv.Detections.empty()
    xyxy = np.array([b for b, _ in boxes_scores], dtype=np.float32)
    return sv.Detections(xyxy=xyxy, confidence=np.array([s for _, s in boxes_scores], np.float32))


def test_low_boxes_continue_a_confirmed_track_and_start_none():
    """ByteTrack's second stage: a car the detector scores under its threshold for three frames
    keeps its id; a low box with no track under it is not in the output, and starts no track."""
    tracker = create_tracker("bytetrack", fps=FPS)
    tracker.split_at(0.54)
    assert tracker.config.high_confidence == tracker.config.activation_confidence == 0.54
    ghost = ([150, 90, 170, 110], 0.3)  # a low box where no car is, every frame
    ids, ghosts = [], 0
    for k in range(10):
        car = [10 + 6 * k, 20, 40 + 6 * k, 40]
        score = 0.2 if k in (4, 5, 6) else 0.8
        out = tracker.update(_scored([(car, score), ghost]), t_s=k / FPS)
        ids.append([int(i) for i, b in zip(out.tracker_id, out.xyxy, strict=True) if b[0] < 140])
        ghosts += int(sum(b[0] >= 140 for b in out.xyxy))
    confirmed = {i for frame in ids for i in frame if i >= 0}
    assert len(confirmed) == 1, ids
    assert all(frame == [next(iter(confirmed))] for frame in ids[2:]), ids  # the low frames too
    assert ghosts == 0


def test_without_the_split_a_low_car_is_lost_like_before():
    """The same car, the detector's own threshold applied first (no second stage): its track
    is lost in the low frames (what the pipeline did before it asked for low boxes)."""
    tracker = create_tracker("bytetrack", fps=FPS)
    seen = []
    for k in range(10):
        car = [10 + 6 * k, 20, 40 + 6 * k, 40]
        boxes = [] if k in (4, 5, 6) else [(car, 0.8)]
        out = tracker.update(_scored(boxes), t_s=k / FPS)
        seen.append(len(out))
    assert seen[4:7] == [0, 0, 0]


def test_split_at_refuses_what_it_cannot_do():
    for name in ("sort", "ocsort", "deepsort"):
        with pytest.raises(ValueError, match="no second stage"):
            create_tracker(name, fps=FPS).split_at(0.5)
    with pytest.raises(ValueError, match=r"threshold in \(0, 1\]"):
        create_tracker("bytetrack", fps=FPS).split_at(0.0)
    with pytest.raises(ValueError, match="low_confidence"):
        TrackerConfig(low_confidence=1.5)
    assert not TrackerConfig(low_confidence=None).second_stage
    assert not TrackerConfig(name="deepsort").second_stage


@pytest.mark.parametrize(("shift_px", "continued"), [(2, True), (16, False)])
def test_a_low_box_continues_a_track_only_at_iou_half(shift_px, continued):
    """ByteTrack's reference second association: IoU >= 0.5 with the predicted box (a 30 px
    box 2 px off its predicted place: IoU 0.88; 16 px off: IoU 0.30, which the first stage's 0.1
    would still take)."""
    tracker = create_tracker("bytetrack", fps=FPS)
    tracker.split_at(0.54)
    for k in range(4):  # a parked car, confirmed
        out = tracker.update(_scored([([50, 20, 80, 50], 0.9)]), t_s=k / FPS)
    (tid,) = out.tracker_id.tolist()
    assert tid >= 0
    low = ([50 + shift_px, 20, 80 + shift_px, 50], 0.3)
    out = tracker.update(_scored([low]), t_s=4 / FPS)
    assert (out.tracker_id.tolist() == [tid]) is continued
