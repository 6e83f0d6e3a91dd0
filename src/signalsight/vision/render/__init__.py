"""signalsight.vision.render"""

from __future__ import annotations

from signalsight.vision.render.background import SKYLINE_DISTANCE_M, render_background
from signalsight.vision.render.conditions import (
    CONDITION_NAMES,
    CONDITIONS,
    Condition,
    get_condition,
    jitter_condition,
    resolve_condition,
)
from signalsight.vision.render.fault_config import FAULT_NAMES, FaultConfig, hard_faults
from signalsight.vision.render.faults import Faults
from signalsight.vision.render.frame import ObjectTruth, RenderedFrame
from signalsight.vision.render.groundtruth import (
    CrossingEvent,
    FrameTruth,
    GroundTruthLog,
    StopLine,
    StopLineCounter,
    mot_line,
    stop_line_of,
)
from signalsight.vision.render.labels import (
    EVAL_SEEDS,
    TRAIN_SEEDS,
    LabelledFrame,
    check_split,
    is_target,
)
from signalsight.vision.render.poses import (
    DEFAULT_HEIGHT_M,
    DEFAULT_LENGTH_M,
    DEFAULT_WIDTH_M,
    VehiclePose,
    queue_poses,
    seeded_color_rgb,
)
from signalsight.vision.render.renderer import Renderer
from signalsight.vision.render.scene import RoadScene, cross_junction
from signalsight.vision.render.vehicles import (
    KIND_SIZES_M,
    VEHICLE_KINDS,
    kind_for_vclass,
    mesh_for,
)

__all__ = [
    "CONDITIONS",
    "CONDITION_NAMES",
    "DEFAULT_HEIGHT_M",
    "DEFAULT_LENGTH_M",
    "DEFAULT_WIDTH_M",
    "EVAL_SEEDS",
    "FAULT_NAMES",
    "KIND_SIZES_M",
    "SKYLINE_DISTANCE_M",
    "TRAIN_SEEDS",
    "VEHICLE_KINDS",
    "Condition",
    "CrossingEvent",
    "FaultConfig",
    "Faults",
    "FrameTruth",
    "GroundTruthLog",
    "LabelledFrame",
    "ObjectTruth",
    "RenderedFrame",
    "Renderer",
    "RoadScene",
    "StopLine",
    "StopLineCounter",
    "VehiclePose",
    "check_split",
    "cross_junction",
    "get_condition",
    "hard_faults",
    "is_target",
    "jitter_condition",
    "kind_for_vclass",
    "mesh_for",
    "mot_line",
    "queue_poses",
    "render_background",
    "resolve_condition",
    "seeded_color_rgb",
    "stop_line_of",
]
