import numpy as np
import pytest

from signalsight.experiments.evaluate.count_scoring import (
    TRUTH_BOXES,
    TRUTH_NOISY,
    TruthDetector,
    truth_box_detections,
)
from signalsight.vision.pipeline import CameraPipeline
from signalsight.vision.render import ObjectTruth
from signalsight.vision.track import create_tracker

FRAME = np.zeros((360, 640, 3), np.uint8)


def make_objects(n, *, x0=0.0, visibility=1.0):
    return [
        ObjectTruth(
            f"v{k}",
            (x0 + 40 * k, 100, x0 + 40 * k + 30, 130),
            (x0 + 40 * k, 100, x0 + 40 * k + 30, 130),
            visibility,
            900,
            20.0,
        )
        for k in range(n)
    ]


def make_detector(name=TRUTH_BOXES, camera="north"):
    return TruthDetector(name, camera, seed=4, min_visibility=0.3)


def test_truth_boxes_detector_returns_the_shown_boxes():
    det = make_detector()
    objs = [*make_objects(3), *make_objects(1, x0=400, visibility=0.2)]
    det.show(objs, 1)
    got = det.detect(FRAME)
    assert np.array_equal(got.xyxy, truth_box_detections(objs, min_visibility=0.3).xyxy)
    assert len(got) == 3  # the 20 % visible vehicle is left out


def test_truth_noisy_detector_is_seeded_by_camera_and_frame():
    a, b, other = (
        make_detector(TRUTH_NOISY),
        make_detector(TRUTH_NOISY),
        make_detector(TRUTH_NOISY, "south"),
    )
    objs = make_objects(12)
    for det in (a, b, other):
        det.show(objs, 5)
    first = a.detect(FRAME)
    assert np.array_equal(first.xyxy, a.detect(FRAME).xyxy)  # same frame, same boxes
    assert np.array_equal(first.xyxy, b.detect(FRAME).xyxy)
    assert not np.array_equal(first.xyxy, other.detect(FRAME).xyxy)
    a.show(objs, 6)
    assert not np.array_equal(first.xyxy, a.detect(FRAME).xyxy)


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        pytest.param(
            lambda: TruthDetector("truth", "n", seed=0, min_visibility=0.3),
            ValueError,
            "truth-boxes, truth-noisy",
            id="unknown-name",
        ),
        pytest.param(
            lambda: make_detector().detect(FRAME),
            RuntimeError,
            "no frame truth",
            id="nothing-shown",
        ),
        pytest.param(
            lambda: make_detector().detect_batch([FRAME, FRAME]),
            ValueError,
            "one frame's truth",
            id="batch-of-two",
        ),
    ],
)
def test_truth_detector_misuse(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_truth_detector_runs_in_the_vision_pipeline():
    det = make_detector()
    pipe = CameraPipeline(det, create_tracker("bytetrack", fps=5.0), [], name="north")
    for k in range(4):
        det.show(make_objects(2, x0=5.0 * k), k + 1)
        result = pipe.process(FRAME, k / 5.0)
    assert sorted(int(i) for i in result.detections.tracker_id) == [0, 1]
    pipe.reset()
    with pytest.raises(RuntimeError, match="no frame truth"):
        det.detect(FRAME)
