"""The vision sensor's detector zones: the hi-res log's detector channels, from pixels only."""

from __future__ import annotations

import numpy as np
import pytest
import supervision as sv

from signalsight.vision.sensor import CameraFrames, ViewZone, VisionSensor

SQUARE = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
FAR = ((50.0, 0.0), (60.0, 0.0), (60.0, 10.0), (50.0, 10.0))


class _Result:
    def __init__(self, boxes: list[tuple[float, float, float, float]]) -> None:
        self.detections = sv.Detections(
            xyxy=np.asarray(boxes, dtype=float).reshape(-1, 4),
            tracker_id=np.arange(len(boxes)),
        )

    def counts(self) -> dict[str, int]:
        return {}


class _Pipeline:
    """Shows each frame's boxes, per camera, as given."""

    def __init__(self, script: dict[float, dict[str, list[tuple[float, float, float, float]]]]):
        self.script = script
        self.cameras = {"north": None, "east": None}
        self.detector = None

    def process(self, images, t_s):
        boxes = self.script.get(t_s, {})
        return {name: _Result(boxes.get(name, [])) for name in images}


def _box(x: float, y: float) -> tuple[float, float, float, float]:
    return (x - 1, y - 1, x + 1, y + 1)


def frames(t: float) -> CameraFrames:
    img = np.zeros((16, 16, 3), dtype=np.uint8)
    return CameraFrames(t, int(t * 5) + 1, ("north", "east"), (img, img))


def test_a_channel_is_on_while_a_box_centre_is_in_its_zone():
    script = {
        0.2: {"north": [_box(5, 5)]},  # in channel 1
        0.4: {"north": [_box(5, 5), _box(55, 5)]},  # channel 2 too
        0.6: {"north": [_box(55, 5)]},  # channel 1 empties
        0.8: {},  # and channel 2
    }
    zones = [
        ViewZone("north", "n_0", SQUARE, "detector", channel=1),
        ViewZone("north", "n_0", FAR, "detector", channel=2),
    ]
    sensor = VisionSensor(_Pipeline(script), {"north": "n_0", "east": "e_0"}, zones=zones)
    got = []
    for t in (0.2, 0.4, 0.6, 0.8):
        sensor.push(frames(t))
        got.append(sensor.take_edges())
    assert got == [[(0.2, 1, True)], [(0.4, 2, True)], [(0.6, 1, False)], [(0.8, 2, False)]]


def test_one_channel_seen_by_two_cameras_is_on_while_either_sees_a_vehicle():
    script = {0.2: {"north": [_box(5, 5)]}, 0.4: {"east": [_box(5, 5)]}, 0.6: {}}
    zones = [
        ViewZone("north", "n_0", SQUARE, "detector", channel=7),
        ViewZone("east", "n_0", SQUARE, "detector", channel=7),
    ]
    sensor = VisionSensor(_Pipeline(script), {"north": "n_0", "east": "e_0"}, zones=zones)
    for t in (0.2, 0.4, 0.6):
        sensor.push(frames(t))
    assert sensor.take_edges() == [(0.2, 7, True), (0.6, 7, False)]


@pytest.mark.parametrize(
    ("kind", "channel"),
    [
        pytest.param("detector", None, id="detector-without-channel"),
        pytest.param("loop", 3, id="loop-with-channel"),
    ],
)
def test_only_a_detector_zone_names_a_channel(kind, channel):
    with pytest.raises(ValueError, match="channel"):
        ViewZone("north", "n_0", SQUARE, kind, channel=channel)
