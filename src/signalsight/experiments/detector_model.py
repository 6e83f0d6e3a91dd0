"""The bundled detector's network in PyTorch (TinyCenterNet: a CenterNet-style single-class
detector, a stride-4 heatmap, box size and centre offset over a small FPN), its training targets
(Gaussian heat peaks, log sizes, offsets) and its ONNX export (``heat`` peaks and ``box``, dynamic
batch, opset 17). Imports torch only when called."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

INPUT_HW = (192, 320)  # model input (height, width)
STRIDE = 4  # output cells per input pixel

__all__ = ["INPUT_HW", "STRIDE", "export_onnx", "gaussian_targets", "make_model"]


def _torch():
    try:
        import torch
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise RuntimeError(
            "training the bundled detector needs PyTorch: pip install torch==2.13.0 onnx "
            "(or pip install 'signalsight[train]')"
        ) from exc
    return torch


def make_model(width: int = 1) -> Any:
    """The detector as a ``torch.nn.Module`` (imports torch)."""
    torch = _torch()
    nn: Any = torch.nn

    # No batch norm: on a CPU it costs as much as the convolutions in training, and a net this
    # shallow trains well without it (residual branches start near zero).
    def cbr(cin: int, cout: int, stride: int = 1, k: int = 3) -> Any:
        return nn.Sequential(nn.Conv2d(cin, cout, k, stride, k // 2), nn.ReLU(inplace=True))

    def dws(c: int) -> Any:
        """Depthwise-separable block (the residual branch)."""
        pw = nn.Conv2d(c, c, 1)
        nn.init.normal_(pw.weight, std=0.01)
        nn.init.zeros_(pw.bias)
        return nn.Sequential(nn.Conv2d(c, c, 3, 1, 1, groups=c), pw, nn.ReLU(inplace=True))

    class Residual(nn.Module):
        def __init__(self, block: Any) -> None:
            super().__init__()
            self.block = block

        def forward(self, x: Any) -> Any:
            return x + self.block(x)

    class TinyCenterNet(nn.Module):
        """Stride-4 CenterNet over a 3-level FPN; input BGR uint8-range float NCHW."""

        def __init__(self) -> None:
            super().__init__()
            c1, c4, c8, c16 = 12, 24, 48, 64
            self.stem = nn.Sequential(cbr(3, c1, 2), cbr(c1, c4, 2))  # stride 4
            self.s4 = Residual(dws(c4))
            self.s8 = nn.Sequential(cbr(c4, c8, 2), Residual(dws(c8)), Residual(dws(c8)))
            self.s16 = nn.Sequential(cbr(c8, c16, 2), Residual(dws(c16)), Residual(dws(c16)))
            self.lat16 = nn.Conv2d(c16, c8, 1)
            self.up8 = Residual(dws(c8))
            self.lat8 = nn.Conv2d(c8, c4, 1)
            self.up4 = Residual(dws(c4))
            self.head = cbr(c4, c4, 1)
            self.heat = nn.Conv2d(c4, 1, 1)
            self.box = nn.Conv2d(c4, 4, 1)
            nn.init.constant_(self.heat.bias, -4.6)  # prior 0.01

        def forward(self, x: Any) -> tuple[Any, Any]:
            x = x * (1.0 / 255.0) - 0.5
            f4 = self.s4(self.stem(x))
            f8 = self.s8(f4)
            f16 = self.s16(f8)
            up = nn.functional.interpolate(self.lat16(f16), scale_factor=2.0, mode="nearest")
            p8 = self.up8(f8 + up)
            up = nn.functional.interpolate(self.lat8(p8), scale_factor=2.0, mode="nearest")
            p4 = self.head(self.up4(f4 + up))
            return self.heat(p4), self.box(p4)

    class Exported(nn.Module):
        """What goes into the ONNX file: sigmoid heatmap with non-peaks zeroed, raw box maps."""

        def __init__(self, net: Any) -> None:
            super().__init__()
            self.net = net

        def forward(self, x: Any) -> tuple[Any, Any]:
            # uint8 NHWC BGR (what OpenCV gives) in: the cast and transpose run inside the graph
            logit, box = self.net(x.permute(0, 3, 1, 2).to(torch.float32))
            heat = torch.sigmoid(logit)
            peak = nn.functional.max_pool2d(heat, 3, 1, 1)
            return heat * (peak == heat).to(heat.dtype), box

    model = TinyCenterNet()
    model.exported_wrapper = Exported
    return model


def export_onnx(model: Any, path: Path, input_hw: tuple[int, int] = INPUT_HW) -> None:
    """Write ``model`` (eval mode) as ONNX with a dynamic batch axis."""
    torch = _torch()
    wrapper = model.exported_wrapper(model).eval()
    dummy = torch.zeros(1, *input_hw, 3, dtype=torch.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        wrapper,
        (dummy,),
        str(path),
        input_names=["images"],
        output_names=["heat", "box"],
        dynamic_axes={"images": {0: "batch"}, "heat": {0: "batch"}, "box": {0: "batch"}},
        opset_version=17,
        dynamo=False,
    )


def gaussian_targets(
    data: dict[str, np.ndarray], input_hw: tuple[int, int] = INPUT_HW
) -> dict[str, np.ndarray]:
    """CenterNet targets at stride 4: heatmap, loss weight (0 over ignore boxes), box targets.

    Heat: an elliptical Gaussian per target box (sigma = 0.54 x box size / 6, TTFNet's choice),
    peak 1 at the cell holding the box centre. Box targets at that cell: log width, log height
    (input pixels), centre offset within the cell (x, y).
    """
    n = len(data["images"])
    oh, ow = input_hw[0] // STRIDE, input_hw[1] // STRIDE
    heat = np.zeros((n, oh, ow), np.float32)
    weight = np.ones((n, oh, ow), np.float32)
    # box targets on every cell of a target's Gaussian core (weight = the Gaussian, >= 0.3), the
    # closest target (highest Gaussian) owning a cell; the offset is relative to that cell
    reg = np.zeros((n, 4, oh, ow), np.float32)
    reg_w = np.zeros((n, oh, ow), np.float32)
    ys, xs = np.mgrid[0:oh, 0:ow].astype(np.float32)
    pos_frame: list[int] = []
    pos_y: list[int] = []
    pos_x: list[int] = []
    pos_box: list[tuple[float, float, float, float]] = []
    pos_extent: list[tuple[float, float, float, float]] = []
    boxes, frames, target = data["boxes"], data["box_frame"], data["box_target"]
    for b in np.flatnonzero(~target):
        x1, y1, x2, y2 = boxes[b] / STRIDE
        f = frames[b]
        weight[
            f,
            max(0, int(y1) - 1) : min(oh, math.ceil(y2) + 1),
            max(0, int(x1) - 1) : min(ow, math.ceil(x2) + 1),
        ] = 0.0
    for b in np.flatnonzero(target):
        x1, y1, x2, y2 = boxes[b]
        w, h = max(x2 - x1, 1.0), max(y2 - y1, 1.0)
        cx, cy = (x1 + x2) / 2 / STRIDE, (y1 + y2) / 2 / STRIDE
        ix, iy = min(ow - 1, int(cx)), min(oh - 1, int(cy))
        sx, sy = max(0.54 * w / STRIDE / 6, 0.25), max(0.54 * h / STRIDE / 6, 0.25)
        g = np.exp(-((xs - ix) ** 2) / (2 * sx * sx) - ((ys - iy) ** 2) / (2 * sy * sy))
        f = frames[b]
        g[iy, ix] = 1.0
        own = (g >= 0.3) & (g > reg_w[f])
        reg_w[f][own] = g[own]
        reg[f, 0][own] = math.log(w)
        reg[f, 1][own] = math.log(h)
        reg[f, 2][own] = cx - xs[own]
        reg[f, 3][own] = cy - ys[own]
        heat[f] = np.maximum(heat[f], g)
        pos_frame.append(f)
        pos_y.append(iy)
        pos_x.append(ix)
        pos_box.append((math.log(w), math.log(h), cx - ix, cy - iy))
        pos_extent.append((x1 / STRIDE, y1 / STRIDE, x2 / STRIDE, y2 / STRIDE))
    weight = np.maximum(weight, (heat > 0.05).astype(np.float32))
    return {
        "heat": heat,
        "weight": weight,
        "pos_frame": np.array(pos_frame, np.int64),
        "pos_y": np.array(pos_y, np.int64),
        "pos_x": np.array(pos_x, np.int64),
        "pos_box": np.array(pos_box, np.float32).reshape(-1, 4),
        "pos_extent": np.array(pos_extent, np.float32).reshape(-1, 4),
        "reg": reg,
        "reg_w": reg_w,
    }
