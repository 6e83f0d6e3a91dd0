"""``darknet``: YOLOv4-Tiny (the paper's detector) and other Darknet YOLOs through OpenCV DNN.

The user brings a ``.cfg`` and its ``.weights`` (nothing is downloaded). Frames are letterboxed
into the network input by default (aspect kept, grey padding; ``letterbox=False`` stretches them
as Darknet itself does; a COCO YOLO was seen to miss, stretched, a bus in a street photo that
it found letterboxed), a batch of frames goes through one forward pass
(``cv2.dnn.blobFromImages``), the YOLO layers' outputs are decoded
(:func:`signalsight.vision.detect.yolo_decode.decode_darknet`) into the vehicle classes only,
and class-agnostic NMS merges the boxes of one vehicle
(:func:`signalsight.vision.detect.nms.nms_vehicles`: a car box with a truck box inside is one
vehicle; ``class_agnostic_nms=False`` goes back to class-aware NMS).

The weights file is checked against the cfg before OpenCV sees it (:func:`darknet_weight_count`):
a file of the wrong size raises ``ValueError`` naming both files and the expected and actual
number of floats. :func:`write_random_weights` writes architecture-equivalent random weights (for
benchmarks and tests; real weights cannot be fetched here).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import cv2
import numpy as np
import supervision as sv

from signalsight.vision.detect.base import register_detector
from signalsight.vision.detect.class_names import VEHICLE_CLASSES, load_names, vehicle_class_ids
from signalsight.vision.detect.letterboxing import letterbox_frames
from signalsight.vision.detect.nms import NMS_CONTAINMENT, check_containment
from signalsight.vision.detect.yolo_decode import decode_darknet
from signalsight.vision.detect.yolo_options import (
    check_score_thresholds,
    postprocess_with,
    resolve_config,
)

__all__ = [
    "DarknetConfig",
    "DarknetDetector",
    "darknet_weight_count",
    "parse_darknet_cfg",
    "write_random_weights",
    "yolov4_tiny_cfg",
]

HEADER_BYTES = 20  # major, minor, revision (int32) + images seen (int64) for version >= 0.2


def yolov4_tiny_cfg() -> Path:
    """The YOLOv4-Tiny cfg shipped with the package (416x416, 80 COCO classes)."""
    return Path(str(resources.files("signalsight.vision.detect") / "cfg" / "yolov4-tiny.cfg"))


# --- cfg parsing (enough to size the weights) --------------------------------------------------


def parse_darknet_cfg(path: str | Path) -> list[dict[str, str]]:
    """The cfg's sections in order, each a dict with ``"type"`` and its ``key=value`` pairs."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"Darknet cfg not found: {p}")
    sections: list[dict[str, str]] = []
    for raw in p.read_text().splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"\[(\w+)\]", line)
        if m:
            sections.append({"type": m.group(1).lower()})
        elif "=" in line and sections:
            k, v = line.split("=", 1)
            sections[-1][k.strip()] = v.strip()
        else:
            raise ValueError(f"Darknet cfg {p}: cannot read line {raw!r}")
    if not sections or sections[0]["type"] not in ("net", "network"):
        raise ValueError(f"Darknet cfg {p}: expected a [net] section first")
    return sections


def _conv_layers(sections: list[dict[str, str]], path: Path) -> list[tuple[int, int, int, bool]]:
    """``(filters, in_channels, size, batch_normalize)`` of every convolutional layer."""
    net = sections[0]
    channels = [int(net.get("channels", 3))]  # channels[-1] = the previous layer's output
    out_ch: list[int] = []
    convs = []
    for i, s in enumerate(sections[1:]):
        t = s["type"]
        prev = out_ch[-1] if out_ch else channels[0]
        if t == "convolutional":
            f, k = int(s["filters"]), int(s.get("size", 1))
            groups = int(s.get("groups", 1))
            convs.append((f, prev // groups, k, s.get("batch_normalize", "0") == "1"))
            out_ch.append(f)
        elif t == "route":
            ids = [int(x) for x in s["layers"].split(",")]
            ids = [x if x >= 0 else i + x for x in ids]
            if any(x < 0 or x >= i for x in ids):
                raise ValueError(f"Darknet cfg {path}: route layer {i} refers to {s['layers']}")
            out_ch.append(sum(out_ch[x] for x in ids) // int(s.get("groups", 1)))
        elif t in ("shortcut", "maxpool", "upsample", "yolo", "region", "dropout", "avgpool"):
            out_ch.append(prev)
        else:
            raise ValueError(f"Darknet cfg {path}: unsupported layer type [{t}] at layer {i}")
    return convs


def darknet_weight_count(cfg: str | Path) -> int:
    """How many float32 values the cfg's ``.weights`` file holds after its header."""
    path = Path(cfg)
    n = 0
    for f, c, k, bn in _conv_layers(parse_darknet_cfg(path), path):
        n += f * (4 if bn else 1) + f * c * k * k
    return n


def write_random_weights(cfg: str | Path, weights: str | Path, *, seed: int = 0) -> Path:
    """Write architecture-equivalent random weights for ``cfg`` (He-normal convolutions,
    identity batch norm), in Darknet's format (version 0.2.0 header)."""
    path = Path(cfg)
    rng = np.random.default_rng(seed)
    out = Path(weights)
    with out.open("wb") as fh:
        np.array([0, 2, 0], np.int32).tofile(fh)
        np.array([0], np.int64).tofile(fh)
        for f, c, k, bn in _conv_layers(parse_darknet_cfg(path), path):
            if bn:
                np.zeros(f, np.float32).tofile(fh)  # biases (beta)
                np.ones(f, np.float32).tofile(fh)  # scales (gamma)
                np.zeros(f, np.float32).tofile(fh)  # rolling mean
                np.ones(f, np.float32).tofile(fh)  # rolling variance
            else:
                np.full(f, -2.0, np.float32).tofile(fh)  # biases: few confident random boxes
            std = np.sqrt(2.0 / (c * k * k))
            rng.normal(0.0, std, f * c * k * k).astype(np.float32).tofile(fh)
    return out


# --- the backend -------------------------------------------------------------------------------


@dataclass(frozen=True)
class DarknetConfig:
    """Settings of the ``darknet`` backend.

    Attributes:
        cfg: the Darknet ``.cfg`` file (default: the shipped YOLOv4-Tiny cfg).
        weights: the matching ``.weights`` file (required).
        names: class names: ``None`` (COCO's 80), a ``.names`` file, or a list.
        input_size_px: network input width (multiple of 32; YOLOv4-Tiny: 416).
        input_height_px: network input height (multiple of 32); ``None`` = square. A 16:9 camera
            letterboxed into 416x256 (``letterbox=True``) costs ~60 % of 416x416 with the same
            weights (YOLO is fully convolutional).
        conf_threshold: minimum class confidence (objectness x class probability).
        nms_iou: IoU above which a lower-confidence box is suppressed.
        classes: class names kept (vehicles by default).
        letterbox: keep the frame's aspect with grey padding (default; ``False``: stretch, as
            Darknet does).
        class_agnostic_nms: boxes of different kept classes suppress each other, so one vehicle
            is one box with the class of its best box (``False``: class-aware NMS, a car and a
            truck box on the same pickup both stay).
        nms_containment: a box with at least this fraction of its area inside a higher-scoring
            box is suppressed too (``None``: IoU only).
    """

    weights: str
    cfg: str = ""
    names: str | tuple[str, ...] | None = None
    input_size_px: int = 416
    input_height_px: int | None = None
    conf_threshold: float = 0.25
    nms_iou: float = 0.45
    classes: tuple[str, ...] = field(default=VEHICLE_CLASSES)
    letterbox: bool = True
    class_agnostic_nms: bool = True
    nms_containment: float | None = NMS_CONTAINMENT

    def __post_init__(self) -> None:
        for name in ("input_size_px", "input_height_px"):
            v = getattr(self, name)
            if v is not None and (v <= 0 or v % 32):
                raise ValueError(f"{name} must be a positive multiple of 32, got {v}")
        check_score_thresholds(self.conf_threshold, self.nms_iou)
        check_containment(self.nms_containment)


@register_detector("darknet")
class DarknetDetector:
    """A Darknet YOLO through ``cv2.dnn`` (see the module docstring).

    Args: the fields of :class:`DarknetConfig` as keywords, or ``config=``.
    """

    name = "darknet"

    def __init__(self, config: DarknetConfig | None = None, **options: object) -> None:
        config = resolve_config(
            DarknetConfig,
            config,
            options,
            required="weights",
            missing="darknet backend: expected weights=PATH (a Darknet .weights file)",
            path_keys=("cfg", "weights"),
        )
        cfg = Path(config.cfg) if config.cfg else yolov4_tiny_cfg()
        weights = Path(config.weights)
        if not weights.is_file():
            raise FileNotFoundError(f"Darknet weights not found: {weights}")
        sections = parse_darknet_cfg(cfg)
        expected = darknet_weight_count(cfg)
        size = weights.stat().st_size
        for header in (HEADER_BYTES, 16):  # version >= 0.2 has an int64 'seen', older int32
            if size - header == 4 * expected:
                break
        else:
            raise ValueError(
                f"Darknet weights {weights} do not match cfg {cfg}: expected "
                f"{expected} floats ({4 * expected + HEADER_BYTES} bytes), file has {size} bytes"
            )
        self._config = config
        self.names = load_names(config.names)
        yolo_classes = {int(s.get("classes", -1)) for s in sections if s["type"] in ("yolo",)}
        if yolo_classes and yolo_classes != {len(self.names)}:
            raise ValueError(
                f"Darknet cfg {cfg} has classes={sorted(yolo_classes)} but {len(self.names)} "
                "class names were given; pass names= matching the model"
            )
        self.keep_ids = vehicle_class_ids(self.names, config.classes)
        try:
            self.net = cv2.dnn.readNetFromDarknet(str(cfg), str(weights))
        except cv2.error as exc:
            raise ValueError(
                f"OpenCV cannot load Darknet cfg {cfg} / weights {weights}: {exc}"
            ) from None
        self.net.setPreferableBackend(cv2.dnn.DNN_BACKEND_OPENCV)
        self.net.setPreferableTarget(cv2.dnn.DNN_TARGET_CPU)
        self.out_names = self.net.getUnconnectedOutLayersNames()
        self.cfg_path, self.weights_path = cfg, weights

    @property
    def config(self) -> DarknetConfig:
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
        """All ``frames`` in one forward pass (one ``[B, 3, S, S]`` blob). With ``min_score`` under
        ``conf_threshold``, the boxes scored down to it as well (for a tracker's second stage)."""
        if len(frames) == 0:
            return []
        threshold = self._config.conf_threshold
        if min_score is not None:
            threshold = min(threshold, min_score)
        w = self._config.input_size_px
        h = self._config.input_height_px or w
        inputs, transforms = letterbox_frames(frames, (w, h), keep_aspect=self._config.letterbox)
        blob = cv2.dnn.blobFromImages(inputs, 1 / 255.0, (w, h), swapRB=True, crop=False)
        self.net.setInput(blob)
        outs = self.net.forward(self.out_names)
        n_attr = 5 + len(self.names)
        b = len(frames)
        per_image: list[list[np.ndarray]] = [[] for _ in range(b)]
        for o in outs:
            a = np.asarray(o).reshape(-1, n_attr) if np.asarray(o).size else np.zeros((0, n_attr))
            if a.shape[0] % b:
                raise ValueError(
                    f"Darknet output of {a.shape[0]} rows does not split into {b} images"
                )
            for k, part in enumerate(np.split(a, b)):
                per_image[k].append(part)
        results = []
        for k in range(b):
            xyxy, conf, cls = decode_darknet(
                per_image[k],
                (w, h),
                n_classes=len(self.names),
                conf_threshold=threshold,
                keep_ids=self.keep_ids,
            )
            results.append(
                postprocess_with(self._config, xyxy, conf, cls, transforms[k], self.names)
            )
        return results
