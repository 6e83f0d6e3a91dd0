"""YOLO pre- and post-processing shared by the ``darknet`` and ``onnx`` backends, in one import.

This module gathers the public names of the modules that do it, so that
``from signalsight.vision.detect.yolo import ...`` reaches all of them:

- :mod:`signalsight.vision.detect.letterbox`: :func:`letterbox` (a frame into the network's
  input, aspect kept with grey padding, or stretched as Darknet does) and
  :class:`LetterboxTransform` (boxes back to the frame);
- :mod:`signalsight.vision.detect.yolo_decode`: :func:`decode_darknet` (OpenCV-DNN's Darknet
  outputs), :func:`decode_yolo_tensor` and :func:`detect_layout` (ONNX exports, YOLOv5- and
  YOLOv8/11-style);
- :mod:`signalsight.vision.detect.nms`: :func:`nms_vehicles` (class-agnostic NMS where a box
  nested in a better one goes too: one vehicle, one box), :func:`nms_per_class`,
  :func:`make_detections` and :func:`postprocess` (NMS, back to the frame, ``Detections``);
- :mod:`signalsight.vision.detect.class_names`: ``COCO_NAMES``, ``VEHICLE_CLASSES``,
  :func:`load_names`, :func:`vehicle_class_ids`;
- :mod:`signalsight.vision.detect.yolo_options`: :func:`config_options` and the other helpers
  the backends share around their configs.
"""

from __future__ import annotations

from signalsight.vision.detect.class_names import (
    COCO_NAMES,
    VEHICLE_CLASSES,
    load_names,
    vehicle_class_ids,
)
from signalsight.vision.detect.letterbox import (
    PAD_GREY,
    LetterboxTransform,
    letterbox,
    letterbox_transform,
)
from signalsight.vision.detect.nms import (
    NMS_CONTAINMENT,
    check_containment,
    make_detections,
    nms_per_class,
    nms_vehicles,
    postprocess,
)
from signalsight.vision.detect.yolo_decode import decode_darknet, decode_yolo_tensor, detect_layout
from signalsight.vision.detect.yolo_options import config_options

__all__ = [
    "COCO_NAMES",
    "NMS_CONTAINMENT",
    "PAD_GREY",
    "VEHICLE_CLASSES",
    "LetterboxTransform",
    "check_containment",
    "config_options",
    "decode_darknet",
    "decode_yolo_tensor",
    "detect_layout",
    "letterbox",
    "letterbox_transform",
    "load_names",
    "make_detections",
    "nms_per_class",
    "nms_vehicles",
    "postprocess",
    "vehicle_class_ids",
]
