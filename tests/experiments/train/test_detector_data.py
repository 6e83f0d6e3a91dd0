"""The detector's training data: zoom, crop and flip move the boxes with the pixels; CenterNet
targets; no benchmark scene can be trained on."""

import json

import cv2
import numpy as np
import pytest

from signalsight.experiments.train.data import Sampler, SourceSet, real_set
from signalsight.experiments.train.model import centernet_targets


def _frame_with_boxes():
    """A grey 200x120 frame with a white box (a target) and a black box (an ignore box)."""
    image = np.full((120, 200, 3), 100, np.uint8)
    image[30:70, 40:90] = 255
    image[80:100, 150:180] = 0
    boxes = np.array([[40, 30, 90, 70], [150, 80, 180, 100]], np.float32)
    return SourceSet([image], [boxes], [np.array([True, False])], ["synthetic"])


@pytest.mark.parametrize("seed", range(12))
def test_boxes_follow_the_pixels_through_zoom_crop_and_flip(seed):
    sampler = Sampler([_frame_with_boxes()], [1.0], (96, 160), zoom=(0.6, 2.5), seed=seed)
    x, boxes, target = sampler.sample()
    assert x.shape == (96, 160, 3) and x.dtype == np.uint8
    for b, is_target in zip(boxes, target, strict=True):
        x1, y1, x2, y2 = np.round(b).astype(int)
        inner = x[y1 + 2 : y2 - 2, x1 + 2 : x2 - 2].astype(float).mean()
        if x2 - x1 > 6 and y2 - y1 > 6:
            # photometric changes scale the grey levels, but white stays above the grey of 100
            # around it and black below: every box still lies on one of the two patches, and a
            # target only on the white one (the black is an ignore box; a white box cut by the
            # window becomes one too)
            around = np.median(x.astype(float))
            assert abs(inner - around) > 20, (seed, b, inner, around)
            if is_target:
                assert inner > around, (seed, b, inner, around)


def test_a_box_cut_by_the_window_is_no_longer_a_target():
    src = _frame_with_boxes()
    # zoom 2.5: the 200 x 120 frame is 2.5x the 160 x 96 input; most windows cut the boxes
    sampler = Sampler([src], [1.0], (96, 160), zoom=(2.5, 2.5), seed=3)
    cut_seen = False
    for _ in range(30):
        _, boxes, target = sampler.sample()
        for b, t in zip(boxes, target, strict=True):
            w, h = b[2] - b[0], b[3] - b[1]
            if t:
                assert w * h >= 0.6 * (50 * 2.5 * 0.8) * (40 * 2.5 * 0.8) - 1
            cut_seen |= not t and w < 50 * 2.5 * 0.8 - 1
    assert cut_seen


def test_targets_put_the_peak_at_the_centre_and_zero_the_ignore_boxes():
    t = centernet_targets(
        [np.array([[16, 16, 48, 40], [0, 48, 24, 64]], np.float32)],
        [np.array([True, False])],
        (64, 64),
        8,
    )
    assert t["heat"][0, 3, 4] == 1.0
    assert np.exp(t["reg"][0, :2, 3, 4]).round(1).tolist() == [32.0, 24.0]
    assert t["weight"][0, 6:8, 0:3].max() == 0.0  # the ignore box: no loss there
    assert t["weight"][0, 0, 7] == 1.0  # background


def test_a_scene_not_marked_for_training_is_refused(tmp_path):
    (tmp_path / "img").mkdir()
    cv2.imwrite(str(tmp_path / "img" / "a.png"), np.zeros((20, 20, 3), np.uint8))
    data = {
        "images": [{"id": 1, "file_name": "img/a.png", "width": 20, "height": 20, "scene": "s"}],
        "annotations": [],
        "scenes": [{"name": "s", "split": "test"}],
    }
    (tmp_path / "annotations.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="only scenes marked 'train'"):
        real_set([tmp_path])
    data["scenes"][0]["split"] = "train"
    (tmp_path / "annotations.json").write_text(json.dumps(data))
    assert len(real_set([tmp_path])) == 1


def test_the_benchmark_cannot_be_trained_on():
    from pathlib import Path

    bench = Path(__file__).resolve().parents[3] / "data" / "real-cameras"
    with pytest.raises(ValueError, match="split='test'"):
        real_set([bench])
