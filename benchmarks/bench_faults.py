"""Benchmark (not a test): added cost of each camera fault per 640x360 frame, one core.

Run::

    taskset -c 0 python benchmarks/bench_faults.py

The scene is bench_render.py's: 14 queued cars and 6 leaving, one camera. For each fault (at a
typical strength of the ``hard`` condition) it times :meth:`Faults.apply` alone on copies of
the same clean frame (moving time, so shake and exposure do their work every frame) and prints
the median milliseconds per frame; then the same for the fault mixes of the first ``hard``
seeds, H.264 timed apart. Times are the thread's CPU time (``time.thread_time``), so other
processes on a busy machine do not count; wall time on an idle core is the same.
"""

from __future__ import annotations

import argparse
import statistics
import time
from dataclasses import replace

import cv2

from signalsight.vision.camera import CameraIntrinsics, LaneGeometry, place_camera
from signalsight.vision.render import (
    FaultConfig,
    Faults,
    Renderer,
    VehiclePose,
    cross_junction,
    queue_poses,
    resolve_condition,
)

FAULTS = {
    "shake": FaultConfig(shake_px=2.0),
    "exposure": FaultConfig(exposure_step=0.35, exposure_every_s=2.0),
    "glare": FaultConfig(glare=0.6),
    "wet": FaultConfig(wet=0.8),
    "dirt": FaultConfig(dirt=0.7),
    "blur": FaultConfig(blur_px=1.2),
    "lowres": FaultConfig(resolution=0.6),
    "h264": FaultConfig(h264_kbps=900),
    "drops": FaultConfig(drop=0.05, duplicate=0.05),
}


def scene_poses() -> tuple[object, object, list[VehiclePose]]:
    scene, incoming = cross_junction()
    poses = queue_poses(incoming[0], 14, prefix="q")
    leaving = next(lane for lane in scene.lanes if lane.name == "to_north")
    reverse = LaneGeometry("leaving", leaving.shape_xy_m[::-1], leaving.width_m)
    for p in queue_poses(reverse, 6, gap_m=12.0, first_m=8.0, prefix="l"):
        poses.append(replace(p, heading_deg=(p.heading_deg + 180.0) % 360.0))
    return scene, incoming, poses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--condition", default="day", help="the light under the faults")
    parser.add_argument("--seeds", type=int, default=12, help="hard seeds to time")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    scene, incoming, poses = scene_poses()
    camera = place_camera(incoming[0], CameraIntrinsics(640, 360))  # type: ignore[attr-defined]
    base = Renderer(camera, scene, args.condition, seed=0)  # type: ignore[arg-type]
    clean = base.render(poses)
    print(
        f"640x360 {args.condition}, {len(clean.objects)} visible vehicles, median ms/frame "
        "of thread CPU time (least in brackets):"
    )
    for name, config in FAULTS.items():
        med, low = time_faults(config, camera, base, clean, args.frames, name == "h264")
        print(f"  {name:9s} {med:6.2f}  (least {low:.2f})")
    print("hard condition, its faults on the same frame (H.264 apart):")
    for seed in range(args.seeds):
        config = resolve_condition("hard", seed).faults
        med, low = time_faults(config, camera, base, clean, args.frames)
        h264, h264_low = time_faults(config, camera, base, clean, args.frames, True)
        print(
            f"  seed {seed:2d}: {med:5.2f} (least {low:4.2f}) + h264 {h264:5.2f} "
            f"(least {h264_low:4.2f})  {config.describe()}"
        )


def time_faults(
    config: FaultConfig, camera, base: Renderer, clean, n: int, h264_only: bool = False
) -> tuple[float, float]:
    """Median and least ms of ``config``'s faults (less H.264, or H.264 alone) on ``clean``."""
    if h264_only:
        if config.h264_kbps <= 0:
            return 0.0, 0.0
        config = FaultConfig(h264_kbps=config.h264_kbps, h264_fps=config.h264_fps)
    else:
        config = replace(config, h264_kbps=0.0)
    faults = Faults(config, camera, seed=0)
    faults.prepare_background(base.background)
    times = []
    for k in range(n):
        frame = replace(clean, image=clean.image.copy())
        t0 = time.thread_time()
        faults.apply(frame, k / 5.0)
        times.append(time.thread_time() - t0)
    return statistics.median(times) * 1e3, min(times) * 1e3


if __name__ == "__main__":
    main()
