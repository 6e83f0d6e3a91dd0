"""``bench detect``: each detector backend timed on ONE core.

OpenCV and onnxruntime are limited to one thread (pin the process too with ``taskset -c 0``):
median milliseconds per frame, frames per second, and for the batching backends the same per
frame with ``--batch`` frames (the four cameras) per forward pass. Darknet runs the real
YOLOv4-Tiny cfg (416x416, 80 classes, shipped in the package) with architecture-equivalent random
weights; onnx a YOLOv8n-architecture graph (3.2 M random weights, exported with PyTorch when
installed, :mod:`signalsight.experiments.evaluate.yolov8n_onnx`), since real weights cannot be
fetched here.
"""

from __future__ import annotations

import math
import os
import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.experiments.evaluate.detection import config_dict
from signalsight.experiments.evaluate.yolov8n_onnx import write_yolov8n_onnx

__all__ = ["BENCH_BACKENDS", "REALTIME_FPS", "bench_backends", "bench_detect_from_options"]

BENCH_BACKENDS = ("bundled", "bgsub", "darknet", "darknet-416x256", "onnx")
REALTIME_FPS = 20.0  # four cameras at the paper's 5 frames/s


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

    from signalsight.vision.detect import create_detector, write_random_weights, yolov4_tiny_cfg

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
                    cfgd = config_dict(det.config)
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


def bench_detect_from_options(
    backends: Sequence[str],
    *,
    frames: int = 200,
    batch: int = 4,
    onnx_size: int = 640,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The ``bench detect`` options checked and timed: the rows of :func:`bench_backends` and
    the settings, the CPUs allowed and the provenance.

    Raises:
        ValueError: an unknown backend, ``frames`` or ``batch`` < 1, a bad ONNX input size.
    """
    from signalsight.experiments.names import check_names
    from signalsight.provenance import provenance

    names = check_names(backends, BENCH_BACKENDS, "--backends")
    if not names:
        raise ValueError("--backends expects at least one backend, got none")
    if frames < 1:
        raise ValueError(f"--frames must be >= 1, got {frames}")
    if batch < 1:
        raise ValueError(f"--batch must be >= 1, got {batch}")
    if onnx_size <= 0 or onnx_size % 32:
        raise ValueError(f"--onnx-size must be a positive multiple of 32, got {onnx_size}")
    rows = bench_backends(names, n_frames=frames, batch=batch, onnx_size_px=onnx_size, log=log)
    affinity = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "results": rows,
        "frames": frames,
        "batch": batch,
        "threads": 1,
        "cpu_affinity": affinity,
        "realtime_needs_frames_per_s": REALTIME_FPS,
        "provenance": provenance(),
    }
