"""The darknet backend on real weights and a real photo, where they are on this machine.

Never committed (the weights are 35 MB): YOLOv3-Tiny's ``yolov3-tiny.cfg``,
``yolov3-tiny.weights`` and ``coco.names`` in ``$SIGNALSIGHT_YOLOV3_TINY_DIR`` (default
``/work/weights/yolo``), and Darknet's sample photos (Debian's ``darknet`` package) in
``$SIGNALSIGHT_DARKNET_DATA`` (default ``/usr/share/darknet/data``, then
``/work/weights/darknet/usr/share/darknet/data``). Skipped, saying which file is missing,
elsewhere.
"""

import os
from pathlib import Path

import numpy as np
import pytest

from signalsight.vision.detect import create_detector

YOLO_FILES = ("yolov3-tiny.cfg", "yolov3-tiny.weights", "coco.names")


def _yolo_dir() -> Path:
    return Path(os.environ.get("SIGNALSIGHT_YOLOV3_TINY_DIR", "/work/weights/yolo"))


def _data_dir() -> Path | None:
    if "SIGNALSIGHT_DARKNET_DATA" in os.environ:
        return Path(os.environ["SIGNALSIGHT_DARKNET_DATA"])
    for d in ("/usr/share/darknet/data", "/work/weights/darknet/usr/share/darknet/data"):
        if Path(d).is_dir():
            return Path(d)
    return None


@pytest.fixture(scope="module")
def dog_photo() -> np.ndarray:
    cv2 = pytest.importorskip("cv2")
    data = _data_dir()
    if data is None or not (data / "dog.jpg").is_file():
        pytest.skip(
            "Darknet's dog.jpg not found: set SIGNALSIGHT_DARKNET_DATA to the folder holding "
            "it (Debian package darknet: /usr/share/darknet/data)"
        )
    img = cv2.imread(str(data / "dog.jpg"))
    assert img is not None, f"cannot read {data / 'dog.jpg'}"
    return img


@pytest.fixture(scope="module")
def yolov3_tiny() -> dict[str, str]:
    d = _yolo_dir()
    missing = [f for f in YOLO_FILES if not (d / f).is_file()]
    if missing:
        pytest.skip(
            f"YOLOv3-Tiny files {missing} not in {d}: set SIGNALSIGHT_YOLOV3_TINY_DIR to a folder "
            "with yolov3-tiny.cfg, yolov3-tiny.weights and coco.names"
        )
    return {
        "cfg": str(d / YOLO_FILES[0]),
        "weights": str(d / YOLO_FILES[1]),
        "names": str(d / YOLO_FILES[2]),
    }


@pytest.mark.parametrize("letterbox", [True, False], ids=["letterbox", "stretch"])
def test_yolov3_tiny_finds_the_parked_pickup_once(yolov3_tiny, dog_photo, letterbox):
    det = create_detector("darknet", **yolov3_tiny, letterbox=letterbox)
    d = det.detect(dog_photo)
    # one vehicle in dog.jpg (the bicycle is not a kept class): the pickup, top right
    assert len(d) == 1, list(zip(d.data["class_name"], d.confidence, d.xyxy.tolist(), strict=True))
    assert d.data["class_name"][0] in ("car", "truck")
    x1, _, _, y2 = d.xyxy[0]
    assert x1 > 400 and y2 < 250 and d.confidence[0] > 0.5
    # the old class-aware NMS kept a second (truck) box on the same vehicle
    aware = create_detector(
        "darknet",
        **yolov3_tiny,
        letterbox=letterbox,
        class_agnostic_nms=False,
        nms_containment=None,
    ).detect(dog_photo)
    assert len(aware) >= 2


NO_VEHICLE = ("person.jpg", "horses.jpg", "giraffe.jpg", "eagle.jpg", "kite.jpg")


@pytest.mark.parametrize("photo", NO_VEHICLE)
def test_the_bundled_detector_boxes_at_most_one_thing_in_a_photo_without_vehicles(photo):
    """Darknet's sample photos of people, horses, giraffes, an eagle and kites hold no vehicle:
    the shipped model, at its default threshold, may put at most one (false) box on each."""
    cv2 = pytest.importorskip("cv2")
    data = _data_dir()
    if data is None or not (data / photo).is_file():
        pytest.skip(f"Darknet's {photo} not found: set SIGNALSIGHT_DARKNET_DATA (Debian: darknet)")
    d = create_detector("bundled").detect(cv2.imread(str(data / photo)))
    assert len(d) <= 1, list(zip(d.confidence.round(2).tolist(), d.xyxy.tolist(), strict=True))
