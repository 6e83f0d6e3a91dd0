"""signalsight.vision.io"""

from __future__ import annotations

from signalsight.vision.io.stream import FrameSource, is_stream, shown_source
from signalsight.vision.io.video import (
    COUNTER_CHOICES,
    LINEZONE,
    AnnotatedVideo,
    CountSummary,
    VideoWriter,
    annotate_frame,
    count_video,
    make_counter,
)

__all__ = [
    "COUNTER_CHOICES",
    "LINEZONE",
    "AnnotatedVideo",
    "CountSummary",
    "FrameSource",
    "VideoWriter",
    "annotate_frame",
    "count_video",
    "is_stream",
    "make_counter",
    "shown_source",
]
