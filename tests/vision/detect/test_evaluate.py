import math

import numpy as np
import pytest

from signalsight.vision.detect import MetricsAccumulator, average_precision, box_iou, match_frame

GT = [[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10]]


def metrics(frames, iou=0.5):
    acc = MetricsAccumulator(iou)
    for det, conf, gt, ign in frames:
        acc.add(match_frame(det, conf, gt, ign, iou_threshold=iou))
    return acc.result()


def test_perfect():
    m = metrics([(GT, [0.9, 0.8, 0.7], GT, [])] * 2)
    assert (m.precision, m.recall, m.ap, m.tp, m.fp, m.n_targets) == (1.0, 1.0, 1.0, 6, 0, 6)


def test_one_miss():
    m = metrics([(GT[:2], [0.9, 0.8], GT, [])])
    assert m.precision == 1.0 and m.recall == pytest.approx(2 / 3)
    assert m.ap == pytest.approx(2 / 3)


def test_one_false_positive_ranked_last_and_first():
    fp = [[100, 100, 110, 110]]
    last = metrics([(GT + fp, [0.9, 0.8, 0.7, 0.1], GT, [])])
    assert last.precision == 0.75 and last.recall == 1.0 and last.ap == pytest.approx(1.0)
    first = metrics([(GT + fp, [0.5, 0.4, 0.3, 0.9], GT, [])])
    assert first.precision == 0.75 and first.recall == 1.0
    # raw precision at recall 1/3, 2/3, 1 is 0.5, 0.67, 0.75; all-point interpolation takes the
    # best precision at any recall >= r, so 0.75 throughout (not the raw 0.64)
    assert first.ap == pytest.approx(0.75)
    two_fp = metrics([(GT + fp + [[200, 0, 210, 10]], [0.5, 0.4, 0.2, 0.9, 0.3], GT, [])])
    # ranked: FP, TP, TP, FP, TP -> precision 1/2, 2/3 at recall 1/3, 2/3; 3/5 at recall 1
    assert two_fp.ap == pytest.approx(2 / 3 * 2 / 3 + 1 / 3 * 3 / 5)


def test_ignore_region_is_neither_hit_nor_miss():
    ign = [[60, 0, 70, 10]]
    found = metrics([(GT + ign, [0.9, 0.8, 0.7, 0.95], GT, ign)])
    missed = metrics([(GT, [0.9, 0.8, 0.7], GT, ign)])
    for m in (found, missed):
        assert (m.precision, m.recall, m.fp, m.n_targets) == (1.0, 1.0, 0, 3)
    assert found.n_ignored == 1 and missed.n_ignored == 0
    # a detection mostly inside an ignore box (a part of a half-hidden car) is ignored too
    part = metrics([([[60, 0, 64, 10]], [0.9], [], ign)])
    assert part.fp == 0 and part.n_ignored == 1


def test_low_iou_is_a_miss_and_a_false_positive():
    m = metrics([([[5, 0, 15, 10]], [0.9], [[0, 0, 10, 10]], [])])  # IoU 1/3
    assert (m.tp, m.fp, m.recall) == (0, 1, 0.0)
    loose = metrics([([[5, 0, 15, 10]], [0.9], [[0, 0, 10, 10]], [])], iou=0.3)
    assert loose.tp == 1


def test_greedy_matching_takes_one_target_per_detection():
    m = match_frame([[0, 0, 10, 10], [0, 0, 10, 10]], [0.9, 0.8], [[0, 0, 10, 10]])
    assert m.is_tp.tolist() == [True, False]


def test_no_targets_and_no_detections_are_nan_not_zero():
    m = metrics([([], [], [], [])])
    assert math.isnan(m.precision) and math.isnan(m.recall) and math.isnan(m.ap)
    d = m.to_dict()
    assert d["precision"] is None and d["n_vehicles"] == 0
    assert average_precision(np.zeros(0), np.zeros(0, bool), 3) == 0.0


def test_iou_and_bad_shapes():
    assert box_iou(np.array([[0, 0, 10, 10]]), np.array([[0, 0, 10, 10]]))[0, 0] == 1.0
    assert box_iou(np.array([[0, 0, 10, 10]]), np.array([[10, 0, 20, 10]]))[0, 0] == 0.0
    with pytest.raises(ValueError, match=r"\[N, 4\]"):
        match_frame([[0, 0, 10]], [0.5], GT)
    with pytest.raises(ValueError, match="one confidence per detection"):
        match_frame(GT, [0.5], GT)
    with pytest.raises(ValueError, match="iou_threshold"):
        match_frame(GT, [0.5] * 3, GT, iou_threshold=0.0)


def test_the_false_positives_are_named_by_their_index_and_the_curve_is_the_sweep():
    from signalsight.vision.detect import precision_recall_curve

    ign = [[60, 0, 70, 10]]
    det = [[100, 0, 110, 10], GT[0], [60, 0, 70, 10], [5, 0, 15, 10], GT[1]]
    conf = [0.2, 0.9, 0.8, 0.7, 0.6]
    m = match_frame(det, conf, GT, ign)
    assert sorted(m.fp_index.tolist()) == [0, 3]  # not the one on the ignore box
    score, precision, recall, last = precision_recall_curve(m.confidence, m.is_tp, m.n_targets)
    assert score.tolist() == [0.9, 0.7, 0.6, 0.2]
    assert precision.tolist() == pytest.approx([1.0, 0.5, 2 / 3, 0.5])
    assert recall.tolist() == pytest.approx([1 / 3, 1 / 3, 2 / 3, 2 / 3])
    assert last.all()
    for k, threshold in enumerate(score):  # each prefix is what that threshold would score
        keep = np.asarray(conf) >= threshold
        again = match_frame(np.asarray(det)[keep], np.asarray(conf)[keep], GT, ign)
        assert again.tp / (again.tp + again.fp) == pytest.approx(precision[k])
