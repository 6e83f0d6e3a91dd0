"""The labelled-dataset format (COCO JSON with scenes, ignore regions, clips) and its checks."""

import json

import cv2
import numpy as np
import pytest

from signalsight.vision.detect import load_dataset


def make_dataset(tmp_path, images=None, annotations=None, scenes=None, write_images=True):
    """A tiny COCO dataset on disk: two 64x48 images of scene 'a' and one of 'b'."""
    images = images or [
        {"id": 1, "file_name": "img/a1.png", "width": 64, "height": 48, "scene": "a"},
        {"id": 2, "file_name": "img/a2.png", "width": 64, "height": 48, "scene": "a"},
        {"id": 3, "file_name": "img/b1.png", "width": 64, "height": 48, "scene": "b"},
    ]
    annotations = annotations or [
        {"id": 1, "image_id": 1, "category_id": 1, "bbox": [2, 2, 20, 34], "iscrowd": 0},
        {"id": 2, "image_id": 1, "category_id": 4, "bbox": [30, 10, 30, 10], "iscrowd": 0},
        {"id": 3, "image_id": 1, "category_id": 1, "bbox": [0, 0, 64, 4], "iscrowd": 1},
        {"id": 4, "image_id": 2, "category_id": 1, "bbox": [5, 5, 10, 40], "occluded": True},
    ]
    if write_images:
        (tmp_path / "img").mkdir(exist_ok=True)
        for im in images:
            cv2.imwrite(str(tmp_path / im["file_name"]), np.zeros((48, 64, 3), np.uint8))
    data = {
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 1, "name": "car"}, {"id": 4, "name": "bus"}],
        "scenes": scenes or [{"name": "a", "split": "test"}, {"name": "b", "split": "test"}],
    }
    (tmp_path / "annotations.json").write_text(json.dumps(data))
    return tmp_path


def test_load_reads_boxes_kinds_flags_and_scenes(tmp_path):
    ds = load_dataset(make_dataset(tmp_path))
    assert ds.scene_names == ("a", "b")
    first = ds.images[0]
    assert first.boxes.tolist() == [[2, 2, 22, 36], [30, 10, 60, 20], [0, 0, 64, 4]]
    assert first.kinds == ("car", "bus", "car")
    assert first.crowd.tolist() == [False, False, True]
    targets, index, ignores = first.split(min_height_px=32)
    assert targets.tolist() == [[2, 2, 22, 36]] and index.tolist() == [0]
    assert len(ignores) == 2  # the 10 px bus and the crowd region
    t2, _, ign2 = ds.images[1].split(min_height_px=32)
    assert len(t2) == 0 and len(ign2) == 1  # occluded: ignored, never missed
    assert len(ds.select(("b",)).images) == 1


@pytest.mark.parametrize(
    ("change", "match"),
    [
        pytest.param({"bbox": [2, 2, -5, 10]}, "expected bbox", id="negative-width"),
        pytest.param({"bbox": [60, 2, 20, 10]}, "inside the 64x48", id="outside"),
        pytest.param({"bbox": "2,2,5,5"}, "expected bbox", id="not-a-list"),
    ],
)
def test_bad_boxes_name_the_annotation(tmp_path, change, match):
    bad = [{"id": 9, "image_id": 1, "category_id": 1, "bbox": [1, 1, 5, 5], **change}]
    with pytest.raises(ValueError, match=match):
        load_dataset(make_dataset(tmp_path, annotations=bad))


def test_missing_folder_file_and_image(tmp_path):
    with pytest.raises(ValueError, match=r"annotations\.json"):
        load_dataset(tmp_path / "nope")
    (tmp_path / "annotations.json").write_text("{not json")
    with pytest.raises(ValueError, match="not JSON"):
        load_dataset(tmp_path)
    make_dataset(tmp_path, write_images=False)
    with pytest.raises(ValueError, match="is not there"):
        load_dataset(tmp_path)


def test_unknown_scene_is_refused(tmp_path):
    ds = load_dataset(make_dataset(tmp_path))
    with pytest.raises(ValueError, match="expected some of a, b"):
        ds.select(("c",))


def test_pooled_matches_scores_every_image_and_names_an_unreadable_one(tmp_path):
    import supervision as sv

    ds = load_dataset(make_dataset(tmp_path))

    def detect(frame):  # one box on image 1's 34-px car, one on nothing; the same on every frame
        assert frame.shape == (48, 64, 3)
        boxes = np.array([[2, 2, 22, 36], [40, 30, 50, 40]], float)
        return sv.Detections(xyxy=boxes, confidence=np.array([0.9, 0.3]))

    acc = ds.pooled_matches(detect, min_height_px=32)
    assert (acc.n_frames, acc.n_targets) == (3, 1)
    conf, tp = acc.pooled()
    assert tp.sum() == 1 and (~tp).sum() == 5  # the car once; the empty box on 3, the car box on 2
    assert sorted(conf.tolist()) == [0.3, 0.3, 0.3, 0.9, 0.9, 0.9]
    more = ds.pooled_matches(detect, min_height_px=32, into=acc)
    assert more is acc and acc.n_frames == 6
    (tmp_path / "img" / "b1.png").write_bytes(b"not a png")
    with pytest.raises(ValueError, match=r"b1.png: not an image OpenCV can read"):
        ds.pooled_matches(detect)
