from pathlib import Path

import numpy as np
import pytest

from signalsight.vision.detect import (
    DarknetDetector,
    create_detector,
    darknet_weight_count,
    write_random_weights,
    yolov4_tiny_cfg,
)

# A 64x64 net: conv (BN) -> maxpool to a 2x2 grid -> 1x1 conv with 3 anchors x (5 + 2 classes)
# a 64x64 net: conv (BN) -> maxpool to a 2x2 grid -> 1x1 conv, 3 anchors x (5 + 2 classes)
TINY_CFG = (Path(__file__).parents[2] / "data" / "tiny_yolo.cfg").read_text()
NAMES = ["car", "person"]


def write_tiny(tmp_path, head_bias):
    """The tiny cfg with zero conv weights: every cell's raw output equals ``head_bias``."""
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    weights = tmp_path / "tiny.weights"
    with weights.open("wb") as fh:
        np.array([0, 2, 0], np.int32).tofile(fh)
        np.array([0], np.int64).tofile(fh)
        for arr in (np.zeros(4), np.ones(4), np.zeros(4), np.ones(4), np.zeros(4 * 3 * 9)):
            arr.astype(np.float32).tofile(fh)
        np.asarray(head_bias, np.float32).tofile(fh)
        np.zeros(21 * 4, np.float32).tofile(fh)
    return cfg, weights


def planted_bias():
    b = np.zeros(21)
    b[4], b[5], b[6] = 10.0, 10.0, -10.0  # anchor 0 (16x16): confident car
    b[7 + 4] = b[14 + 4] = -10.0  # anchors 1 and 2: nothing
    return b


def test_planted_raw_output_decodes_to_known_boxes_in_frame_pixels(tmp_path):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    det = DarknetDetector(
        cfg=str(cfg), weights=str(weights), names=NAMES, input_size_px=64, letterbox=False
    )
    d = det.detect(np.full((64, 128, 3), 90, np.uint8))  # stretched 2x horizontally
    # cells of the 2x2 grid centred at (16, 16), (48, 16), ... in the 64x64 input, 16x16 each;
    # back in the 128x64 frame: x doubled
    order = np.lexsort((d.xyxy[:, 0], d.xyxy[:, 1]))
    expect = [[16, 8, 48, 24], [80, 8, 112, 24], [16, 40, 48, 56], [80, 40, 112, 56]]
    np.testing.assert_allclose(d.xyxy[order], expect, atol=0.5)
    assert d.data["class_name"].tolist() == ["car"] * 4
    assert np.all(d.confidence > 0.99)


def test_letterbox_is_the_default_and_maps_boxes_back(tmp_path):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    det = DarknetDetector(cfg=str(cfg), weights=str(weights), names=NAMES, input_size_px=64)
    assert det.config.letterbox is True
    d = det.detect(np.full((64, 128, 3), 90, np.uint8))  # scale 0.5, 16 px grey above and below
    # input cells centred at y 16 and 48 (16x16 boxes) -> frame y (16 - 16) / 0.5 = 0 and 64,
    # clipped to the 64 px frame; x halved back
    order = np.lexsort((d.xyxy[:, 0], d.xyxy[:, 1]))
    expect = [[16, 0, 48, 16], [80, 0, 112, 16], [16, 48, 48, 64], [80, 48, 112, 64]]
    np.testing.assert_allclose(d.xyxy[order], expect, atol=0.5)


def test_batch_equals_single_frames(tmp_path):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    det = DarknetDetector(cfg=str(cfg), weights=str(weights), names=NAMES, input_size_px=64)
    frames = [np.full((64, 64, 3), v, np.uint8) for v in (0, 128, 255)]
    batch = det.detect_batch(frames)
    assert len(batch) == 3
    for f, b in zip(frames, batch, strict=True):
        np.testing.assert_allclose(det.detect(f).xyxy, b.xyxy)


def test_random_weights_load_and_run(tmp_path):
    cfg = tmp_path / "tiny.cfg"
    cfg.write_text(TINY_CFG)
    weights = write_random_weights(cfg, tmp_path / "random.weights", seed=1)
    assert weights.stat().st_size == 20 + 4 * darknet_weight_count(cfg)
    det = create_detector("darknet", cfg=cfg, weights=weights, names=NAMES, input_size_px=64)
    rng = np.random.default_rng(0)
    d = det.detect(rng.integers(0, 256, (90, 160, 3), dtype=np.uint8))
    assert d.xyxy.shape[1] == 4 and "class_name" in d.data
    assert set(d.data["class_name"].tolist()) <= {"car"}


def test_shipped_yolov4_tiny_cfg_sizes_its_weights():
    # the published yolov4-tiny.weights file is 24,251,276 bytes: a 20-byte header + floats
    assert 20 + 4 * darknet_weight_count(yolov4_tiny_cfg()) == 24_251_276


def test_missing_files_are_named(tmp_path):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    with pytest.raises(FileNotFoundError, match=r"nope\.weights"):
        DarknetDetector(cfg=str(cfg), weights=str(tmp_path / "nope.weights"), names=NAMES)
    with pytest.raises(FileNotFoundError, match=r"nope\.cfg"):
        DarknetDetector(cfg=str(tmp_path / "nope.cfg"), weights=str(weights), names=NAMES)
    with pytest.raises(ValueError, match="expected weights"):
        create_detector("darknet")


def test_mismatched_weights_name_both_files(tmp_path):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    weights.write_bytes(weights.read_bytes()[:-40])
    with pytest.raises(ValueError, match=r"tiny\.weights do not match cfg .*tiny\.cfg"):
        DarknetDetector(cfg=str(cfg), weights=str(weights), names=NAMES, input_size_px=64)


def test_names_that_do_not_match_the_cfg_classes(tmp_path):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    with pytest.raises(ValueError, match=r"classes=\[2\] but 80 class names"):
        DarknetDetector(cfg=str(cfg), weights=str(weights), input_size_px=64)


@pytest.mark.parametrize(
    ("frame", "match"),
    [
        pytest.param(np.zeros((64, 64, 3), np.float32), "dtype uint8", id="float"),
        pytest.param(np.zeros((64, 64), np.uint8), "H x W x 3", id="grey"),
        pytest.param(np.zeros((64, 64, 4), np.uint8), "H x W x 3", id="bgra"),
        pytest.param(np.zeros((0, 64, 3), np.uint8), "empty frame", id="empty"),
        pytest.param([[0, 0, 0]], "numpy array", id="list"),
    ],
)
def test_bad_frames(tmp_path, frame, match):
    cfg, weights = write_tiny(tmp_path, planted_bias())
    det = DarknetDetector(cfg=str(cfg), weights=str(weights), names=NAMES, input_size_px=64)
    with pytest.raises(ValueError, match=match):
        det.detect(frame)
