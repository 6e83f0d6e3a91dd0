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


class Recorder:
    """An observer that keeps what it is shown."""

    def __init__(self):
        self.calls = []

    def __call__(self, camera, frame, result):
        self.calls.append((camera, frame, result))


def test_camera_observers_see_every_result_in_order_with_running_totals():
    first, second = Recorder(), Recorder()
    order = []
    ordered = [lambda c, f, r: order.append("a"), lambda c, f, r: order.append("b")]
    counter = create_counter(LaneSectors("north", S1, S2), "paper")
    pipe = CameraPipeline(
        BrightBlobDetector(),
        create_tracker("bytetrack", fps=5.0),
        [counter],
        name="north",
        observers=[first, second, *ordered],
    )
    frames = [frame_with_car(y) for y in range(20, 155, 10)]
    results = [pipe.process(f, k / 5.0) for k, f in enumerate(frames)]
    assert [r for _, _, r in first.calls] == results == [r for _, _, r in second.calls]
    assert {c for c, _, _ in first.calls} == {"north"}
    assert all(f is g for (_, f, _), g in zip(first.calls, frames, strict=True))
    assert order == ["a", "b"] * len(frames)
    totals = [r.totals["north"] for r in results]
    assert totals == sorted(totals) and totals[0] == 0 and totals[-1] == 1 == pipe.totals["north"]


def test_a_pipeline_without_counters_only_tracks_and_observers_count():
    seen = Recorder()
    pipe = CameraPipeline(
        BrightBlobDetector(), create_tracker("bytetrack", fps=5.0), [], name="n", observers=[seen]
    )
    counter = create_counter(LaneSectors("n", S1, S2), "paper")
    for k, y in enumerate(range(20, 155, 10)):
        result = pipe.process(frame_with_car(y), k / 5.0)
        counter.update(result.detections, result.t_s)
        assert result.crossings == () and dict(result.totals) == {}
    assert counter.total == 1 and len(seen.calls) == 14


def test_process_detections_reaches_the_observers_without_a_frame():
    seen = Recorder()
    pipe = CameraPipeline(
        BrightBlobDetector(), create_tracker("bytetrack", fps=5.0), [], observers=[seen]
    )
    pipe.process_detections(sv.Detections.empty(), None, 0.0)
    assert seen.calls[0][0] == "camera" and seen.calls[0][1] is None


def test_junction_observers_run_once_every_camera_is_processed():
    det = BrightBlobDetector()
    cams = {"north": camera(det, "north"), "south": camera(det, "south")}
    seen = []

    def observer(name, frame, result):
        # every camera's tracker has already seen this time step
        seen.append((name, result.t_s, {n: p._t_prev for n, p in cams.items()}))

    junction = JunctionPipeline(cams, observers=[observer])
    junction.process({"north": frame_with_car(30), "south": frame_with_car(60)}, 0.0)
    junction.process({"north": frame_with_car(40), "south": frame_with_car(70)}, 0.2)
    assert seen == [
        ("north", 0.0, {"north": 0.0, "south": 0.0}),
        ("south", 0.0, {"north": 0.0, "south": 0.0}),
        ("north", 0.2, {"north": 0.2, "south": 0.2}),
        ("south", 0.2, {"north": 0.2, "south": 0.2}),
    ]


class ScoredBlobDetector(BrightBlobDetector):
    """The blob scored 0.3 (under its 0.5 threshold) in some frames; hands low boxes over
    only when asked (``min_score``), like the bundled model."""

    scores_below_threshold = True
    score_threshold = 0.5

    def __init__(self, low_frames):
        super().__init__()
        self.low_frames = set(low_frames)
        self.asked = []
        self.calls = 0

    def detect_batch(self, frames, *, min_score=None):
        self.asked.append(min_score)
        out = []
        for f in frames:
            d = self.detect(f)
            if self.calls in self.low_frames and len(d):
                d.confidence = np.array([0.3], np.float32)
                if min_score is None or min_score > 0.3:
                    d = sv.Detections.empty()
            out.append(d)
        self.calls += 1
        return out


def test_pipeline_asks_a_scoring_detector_for_the_trackers_low_boxes():
    det = ScoredBlobDetector(low_frames=range(3, 12))
    pipe = camera(det)
    assert pipe.min_score == 0.1 and pipe.tracker.config.high_confidence == 0.5
    for k, y in enumerate(range(20, 155, 10)):
        pipe.process(frame_with_car(y), k / 5.0)
    assert set(det.asked) == {0.1}
    assert pipe.totals == {"north": 1}  # the car was scored low while it crossed


def test_a_detector_that_cannot_score_lower_is_asked_as_before():
    det = ScoredBlobDetector(low_frames=range(3, 12))
    det.scores_below_threshold = False
    pipe = camera(det)
    for k, y in enumerate(range(20, 155, 10)):
        pipe.process(frame_with_car(y), k / 5.0)
    assert pipe.min_score is None and set(det.asked) == {None}
    assert pipe.totals == {"north": 0}  # lost while it was low: what the second stage recovers


def test_sort_has_no_second_stage_in_the_pipeline():
    det = ScoredBlobDetector(low_frames=())
    counter = create_counter(LaneSectors("north", S1, S2), "paper")
    pipe = CameraPipeline(det, create_tracker("sort", fps=5.0), [counter], name="north")
    pipe.process(frame_with_car(20), 0.0)
    assert pipe.min_score is None and det.asked == [None]
