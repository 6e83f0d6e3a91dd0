"""``signalsight evaluate detect`` and ``signalsight bench detect``.

``evaluate detect`` runs a detector backend on labelled frames from seeded SUMO runs of the
two-ring map (:func:`signalsight.sim.dataset.labelled_frames`, ``split="eval"``: seeds, poses,
colours never used in training) and scores it per condition against the renderer's ground truth
(:mod:`signalsight.vision.detect.evaluate`: greedy matching at ``--iou``, vehicles under 50 %
visible or tiny are ignore regions). ``bgsub`` is stateful: each camera gets its own model, fed
its frames in time order, starting ``warmup_s`` (its config, 10 s = 50 frames) before the
evaluated frames; the warm-up frames are not scored. The other backends see the same evaluated
frames in batches of the four cameras.

``bench detect`` times each backend on ONE core (OpenCV and onnxruntime limited to one thread;
pin the process too with ``taskset -c 0``): median milliseconds per frame, frames per second, and
for the batching backends the same per frame with ``--batch`` frames (the four cameras) per
forward pass. Darknet runs the real YOLOv4-Tiny cfg (416x416, 80 classes, shipped in the package)
with architecture-equivalent random weights; onnx a YOLOv8n-architecture graph (3.2 M random
weights, exported with PyTorch when installed), since real weights cannot be fetched here.
"""

from __future__ import annotations

import functools
import json
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

__all__ = [
    "bench_backends",
    "bench_detect_command",
    "evaluate_backend",
    "evaluate_detect_command",
    "parse_seeds",
    "parse_settings",
    "register",
    "write_yolov8n_onnx",
]

EVAL_CONDITIONS = ("day", "dusk", "night", "rain")
BENCH_BACKENDS = ("bundled", "bgsub", "darknet", "darknet-416x256", "onnx")
REALTIME_FPS = 20.0  # four cameras at the paper's 5 frames/s


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-3"`` -> ``(0, 1, 2, 3)``; ``"0,5,7"``; mixes like ``"0-1,9"``.

    >>> parse_seeds("0-2,7")
    (0, 1, 2, 7)
    """
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"--seeds expects e.g. '0-3' or '0,2,5', got {text!r}") from None
    if not out:
        raise ValueError(f"--seeds expects at least one seed, got {text!r}")
    return tuple(dict.fromkeys(out))


def parse_settings(items: Sequence[str]) -> dict[str, Any]:
    """``["warmup_s=30", "method=knn"]`` -> ``{"warmup_s": 30, "method": "knn"}`` (JSON values
    where they parse, else strings).

    >>> parse_settings(["warmup_s=30", "method=knn", "letterbox=true"])
    {'warmup_s': 30, 'method': 'knn', 'letterbox': True}
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def _split_names(text: str, known: Sequence[str], option: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise ValueError(f"{option} expects a comma-separated list, got {text!r}")
    for n in names:
        if n not in known:
            raise ValueError(f"{option}: unknown name {n!r}, expected some of {', '.join(known)}")
    return names


def _config_dict(config: Any) -> dict[str, Any]:
    if is_dataclass(config) and not isinstance(config, type):
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(config).items()}
    return {"repr": repr(config)}


def _backend_options(
    backend: str,
    cfg: Path | None,
    weights: Path | None,
    model: Path | None,
    names: Path | None,
    conf: float | None,
) -> dict[str, Any]:
    options: dict[str, Any] = {}
    if backend == "darknet":
        if weights is None:
            raise ValueError(
                "--backend darknet needs --weights FILE (and --cfg FILE, default: "
                "the shipped YOLOv4-Tiny cfg)"
            )
        options["weights"] = str(weights)
        if cfg is not None:
            options["cfg"] = str(cfg)
    elif backend == "onnx":
        if model is None:
            raise ValueError("--backend onnx needs --model FILE.onnx")
        options["model"] = str(model)
    elif cfg is not None or weights is not None or model is not None:
        raise ValueError(f"--cfg/--weights/--model do not apply to --backend {backend}")
    if names is not None:
        if backend not in ("darknet", "onnx"):
            raise ValueError(f"--names does not apply to --backend {backend}")
        options["names"] = str(names)
    if conf is not None:
        if backend == "bgsub":
            raise ValueError(
                "--conf does not apply to --backend bgsub (it has no confidence threshold)"
            )
        if not 0.0 <= conf <= 1.0:
            raise ValueError(f"--conf must be in [0, 1], got {conf}")
        options["score_threshold" if backend == "bundled" else "conf_threshold"] = conf
    return options


# --- evaluation --------------------------------------------------------------------------------


HEIGHT_BANDS_PX = ((8, 16), (16, 24), (24, 48), (48, 10_000))


def _band_name(lo: int, hi: int) -> str:
    return f"{lo}+" if hi >= 10_000 else f"{lo}-{hi}"


class _Breakdown:
    """Recall at IoU 0.5 per target height band and per vehicle class (targets: >= 50 % visible
    and >= 8 px tall, whatever --min-height-px says, so the small cars are always reported)."""

    def __init__(self) -> None:
        self.bands = {_band_name(*b): [0, 0] for b in HEIGHT_BANDS_PX}
        self.kinds: dict[str, list[int]] = {}

    def add(self, lf: Any, det: Any) -> None:
        from signalsight.vision.detect.evaluate import match_frame

        tgt = [o for o in lf.objects if _counts(o, 8)]
        ign = [o.box_xyxy for o in lf.objects if o not in tgt]
        m = match_frame(det.xyxy, det.confidence, [o.box_xyxy for o in tgt], ign)
        found = m.target_found if m.target_found is not None else np.zeros(len(tgt), bool)
        for o, hit in zip(tgt, found, strict=True):
            h = o.box_xyxy[3] - o.box_xyxy[1]
            for lo, hi in HEIGHT_BANDS_PX:
                if lo <= h < hi:
                    cell = self.bands[_band_name(lo, hi)]
                    cell[0] += 1
                    cell[1] += int(hit)
            kind = self.kinds.setdefault(getattr(o, "kind", "car"), [0, 0])
            kind[0] += 1
            kind[1] += int(hit)

    def to_dict(self) -> dict[str, Any]:
        def table(cells: dict[str, list[int]]) -> dict[str, Any]:
            return {
                k: {"targets": n, "recall": round(hit / n, 4) if n else None}
                for k, (n, hit) in cells.items()
            }

        return {"recall_by_height_px": table(self.bands), "recall_by_kind": table(self.kinds)}


def _counts(o: Any, min_height_px: float) -> bool:
    """A target: >= 50 % visible, >= 50 % inside the frame, >= ``min_height_px`` tall."""
    return (
        o.visibility >= 0.5
        and getattr(o, "in_frame", 1.0) >= 0.5
        and o.box_xyxy[3] - o.box_xyxy[1] >= min_height_px
    )


def _split_targets(lf: Any, min_height_px: float | None) -> tuple[list[Any], list[Any]]:
    """Targets and ignore boxes of a frame (``min_height_px`` None: the default 1/45 rule)."""
    if min_height_px is None:
        return [o.box_xyxy for o in lf.targets], [o.box_xyxy for o in lf.ignored]
    tgt: list[Any] = []
    ign: list[Any] = []
    for o in lf.objects:
        (tgt if _counts(o, min_height_px) else ign).append(o.box_xyxy)
    return tgt, ign


def _score(
    frames: Sequence[Any],
    dets: Sequence[Any],
    accs: Sequence[Any],
    on_frames: Callable[[int], None] | None,
    min_height_px: float | None = None,
    breakdown: _Breakdown | None = None,
) -> None:
    from signalsight.vision.detect.evaluate import match_frame

    for lf, d in zip(frames, dets, strict=True):
        tgt, ign = _split_targets(lf, min_height_px)
        for a in accs:
            a.add(match_frame(d.xyxy, d.confidence, tgt, ign, iou_threshold=a.iou_threshold))
        if breakdown is not None:
            breakdown.add(lf, d)
    if on_frames is not None:
        on_frames(len(frames))


def evaluate_backend(
    make_detector: Callable[[], Any],
    *,
    conditions: Sequence[str],
    seeds: Sequence[int],
    n_frames: int,
    iou: float,
    cameras: Sequence[str] = ("north", "south", "east", "west"),
    sumo_warmup_s: float = 60.0,
    on_frames: Callable[[int], None] | None = None,
    min_height_px: float | None = None,
) -> tuple[list[dict[str, Any]], Any]:
    """Score a backend per condition; returns the result rows and the detector's config.

    A stateful backend (one with ``warmed_up``: bgsub) gets one detector per camera and seed, fed
    ``config.warmup_frames`` extra frames before the scored ones (the scored frames are the same
    simulated instants as for the other backends).
    """
    from signalsight.sim.dataset import labelled_frames
    from signalsight.vision.detect.evaluate import MetricsAccumulator

    probe = make_detector()
    stateful = hasattr(probe, "warmed_up")
    fps = 5.0
    extra = int(getattr(probe.config, "warmup_frames", 0)) if stateful else 0
    if stateful and extra / fps > sumo_warmup_s:
        raise ValueError(
            f"bgsub warm-up {extra / fps:.0f} s exceeds the {sumo_warmup_s:.0f} s SUMO warm-up"
        )
    rows = []
    for condition in conditions:
        acc = MetricsAccumulator(iou)
        acc50 = MetricsAccumulator(0.5)
        breakdown = _Breakdown()
        score = functools.partial(
            _score, on_frames=on_frames, min_height_px=min_height_px, breakdown=breakdown
        )
        for seed in seeds:
            stream = labelled_frames(
                seed,
                condition,
                split="eval",
                n_frames=n_frames + extra,
                fps=fps,
                cameras=tuple(cameras),
                warmup_s=sumo_warmup_s - extra / fps,
            )
            detectors: dict[str, Any] = {}
            batch: list[Any] = []

            for lf in stream:
                if stateful:
                    det = detectors.get(lf.camera)
                    if det is None:
                        det = detectors[lf.camera] = make_detector()
                    d = det.detect(lf.image)
                    if lf.frame_index >= extra:
                        score([lf], [d], (acc, acc50))
                    continue
                batch.append(lf)
                if len(batch) == len(cameras):
                    score(batch, probe.detect_batch([b.image for b in batch]), (acc, acc50))
                    batch = []
            if batch:
                score(batch, probe.detect_batch([b.image for b in batch]), (acc, acc50))
        m, m50 = acc.result(), acc50.result()
        row: dict[str, Any] = {"condition": condition, **m.to_dict()}
        row["ap50"] = m50.to_dict()["ap"]
        row.pop("ap")
        if iou != 0.5:
            row[f"ap{round(iou * 100)}"] = m.to_dict()["ap"]
        row.update(breakdown.to_dict())
        rows.append(row)
    return rows, probe.config


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )


def evaluate_detect_command(
    backend: Annotated[
        str, typer.Option("--backend", help="bundled, bgsub, darknet or onnx.")
    ] = "bundled",
    conditions: Annotated[
        str,
        typer.Option(
            "--conditions",
            help="Comma-separated: day, dusk, night, rain, fog, hard (seeded camera faults).",
        ),
    ] = ",".join(EVAL_CONDITIONS),
    seeds: Annotated[
        str, typer.Option("--seeds", help="Evaluation seeds (0-999), e.g. '0-1' or '0,5'.")
    ] = "0-1",
    frames: Annotated[
        int, typer.Option("--frames", help="Scored frames per camera and seed (5 frames/s).")
    ] = 60,
    iou: Annotated[float, typer.Option("--iou", help="IoU for a true positive.")] = 0.5,
    min_height_px: Annotated[
        float | None,
        typer.Option(
            "--min-height-px",
            help="Targets are >= this many px tall (smaller vehicles become ignore regions); "
            "default 1/45 of the frame height (8 px at 360 rows).",
        ),
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print machine-readable JSON only.")
    ] = False,
    out: Annotated[
        Path | None, typer.Option("--out", help="Also write detect_<backend>.json here.")
    ] = None,
    cfg: Annotated[Path | None, typer.Option("--cfg", help="darknet: the .cfg file.")] = None,
    weights: Annotated[
        Path | None, typer.Option("--weights", help="darknet: the .weights file.")
    ] = None,
    model: Annotated[Path | None, typer.Option("--model", help="onnx: the .onnx file.")] = None,
    names: Annotated[
        Path | None, typer.Option("--names", help="darknet/onnx: class names file.")
    ] = None,
    conf: Annotated[
        float | None, typer.Option("--conf", help="Confidence threshold (backend default).")
    ] = None,
    settings: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            help="A backend config field, KEY=VALUE (repeatable), e.g. --set warmup_s=30 "
            "--set method=knn for bgsub, --set input_size_px=320 for darknet.",
        ),
    ] = None,
) -> None:
    """Precision, recall and AP50 of a detector per condition on unseen rendered SUMO scenes.

    Each seed is a SUMO run of the two-ring map filmed by the four cameras (60 s warm-up, then
    --frames frames at 5 frames/s; the 'urban' vehicle mix). Vehicles < 50 % visible or < 8 px
    tall (--min-height-px) are ignore regions. Recall is also given per height band and class.

    Example: signalsight evaluate detect --backend bgsub --seeds 0-1 --frames 60 --json
    """
    from signalsight.provenance import provenance
    from signalsight.vision.detect.base import create_detector

    conds = _split_names(
        conditions, ("day", "dusk", "night", "rain", "fog", "hard"), "--conditions"
    )
    seed_list = parse_seeds(seeds)
    from signalsight.vision.labels import check_split

    for seed in seed_list:
        check_split(seed, "eval")
    if frames < 1:
        raise ValueError(f"--frames must be >= 1, got {frames}")
    if not 0.0 < iou <= 1.0:
        raise ValueError(f"--iou must be in (0, 1], got {iou}")
    if min_height_px is not None and not (math.isfinite(min_height_px) and min_height_px >= 1):
        raise ValueError(f"--min-height-px must be >= 1, got {min_height_px}")
    options = _backend_options(backend, cfg, weights, model, names, conf)
    options.update(parse_settings(settings or []))
    try:
        create_detector(backend, **options)
    except TypeError as exc:  # an unknown config field
        raise ValueError(f"--set: {exc}") from None  # fail fast on bad files before SUMO runs

    err = Console(stderr=True)
    total = len(conds) * len(seed_list) * frames * 4
    t0 = time.perf_counter()
    with _progress(err) as progress:
        task = progress.add_task(f"evaluating {backend}", total=total)
        rows, config = evaluate_backend(
            lambda: create_detector(backend, **options),
            conditions=conds,
            seeds=seed_list,
            n_frames=frames,
            iou=iou,
            on_frames=lambda n: progress.advance(task, n),
            min_height_px=min_height_px,
        )
    result = {
        "backend": backend,
        "iou": iou,
        "min_height_px": min_height_px,
        "results": rows,
        "seeds": list(seed_list),
        "frames_per_camera": frames,
        "cameras": ["north", "south", "east", "west"],
        "config": _config_dict(config),
        "wall_s": round(time.perf_counter() - t0, 2),
        "provenance": provenance(),
    }
    text = json.dumps(result, indent=2, allow_nan=False)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"detect_{backend}.json"
        path.write_text(text + "\n")
        err.print(f"wrote {path}")
    if as_json:
        sys.stdout.write(text + "\n")
        return
    t = Table(
        title=f"{backend}: detection at IoU {iou} (seeds {seeds}, {frames} frames x 4 "
        "cameras each)",
        title_justify="left",
    )
    for col in ("condition", "precision", "recall", "ap50", "n_frames", "n_vehicles", "fp"):
        t.add_column(col, justify="left" if col == "condition" else "right")
    for r in rows:
        t.add_row(
            *(
                ("-" if r[c] is None else f"{r[c]:.3f}")
                if c in ("precision", "recall", "ap50")
                else str(r[c])
                for c in (
                    "condition",
                    "precision",
                    "recall",
                    "ap50",
                    "n_frames",
                    "n_vehicles",
                    "fp",
                )
            )
        )
    Console().print(t)
    for r in rows:
        bands = ", ".join(
            f"{k} px {v['recall']:.2f} ({v['targets']})"
            for k, v in r["recall_by_height_px"].items()
            if v["targets"]
        )
        kinds = ", ".join(
            f"{k} {v['recall']:.2f} ({v['targets']})" for k, v in r["recall_by_kind"].items()
        )
        Console().print(f"{r['condition']}: recall by height {bands}; by class {kinds}")
    Console().print(f"wall time {result['wall_s']:.1f} s")


# --- benchmark ---------------------------------------------------------------------------------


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


def _bench_frames(n_cameras: int = 4, n_frames: int = 40, seed: int = 0) -> list[list[np.ndarray]]:
    """Per camera, a sequence of rendered frames: a queue at the stop line and a moving platoon."""
    import math as _m

    from signalsight.vision.camera import lane_point_from_end, place_camera
    from signalsight.vision.render import Renderer, VehiclePose, cross_junction, queue_poses

    scene, incoming = cross_junction()
    out = []
    for lane in incoming[:n_cameras]:
        r = Renderer(place_camera(lane), scene, "day", seed=seed)
        queue = queue_poses(lane, 5, prefix=f"{lane.name}q", seed=seed)
        u = lane.end_direction
        heading = _m.degrees(_m.atan2(u[0], u[1])) % 360.0
        frames = []
        for k in range(n_frames):
            moving = []
            for j in range(4):
                d = 75.0 - ((k * 2.0 + j * 9.0) % 40.0)
                xy = lane_point_from_end(lane, d) + np.array([u[1], -u[0]]) * -3.2
                moving.append(
                    VehiclePose(
                        f"{lane.name}m{j}", float(xy[0]), float(xy[1]), (heading + 180.0) % 360.0
                    )
                )
            frames.append(r.render(queue + moving).image)
        out.append(frames)
    return out


def _time_over(
    call: Callable[[Any], Any], items: Sequence[Any], n_calls: int, warmup: int = 3
) -> tuple[list[float], list[float]]:
    """Wall and CPU seconds (this thread: with one thread, the compute without the time other
    processes took the core) of each of ``n_calls`` calls of ``call`` on ``items`` in turn."""
    for k in range(warmup):
        call(items[k % len(items)])
    wall, cpu = [], []
    for k in range(n_calls):
        item = items[(k + warmup) % len(items)]
        t0, c0 = time.perf_counter(), time.thread_time()
        call(item)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return wall, cpu


def bench_backends(
    backends: Sequence[str],
    *,
    n_frames: int = 200,
    batch: int = 4,
    onnx_size_px: int = 640,
    log: Callable[[str], None] = print,
) -> list[dict[str, Any]]:
    """Median ms per frame (single frames and ``batch`` frames per call) per backend, one core."""
    import cv2

    from signalsight.vision.detect.base import create_detector
    from signalsight.vision.detect.darknet import write_random_weights, yolov4_tiny_cfg

    cv2.setNumThreads(1)
    seqs = _bench_frames()
    flat = [f for group in zip(*seqs, strict=True) for f in group]  # camera-interleaved
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="signalsight-bench-") as tmp:
        for name in backends:
            row: dict[str, Any] = {"backend": name}
            try:
                if name.startswith("darknet"):
                    w = write_random_weights(yolov4_tiny_cfg(), Path(tmp) / "yolov4-tiny.weights")
                    if name == "darknet":
                        det = create_detector("darknet", weights=str(w))
                    else:  # darknet-416x256: the 16:9 frame letterboxed, same weights
                        det = create_detector(
                            "darknet", weights=str(w), input_height_px=256, letterbox=True
                        )
                    row["model"] = "YOLOv4-Tiny cfg, random weights"
                    c = det.config
                    row["input_px"] = [c.input_size_px, c.input_height_px or c.input_size_px]
                elif name == "onnx":
                    m = write_yolov8n_onnx(Path(tmp) / "yolov8n.onnx", onnx_size_px)
                    det = create_detector("onnx", model=str(m), intra_op_num_threads=1)
                    row["model"] = "YOLOv8n architecture, random weights"
                    row["input_px"] = onnx_size_px
                elif name == "bgsub":
                    det = create_detector("bgsub")
                    row["model"] = f"{det.config.method} background subtraction"
                    row["input_px"] = list(flat[0].shape[1::-1])
                else:
                    det = create_detector(name)
                    row["model"] = type(det).__name__
                    cfgd = _config_dict(det.config)
                    if "input_width_px" in cfgd:
                        row["input_px"] = [cfgd["input_width_px"], cfgd.get("input_height_px")]
                    else:
                        row["input_px"] = cfgd.get("input_size_px")
            except (ImportError, OSError, RuntimeError, ValueError, KeyError) as exc:
                row["skipped"] = f"{type(exc).__name__}: {exc}"
                log(f"{name}: skipped ({row['skipped']})")
                rows.append(row)
                continue
            log(f"{name}: timing {n_frames} frames")
            items = seqs[0] if name == "bgsub" else flat  # bgsub: one camera, in order
            wall, cpu = _time_over(det.detect, items, n_frames)
            ms = statistics.median(wall) * 1000.0
            row.update(
                ms_per_frame=round(ms, 3),
                frames_per_s=round(1000.0 / ms, 1),
                cpu_ms_per_frame=round(statistics.median(cpu) * 1000.0, 3),
            )
            if name != "bgsub" and batch > 1:  # the four cameras in one forward pass
                groups = [flat[k : k + batch] for k in range(0, len(flat) - batch + 1, batch)]
                bt, bc = _time_over(det.detect_batch, groups, max(3, n_frames // batch))
                bms = statistics.median(bt) * 1000.0 / batch
                row.update(
                    batch=batch,
                    batch_ms_per_frame=round(bms, 3),
                    batch_frames_per_s=round(1000.0 / bms, 1),
                    batch_cpu_ms_per_frame=round(statistics.median(bc) * 1000.0 / batch, 3),
                )
            best = min(row["ms_per_frame"], row.get("batch_ms_per_frame", math.inf))
            row["realtime_4_cameras_5_fps"] = bool(1000.0 / best >= REALTIME_FPS)
            best_cpu = min(row["cpu_ms_per_frame"], row.get("batch_cpu_ms_per_frame", math.inf))
            row["realtime_4_cameras_5_fps_cpu"] = bool(1000.0 / max(best_cpu, 1e-9) >= REALTIME_FPS)
            rows.append(row)
    return rows


def bench_detect_command(
    backends: Annotated[
        str,
        typer.Option(
            "--backends",
            help="Comma-separated: bundled, bgsub, darknet (416x416), darknet-416x256 "
            "(letterboxed 16:9), onnx.",
        ),
    ] = ",".join(BENCH_BACKENDS),
    frames: Annotated[int, typer.Option("--frames", help="Timed calls per backend.")] = 200,
    batch: Annotated[
        int, typer.Option("--batch", help="Frames per forward pass in the batched run.")
    ] = 4,
    onnx_size: Annotated[
        int, typer.Option("--onnx-size", help="Input side of the YOLOv8n ONNX graph.")
    ] = 640,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print machine-readable JSON only.")
    ] = False,
) -> None:
    """Median ms per frame and frames/s of each detector backend on one core.

    Threads are limited to one (cv2.setNumThreads(1), onnxruntime intra_op 1); pin the process
    as well for clean numbers: taskset -c 0 signalsight bench detect. Real time for the paper's
    junction = four cameras at 5 frames/s = 20 frames/s.

    Example: taskset -c 0 signalsight bench detect --backends darknet,bgsub --frames 100 --json
    """
    from signalsight.provenance import provenance

    names = _split_names(backends, BENCH_BACKENDS, "--backends")
    if frames < 1:
        raise ValueError(f"--frames must be >= 1, got {frames}")
    if batch < 1:
        raise ValueError(f"--batch must be >= 1, got {batch}")
    if onnx_size <= 0 or onnx_size % 32:
        raise ValueError(f"--onnx-size must be a positive multiple of 32, got {onnx_size}")
    err = Console(stderr=True)
    rows = bench_backends(
        names, n_frames=frames, batch=batch, onnx_size_px=onnx_size, log=err.print
    )
    import os

    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    result = {
        "results": rows,
        "frames": frames,
        "batch": batch,
        "threads": 1,
        "cpu_affinity": affinity,
        "realtime_needs_frames_per_s": REALTIME_FPS,
        "provenance": provenance(),
    }
    if as_json:
        sys.stdout.write(json.dumps(result, indent=2) + "\n")
        return
    t = Table(title=f"detector speed, one thread (CPUs allowed: {affinity})", title_justify="left")
    cols = ("backend", "model", "input", "ms/frame", "CPU ms", "frames/s", f"ms/frame x{batch}",
            f"CPU ms x{batch}", f"frames/s x{batch}", "4 cams @ 5 fps (wall/CPU)")  # fmt: skip
    for col in cols:
        t.add_column(col, justify="left" if col in ("backend", "model") else "right")

    def num(r: dict[str, Any], key: str, fmt: str) -> str:
        return format(r[key], fmt) if key in r else "-"

    for r in rows:
        if "skipped" in r:
            t.add_row(r["backend"], f"skipped: {r['skipped']}", *[""] * (len(cols) - 2))
            continue
        yes = {True: "yes", False: "no"}
        t.add_row(
            r["backend"], r["model"], str(r["input_px"]), num(r, "ms_per_frame", ".2f"),
            num(r, "cpu_ms_per_frame", ".2f"), num(r, "frames_per_s", ".1f"),
            num(r, "batch_ms_per_frame", ".2f"), num(r, "batch_cpu_ms_per_frame", ".2f"),
            num(r, "batch_frames_per_s", ".1f"),
            f"{yes[r['realtime_4_cameras_5_fps']]}/{yes[r['realtime_4_cameras_5_fps_cpu']]}",
        )  # fmt: skip
    Console().print(t)


def register(*, evaluate_app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``evaluate detect`` and ``bench detect``."""
    evaluate_app.command("detect")(evaluate_detect_command)
    bench_app.command("detect")(bench_detect_command)
