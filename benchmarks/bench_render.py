"""Benchmark (not a test): frames per second of one 640x360 camera with ~20 visible vehicles.

Run on one core::

    taskset -c 0 python benchmarks/bench_render.py

The scene is the paper's junction shape in plain geometry: a queue of 14 cars on the watched
approach and 6 cars leaving on the other lane, day condition with shadows and sensor noise.
"""

from __future__ import annotations

import argparse
import statistics
import time

import cv2

from signalsight.vision.camera import CameraIntrinsics, place_camera
from signalsight.vision.render import Renderer, cross_junction, queue_poses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--condition", default="day")
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=360)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    scene, incoming = cross_junction()
    camera = place_camera(incoming[0], CameraIntrinsics(args.width, args.height))
    poses = queue_poses(incoming[0], 14, prefix="q")
    # the other lane of the same road: cars leaving the junction, seen from behind
    leaving = next(lane for lane in scene.lanes if lane.name == "to_north")
    from signalsight.vision.camera import LaneGeometry

    reverse = LaneGeometry("leaving", leaving.shape_xy_m[::-1], leaving.width_m)
    for p in queue_poses(reverse, 6, gap_m=12.0, first_m=8.0, prefix="l"):
        poses.append(
            type(p)(
                p.vehicle_id, p.x_m, p.y_m, (p.heading_deg + 180.0) % 360.0, color_rgb=p.color_rgb
            )
        )
    renderer = Renderer(camera, scene, args.condition, seed=0)
    frame = renderer.render(poses)
    times = []
    for _ in range(args.frames):
        t0 = time.perf_counter()
        renderer.render(poses)
        times.append(time.perf_counter() - t0)
    median_ms = statistics.median(times) * 1e3
    print(
        f"{args.width}x{args.height} {args.condition}: {len(frame.objects)} visible vehicles, "
        f"median {median_ms:.2f} ms/frame = {1e3 / median_ms:.0f} frames/s "
        f"(mean {statistics.fmean(times) * 1e3:.2f} ms over {args.frames} frames)"
    )


if __name__ == "__main__":
    main()
