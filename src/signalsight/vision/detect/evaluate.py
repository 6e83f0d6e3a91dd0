"""Detection metrics against ground truth: greedy IoU matching, precision, recall, AP.

Per frame (:func:`match_frame`): detections are taken in descending confidence; each one takes the
unmatched target box with the highest IoU if that IoU is at least ``iou_threshold`` (a true
positive), else it is *ignored* when it lies on an ignore box (a vehicle less than half visible:
IoU >= ``iou_threshold`` with it, or at least half of the detection inside it), else it is a false
positive. Ignored detections count neither way; ignore boxes are never missed.

Over many frames (:class:`MetricsAccumulator`): precision = TP / (TP + FP) and recall = TP / targets
at the detector's own operating point (all the boxes it returns), and AP (:func:`average_precision`)
is the area under the precision-recall curve of the confidence-sorted detections, with VOC's
all-point interpolation (precision made monotone from the right). AP at IoU 0.5 is AP50.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "DetectionMetrics",
    "FrameMatch",
    "MetricsAccumulator",
    "average_precision",
    "best_f1_threshold",
    "box_iou",
    "match_frame",
    "precision_recall_curve",
]


def _boxes(b: object, name: str) -> np.ndarray:
    a = np.asarray(b, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, 4))
    if a.ndim != 2 or a.shape[1] != 4:
        raise ValueError(f"{name}: expected boxes of shape [N, 4] (x1, y1, x2, y2), got {a.shape}")
    return a


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix ``[len(a), len(b)]`` of ``xyxy`` boxes (``x2, y2`` exclusive: width = x2 - x1).

    >>> box_iou(np.array([[0, 0, 10, 10]]), np.array([[5, 0, 15, 10]])).round(3).tolist()
    [[0.333]]
    """
    a, b = _boxes(a, "a"), _boxes(b, "b")
    ix = np.clip(
        np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None
    )
    iy = np.clip(
        np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None
    )
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def _inside_fraction(det: np.ndarray, region: np.ndarray) -> np.ndarray:
    """Fraction of each detection's area inside each region: ``[len(det), len(region)]``."""
    ix = np.clip(
        np.minimum(det[:, None, 2], region[None, :, 2])
        - np.maximum(det[:, None, 0], region[None, :, 0]),
        0,
        None,
    )
    iy = np.clip(
        np.minimum(det[:, None, 3], region[None, :, 3])
        - np.maximum(det[:, None, 1], region[None, :, 1]),
        0,
        None,
    )
    area = np.maximum((det[:, 2] - det[:, 0]) * (det[:, 3] - det[:, 1]), 1e-9)
    return ix * iy / area[:, None]


@dataclass(frozen=True)
class FrameMatch:
    """One frame's matching: the kept detections' confidences, whether each is a true positive,
    the number of targets, how many detections were ignored, which targets were found, and which
    of the given detections (their indices, in the order given) are the false positives."""

    confidence: np.ndarray
    is_tp: np.ndarray
    n_targets: int
    n_ignored: int = 0
    target_found: np.ndarray | None = None
    fp_index: np.ndarray | None = None

    @property
    def tp(self) -> int:
        return int(self.is_tp.sum())

    @property
    def fp(self) -> int:
        return int(len(self.is_tp) - self.is_tp.sum())


def match_frame(
    det_xyxy: object,
    det_confidence: object,
    target_xyxy: object,
    ignore_xyxy: object = (),
    *,
    iou_threshold: float = 0.5,
    count_fp: object = None,
) -> FrameMatch:
    """Greedy matching of one frame's detections to its targets (see the module docstring).

    ``count_fp`` (one bool per detection, default all true): a detection that matches no target
    and is not on an ignore box is a false positive only where this is true, else ignored — how a
    size band is scored: detections of another size that match nothing belong to another band
    (COCO's area ranges do the same).

    >>> m = match_frame([[0, 0, 10, 10], [50, 50, 60, 60]], [0.9, 0.8], [[0, 0, 10, 10]])
    >>> m.is_tp.tolist(), m.n_targets
    ([True, False], 1)
    """
    if not 0.0 < iou_threshold <= 1.0:
        raise ValueError(f"iou_threshold must be in (0, 1], got {iou_threshold}")
    det = _boxes(det_xyxy, "detections")
    conf = np.asarray(det_confidence, dtype=np.float64).reshape(-1)
    if len(conf) != len(det):
        raise ValueError(f"expected one confidence per detection, got {len(conf)} for {len(det)}")
    tgt = _boxes(target_xyxy, "targets")
    ign = _boxes(ignore_xyxy, "ignore boxes")
    fp_ok = np.ones(len(det), bool) if count_fp is None else np.asarray(count_fp, bool).reshape(-1)
    if len(fp_ok) != len(det):
        raise ValueError(f"expected one count_fp flag per detection, got {len(fp_ok)}")
    order = np.argsort(-conf, kind="stable")
    det, conf, fp_ok = det[order], conf[order], fp_ok[order]
    iou = box_iou(det, tgt)
    iou_ign = box_iou(det, ign)
    inside_ign = _inside_fraction(det, ign) if len(ign) else np.zeros((len(det), 0))
    taken = np.zeros(len(tgt), bool)
    keep_conf, keep_tp, fp_index = [], [], []
    n_ignored = 0
    for i in range(len(det)):
        if len(tgt):
            cand = np.where(taken, -1.0, iou[i])
            j = int(np.argmax(cand))
            if cand[j] >= iou_threshold:
                taken[j] = True
                keep_conf.append(conf[i])
                keep_tp.append(True)
                continue
        if not fp_ok[i] or (
            len(ign) and (iou_ign[i].max() >= iou_threshold or inside_ign[i].max() >= 0.5)
        ):
            n_ignored += 1
            continue
        keep_conf.append(conf[i])
        keep_tp.append(False)
        fp_index.append(int(order[i]))
    return FrameMatch(
        np.array(keep_conf, float),
        np.array(keep_tp, bool),
        len(tgt),
        n_ignored,
        taken,
        np.array(fp_index, int),
    )


def average_precision(confidence: np.ndarray, is_tp: np.ndarray, n_targets: int) -> float:
    """VOC all-point interpolated AP of detections pooled over frames (NaN without targets).

    >>> average_precision(np.array([0.9, 0.8, 0.7]), np.array([True, False, True]), 2)
    0.8333333333333333
    """
    if n_targets <= 0:
        return math.nan
    conf = np.asarray(confidence, float)
    tp = np.asarray(is_tp, bool)
    if len(conf) == 0:
        return 0.0
    order = np.argsort(-conf, kind="stable")
    tp = tp[order]
    ctp = np.cumsum(tp)
    cfp = np.cumsum(~tp)
    recall = ctp / n_targets
    precision = ctp / np.maximum(ctp + cfp, 1)
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = np.concatenate([[0.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    steps = np.flatnonzero(mrec[1:] != mrec[:-1])
    return float(np.sum((mrec[steps + 1] - mrec[steps]) * mpre[steps + 1]))


def best_f1_threshold(
    confidence: np.ndarray, is_tp: np.ndarray, n_targets: int
) -> tuple[float, float, float, float]:
    """The confidence threshold with the best F1 over detections pooled from a low threshold, and
    the precision, recall and F1 there: ``(threshold, precision, recall, f1)``.

    One matching serves the whole sweep (:func:`precision_recall_curve`).

    >>> best_f1_threshold(np.array([0.9, 0.8, 0.5, 0.4]), np.array([True, True, False, True]), 4)
    (0.4, 0.75, 0.75, 0.75)
    """
    if n_targets <= 0 or len(np.asarray(confidence)) == 0:
        return math.nan, math.nan, math.nan, math.nan
    conf, precision, recall, last = precision_recall_curve(confidence, is_tp, n_targets)
    f1 = np.where(recall > 0, 2 * precision * recall / np.maximum(precision + recall, 1e-12), 0.0)
    k = int(np.flatnonzero(last)[np.argmax(f1[last])])
    return float(conf[k]), float(precision[k]), float(recall[k]), float(f1[k])


def precision_recall_curve(
    confidence: np.ndarray, is_tp: np.ndarray, n_targets: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Detections pooled from a low threshold, by descending score: ``(score, precision, recall,
    last)``, where element k is what the threshold ``score[k]`` keeps (the first k + 1) and
    ``last[k]`` is true where the next score is lower (a threshold keeps all of a tied score, so
    only those k are thresholds one can set).

    Greedy matching takes detections by descending confidence, so the matches of every higher
    threshold are the first ones of the pooled list: one matching serves the whole sweep.

    >>> s, p, r, last = precision_recall_curve(np.array([0.5, 0.9]), np.array([False, True]), 2)
    >>> s.tolist(), p.tolist(), r.tolist(), last.tolist()
    ([0.9, 0.5], [1.0, 0.5], [0.5, 0.5], [True, True])
    """
    conf = np.asarray(confidence, float)
    tp = np.asarray(is_tp, bool)
    order = np.argsort(-conf, kind="stable")
    conf, tp = conf[order], tp[order]
    ctp = np.cumsum(tp)
    precision = ctp / np.arange(1, len(tp) + 1)
    recall = ctp / n_targets if n_targets > 0 else np.full(len(tp), math.nan)
    last = np.r_[conf[1:] < conf[:-1], True] if len(conf) else np.zeros(0, bool)
    return conf, precision, recall, last


@dataclass(frozen=True)
class DetectionMetrics:
    """Precision, recall (at the detector's operating point) and AP at ``iou_threshold``.

    NaN where undefined: precision without detections, recall and AP without targets.
    """

    precision: float
    recall: float
    ap: float
    n_frames: int
    n_targets: int
    n_detections: int
    tp: int
    fp: int
    n_ignored: int
    iou_threshold: float

    def to_dict(self) -> dict[str, float | int | None]:
        def f(x: float) -> float | None:
            return None if math.isnan(x) else round(x, 4)

        return {
            "precision": f(self.precision),
            "recall": f(self.recall),
            "ap": f(self.ap),
            "n_frames": self.n_frames,
            "n_vehicles": self.n_targets,
            "n_detections": self.n_detections,
            "tp": self.tp,
            "fp": self.fp,
            "fn": self.n_targets - self.tp,
            "n_ignored_detections": self.n_ignored,
        }


@dataclass
class MetricsAccumulator:
    """Pools :class:`FrameMatch` results of many frames into :class:`DetectionMetrics`."""

    iou_threshold: float = 0.5
    _conf: list[np.ndarray] = field(default_factory=list)
    _tp: list[np.ndarray] = field(default_factory=list)
    n_frames: int = 0
    n_targets: int = 0
    n_ignored: int = 0

    def add(self, m: FrameMatch) -> None:
        self._conf.append(m.confidence)
        self._tp.append(m.is_tp)
        self.n_frames += 1
        self.n_targets += m.n_targets
        self.n_ignored += m.n_ignored

    def pooled(self) -> tuple[np.ndarray, np.ndarray]:
        """Every kept detection's confidence and whether it matched, over all frames."""
        conf = np.concatenate(self._conf) if self._conf else np.zeros(0)
        tp = np.concatenate(self._tp) if self._tp else np.zeros(0, bool)
        return conf, tp

    def result(self) -> DetectionMetrics:
        conf = np.concatenate(self._conf) if self._conf else np.zeros(0)
        tp = np.concatenate(self._tp) if self._tp else np.zeros(0, bool)
        n_tp, n_det = int(tp.sum()), len(tp)
        return DetectionMetrics(
            precision=n_tp / n_det if n_det else math.nan,
            recall=n_tp / self.n_targets if self.n_targets else math.nan,
            ap=average_precision(conf, tp, self.n_targets),
            n_frames=self.n_frames,
            n_targets=self.n_targets,
            n_detections=n_det,
            tp=n_tp,
            fp=n_det - n_tp,
            n_ignored=self.n_ignored,
            iou_threshold=self.iou_threshold,
        )
