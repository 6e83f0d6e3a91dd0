"""``evaluate detect --dataset``: scores per scene and height band against hand-worked values."""

import json

import cv2
import numpy as np
import pytest
import supervision as sv

from signalsight.cli import main
from signalsight.experiments.evaluate.detection_dataset import (
    check_not_trained_on,
    evaluate_dataset,
    height_bands,
)
from signalsight.vision.detect import load_dataset

SIZE = (120, 160)  # h, w


def _write(tmp_path, images, annotations):
    (tmp_path / "img").mkdir(exist_ok=True)
    for im in images:
        # each image a distinct grey level, so the fake detector knows which one it sees
        grey = np.full((*SIZE, 3), 10 * im["id"], np.uint8)
        cv2.imwrite(str(tmp_path / im["file_name"]), grey)
    data = {
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 1, "name": "car"}, {"id": 4, "name": "bus"}],
        "scenes": [{"name": "x", "split": "test"}, {"name": "y", "split": "test"}],
    }
    (tmp_path / "annotations.json").write_text(json.dumps(data))
    return load_dataset(tmp_path)


class FakeDetector:
    """Returns the boxes listed for the image whose grey level it is shown."""

    config = None

    def __init__(self, per_image):
        self.per_image = per_image

    def detect(self, frame):
        boxes = self.per_image.get(round(float(frame.mean()) / 10), [])
        if not boxes:
            return sv.Detections.empty()
        xyxy = np.array([b[:4] for b in boxes], np.float32)
        return sv.Detections(xyxy=xyxy, confidence=np.array([b[4] for b in boxes], np.float32))


def _box(x, y, w, h, image_id, k, **kw):
    cat = kw.pop("cat", 1)
    return {"id": k, "image_id": image_id, "category_id": cat, "bbox": [x, y, w, h], **kw}


@pytest.fixture
def dataset(tmp_path):
    images = [
        {"id": 1, "file_name": "img/1.png", "width": 160, "height": 120, "scene": "x"},
        {"id": 2, "file_name": "img/2.png", "width": 160, "height": 120, "scene": "y"},
    ]
    annotations = [
        _box(10, 10, 30, 40, 1, 1),  # 40 px tall target (band 32-64)
        _box(60, 10, 60, 80, 1, 2, cat=4),  # 80 px tall bus (band 64-128)
        _box(130, 5, 20, 20, 1, 3),  # 20 px: ignored at min height 32
        _box(0, 100, 160, 20, 1, 4, iscrowd=1),  # ignore region
        _box(20, 20, 40, 50, 2, 5),  # 50 px target in scene y
        _box(100, 20, 40, 50, 2, 6, occluded=True),  # ignored
    ]
    return _write(tmp_path, images, annotations)


def test_scores_per_scene_band_and_class(dataset):
    dets = {
        # image 1: the car found, the bus missed, a hit on the small car (ignored), a box in the
        # crowd region (ignored), a false 40 px box (a false positive of band 32-64)
        1: [
            (10, 10, 40, 50, 0.9),
            (131, 5, 150, 25, 0.8),
            (10, 101, 40, 118, 0.7),
            (125, 40, 145, 80, 0.6),
        ],
        # image 2: the target found, the occluded one found (ignored)
        2: [(20, 20, 60, 70, 0.9), (100, 20, 140, 70, 0.8)],
    }
    rows, _ = evaluate_dataset(lambda: FakeDetector(dets), dataset, min_height_px=32)
    by = {r["scene"]: r for r in rows}
    assert list(by) == ["x", "y", "all"]
    x = by["x"]
    assert (x["n_vehicles"], x["tp"], x["fp"], x["fn"]) == (2, 1, 1, 1)
    assert x["precision"] == 0.5 and x["recall"] == 0.5
    band = {"targets": 1, "precision": 0.5, "recall": 1.0, "ap50": 1.0}
    assert x["by_height_px"]["32-64"] == band
    assert x["by_height_px"]["64-128"]["recall"] == 0.0
    assert x["by_height_px"]["64-128"]["precision"] is None  # no detection of that height
    kinds = {"bus": {"targets": 1, "recall": 0.0}, "car": {"targets": 1, "recall": 1.0}}
    assert x["recall_by_kind"] == kinds
    assert by["y"]["precision"] == 1.0 and by["y"]["recall"] == 1.0
    assert by["all"]["tp"] == 2 and by["all"]["n_vehicles"] == 3


def test_a_lower_min_height_makes_the_small_car_a_target(dataset):
    rows, _ = evaluate_dataset(lambda: FakeDetector({}), dataset, min_height_px=16)
    assert rows[-1]["n_vehicles"] == 4
    assert "16-32" in rows[-1]["by_height_px"]
    assert height_bands(32)[0] == (32, 64.0)


def test_the_bundled_model_is_never_scored_on_its_training_scenes(tmp_path):
    model = tmp_path / "m.onnx"
    model.write_bytes(b"")
    model.with_suffix(".json").write_text(json.dumps({"train": {"real_scenes": ["x"]}}))
    with pytest.raises(ValueError, match=r"scene 'x' was used to train"):
        check_not_trained_on("bundled", {"model": str(model)}, ["x", "y"])
    check_not_trained_on("bundled", {"model": str(model)}, ["y"])
    check_not_trained_on("bgsub", {}, ["x"])


def test_cli_scores_a_dataset_and_refuses_a_missing_one(dataset, capsys, tmp_path):
    assert main(["evaluate", "detect", "--dataset", str(dataset.root), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["scene"] for r in out["results"]] == ["x", "y", "all"]
    assert out["min_height_px"] == 32
    assert main(["evaluate", "detect", "--dataset", str(tmp_path / "none")]) == 2
    assert "annotations.json" in capsys.readouterr().err
    assert main(["evaluate", "detect", "--scenes", "x"]) == 2
    assert "--scenes needs --dataset" in capsys.readouterr().err
