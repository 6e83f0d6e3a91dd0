import json
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from signalsight.sim.dataset import labelled_frames
from signalsight.vision.detect import (
    BundledConfig,
    BundledDetector,
    MetricsAccumulator,
    create_detector,
    decode_centernet,
    default_model_path,
    fit_to_input,
    match_frame,
)
from signalsight.vision.render import is_target


@pytest.fixture(scope="module")
def detector():
    return BundledDetector()


def _decode(heat, box, **kw):
    args = {
        "scale": 1.0,
        "frame_hw": (64, 64),
        "stride": 4,
        "score_threshold": 0.3,
        "nms_iou": 0.6,
        "max_detections": 10,
    }
    return decode_centernet(heat, box, **{**args, **kw})


def _scenes(folder: str) -> set[str]:
    root = Path(__file__).resolve().parents[3] / "data" / folder
    return {s["name"] for s in json.loads((root / "annotations.json").read_text())["scenes"]}


def test_shipped_model_and_card_are_in_the_package():
    path = default_model_path()
    assert path.is_file()
    assert path.stat().st_size < 6 * 1024 * 1024  # a few MB
    card = json.loads(path.with_suffix(".json").read_text())
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    (inp,) = session.get_inputs()
    # dynamic batch, height and width axes; the card names the default size, a multiple of 32
    assert not any(isinstance(v, int) for v in inp.shape[:3]) and inp.shape[3] == 3
    assert card["input"]["height_px"] % 32 == 0 and card["input"]["width_px"] % 32 == 0
    assert card["classes"] == ["vehicle"]
    assert card["data"]["rendered"]["split"] == "train"
    assert min(card["data"]["rendered"]["scene_seeds"]) >= 1000
    assert 0.0 < card["score_threshold"] < 1.0
    # trained on real scenes, none of which is reported (the benchmark) or used to choose its
    # threshold (the validation scenes)
    trained = set(card["train"]["real_scenes"])
    assert trained
    assert not trained & _scenes("real-cameras")
    assert not trained & _scenes("real-val")
    assert set(card["validation"]["scenes"]) == _scenes("real-val")


def test_create_detector_gives_the_bundled_backend(detector):
    made = create_detector("bundled", score_threshold=0.4)
    assert isinstance(made, BundledDetector)
    assert made.config.score_threshold == 0.4
    assert detector.config == BundledConfig()
    assert detector.model_card is not None
    assert detector.score_threshold == detector.model_card["score_threshold"]


def test_decode_maps_a_peak_back_through_the_letterbox_scale():
    heat = np.zeros((1, 8, 8), np.float32)
    box = np.zeros((4, 8, 8), np.float32)
    heat[0, 2, 3] = 0.8
    box[:, 2, 3] = (np.log(12.0), np.log(6.0), 0.25, 0.75)
    d = _decode(heat, box, scale=0.5, frame_hw=(128, 128))
    # centre (3.25, 2.75) cells = (13, 11) input px = (26, 22) frame px; size 24 x 12 frame px
    assert d.xyxy.tolist() == [[14.0, 16.0, 38.0, 28.0]]
    assert d.class_id.tolist() == [0]
    assert d.data["class_name"].tolist() == ["vehicle"]


def test_decode_threshold_clipping_nms_and_limit():
    heat = np.zeros((1, 8, 8), np.float32)
    box = np.zeros((4, 8, 8), np.float32)
    heat[0, 4, 4], heat[0, 4, 6], heat[0, 0, 0], heat[0, 7, 7] = 0.9, 0.7, 0.5, 0.2
    box[:2] = np.log(16.0)
    d = _decode(heat, box)
    # 16 px boxes 8 px apart: IoU 1/3, kept at nms_iou 0.6, dropped at 0.3; (7,7) under threshold
    assert sorted(d.confidence.tolist()) == pytest.approx([0.5, 0.7, 0.9])
    assert _decode(heat, box, nms_iou=0.3).confidence.tolist() == pytest.approx([0.9, 0.5])
    corner = d.xyxy[np.argmin(d.confidence)]
    assert corner.tolist() == [0.0, 0.0, 8.0, 8.0]  # clipped to the frame
    assert len(_decode(heat, box, max_detections=1)) == 1
    assert len(_decode(heat * 0, box)) == 0


def test_fit_to_input_pads_right_and_bottom():
    img = np.full((180, 320, 3), 7, np.uint8)
    out, scale = fit_to_input(img, (192, 320))
    assert scale == 1.0 and out.shape == (192, 320, 3)
    assert (out[:180] == 7).all() and (out[180:] == 114).all()
    same, _ = fit_to_input(np.zeros((192, 320, 3), np.uint8), (192, 320))
    assert same.shape == (192, 320, 3) and not same.any()


def test_batch_equals_single_frames(detector):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 255, (360, 640, 3), dtype=np.uint8) for _ in range(3)]
    frames.append(np.full((180, 320, 3), 90, np.uint8))
    batch = detector.detect_batch(frames)
    assert len(batch) == 4
    for frame, d in zip(frames, batch, strict=True):
        single = detector.detect(frame)
        np.testing.assert_allclose(d.xyxy, single.xyxy, atol=1e-3)
        assert d.xyxy.dtype == np.float32 and d.confidence.dtype == np.float32
    assert detector.detect_batch([]) == []


def test_min_score_adds_the_boxes_under_the_threshold_for_a_tracker(detector):
    """``detect_batch(frames, min_score=s)`` gives the detector's own boxes and those scored in
    [s, threshold) besides (a tracker's second stage); ``operating_threshold`` finds the card's."""
    from signalsight.vision.detect import operating_threshold

    assert operating_threshold(detector) == detector.score_threshold
    rng = np.random.default_rng(1)
    frames = [rng.integers(0, 255, (360, 640, 3), dtype=np.uint8) for _ in range(2)]
    own = detector.detect_batch(frames)
    low = detector.detect_batch(frames, min_score=0.01)
    extra = 0
    for a, b in zip(own, low, strict=True):
        assert (b.confidence >= 0.01).all()
        high = b.confidence >= detector.score_threshold
        np.testing.assert_allclose(np.sort(b.confidence[high]), np.sort(a.confidence), atol=1e-6)
        extra += int((~high).sum())
    assert extra > 0  # noise frames do score something between 0.01 and the threshold


@pytest.mark.parametrize(
    ("frame", "match"),
    [
        (np.zeros((10, 10, 3), np.float32), "dtype uint8"),
        (np.zeros((10, 10), np.uint8), "H x W x 3"),
        (np.zeros((10, 10, 4), np.uint8), "H x W x 3"),
        (np.zeros((0, 10, 3), np.uint8), "empty frame"),
        ([[0]], "numpy array"),
    ],
)
def test_bad_frames_raise(detector, frame, match):
    with pytest.raises(ValueError, match=match):
        detector.detect(frame)


def test_missing_and_corrupt_model_files_name_the_file(tmp_path):
    missing = tmp_path / "nope.onnx"
    with pytest.raises(OSError, match=r"nope\.onnx"):
        BundledDetector(model=str(missing))
    corrupt = tmp_path / "corrupt.onnx"
    corrupt.write_bytes(b"not an onnx model")
    with pytest.raises(ValueError, match=r"corrupt\.onnx"):
        BundledDetector(model=str(corrupt))


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"score_threshold": 0.0}, "score_threshold"),
        ({"nms_iou": 1.5}, "nms_iou"),
        ({"max_detections": 0}, "max_detections"),
        ({"input_width_px": 322, "stride": 4}, "multiple of the stride"),
        ({"stride": 3}, "power of two"),
        ({"intra_op_threads": 0}, "intra_op_threads"),
    ],
)
def test_bad_config_raises(options, match):
    with pytest.raises(ValueError, match=match):
        BundledConfig(**options)


def test_the_card_gives_the_default_input_and_any_multiple_of_32_runs(detector):
    card = detector.model_card
    assert detector._hw == (card["input"]["height_px"], card["input"]["width_px"])
    frame = np.full((360, 640, 3), 90, np.uint8)
    big = BundledDetector(input_height_px=384, input_width_px=672)
    assert big._hw == (384, 672)
    assert len(big.detect(frame)) == 0  # a flat grey frame holds no vehicle at any size


def test_input_size_not_a_multiple_of_32_is_refused():
    with pytest.raises(ValueError, match="input_height_px must be a multiple of 32, got 250"):
        BundledDetector(input_height_px=250)


def test_a_fixed_size_model_refuses_another_size(tmp_path):
    onnx = pytest.importorskip("onnx")
    m = onnx.load(str(default_model_path()))
    dims = m.graph.input[0].type.tensor_type.shape.dim
    dims[1].dim_value, dims[2].dim_value = 256, 448
    for out in m.graph.output:
        od = out.type.tensor_type.shape.dim
        od[2].dim_value, od[3].dim_value = 32, 56
    fixed = tmp_path / "fixed.onnx"
    onnx.save(m, str(fixed))
    assert BundledDetector(model=str(fixed))._hw == (256, 448)
    with pytest.raises(ValueError, match="expected input N x 288 x 448 x 3"):
        BundledDetector(model=str(fixed), input_height_px=288)


# Regression on a fixed clip of evaluation seeds (never used in training). Tolerance: the shipped
# model measures precision 0.77 / recall 0.68 by day on evaluation seeds 0-1 (docs/detection.md;
# the issue-5 floor of 0.95 is NOT met: its threshold is chosen on real validation frames and it
# misses most vehicles under 16 px); this clip of other seeds must stay above 0.5 for both, so a
# broken decode, letterbox or model file fails while the small-sample spread does not.
@pytest.mark.sumo
@pytest.mark.slow
@pytest.mark.parametrize(("width", "height"), [(640, 360), (320, 192)])
def test_finds_the_planted_vehicles_by_day(detector, width, height):
    acc = MetricsAccumulator()
    for seed in (17, 18):
        frames = labelled_frames(
            seed, "day", split="eval", n_frames=3, fps=1.0, width=width, height=height
        )
        for f in frames:
            d = detector.detect(f.image)
            targets = [o.box_xyxy for o in f.objects if is_target(o, image_height_px=height)]
            ignore = [o.box_xyxy for o in f.objects if not is_target(o, image_height_px=height)]
            acc.add(match_frame(d.xyxy, d.confidence, targets, ignore))
    result = acc.result()
    assert result.n_targets >= 40
    assert result.recall >= 0.5, result
    assert result.precision >= 0.5, result


def test_a_small_frame_runs_at_its_own_size_not_scaled_up(detector):
    default = detector._hw
    assert detector.input_hw_for([(180, 320)]) == (192, 320)
    assert detector.input_hw_for([(180, 320), (100, 100)]) == (192, 320)
    assert detector.input_hw_for([(360, 640)]) == default
    assert detector.input_hw_for([(288, 352)]) == default  # taller than the default: scaled down
    set_size = BundledDetector(input_height_px=default[0], input_width_px=default[1])
    assert set_size.input_hw_for([(180, 320)]) == default  # a size that was asked for is kept
    frame = np.full((180, 320, 3), 90, np.uint8)
    assert len(detector.detect(frame)) == 0
