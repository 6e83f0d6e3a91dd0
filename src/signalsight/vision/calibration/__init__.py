"""signalsight.vision.calibration"""

from __future__ import annotations

from signalsight.vision.calibration.files import (
    calibrate_from_files,
    calibration_overlay,
    calibration_toml,
    draw_calibration,
    load_calibration,
    read_points_file,
)
from signalsight.vision.calibration.from_points import (
    CalibratedLane,
    CameraCalibration,
    calibrate_camera,
    clicked_calibration,
)

__all__ = [
    "CalibratedLane",
    "CameraCalibration",
    "calibrate_camera",
    "calibrate_from_files",
    "calibration_overlay",
    "calibration_toml",
    "clicked_calibration",
    "draw_calibration",
    "load_calibration",
    "read_points_file",
]
