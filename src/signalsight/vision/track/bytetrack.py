"""ByteTrack's second association as its reference code has it, on the ``trackers`` library's
ByteTrack (see :mod:`signalsight.vision.track.tracker` for when a pipeline uses it)."""

from __future__ import annotations

from typing import Any

import numpy as np
import supervision as sv
from trackers import ByteTrackTracker

__all__ = ["SecondStageByteTrack"]


class SecondStageByteTrack(ByteTrackTracker):
    """``trackers``' ByteTrack with the reference code's second association: a low box continues
    a track only at IoU >= ``low_min_iou``, where the library takes ``minimum_iou_threshold`` for
    both stages. (The library associates twice per ``update``, the confident boxes first; the
    tests check the behaviour, so a library that changes this fails them.)"""

    tracker_id = None  # type: ignore[assignment]  # not in the library's own registry
    search_space = None  # type: ignore[assignment]  # not tunable by the library's CLI

    def __init__(self, *, low_min_iou: float, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.low_min_iou = low_min_iou
        self._stage = 0

    def update(
        self,
        detections: sv.Detections,
        frame: np.ndarray | None = None,
        timestamp: float | None = None,
    ) -> sv.Detections:
        self._stage = 0
        return super().update(detections, frame, timestamp)

    def _get_associated_indices(
        self, similarity_matrix: np.ndarray, min_similarity_thresh: float
    ) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        self._stage += 1
        if self._stage == 2:
            min_similarity_thresh = max(min_similarity_thresh, self.low_min_iou)
        return super()._get_associated_indices(similarity_matrix, min_similarity_thresh)
