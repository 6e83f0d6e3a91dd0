import numpy as np
import pytest
import supervision as sv

from signalsight.vision.count import LaneSectors, create_counter
from signalsight.vision.pipeline import CameraPipeline, JunctionPipeline
from signalsight.vision.track import create_tracker

S1 = ((0.0, 0.0), (40.0, 0.0), (40.0, 100.0), (0.0, 100.0))
S2 = ((0.0, 100.0), (40.0, 100.0), (40.0, 160.0), (0.0, 160.0))


class BrightBlobDetector:
    """Boxes around the white pixels of each frame (one blob per frame, for the tests)."""

    name = "blob"
    config = None

    def __init__(self):
        self.batches = []

    def detect(self, frame):
        ys, xs = np.nonzero(frame[:, :, 0] > 200)
        if len(xs) == 0:
            return sv.Detections.empty()
        box = [[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]]
        return sv.Detections(xyxy=np.array(box, np.float32), confidence=np.array([0.9], np.float32))

    def detect_batch(self, frames):
        self.batches.append(len(frames))
        return [self.detect(f) for f in frames]

    def reset(self):
        pass


def frame_with_car(y):
    img = np.zeros((175, 60, 3), np.uint8)
    img[y - 15 : y + 15, 10:30] = 255
    return img


def camera(detector, name="north"):
    counter = create_counter(LaneSectors(name, S1, S2), "paper")
    return CameraPipeline(detector, create_tracker("bytetrack", fps=5.0), [counter], name=name)


def test_camera_pipeline_counts_a_car_driving_through():
    pipe = camera(BrightBlobDetector())
    counts = []
    for k, y in enumerate(range(20, 155, 10)):
        result = pipe.process(frame_with_car(y), k / 5.0)
        counts.append(sum(result.counts().values()))
    assert sum(counts) == 1 and pipe.totals == {"north": 1}
    pipe.reset()
    assert pipe.totals == {"north": 0}


def test_junction_pipeline_batches_the_cameras():
    det = BrightBlobDetector()
    junction = JunctionPipeline({"north": camera(det, "north"), "south": camera(det, "south")})
    for k, y in enumerate(range(20, 155, 10)):
        frames = {"north": frame_with_car(y), "south": frame_with_car(min(150, y + 20))}
        junction.process(frames, k / 5.0)
    assert set(det.batches) == {2} and junction.totals == {"north": 1, "south": 1}


def test_pipeline_bad_input():
    det = BrightBlobDetector()
    with pytest.raises(ValueError, match="share one detector"):
        JunctionPipeline({"a": camera(BrightBlobDetector(), "a"), "b": camera(det, "b")})
    junction = JunctionPipeline({"a": camera(det, "a")})
    with pytest.raises(ValueError, match="expected frames for cameras"):
        junction.process({"b": frame_with_car(50)}, 0.0)
    pipe = camera(det)
    pipe.process(frame_with_car(50), 1.0)
    with pytest.raises(ValueError, match="increase"):
        pipe.process(frame_with_car(50), 1.0)
    with pytest.raises(ValueError, match="uint8"):
        pipe.process(np.zeros((10, 10, 3), np.float32), 2.0)
