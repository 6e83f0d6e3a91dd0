"""``onnx``: any YOLO exported to ONNX, through onnxruntime (CPU).

Supported outputs (the first graph output; read from its shape, see
:func:`signalsight.vision.detect.yolo_decode.detect_layout`): YOLOv5-style ``[B, N, 5 + C]``
(centre x, centre y, width, height in input pixels, objectness, class probabilities) and
YOLOv8/11-style ``[B, 4 + C, N]`` (centre, size, class scores). Input: ``[B, 3, H, W]`` float
RGB in [0, 1], letterboxed (Ultralytics' export convention). A fixed batch dimension of 1 means
frames run one by one; a dynamic batch dimension runs :meth:`OnnxYoloDetector.detect_batch` in
one call.

Only the vehicle classes are decoded, and class-agnostic NMS merges the boxes of one vehicle
(:func:`signalsight.vision.detect.nms.nms_vehicles`; ``class_agnostic_nms=False``: class-aware).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import supervision as sv

from signalsight.vision.detect.base import register_detector
from signalsight.vision.detect.class_names import VEHICLE_CLASSES, load_names, vehicle_class_ids
from signalsight.vision.detect.letterboxing import letterbox_frames
from signalsight.vision.detect.nms import NMS_CONTAINMENT, check_containment
from signalsight.vision.detect.yolo_decode import decode_yolo_tensor, detect_layout
from signalsight.vision.detect.yolo_options import (
    check_score_thresholds,
    postprocess_with,
    resolve_config,
)

__all__ = ["OnnxYoloConfig", "OnnxYoloDetector"]


@dataclass(frozen=True)
class OnnxYoloConfig:
    """Settings of the ``onnx`` backend.

    Attributes:
        model: the ``.onnx`` file.
        names: class names: ``None`` (COCO's 80), a ``.names`` file (one a line), or a list.
        input_size_px: input side when the model's input shape is dynamic (else the model's).
        conf_threshold: minimum class confidence.
        nms_iou: IoU above which a lower-confidence box is suppressed.
        classes: class names kept (vehicles by default).
        layout: ``auto`` (from the output shape), ``v5`` or ``v8``.
        letterbox: keep the aspect with grey padding (``False``: stretch).
        class_agnostic_nms: boxes of different kept classes suppress each other, so one vehicle
            is one box with the class of its best box (``False``: class-aware NMS).
        nms_containment: a box with at least this fraction of its area inside a higher-scoring
            box is suppressed too (``None``: IoU only).
        intra_op_num_threads: onnxruntime threads inside one operator (1 = one core).
    """

    model: str
    names: str | tuple[str, ...] | None = None
    input_size_px: int = 640
    conf_threshold: float = 0.25
    nms_iou: float = 0.45
    classes: tuple[str, ...] = field(default=VEHICLE_CLASSES)
    layout: str = "auto"
    letterbox: bool = True
    intra_op_num_threads: int = 1
    class_agnostic_nms: bool = True
    nms_containment: float | None = NMS_CONTAINMENT

    def __post_init__(self) -> None:
        check_containment(self.nms_containment)
        if self.input_size_px <= 0:
            raise ValueError(f"input_size_px must be > 0, got {self.input_size_px}")
        check_score_thresholds(self.conf_threshold, self.nms_iou)
        if self.layout not in ("auto", "v5", "v8"):
            raise ValueError(f"layout must be 'auto', 'v5' or 'v8', got {self.layout!r}")
        if self.intra_op_num_threads < 0:
            raise ValueError(
                f"intra_op_num_threads must be >= 0 (0 = all cores), got "
                f"{self.intra_op_num_threads}"
            )


def _dim(d: object) -> int | None:
    return d if isinstance(d, int) and d > 0 else None


@register_detector("onnx")
class OnnxYoloDetector:
    """A YOLO ONNX model through onnxruntime (see the module docstring).

    Args: the fields of :class:`OnnxYoloConfig` as keywords, or ``config=``.
    """

    name = "onnx"

    def __init__(self, config: OnnxYoloConfig | None = None, **options: object) -> None:
        import onnxruntime as ort

        config = resolve_config(
            OnnxYoloConfig,
            config,
            options,
            required="model",
            missing="onnx backend: expected model=PATH (a YOLO .onnx file)",
            path_keys=("model",),
        )
        path = Path(config.model)
        if not path.is_file():
            raise FileNotFoundError(f"ONNX model not found: {path}")
        so = ort.SessionOptions()
        so.intra_op_num_threads = config.intra_op_num_threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        try:
            self.session = ort.InferenceSession(
                str(path), sess_options=so, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ValueError(f"onnxruntime cannot load {path}: {exc}") from exc
        self._config = config
        self.path = path
        self.names = load_names(config.names)
        self.keep_ids = vehicle_class_ids(self.names, config.classes)
        inp = self.session.get_inputs()[0]
        if len(inp.shape) != 4:
            raise ValueError(f"ONNX model {path}: expected a [B, 3, H, W] input, got {inp.shape}")
        self.input_name = inp.name
        self.fixed_batch = _dim(inp.shape[0])
        h, w = _dim(inp.shape[2]), _dim(inp.shape[3])
        self.input_hw = (h or config.input_size_px, w or config.input_size_px)
        out = self.session.get_outputs()[0]
        self.output_name = out.name
        shape = [_dim(d) for d in out.shape]
        if len(shape) != 3:
            raise ValueError(
                f"ONNX model {path}: unknown YOLO output layout {out.shape}: expected "
                f"[1, N, 5+C] (YOLOv5) or [1, 4+C, N] (YOLOv8/11)"
            )
        self.layout = config.layout
        if config.layout == "auto" and shape[1] is not None and shape[2] is not None:
            try:
                self.layout = detect_layout([1, shape[1], shape[2]], len(self.names))
            except ValueError as exc:
                raise ValueError(f"ONNX model {path}: {exc}") from None

    @property
    def config(self) -> OnnxYoloConfig:
        return self._config

    def reset(self) -> None:
        """Stateless: nothing to clear."""

    def detect(self, frame: np.ndarray) -> sv.Detections:
        return self.detect_batch([frame])[0]

    scores_below_threshold = True  # detect_batch(frames, min_score=...): a tracker's low boxes

    @property
    def score_threshold(self) -> float:
        """The confidence threshold in use (``conf_threshold``)."""
        return float(self._config.conf_threshold)

    def detect_batch(
        self, frames: Sequence[np.ndarray], *, min_score: float | None = None
    ) -> list[sv.Detections]:
        """One session call for all frames when the batch dimension is dynamic, else one each.
        With ``min_score`` under ``conf_threshold``, the boxes scored down to it as well (for a
        tracker's second stage)."""
        if len(frames) == 0:
            return []
        threshold = self._config.conf_threshold
        if min_score is not None:
            threshold = min(threshold, min_score)
        h, w = self.input_hw
        images, transforms = letterbox_frames(frames, (w, h), keep_aspect=self._config.letterbox)
        blobs = [img[..., ::-1].transpose(2, 0, 1) for img in images]
        x = np.ascontiguousarray(np.stack(blobs), dtype=np.float32) / np.float32(255.0)
        if self.fixed_batch is not None and self.fixed_batch != len(frames):
            outs = [
                self.session.run([self.output_name], {self.input_name: x[k : k + 1]})[0]
                for k in range(len(frames))
            ]
        else:
            y = self.session.run([self.output_name], {self.input_name: x})[0]
            outs = [y[k : k + 1] for k in range(len(frames))]
        results = []
        for k, y in enumerate(outs):
            try:
                xyxy, conf, cls = decode_yolo_tensor(
                    y,
                    n_classes=len(self.names),
                    conf_threshold=threshold,
                    keep_ids=self.keep_ids,
                    layout=self.layout,
                )
            except ValueError as exc:
                raise ValueError(f"ONNX model {self.path}: {exc}") from None
            results.append(
                postprocess_with(self._config, xyxy, conf, cls, transforms[k], self.names)
            )
        return results
