"""signalsight.vision.track.tracker"""

from __future__ import annotations

from signalsight.vision.track.tracker import (
    TRACKER_NAMES,
    Tracker,
    TrackerConfig,
    colour_histograms,
    create_tracker,
)

__all__ = ["TRACKER_NAMES", "Tracker", "TrackerConfig", "colour_histograms", "create_tracker"]
