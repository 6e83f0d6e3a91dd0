"""signalsight.vision.approach.view"""

from __future__ import annotations

from signalsight.vision.approach.view import (
    CENTRE_TO_FRONT_M,
    ApproachEstimator,
    LaneRuler,
    lane_ruler,
)

__all__ = ["CENTRE_TO_FRONT_M", "ApproachEstimator", "LaneRuler", "lane_ruler"]
