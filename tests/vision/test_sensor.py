"""The vision sensor: frames in, counts per lane out, through the Sensor contract."""

from __future__ import annotations

import numpy as np
import pytest
import supervision as sv

from signalsight.traffic.measurements import Sensor
from signalsight.vision.count import Crossing
from signalsight.vision.pipeline import FrameResult
from signalsight.vision.sensor import CameraFrames, VisionConfig, VisionSensor


def _img() -> np.ndarray:
    return np.zeros((36, 64, 3), np.uint8)


def _crossing(lane: str, t: float, vehicles: int = 1) -> Crossing:
    return Crossing(lane=lane, tracker_id=1, t_s=t, vehicles=vehicles)


class ScriptedPipeline:
    """Stands in for a JunctionPipeline: crossings per (camera, frame time) from a script."""

    def __init__(self, script: dict[tuple[str, float], int]) -> None:
        self.script = script
        self.detector = type("D", (), {"busy_s": 0.0})()
        self.seen: list[float] = []
        self.resets = 0

    def process(self, frames, t_s):
        self.seen.append(t_s)
        out = {}
        for name in frames:
            n = self.script.get((name, t_s), 0)
            crossings = tuple(_crossing(name, t_s) for _ in range(n))
            out[name] = FrameResult(t_s, sv.Detections.empty(), crossings)
        return out

    def reset(self) -> None:
        self.resets += 1


def _frames(t: float, index: int, names=("north", "south")) -> CameraFrames:
    return CameraFrames(t, index, tuple(names), tuple(_img() for _ in names))


def test_counts_per_lane_between_reads_and_totals():
    pipe = ScriptedPipeline({("north", 0.2): 1, ("south", 0.4): 2, ("north", 0.6): 1})
    sensor = VisionSensor(pipe, {"north": "Lne", "south": "Lse"})
    assert isinstance(sensor, Sensor)
    first = sensor.read(0.0)
    assert dict(first.counts) == {"Lne": 0, "Lse": 0}
    for i, t in enumerate((0.2, 0.4), start=1):
        sensor.push(_frames(t, i))
    m = sensor.read(0.4)
    assert (m.since_s, m.t_s) == (0.0, 0.4)
    assert dict(m.counts) == {"Lne": 1, "Lse": 2}
    sensor.push(_frames(0.6, 3))
    assert dict(sensor.read(0.6).counts) == {"Lne": 1, "Lse": 0}
    assert sensor.totals == {"Lne": 2, "Lse": 2}
    assert sensor.timings.frames == 6


def test_merged_box_crossing_counts_its_vehicles():
    class Two(ScriptedPipeline):
        def process(self, frames, t_s):
            return {
                n: FrameResult(t_s, sv.Detections.empty(), (_crossing(n, t_s, 2),)) for n in frames
            }

    sensor = VisionSensor(Two({}), {"north": "Lne"})
    sensor.push(_frames(0.2, 1, names=("north",)))
    assert sensor.totals == {"Lne": 2}


def test_reset_clears_counts_and_the_pipeline():
    pipe = ScriptedPipeline({("north", 0.2): 1})
    sensor = VisionSensor(pipe, {"north": "Lne"})
    sensor.push(_frames(0.2, 1, names=("north",)))
    sensor.reset()
    assert sensor.totals == {"Lne": 0}
    assert pipe.resets == 2  # construction and reset


def test_rejects_anything_but_pixels_and_bad_times():
    sensor = VisionSensor(ScriptedPipeline({}), {"north": "Lne"})
    with pytest.raises(TypeError, match="pixels only"):
        sensor.push({"north": _img()})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown camera"):
        sensor.push(_frames(0.2, 1, names=("east",)))
    sensor.push(_frames(0.4, 1, names=("north",)))
    with pytest.raises(ValueError, match="backwards"):
        sensor.push(_frames(0.2, 2, names=("north",)))
    with pytest.raises(ValueError, match="at least one counter"):
        VisionSensor(ScriptedPipeline({}), {})


def test_camera_frames_validation():
    with pytest.raises(ValueError, match="one image per camera"):
        CameraFrames(0.0, 1, ("a", "b"), (_img(),))
    with pytest.raises(ValueError, match="uint8"):
        CameraFrames(0.0, 1, ("a",), (np.zeros((4, 4, 3), np.float32),))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"fps": 0.0}, "fps"), ({"width_px": 8}, "width_px"), ({"height_px": 10.5}, "height_px")],
)
def test_vision_config_rejects_bad_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VisionConfig(**kwargs)
