"""The bundled detector (the default backend): a small CenterNet in the package, run by ONNX.

The model (``models/yolotiny_centernet.onnx``: YOLOv3-Tiny's first convolutions with their COCO
weights, trained by :mod:`signalsight.experiments.train.detector` on our renders and on real
camera frames, see ``docs/detection.md``) takes a batch of letterboxed ``uint8`` BGR frames
(``N x 288 x 512 x 3``; the cast and transpose happen inside the graph) and returns, at stride 8,

- ``heat`` ``N x 1 x 36 x 64``: the vehicle-centre score (sigmoid), zero except at 3x3 local maxima;
- ``box`` ``N x 4 x 36 x 64``: log width and log height in input pixels and the centre's offset
  within its cell.

Decoding keeps the peaks above ``score_threshold``, turns them into boxes, maps them back to the
frame (undoing the letterbox), and applies a class-agnostic NMS. Runs with onnxruntime only.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.detect.base import check_frame, empty_detections, register_detector

__all__ = [
    "DEFAULT_MODEL",
    "BundledConfig",
    "BundledDetector",
    "decode_centernet",
    "default_model_path",
    "fit_to_input",
]

MODEL_FILE = "yolotiny_centernet.onnx"
CLASS_NAME = "vehicle"


def default_model_path() -> Path:
    """The shipped model file inside the installed package."""
    return Path(str(resources.files("signalsight.vision.detect") / "models" / MODEL_FILE))


DEFAULT_MODEL = "bundled"  # the config's marker for "the shipped file"


def fit_to_input(image: np.ndarray, input_hw: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Scale ``image`` to fit ``input_hw`` (height, width) keeping its aspect; pad right/bottom.

    Returns the ``input_hw`` image (padding grey 114) and the scale (input px per frame px).
    Training uses the same function, so frames rendered at 640x360, at 320x180 or directly at the
    input size all reach the model the same way.

    >>> img, s = fit_to_input(np.zeros((360, 640, 3), np.uint8), (192, 320))
    >>> img.shape, s, int(img[185, 0, 0])
    ((192, 320, 3), 0.5, 114)
    """
    h, w = image.shape[:2]
    ih, iw = input_hw
    scale = min(iw / w, ih / h)
    nw, nh = min(iw, round(w * scale)), min(ih, round(h * scale))
    if (nw, nh) != (w, h):
        interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
        image = cv2.resize(image, (nw, nh), interpolation=interp)
    if (nh, nw) == (ih, iw):
        return np.ascontiguousarray(image), scale
    out = np.full((ih, iw, 3), 114, np.uint8)
    out[:nh, :nw] = image
    return out, scale


@dataclass(frozen=True)
class BundledConfig:
    """Settings of the bundled detector.

    Attributes:
        model: ONNX file, or ``"bundled"`` for the shipped model.
        input_height_px, input_width_px: the model's input size; ``None`` (default): the model
            file's, or where the file takes any size (the shipped model does), its card's
            default (the shipped model: 256 x 448, the largest that runs at 40 frames/s on one
            core); given, it must match a fixed-size file, or be a multiple of 32 (the card's
            ``multiple_of_px``) for a file of any size: a larger input finds smaller vehicles
            in a high-resolution frame at a higher cost.
        score_threshold: minimum heat-map peak score of a detection; ``None`` (default): the
            model card's ``score_threshold`` (chosen on validation scenes when it was trained),
            else 0.3.
        nms_iou: IoU above which the lower-scored of two boxes is dropped.
        max_detections: at most this many boxes per frame (highest scores first).
        intra_op_threads: onnxruntime threads per forward pass (1: one core per detector).
        stride: output stride of the model in input pixels; ``None``: the input height over the
            heat map's (the shipped model: 8).
    """

    model: str = DEFAULT_MODEL
    input_height_px: int | None = None
    input_width_px: int | None = None
    score_threshold: float | None = None
    nms_iou: float = 0.6
    max_detections: int = 100
    intra_op_threads: int = 1
    stride: int | None = None

    def __post_init__(self) -> None:
        for name in ("input_height_px", "input_width_px", "max_detections", "intra_op_threads"):
            value = getattr(self, name)
            if value is None and name.startswith("input"):
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if self.stride is not None and self.stride not in (1, 2, 4, 8, 16, 32):
            raise ValueError(f"stride must be a power of two up to 32, got {self.stride!r}")
        for name in ("input_height_px", "input_width_px"):
            value = getattr(self, name)
            if self.stride is not None and value is not None and value % self.stride:
                raise ValueError(
                    f"{name} must be a multiple of the stride {self.stride}, got {value}"
                )
        if self.score_threshold is not None and not 0.0 < self.score_threshold < 1.0:
            raise ValueError(f"score_threshold must be in (0, 1), got {self.score_threshold!r}")
        if not 0.0 < self.nms_iou <= 1.0:
            raise ValueError(f"nms_iou must be in (0, 1], got {self.nms_iou!r}")

    @property
    def model_path(self) -> Path:
        return default_model_path() if self.model == DEFAULT_MODEL else Path(self.model)


def decode_centernet(
    heat: np.ndarray,
    box: np.ndarray,
    *,
    scale: float,
    frame_hw: tuple[int, int],
    stride: int,
    score_threshold: float,
    nms_iou: float,
    max_detections: int,
) -> sv.Detections:
    """One frame's ``heat`` (``1 x h x w``, peaks only) and ``box`` (``4 x h x w``) to detections.

    Boxes come back in frame pixels (``scale`` = input px per frame px), clipped to the frame.

    >>> heat = np.zeros((1, 4, 4), np.float32); heat[0, 1, 2] = 0.9
    >>> box = np.zeros((4, 4, 4), np.float32); box[:2, 1, 2] = np.log(8.0); box[2:, 1, 2] = 0.5
    >>> d = decode_centernet(heat, box, scale=0.5, frame_hw=(32, 32), stride=4,
    ...                      score_threshold=0.3, nms_iou=0.6, max_detections=10)
    >>> d.xyxy.tolist(), [round(float(c), 3) for c in d.confidence], d.data["class_name"].tolist()
    ([[12.0, 4.0, 28.0, 20.0]], [0.9], ['vehicle'])
    """
    ys, xs = np.nonzero(heat[0] >= score_threshold)
    if len(ys) == 0:
        return empty_detections()
    scores = heat[0, ys, xs]
    if len(scores) > max_detections:
        top = np.argsort(-scores, kind="stable")[:max_detections]
        ys, xs, scores = ys[top], xs[top], scores[top]
    b = box[:, ys, xs]
    w = np.exp(np.minimum(b[0], 10.0))
    h = np.exp(np.minimum(b[1], 10.0))
    cx = (xs + b[2]) * stride
    cy = (ys + b[3]) * stride
    xyxy = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1) / scale
    fh, fw = frame_hw
    np.clip(xyxy[:, 0::2], 0, fw, out=xyxy[:, 0::2])
    np.clip(xyxy[:, 1::2], 0, fh, out=xyxy[:, 1::2])
    xyxy = xyxy.astype(np.float32)
    keep = (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])
    xyxy, scores = xyxy[keep], scores[keep].astype(np.float32)
    if len(scores) > 1:
        order = np.argsort(-scores, kind="stable")
        xyxy, scores = xyxy[order], scores[order]
        kept = sv.Detections(
            xyxy=xyxy, confidence=scores, class_id=np.zeros(len(scores), int)
        ).with_nms(threshold=nms_iou, class_agnostic=True)
        xyxy = kept.xyxy.astype(np.float32)
        scores = np.asarray(kept.confidence, np.float32)
    if len(scores) == 0:
        return empty_detections()
    n = len(scores)
    return sv.Detections(
        xyxy=xyxy,
        confidence=scores,
        class_id=np.zeros(n, int),
        data={"class_name": np.full(n, CLASS_NAME)},
    )


@register_detector("bundled")
class BundledDetector:
    """The shipped tiny CenterNet vehicle detector (one class, ``vehicle``, id 0).

    Args:
        config: a :class:`BundledConfig`; or its fields as keyword arguments.

    Raises:
        OSError: the model file is missing.
        ValueError: the file is not a usable ONNX model of the expected shape.
    """

    name = "bundled"

    def __init__(self, config: BundledConfig | None = None, **options: Any) -> None:
        if config is not None and options:
            raise ValueError("pass either a BundledConfig or keyword options, not both")
        self._config = config or BundledConfig(**options)
        path = self._config.model_path
        if not path.is_file():
            raise OSError(f"bundled detector model not found: {path}")
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.intra_op_num_threads = self._config.intra_op_threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3
        try:
            self._session = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ValueError(f"cannot load ONNX model {path}: {exc}") from exc
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        names = [o.name for o in outputs]
        if len(inputs) != 1 or names != ["heat", "box"]:
            raise ValueError(
                f"{path}: expected one input and outputs ['heat', 'box'] (a bundled CenterNet), "
                f"got inputs {[i.name for i in inputs]} and outputs {names}"
            )
        shape = inputs[0].shape
        if len(shape) != 4 or shape[3] != 3:
            raise ValueError(f"{path}: expected input N x H x W x 3 (uint8 BGR), got {shape}")
        c = self._config
        card = self.model_card or {}
        default = card.get("input", {})
        self._multiple = int(default.get("multiple_of_px", 32))
        any_size = not all(isinstance(v, int) for v in shape[1:3])
        if not any_size:  # a fixed input size: the file's
            want = [c.input_height_px or shape[1], c.input_width_px or shape[2], 3]
            if list(shape[1:]) != want:
                raise ValueError(
                    f"{path}: expected input N x {want[0]} x {want[1]} x 3, got {shape}"
                )
        else:  # any size the network's strides divide: the config's, else the card's default
            want = [
                c.input_height_px or default.get("height_px"),
                c.input_width_px or default.get("width_px"),
                3,
            ]
            if want[0] is None or want[1] is None:
                raise ValueError(
                    f"{path}: the model takes any input size and its card names none: set "
                    "input_height_px and input_width_px"
                )
            for name, v in (("input_height_px", want[0]), ("input_width_px", want[1])):
                if v % self._multiple:
                    raise ValueError(f"{name} must be a multiple of {self._multiple}, got {v}")
        self._input = inputs[0].name
        self._dynamic_batch = not isinstance(shape[0], int)
        self._hw = (int(want[0]), int(want[1]))
        # a model of any size, its size not set: a frame smaller than the default input runs at
        # the smallest multiple of 32 that holds it rather than scaled up (no more information,
        # up to twice the cost)
        self._fit_small = any_size and c.input_height_px is None and c.input_width_px is None
        heat_h = outputs[0].shape[2]
        if not isinstance(heat_h, int):
            heat_h = self._session.run(None, {self._input: np.zeros((1, *want), np.uint8)})[0]
            heat_h = heat_h.shape[2]
        self._stride = c.stride or self._hw[0] // int(heat_h)
        self._threshold = float(
            c.score_threshold if c.score_threshold is not None else card.get("score_threshold", 0.3)
        )
        if self._hw[0] != self._stride * int(heat_h):
            raise ValueError(
                f"{path}: a {self._hw[0]}-row input with a {heat_h}-row heat map is not stride "
                f"{self._stride}"
            )

    @property
    def config(self) -> BundledConfig:
        return self._config

    def input_hw_for(self, frame_sizes: Sequence[tuple[int, int]]) -> tuple[int, int]:
        """The input (height, width) for frames of these sizes: the default, or where the model
        takes any size and none was set, the smallest multiple of 32 holding frames that all
        fit inside the default (a 320x180 frame runs at 320x192, not scaled up to 448x252)."""
        h = max(s[0] for s in frame_sizes)
        w = max(s[1] for s in frame_sizes)
        if not self._fit_small or h > self._hw[0] or w > self._hw[1]:
            return self._hw
        m = self._multiple
        return (-(-h // m) * m, -(-w // m) * m)

    @property
    def score_threshold(self) -> float:
        """The threshold in use (the config's, else the model card's)."""
        return self._threshold

    @property
    def model_card(self) -> dict[str, Any] | None:
        """The JSON model card beside the model file, if there is one."""
        card = self._config.model_path.with_suffix(".json")
        if not card.is_file():
            return None
        data: dict[str, Any] = json.loads(card.read_text(encoding="utf-8"))
        return data

    def detect(self, frame: np.ndarray) -> sv.Detections:
        return self.detect_batch([frame])[0]

    scores_below_threshold = True  # detect_batch(frames, min_score=...): a tracker's low boxes

    def detect_batch(
        self, frames: Sequence[np.ndarray], *, min_score: float | None = None
    ) -> list[sv.Detections]:
        """All ``frames`` in one forward pass (the model has a dynamic batch axis); with
        ``min_score`` below the threshold, the boxes scored down to it as well (for a tracker's
        second stage)."""
        if len(frames) == 0:
            return []
        batch, scales, sizes = [], [], []
        for i, frame in enumerate(frames):
            check_frame(frame, name=f"frame {i}" if len(frames) > 1 else "frame")
        hw = self.input_hw_for([f.shape[:2] for f in frames])
        for frame in frames:
            image, scale = fit_to_input(frame, hw)
            batch.append(image)
            scales.append(scale)
            sizes.append(frame.shape[:2])
        if self._dynamic_batch:
            heat, box = self._session.run(None, {self._input: np.stack(batch)})
        else:
            outs = [self._session.run(None, {self._input: b[None]}) for b in batch]
            heat = np.concatenate([o[0] for o in outs])
            box = np.concatenate([o[1] for o in outs])
        c = self._config
        threshold = self._threshold if min_score is None else min(self._threshold, min_score)
        return [
            decode_centernet(
                heat[i],
                box[i],
                scale=scales[i],
                frame_hw=sizes[i],
                stride=self._stride,
                score_threshold=threshold,
                nms_iou=c.nms_iou,
                max_detections=c.max_detections,
            )
            for i in range(len(frames))
        ]

    def reset(self) -> None:
        """Nothing to reset: the detector keeps no state between frames."""
