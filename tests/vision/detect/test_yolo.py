import numpy as np
import pytest

from signalsight.vision.detect import (
    COCO_NAMES,
    decode_darknet,
    decode_yolo_tensor,
    detect_layout,
    letterbox,
    load_names,
    nms_per_class,
    postprocess,
    vehicle_class_ids,
)

NAMES = ("car", "person", "truck")


def test_letterbox_pads_and_its_inverse_maps_boxes_back():
    frame = np.zeros((300, 600, 3), np.uint8)
    frame[100:200, 150:300] = 255
    img, t = letterbox(frame, 320)
    assert img.shape == (320, 320, 3)
    assert (t.scale_x, t.pad_x_px, t.pad_y_px) == (pytest.approx(320 / 600), 0, 80)
    ys, xs = np.nonzero(img[..., 0] == 255)
    box_in = np.array([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]], float)
    np.testing.assert_allclose(t.to_frame(box_in), [[150, 100, 300, 200]], atol=2.0)
    assert int(img[10, 10, 0]) == 114  # grey padding


def test_stretch_inverse_uses_separate_scales():
    img, t = letterbox(np.zeros((180, 640, 3), np.uint8), 416, keep_aspect=False)
    assert img.shape == (416, 416, 3)
    np.testing.assert_allclose(t.to_frame([[0, 208, 208, 416]]), [[0, 90, 320, 180]])


def test_inverse_clips_to_the_frame():
    _, t = letterbox(np.zeros((100, 200, 3), np.uint8), 64)
    out = t.to_frame([[-10, -10, 80, 80]])
    assert out.min() >= 0 and out[0, 2] <= 200 and out[0, 3] <= 100


def test_decode_darknet_planted_rows():
    # cx, cy, w, h (fractions of a 100x50 input), objectness, class scores (already x obj)
    out = np.array(
        [
            [0.5, 0.5, 0.2, 0.4, 0.9, 0.8, 0.1, 0.0],  # car 0.8 at (40..60, 15..35)
            [0.1, 0.1, 0.1, 0.1, 0.9, 0.0, 0.9, 0.0],  # person: not a vehicle
            [0.8, 0.2, 0.1, 0.2, 0.9, 0.0, 0.0, 0.1],  # truck below threshold
        ],
        np.float32,
    )
    keep = vehicle_class_ids(NAMES)
    xyxy, conf, cls = decode_darknet(
        [out[:1], out[1:]], (100, 50), n_classes=3, conf_threshold=0.25, keep_ids=keep
    )
    np.testing.assert_allclose(xyxy, [[40, 15, 60, 35]], atol=1e-5)
    np.testing.assert_allclose(conf, [0.8])
    assert cls.tolist() == [0]


def test_decode_darknet_wrong_width_names_the_shape():
    with pytest.raises(ValueError, match=r"\[N, 8\].*\[4, 6\]"):
        decode_darknet([np.zeros((4, 6))], (64, 64), n_classes=3, conf_threshold=0.1)


def test_v5_and_v8_tensors_decode_to_the_same_boxes():
    rows = np.array(
        [
            # cx, cy, w, h (input px), obj, car, person, truck
            [50, 40, 20, 10, 0.9, 0.9, 0.1, 0.0],
            [10, 10, 4, 4, 0.8, 0.1, 0.9, 0.1],
            [80, 60, 10, 30, 1.0, 0.0, 0.0, 0.7],
        ],
        np.float32,
    )
    v5 = rows[None]
    v8 = np.concatenate([rows[:, :4], rows[:, 5:] * rows[:, 4:5]], axis=1).T[None]
    assert detect_layout(v5.shape, 3) == "v5" and detect_layout(v8.shape, 3) == "v8"
    keep = vehicle_class_ids(NAMES)
    for tensor in (v5, v8):
        xyxy, conf, cls = decode_yolo_tensor(tensor, n_classes=3, conf_threshold=0.3, keep_ids=keep)
        np.testing.assert_allclose(xyxy, [[40, 35, 60, 45], [75, 45, 85, 75]], atol=1e-5)
        np.testing.assert_allclose(conf, [0.81, 0.7], atol=1e-6)
        assert cls.tolist() == [0, 2]


@pytest.mark.parametrize(
    "shape",
    [
        pytest.param((1, 9, 9), id="no-match"),
        pytest.param((1, 3, 7, 8), id="four-dims"),
        pytest.param((8,), id="one-dim"),
    ],
)
def test_unknown_layout_names_the_shape(shape):
    with pytest.raises(ValueError, match=r"unknown YOLO output layout"):
        detect_layout(shape, 3)


def test_nms_is_class_aware_and_sorted():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [0, 0, 10, 10], [50, 50, 60, 60]], float)
    conf = np.array([0.6, 0.9, 0.8, 0.7])
    cls = np.array([2, 2, 7, 2])
    keep = nms_per_class(boxes, conf, cls, 0.5)
    assert keep.tolist() == [1, 2, 3]  # box 0 suppressed by box 1 (same class, IoU 0.82)
    assert nms_per_class(boxes, conf, np.array([2, 2, 2, 2]), 0.5).tolist() == [1, 3]
    assert nms_per_class(np.zeros((0, 4)), np.zeros(0), np.zeros(0), 0.5).tolist() == []


def test_postprocess_returns_frame_boxes_with_names():
    frame = np.zeros((200, 400, 3), np.uint8)
    _, t = letterbox(frame, 200)  # scale 0.5, pad y 50
    xyxy = np.array([[50, 75, 100, 100], [52, 75, 100, 100]], np.float32)
    d = postprocess(xyxy, np.array([0.9, 0.5], np.float32), np.array([0, 0]), t, NAMES, 0.45)
    assert len(d) == 1
    np.testing.assert_allclose(d.xyxy, [[100, 50, 200, 100]])
    assert d.data["class_name"].tolist() == ["car"]


def test_names_and_vehicle_classes(tmp_path):
    assert [COCO_NAMES[i] for i in vehicle_class_ids(COCO_NAMES)] == [
        "car", "motorbike", "bus", "truck",
    ]  # fmt: skip
    f = tmp_path / "my.names"
    f.write_text("person\nCar\n\nlorry\n")
    names = load_names(f)
    assert names == ("person", "Car", "lorry")
    assert vehicle_class_ids(names, ["lorry", "car"]).tolist() == [1, 2]
    with pytest.raises(ValueError, match="none of the classes"):
        vehicle_class_ids(("person", "dog"))
    with pytest.raises(FileNotFoundError, match=r"missing\.names"):
        load_names(tmp_path / "missing.names")
