import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from signalsight.vision.detect import OnnxYoloDetector, create_detector

NAMES = ["car", "person", "truck"]
# planted rows in a 64x64 input: cx, cy, w, h, objectness, car, person, truck
ROWS = np.array(
    [
        [32, 32, 20, 10, 0.9, 0.9, 0.05, 0.05],  # car, conf 0.81
        [33, 32, 20, 10, 0.9, 0.6, 0.05, 0.05],  # duplicate car, suppressed by NMS
        [10, 40, 8, 8, 0.9, 0.05, 0.9, 0.05],  # person: not a vehicle
        [50, 20, 8, 16, 1.0, 0.0, 0.0, 0.7],  # truck, conf 0.7
    ],
    np.float32,
)


def constant_model(path, output: np.ndarray, input_shape=(1, 3, 64, 64)):
    """A graph that ignores its image input and emits ``output`` (a Constant)."""
    const = helper.make_node(
        "Constant", [], ["raw"], value=numpy_helper.from_array(output.astype(np.float32))
    )
    ident = helper.make_node("Identity", ["raw"], ["output0"])
    graph = helper.make_graph(
        [const, ident],
        "planted",
        [helper.make_tensor_value_info("images", TensorProto.FLOAT, list(input_shape))],
        [helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(output.shape))],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def v5_tensor():
    return ROWS[None]


def v8_tensor():
    return np.concatenate([ROWS[:, :4], ROWS[:, 5:] * ROWS[:, 4:5]], axis=1).T[None]


# In a 128x64 frame letterboxed into 64x64: scale 0.5, 16 px padding above and below.
EXPECTED_FRAME_BOXES = [[44, 22, 84, 42], [92, 0, 108, 24]]  # (input - pad) / 0.5, clipped


@pytest.mark.parametrize("make", [v5_tensor, v8_tensor], ids=["v5", "v8"])
def test_planted_boxes_come_back_in_frame_pixels(tmp_path, make):
    model = constant_model(tmp_path / "m.onnx", make())
    det = OnnxYoloDetector(model=model, names=NAMES, conf_threshold=0.3)
    assert det.layout == ("v5" if make is v5_tensor else "v8")
    d = det.detect(np.zeros((64, 128, 3), np.uint8))
    np.testing.assert_allclose(d.xyxy, EXPECTED_FRAME_BOXES, atol=1e-4)
    np.testing.assert_allclose(d.confidence, [0.81, 0.7], atol=1e-6)
    assert d.data["class_name"].tolist() == ["car", "truck"]
    assert d.class_id.tolist() == [0, 2]


def test_registered_and_batched(tmp_path):
    model = constant_model(tmp_path / "m.onnx", v8_tensor())
    det = create_detector("onnx", model=str(model), names=NAMES, conf_threshold=0.3)
    out = det.detect_batch([np.zeros((64, 128, 3), np.uint8)] * 3)
    assert [len(d) for d in out] == [2, 2, 2]  # fixed batch 1: run one by one


def test_unknown_output_layout_names_the_shape(tmp_path):
    model = constant_model(tmp_path / "odd.onnx", np.zeros((1, 9, 9), np.float32))
    with pytest.raises(ValueError, match=r"odd\.onnx.*unknown YOLO output layout \[1, 9, 9\]"):
        OnnxYoloDetector(model=model, names=NAMES)
    model = constant_model(tmp_path / "4d.onnx", np.zeros((1, 3, 8, 8), np.float32))
    with pytest.raises(ValueError, match="unknown YOLO output layout"):
        OnnxYoloDetector(model=model, names=NAMES)


def test_names_must_match_the_model(tmp_path):
    model = constant_model(tmp_path / "m.onnx", v5_tensor())
    with pytest.raises(ValueError, match="80 classes"):
        OnnxYoloDetector(model=model)  # COCO names: 85 / 84 expected


def test_missing_and_broken_models(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nope\.onnx"):
        OnnxYoloDetector(model=tmp_path / "nope.onnx", names=NAMES)
    bad = tmp_path / "broken.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError, match=r"broken\.onnx"):
        OnnxYoloDetector(model=bad, names=NAMES)


def test_bad_frames(tmp_path):
    det = OnnxYoloDetector(model=constant_model(tmp_path / "m.onnx", v5_tensor()), names=NAMES)
    with pytest.raises(ValueError, match="dtype uint8"):
        det.detect(np.zeros((64, 64, 3), np.float64))
    with pytest.raises(ValueError, match="empty frame"):
        det.detect(np.zeros((64, 0, 3), np.uint8))
    with pytest.raises(ValueError, match="H x W x 3"):
        det.detect(np.zeros((64, 64, 1), np.uint8))
