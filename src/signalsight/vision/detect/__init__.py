"""Vehicle detectors behind one contract: see :mod:`signalsight.vision.detect.base`."""

from __future__ import annotations

from signalsight.vision.detect.base import (
    Detector,
    backend_names,
    check_frame,
    create_detector,
    operating_threshold,
)
from signalsight.vision.detect.bgsub import BgSubConfig, BgSubDetector
from signalsight.vision.detect.bundled import (
    BundledConfig,
    BundledDetector,
    decode_centernet,
    default_model_path,
    fit_to_input,
)
from signalsight.vision.detect.class_names import COCO_NAMES, load_names, vehicle_class_ids
from signalsight.vision.detect.darknet import (
    DarknetConfig,
    DarknetDetector,
    darknet_weight_count,
    write_random_weights,
    yolov4_tiny_cfg,
)
from signalsight.vision.detect.dataset import DetectionDataset, LabelledImage, load_dataset
from signalsight.vision.detect.evaluate import (
    MetricsAccumulator,
    average_precision,
    best_f1_threshold,
    box_iou,
    match_frame,
    precision_recall_curve,
)
from signalsight.vision.detect.letterboxing import LetterboxTransform, letterbox
from signalsight.vision.detect.nms import nms_per_class, nms_vehicles, postprocess
from signalsight.vision.detect.onnx_yolo import OnnxYoloConfig, OnnxYoloDetector
from signalsight.vision.detect.yolo_decode import decode_darknet, decode_yolo_tensor, detect_layout

__all__ = [
    "COCO_NAMES",
    "BgSubConfig",
    "BgSubDetector",
    "BundledConfig",
    "BundledDetector",
    "DarknetConfig",
    "DarknetDetector",
    "DetectionDataset",
    "Detector",
    "LabelledImage",
    "LetterboxTransform",
    "MetricsAccumulator",
    "OnnxYoloConfig",
    "OnnxYoloDetector",
    "average_precision",
    "backend_names",
    "best_f1_threshold",
    "box_iou",
    "check_frame",
    "create_detector",
    "darknet_weight_count",
    "decode_centernet",
    "decode_darknet",
    "decode_yolo_tensor",
    "default_model_path",
    "detect_layout",
    "fit_to_input",
    "letterbox",
    "load_dataset",
    "load_names",
    "match_frame",
    "nms_per_class",
    "nms_vehicles",
    "operating_threshold",
    "postprocess",
    "precision_recall_curve",
    "vehicle_class_ids",
    "write_random_weights",
    "yolov4_tiny_cfg",
]
