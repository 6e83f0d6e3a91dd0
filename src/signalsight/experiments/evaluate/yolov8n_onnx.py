"""A YOLOv8n-architecture ONNX graph with random weights, for ``bench detect`` (real weights
cannot be fetched here): backbone, PAN neck, decoupled DFL head, 80 classes, ~3.2 M parameters."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["write_yolov8n_onnx"]


def write_yolov8n_onnx(path: Path, input_size_px: int = 640, *, seed: int = 0) -> Path:
    """A YOLOv8n-architecture detector (backbone, PAN neck, decoupled DFL head; 80 classes,
    ~3.2 M parameters) with random weights, exported to ONNX with output ``[1, 84, N]``.

    Needs PyTorch (the ``train`` extra); raises ``RuntimeError`` without it.
    """
    try:
        import torch
        from torch import nn
    except ImportError as exc:
        raise RuntimeError("building the YOLOv8n benchmark graph needs PyTorch") from exc

    class Conv(nn.Module):
        def __init__(self, c1: int, c2: int, k: int = 1, s: int = 1) -> None:
            super().__init__()
            self.conv = nn.Conv2d(c1, c2, k, s, k // 2, bias=False)
            self.bn = nn.BatchNorm2d(c2)
            self.act = nn.SiLU()

        def forward(self, x: Any) -> Any:
            return self.act(self.bn(self.conv(x)))

    class Bottleneck(nn.Module):
        def __init__(self, c: int, shortcut: bool) -> None:
            super().__init__()
            self.cv1, self.cv2, self.add = Conv(c, c, 3), Conv(c, c, 3), shortcut

        def forward(self, x: Any) -> Any:
            y = self.cv2(self.cv1(x))
            return x + y if self.add else y

    class C2f(nn.Module):
        def __init__(self, c1: int, c2: int, n: int, shortcut: bool) -> None:
            super().__init__()
            self.c = c2 // 2
            self.cv1 = Conv(c1, 2 * self.c, 1)
            self.cv2 = Conv((2 + n) * self.c, c2, 1)
            self.m = nn.ModuleList(Bottleneck(self.c, shortcut) for _ in range(n))

        def forward(self, x: Any) -> Any:
            y = list(self.cv1(x).chunk(2, 1))
            for m in self.m:
                y.append(m(y[-1]))
            return self.cv2(torch.cat(y, 1))

    class SPPF(nn.Module):
        def __init__(self, c1: int, c2: int) -> None:
            super().__init__()
            self.cv1, self.cv2 = Conv(c1, c1 // 2, 1), Conv(c1 // 2 * 4, c2, 1)
            self.m = nn.MaxPool2d(5, 1, 2)

        def forward(self, x: Any) -> Any:
            y = [self.cv1(x)]
            for _ in range(3):
                y.append(self.m(y[-1]))
            return self.cv2(torch.cat(y, 1))

    class YoloV8n(nn.Module):
        def __init__(self, nc: int = 80, reg_max: int = 16) -> None:
            super().__init__()
            self.b = nn.ModuleList([
                Conv(3, 16, 3, 2), Conv(16, 32, 3, 2), C2f(32, 32, 1, True),
                Conv(32, 64, 3, 2), C2f(64, 64, 2, True), Conv(64, 128, 3, 2),
                C2f(128, 128, 2, True), Conv(128, 256, 3, 2), C2f(256, 256, 1, True),
                SPPF(256, 256),
            ])  # fmt: skip
            self.up = nn.Upsample(scale_factor=2.0, mode="nearest")
            self.h1, self.h2 = C2f(384, 128, 1, False), C2f(192, 64, 1, False)
            self.d1, self.h3 = Conv(64, 64, 3, 2), C2f(192, 128, 1, False)
            self.d2, self.h4 = Conv(128, 128, 3, 2), C2f(384, 256, 1, False)
            c2, c3 = 64, 80
            self.box = nn.ModuleList(
                nn.Sequential(Conv(c, c2, 3), Conv(c2, c2, 3), nn.Conv2d(c2, 4 * reg_max, 1))
                for c in (64, 128, 256)
            )
            self.cls = nn.ModuleList(
                nn.Sequential(Conv(c, c3, 3), Conv(c3, c3, 3), nn.Conv2d(c3, nc, 1))
                for c in (64, 128, 256)
            )
            self.nc, self.reg_max = nc, reg_max

        def forward(self, x: Any) -> Any:
            feats = []
            for m in self.b:
                x = m(x)
                feats.append(x)
            p3, p4, p5 = feats[4], feats[6], feats[9]
            t4 = self.h1(torch.cat([self.up(p5), p4], 1))
            o3 = self.h2(torch.cat([self.up(t4), p3], 1))
            o4 = self.h3(torch.cat([self.d1(o3), t4], 1))
            o5 = self.h4(torch.cat([self.d2(o4), p5], 1))
            boxes, scores = [], []
            for k, (f, stride) in enumerate(((o3, 8), (o4, 16), (o5, 32))):
                b, _, h, w = f.shape
                proj = torch.arange(self.reg_max, dtype=torch.float32).view(1, 1, -1, 1)
                dist = self.box[k](f).view(b, 4, self.reg_max, h * w).softmax(2)
                dist = (dist * proj).sum(2)  # [b, 4, hw]
                ys, xs = torch.meshgrid(
                    torch.arange(h, dtype=torch.float32) + 0.5,
                    torch.arange(w, dtype=torch.float32) + 0.5,
                    indexing="ij",
                )
                ax, ay = xs.reshape(1, -1), ys.reshape(1, -1)
                x1, y1 = ax - dist[:, 0], ay - dist[:, 1]
                x2, y2 = ax + dist[:, 2], ay + dist[:, 3]
                boxes.append(
                    torch.stack([(x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1], 1) * stride
                )
                scores.append(self.cls[k](f).view(b, self.nc, h * w).sigmoid())
            return torch.cat([torch.cat(boxes, 2), torch.cat(scores, 2)], 1)

    torch.manual_seed(seed)
    net = YoloV8n().eval()
    with torch.no_grad():
        for m in net.modules():
            if isinstance(m, nn.Conv2d) and m.out_channels == 80 and m.bias is not None:
                nn.init.constant_(m.bias, -4.0)  # few confident random boxes, like a real model
    path = Path(path)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            net,
            (torch.zeros(1, 3, input_size_px, input_size_px),),
            str(path),
            input_names=["images"],
            output_names=["output0"],
            dynamic_axes={"images": {0: "batch"}, "output0": {0: "batch"}},
            opset_version=17,
            dynamo=False,
        )
    return path
