"""Vehicle detectors behind one contract: see :mod:`signalsight.vision.detect.base`."""

from signalsight.vision.detect.base import Detector, check_frame, create_detector

__all__ = ["Detector", "check_frame", "create_detector"]
