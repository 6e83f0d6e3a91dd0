"""Train the bundled vehicle detector on synthetic camera frames and export it to ONNX.

``python -m signalsight.experiments.train_detector --out PATH [--seed 0] [--frames N] [--epochs E]``

1. **Data**: ``labelled_frames(split="train")`` over many training seeds (each seed: its own SUMO
   run, vehicle amounts, camera poses, colours, textures, noise and jittered light), conditions
   day/dusk/night/rain/fog, frames rendered at 640x360 (then letterboxed to the model input like
   at run time), at 320x180 and at 320x192. Cached as one ``.npz`` under the temporary folder
   (``--cache``), never in the repository.
2. **Model**: :class:`TinyCenterNet` (see ``docs/detector.md``): a CenterNet-style single-class
   detector, stride-4 output (heatmap, box size, centre offset) over a small FPN.
3. **Training**: focal loss on the heatmap, L1 on log-size and offset, AdamW with a one-cycle
   schedule, seeded (``torch.manual_seed``, ``numpy`` generators), ``torch.set_num_threads``.
   Augmentation: brightness/contrast/colour gains, extra sensor noise, blur. No horizontal flip:
   the scenes are right-hand traffic seen from the kerb side, and flipping would teach layouts the
   cameras never see.
4. **Export**: ONNX opset 17, dynamic batch axis, outputs ``heat`` (sigmoid, peaks only: a 3x3 max
   pool keeps local maxima) and ``box`` (log width, log height, offset x, offset y); a model card
   JSON beside it.

Needs PyTorch (the ``train`` extra: ``pip install torch==2.13.0 onnx``); running the model needs
only onnxruntime. (It lives in ``experiments/`` because its data come from SUMO runs, which
``vision/`` never imports; the shipped model's card records the command under its old path,
``python -m signalsight.vision.detect.train``.)
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.experiments.detector_model import (
    INPUT_HW,
    STRIDE,
    _torch,
    export_onnx,
    gaussian_targets,
    make_model,
)
from signalsight.sim.dataset import labelled_frames
from signalsight.vision.detect.bundled import letterbox
from signalsight.vision.labels import CONDITIONS_TRAIN, TRAIN_SEEDS, is_target

__all__ = [
    "INPUT_HW",
    "STRIDE",
    "DataConfig",
    "build_dataset",
    "export_onnx",
    "gaussian_targets",
    "main",
    "make_model",
    "train_and_export",
]

CROP_WIDTH_PX = 192  # training sees random 192-px-wide strips of the 320-px input
CONDITION_WEIGHTS = {
    "day": 0.26,
    "dusk": 0.13,
    "night": 0.16,
    "rain": 0.15,
    "fog": 0.1,
    "hard": 0.2,  # a seeded light/weather with 2-4 camera faults (vision.faults)
}
RENDER_SIZES = (((640, 360), 0.5), ((320, 180), 0.3), ((320, 192), 0.2))


@dataclass(frozen=True)
class DataConfig:
    """What the cached training set holds."""

    seed: int = 0
    n_frames: int = 6000
    frames_per_camera: int = 6
    frame_gap_s: float = 2.5

    @property
    def n_scenes(self) -> int:
        return math.ceil(self.n_frames / (4 * self.frames_per_camera))


def _scene_choices(seed: int, k: int) -> tuple[int, str, tuple[int, int], float]:
    rng = np.random.default_rng([seed, k, 77])
    scene_seed = TRAIN_SEEDS.start + seed * 50_000 + k
    names = list(CONDITION_WEIGHTS)
    cond = names[int(rng.choice(len(names), p=list(CONDITION_WEIGHTS.values())))]
    sizes = [s for s, _ in RENDER_SIZES]
    size = sizes[int(rng.choice(len(sizes), p=[p for _, p in RENDER_SIZES]))]
    warmup = float(rng.uniform(20.0, 240.0))
    return scene_seed, cond, size, warmup


def build_dataset(config: DataConfig, cache: Path, log=print) -> dict[str, np.ndarray]:
    """Render (or load from ``cache``) the training frames, letterboxed to :data:`INPUT_HW`.

    Returns arrays ``images`` (N, H, W, 3) uint8, ``boxes`` (M, 4) float32 in input pixels,
    ``box_frame`` (M,) int32, ``box_target`` (M,) bool, ``frame_condition`` (N,) str,
    ``frame_seed`` (N,) int.
    """
    if cache.exists():
        with np.load(cache) as z:
            data = {k: z[k] for k in z.files}
        if len(data["images"]) >= config.n_frames:
            log(f"loaded {len(data['images'])} frames from {cache}")
            return data
    images: list[np.ndarray] = []
    boxes: list[np.ndarray] = []
    box_frame: list[int] = []
    box_target: list[bool] = []
    conds: list[str] = []
    seeds: list[int] = []
    started = time.perf_counter()
    for k in range(config.n_scenes):
        scene_seed, cond, (w, h), warmup = _scene_choices(config.seed, k)
        for frame in labelled_frames(
            scene_seed,
            cond,
            split="train",
            n_frames=config.frames_per_camera,
            fps=1.0 / config.frame_gap_s,
            width=w,
            height=h,
            warmup_s=warmup,
        ):
            image, scale = letterbox(frame.image, INPUT_HW)
            n = len(images)
            images.append(image)
            conds.append(cond)
            seeds.append(scene_seed)
            for obj in frame.objects:
                boxes.append(np.array(obj.box_xyxy, np.float32) * scale)
                box_frame.append(n)
                box_target.append(is_target(obj, image_height_px=h))
        if k % 10 == 0:
            log(
                f"scene {k + 1}/{config.n_scenes} (seed {scene_seed}, {cond}, {w}x{h}): "
                f"{len(images)} frames, {time.perf_counter() - started:.0f} s"
            )
    data = {
        "images": np.stack(images),
        "boxes": np.array(boxes, np.float32).reshape(-1, 4),
        "box_frame": np.array(box_frame, np.int32),
        "box_target": np.array(box_target, bool),
        "frame_condition": np.array(conds),
        "frame_seed": np.array(seeds, np.int64),
    }
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, **data)
    log(f"rendered {len(images)} frames in {time.perf_counter() - started:.0f} s -> {cache}")
    return data


def _augment(torch: Any, x: Any, gen: Any) -> Any:
    """Photometric augmentation of a float BGR batch (N, 3, H, W) in 0..255."""
    n = x.shape[0]
    u = lambda lo, hi, *shape: lo + (hi - lo) * torch.rand(*shape, generator=gen)  # noqa: E731
    mean = x.mean(dim=(1, 2, 3), keepdim=True)
    contrast = u(0.7, 1.3, n, 1, 1, 1)
    bright = u(0.65, 1.35, n, 1, 1, 1)
    colour = u(0.9, 1.1, n, 3, 1, 1)
    x = ((x - mean) * contrast + mean) * bright * colour
    sigma = u(0.0, 6.0, n, 1, 1, 1) * (torch.rand(n, 1, 1, 1, generator=gen) < 0.5)
    x = x + torch.randn(x.shape, generator=gen) * sigma
    return x.clamp(0.0, 255.0)


def train_and_export(
    data: dict[str, np.ndarray],
    *,
    out: Path,
    seed: int,
    epochs: int,
    batch: int,
    threads: int,
    lr: float,
    init: Path | None = None,
    dense: bool = True,
    log=print,
) -> dict[str, Any]:
    """Train :func:`make_model` on ``data`` and write ``out`` (ONNX); return the model card."""
    torch = _torch()
    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    t = gaussian_targets(data)
    images = torch.from_numpy(data["images"])  # N, H, W, 3 uint8
    heat = torch.from_numpy(t["heat"])
    weight = torch.from_numpy(t["weight"])
    reg = torch.from_numpy(t["reg"])
    reg_w = torch.from_numpy(t["reg_w"])
    n = len(images)
    # positives grouped by frame, for gathering per batch
    order = np.argsort(t["pos_frame"], kind="stable")
    pos_frame, pos_y, pos_x = t["pos_frame"][order], t["pos_y"][order], t["pos_x"][order]
    pos_box = torch.from_numpy(t["pos_box"][order])
    pos_extent = t["pos_extent"][order]
    ow = INPUT_HW[1] // STRIDE
    crop_cells = CROP_WIDTH_PX // STRIDE
    starts = np.searchsorted(pos_frame, np.arange(n + 1))

    model = make_model()
    if init is not None:
        import onnx
        from onnx import numpy_helper

        weights = {
            i.name.removeprefix("net."): torch.from_numpy(numpy_helper.to_array(i).copy())
            for i in onnx.load(str(init)).graph.initializer
            if i.name.startswith("net.")
        }
        model.load_state_dict(weights)
        log(f"initialised from {init}")
    model = model.to(memory_format=torch.channels_last)
    steps_per_epoch = n // batch
    total = steps_per_epoch * epochs
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=total, pct_start=0.1)
    started = time.perf_counter()
    history = []
    model.train()
    step = 0
    for epoch in range(epochs):
        perm = rng.permutation(n)
        sums = np.zeros(3)
        for k in range(steps_per_epoch):
            idx = np.sort(perm[k * batch : (k + 1) * batch])
            # a random vertical strip of the frames (the net is fully convolutional)
            c0 = int(rng.integers(0, ow - crop_cells + 1))
            c1 = c0 + crop_cells
            x0 = c0 * STRIDE
            x = images[idx, :, x0 : x0 + CROP_WIDTH_PX].permute(0, 3, 1, 2).to(torch.float32)
            x = _augment(torch, x.contiguous(memory_format=torch.channels_last), gen)
            logit, box = model(x)
            p = torch.sigmoid(logit[:, 0]).clamp(1e-4, 1 - 1e-4)
            g, w = heat[idx, :, c0:c1], weight[idx, :, c0:c1].clone()
            rw = reg_w[idx, :, c0:c1].clone()
            sel = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in idx])
            ext = pos_extent[sel]
            inside = (ext[:, 0] >= c0) & (ext[:, 2] <= c1)
            cut = ~inside & (ext[:, 2] > c0) & (ext[:, 0] < c1)
            for j in np.flatnonzero(cut):
                # a vehicle the strip cuts: neither a positive nor a negative
                e = ext[j]
                region = (
                    int(np.searchsorted(idx, pos_frame[sel[j]])),
                    slice(max(0, int(e[1]) - 1), math.ceil(e[3]) + 1),
                    slice(max(0, int(e[0]) - c0 - 1), max(0, math.ceil(e[2]) - c0 + 1)),
                )
                w[region] = 0.0
                rw[region] = 0.0
            sel = sel[inside]
            pos = ((g >= 1.0) & (w > 0)).to(p.dtype)
            pos_loss = -((1 - p) ** 2) * torch.log(p) * pos
            neg_loss = -((1 - g) ** 4) * p**2 * torch.log(1 - p) * (1 - pos) * w
            n_pos = max(float(pos.sum()), 1.0)
            hm_loss = (pos_loss.sum() + neg_loss.sum()) / n_pos
            if dense:
                err = (box - reg[idx, :, :, c0:c1]).abs().sum(dim=1)
                box_loss = (err * rw).sum() / (4 * max(float(rw.sum()), 1.0))
            elif len(sel):
                local = torch.from_numpy(np.searchsorted(idx, pos_frame[sel]))
                py = torch.from_numpy(pos_y[sel])
                px = torch.from_numpy(pos_x[sel] - c0)
                pred = box[local, :, py, px]
                box_loss = torch.nn.functional.l1_loss(pred, pos_box[sel], reduction="sum") / (
                    4 * len(sel)
                )
            else:
                box_loss = box.sum() * 0.0
            loss = hm_loss + box_loss
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            sums += (loss.item(), hm_loss.item(), box_loss.item())
        mean = sums / max(steps_per_epoch, 1)
        history.append([round(float(v), 5) for v in mean])
        log(
            f"epoch {epoch + 1}/{epochs}: loss {mean[0]:.4f} (heat {mean[1]:.4f}, box "
            f"{mean[2]:.4f}), {time.perf_counter() - started:.0f} s"
        )
    train_s = time.perf_counter() - started
    model.eval()
    export_onnx(model, out)
    n_params = sum(int(p.numel()) for p in model.parameters())
    return {
        "model": "TinyCenterNet: CenterNet-style, stride-4 heatmap, log size, offset; 3-level FPN",
        "classes": ["vehicle"],
        "input": {
            "layout": "NHWC uint8 BGR",
            "height_px": INPUT_HW[0],
            "width_px": INPUT_HW[1],
            "letterbox": "scale to fit, pad right/bottom with 114",
        },
        "outputs": {
            "heat": "N x 1 x H/4 x W/4, sigmoid score, non-peaks (3x3 max pool) zeroed",
            "box": "N x 4 x H/4 x W/4: log width, log height (input px), offset x, offset y",
        },
        "stride": STRIDE,
        "params": n_params,
        "opset": 17,
        "train": {
            "seed": seed,
            "epochs": epochs,
            "batch": batch,
            "lr": lr,
            "threads": threads,
            "steps": total,
            "init": str(init) if init else None,
            "dense_box_regression": dense,
            "train_s": round(train_s, 1),
            "final_loss": history[-1][0] if history else None,
            "loss_history": history,
        },
        "versions": _card_versions(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m signalsight.experiments.train_detector", description=__doc__.split("\n")[0]
    )
    parser.add_argument("--out", type=Path, required=True, help="ONNX file to write")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--frames", type=int, default=6000, help="training frames")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--lr", type=float, default=4e-3)
    parser.add_argument(
        "--cache", type=Path, default=None, help="training-set .npz (default: under the temp dir)"
    )
    parser.add_argument("--data-only", action="store_true", help="only render the training set")
    parser.add_argument("--init", type=Path, default=None, help="start from this ONNX model")
    parser.add_argument(
        "--centre-box-loss",
        action="store_true",
        help="box loss at the centre cell only (CenterNet) instead of the Gaussian core",
    )
    raw_args = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(raw_args)
    config = DataConfig(seed=args.seed, n_frames=args.frames)
    cache = args.cache or Path(tempfile.gettempdir()) / (
        f"signalsight-detect-train-s{args.seed}-n{args.frames}.npz"
    )
    t0 = time.perf_counter()
    data = build_dataset(config, cache)
    data_s = time.perf_counter() - t0
    if args.data_only:
        return 0
    card = train_and_export(
        data,
        out=args.out,
        seed=args.seed,
        epochs=args.epochs,
        batch=args.batch,
        threads=args.threads,
        lr=args.lr,
        init=args.init,
        dense=not args.centre_box_loss,
    )
    card.update(
        {
            "command": "python -m signalsight.experiments.train_detector "
            + " ".join(argv or sys.argv[1:]),
            "data": {
                "n_frames": len(data["images"]),
                "n_boxes": len(data["boxes"]),
                "n_target_boxes": int(data["box_target"].sum()),
                "scene_seeds": [int(data["frame_seed"].min()), int(data["frame_seed"].max())],
                "split": "train",
                "conditions": {
                    c: int((data["frame_condition"] == c).sum()) for c in CONDITIONS_TRAIN
                },
                "render_sizes": [f"{w}x{h}" for (w, h), _ in RENDER_SIZES],
                "frames_per_camera": config.frames_per_camera,
                "frame_gap_s": config.frame_gap_s,
                "prepare_s": round(data_s, 1),  # rendering, or loading the cache
            },
            "platform": platform.platform(),
            "python": platform.python_version(),
        }
    )
    card_path = args.out.with_suffix(".json")
    card_path.write_text(json.dumps(card, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out} ({args.out.stat().st_size / 1024:.0f} KiB) and {card_path}")
    return 0


def _card_versions() -> dict[str, Any]:
    import onnx
    import torch

    return {"torch": torch.__version__, "onnx": onnx.__version__, "numpy": np.__version__}


if __name__ == "__main__":
    raise SystemExit(main())
