"""What a 4-click camera calibration costs the approach view, against the exact camera.

For a lamppost camera of our renders (8 m up, 60 deg field of view, looking up its lane), four road
points are "clicked": the lane's corners at the stop line and ``--far`` metres up, each off by a
seeded N(0, sigma) and rounded to a whole pixel (``clicked_calibration``). The fitted camera's
ruler is compared with the exact camera's along the lane: the worst scale error of distances
(what a speed is read with) out to 60 m, and the worst distance error (what a queue length is
read with), over ``--seeds`` seeds per row; the median and the 90th percentile are printed.

    python benchmarks/bench_calibration.py [--seeds 40] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from signalsight.provenance import provenance
from signalsight.vision.approach import lane_ruler
from signalsight.vision.calibration import clicked_calibration
from signalsight.vision.camera import Camera, CameraIntrinsics, CameraPose, LaneGeometry


def measure(width: int, height: int, far_m: float, noise_px: float, seeds: int) -> dict:
    lane = LaneGeometry("n", ((0.0, 120.0), (0.0, 0.0)), 3.2)
    true = Camera(
        "n", CameraIntrinsics(width, height, 60.0), CameraPose(4.0, -16.0, 8.0, 4.0, 15.3)
    )
    exact = lane_ruler(true, lane, 80.0)
    pts = np.array(exact.points_px)
    d_true = np.array(exact.distances_m)
    near = d_true <= 60.0
    scale, dist = [], []
    for seed in range(seeds):
        fitted = clicked_calibration(true, [lane], far_m=far_m, noise_px=noise_px, seed=seed)
        d = lane_ruler(fitted.camera, lane, 80.0).distance_m(pts)
        s = np.gradient(d, d_true)
        scale.append(float(np.abs(s[near] - 1).max()))
        dist.append(float(np.abs(d - d_true)[near].max()))
    return {
        "frame": f"{width}x{height}",
        "far_m": far_m,
        "click_sigma_px": noise_px,
        "seeds": seeds,
        "speed_error_median": round(float(np.median(scale)), 3),
        "speed_error_p90": round(float(np.quantile(scale, 0.9)), 3),
        "distance_error_m_median": round(float(np.median(dist)), 2),
        "distance_error_m_p90": round(float(np.quantile(dist, 0.9)), 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=40)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = [
        measure(w, h, far, sigma, args.seeds)
        for w, h in ((640, 360), (1280, 720))
        for far in (35.0, 60.0)
        for sigma in (0.0, 0.5, 1.0)
    ]
    if args.json:
        print(json.dumps({"rows": rows, "provenance": provenance(sys.argv[1:])}, indent=2))
        return 0
    print("frame     far m  click px  speed err median / p90   distance err m median / p90")
    for r in rows:
        print(
            f"{r['frame']:9} {r['far_m']:5.0f} {r['click_sigma_px']:9.1f}  "
            f"{r['speed_error_median']:6.3f} / {r['speed_error_p90']:.3f}            "
            f"{r['distance_error_m_median']:5.2f} / {r['distance_error_m_p90']:.2f}"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
