"""One vehicle is one box: class-agnostic NMS over the vehicle classes, and the bundled
detector's NMS through ``sv.Detections.with_nms`` (no deprecation warnings)."""

import warnings
from pathlib import Path

import numpy as np
import pytest

from signalsight.vision.detect import (
    COCO_NAMES,
    BundledDetector,
    DarknetConfig,
    OnnxYoloConfig,
    create_detector,
    decode_centernet,
    letterbox,
    nms_per_class,
    nms_vehicles,
    postprocess,
)

CAR, TRUCK, BUS = COCO_NAMES.index("car"), COCO_NAMES.index("truck"), COCO_NAMES.index("bus")

# What YOLOv3-Tiny gave the parked pickup in Darknet's dog.jpg (stretched to 416x416, frame px):
# a car box and, entirely inside it, a truck box (IoU 0.34: under any usual NMS threshold).
PICKUP = np.array([[466, 82, 686, 171], [530, 94, 630, 161]], np.float64)
PICKUP_CONF = np.array([0.725, 0.582])
PICKUP_CLS = np.array([CAR, TRUCK])


def test_a_car_box_with_a_truck_box_inside_is_one_vehicle_with_the_best_class():
    assert nms_vehicles(PICKUP, PICKUP_CONF, PICKUP_CLS, 0.45).tolist() == [0]
    # the better box decides the class, whichever it is
    assert nms_vehicles(PICKUP, PICKUP_CONF[::-1], PICKUP_CLS, 0.45).tolist() == [1]


def test_class_aware_option_keeps_both_like_before():
    kept = nms_vehicles(PICKUP, PICKUP_CONF, PICKUP_CLS, 0.45, class_agnostic=False)
    assert kept.tolist() == [0, 1]
    old = nms_per_class(PICKUP, PICKUP_CONF, PICKUP_CLS, 0.45)
    assert old.tolist() == [0, 1]


def test_overlapping_boxes_of_two_classes_merge_by_iou_without_containment():
    boxes = np.array([[0, 0, 100, 50], [5, 2, 104, 52]], float)  # IoU ~0.87, neither nested
    conf, cls = np.array([0.6, 0.8]), np.array([CAR, BUS])
    assert nms_vehicles(boxes, conf, cls, 0.45, containment=None).tolist() == [1]
    assert nms_vehicles(boxes, conf, cls, 0.45, class_agnostic=False).tolist() == [1, 0]


def test_neighbouring_vehicles_stay_separate():
    # two cars queued bumper to bumper, and a car half hidden behind a bus
    boxes = np.array(
        [[0, 0, 40, 20], [36, 0, 76, 20], [100, 0, 160, 40], [140, 10, 180, 30]], float
    )
    conf = np.array([0.9, 0.8, 0.7, 0.6])
    cls = np.array([CAR, CAR, BUS, CAR])
    assert nms_vehicles(boxes, conf, cls, 0.45).tolist() == [0, 1, 2, 3]


def test_class_aware_without_containment_is_nms_per_class():
    rng = np.random.default_rng(3)
    for _ in range(50):
        n = int(rng.integers(1, 30))
        xy = rng.uniform(0, 200, (n, 2))
        boxes = np.concatenate([xy, xy + rng.uniform(5, 60, (n, 2))], axis=1)
        conf = rng.uniform(0.05, 1.0, n)
        cls = rng.choice([CAR, TRUCK, BUS], n)
        new = nms_vehicles(boxes, conf, cls, 0.45, class_agnostic=False, containment=None)
        assert new.tolist() == nms_per_class(boxes, conf, cls, 0.45).tolist()


def test_empty_and_bad_containment():
    assert nms_vehicles(np.zeros((0, 4)), np.zeros(0), np.zeros(0), 0.5).tolist() == []
    with pytest.raises(ValueError, match="nms_containment must be in"):
        nms_vehicles(PICKUP, PICKUP_CONF, PICKUP_CLS, 0.45, containment=1.5)


def test_postprocess_keeps_the_best_box_and_its_class_name():
    frame = np.zeros((576, 768, 3), np.uint8)
    _, t = letterbox(frame, 416, keep_aspect=False)
    xyxy_in = PICKUP * np.array([t.scale_x, t.scale_y, t.scale_x, t.scale_y])
    d = postprocess(xyxy_in, PICKUP_CONF, PICKUP_CLS, t, COCO_NAMES, 0.45)
    assert len(d) == 1
    assert d.data["class_name"].tolist() == ["car"] and d.class_id.tolist() == [CAR]
    np.testing.assert_allclose(d.xyxy, PICKUP[:1], atol=1e-3)
    both = postprocess(xyxy_in, PICKUP_CONF, PICKUP_CLS, t, COCO_NAMES, 0.45, class_agnostic=False)
    assert both.data["class_name"].tolist() == ["car", "truck"]


def test_config_defaults_and_validation(tmp_path):
    c = DarknetConfig(weights="w")
    assert c.letterbox and c.class_agnostic_nms and c.nms_containment == 0.9
    o = OnnxYoloConfig(model="m")
    assert o.class_agnostic_nms and o.nms_containment == 0.9
    assert DarknetConfig(weights="w", nms_containment=None).nms_containment is None
    for bad in (0.0, 1.5, True, "x"):
        with pytest.raises(ValueError, match="nms_containment"):
            DarknetConfig(weights="w", nms_containment=bad)
        with pytest.raises(ValueError, match="nms_containment"):
            OnnxYoloConfig(model="m", nms_containment=bad)


# --- end to end through the darknet and onnx backends, with planted outputs --------------------

# a 64x64 net: conv (BN) -> maxpool to a 2x2 grid -> 1x1 conv, 3 anchors x (5 + 2 classes)
TINY_CFG = (Path(__file__).parents[2] / "data" / "tiny_yolo.cfg").read_text()
TINY_NAMES = ["car", "truck"]


def write_tiny(tmp_path):
    """Zero conv weights, so every cell's raw output is the head's bias: anchor 0 (16x16) a sure
    car, anchor 2 (48x48, around it) a truck at 0.5, anchor 1 nothing."""
    bias = np.zeros(21)
    bias[4], bias[5], bias[6] = 10.0, 10.0, -10.0
    bias[7 + 4] = -10.0
    bias[14 + 4], bias[14 + 5], bias[14 + 6] = 10.0, -10.0, 0.0
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    weights = tmp_path / "tiny.weights"
    with weights.open("wb") as fh:
        np.array([0, 2, 0], np.int32).tofile(fh)
        np.array([0], np.int64).tofile(fh)
        for arr in (np.zeros(4), np.ones(4), np.zeros(4), np.ones(4), np.zeros(4 * 3 * 9)):
            arr.astype(np.float32).tofile(fh)
        bias.astype(np.float32).tofile(fh)
        np.zeros(21 * 4, np.float32).tofile(fh)
    return cfg, weights


def test_darknet_gives_one_box_per_vehicle_and_can_go_back_to_class_aware(tmp_path):
    cfg, weights = write_tiny(tmp_path)
    common = {"cfg": cfg, "weights": weights, "names": TINY_NAMES, "input_size_px": 64}
    frame = np.full((64, 64, 3), 90, np.uint8)
    d = create_detector("darknet", **common).detect(frame)
    assert len(d) == 4 and d.data["class_name"].tolist() == ["car"] * 4  # one per grid cell
    aware = create_detector(
        "darknet", **common, class_agnostic_nms=False, nms_containment=None
    ).detect(frame)
    assert sorted(aware.data["class_name"].tolist()) == ["car"] * 4 + ["truck"] * 4


def test_onnx_gives_one_box_per_vehicle(tmp_path):
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    names = ["car", "person", "truck"]
    rows = np.array(  # v5 layout in a 64x64 input: cx, cy, w, h, objectness, car, person, truck
        [[32, 32, 40, 20, 0.9, 0.8, 0.0, 0.1], [32, 32, 20, 12, 0.9, 0.1, 0.0, 0.7]], np.float32
    )[None]
    const = helper.make_node("Constant", [], ["output0"], value=numpy_helper.from_array(rows))
    graph = helper.make_graph(
        [const],
        "planted",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 64, 64])],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(rows.shape))],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    path = tmp_path / "m.onnx"
    onnx.save(model, str(path))
    frame = np.zeros((64, 64, 3), np.uint8)
    d = create_detector("onnx", model=str(path), names=names).detect(frame)
    assert d.data["class_name"].tolist() == ["car"]
    aware = create_detector(
        "onnx", model=str(path), names=names, class_agnostic_nms=False, nms_containment=None
    ).detect(frame)
    assert aware.data["class_name"].tolist() == ["car", "truck"]


# --- bundled: no deprecation warnings ----------------------------------------------------------


def test_bundled_nms_emits_no_warning():
    heat = np.zeros((1, 8, 8), np.float32)
    heat[0, 2, 2], heat[0, 2, 3], heat[0, 6, 6] = 0.9, 0.8, 0.7  # two overlapping, one apart
    box = np.zeros((4, 8, 8), np.float32)
    box[:2] = np.log(16.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = decode_centernet(
            heat,
            box,
            scale=1.0,
            frame_hw=(32, 32),
            stride=4,
            score_threshold=0.3,
            nms_iou=0.7,
            max_detections=10,
        )
    # centres 4 px apart, 16 px boxes: IoU 0.6, under 0.7: both stay; the third is apart
    assert [round(float(c), 2) for c in d.confidence] == [0.9, 0.8, 0.7]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = decode_centernet(
            heat,
            box,
            scale=1.0,
            frame_hw=(32, 32),
            stride=4,
            score_threshold=0.3,
            nms_iou=0.5,
            max_detections=10,
        )
    assert [round(float(c), 2) for c in d.confidence] == [0.9, 0.7]


def test_bundled_detection_on_a_frame_emits_no_deprecation_warning():
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (360, 640, 3), dtype=np.uint8)
    frame[150:220, 200:330] = (40, 40, 200)  # a red block on noise
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        det = BundledDetector(score_threshold=0.05)  # low: some boxes reach the NMS
        d = det.detect(frame)
        det.detect_batch([frame, frame[::-1].copy()])
    assert d.xyxy.shape[1] == 4
