"""Ground truth beside the frames: per-frame boxes, ids, visibility, stop-line crossings; export.

Produced from the world (vehicle poses) and the renderer's id buffer, never from the pixels, and
never fed back into the vision pipeline. Two exports:

* MOT-challenge text (``frame,id,bb_left,bb_top,bb_width,bb_height,conf,class,visibility``,
  frames 1-based; Milan et al. 2016, "MOT16: A benchmark for multi-object tracking", Sec. 3.3),
  readable by ``trackers.eval.load_mot_file``. ``class`` is 3 (MOT's "car"), ``conf`` 1 (consider).
* JSON with every field, the camera and the crossing events.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.vision.camera import Camera, LaneGeometry
from signalsight.vision.render.frame import ObjectTruth
from signalsight.vision.render.poses import VehiclePose

__all__ = [
    "MOT_CLASS_CAR",
    "CrossingEvent",
    "FrameTruth",
    "GroundTruthLog",
    "StopLine",
    "StopLineCounter",
    "crossing_time_s",
    "mot_line",
    "stop_line_of",
]

MOT_CLASS_CAR = 3  # MOT16/17 label "car"


@dataclass(frozen=True)
class StopLine:
    """A stop line: its centre, the lane's driving direction there and the lane's half width.

    Attributes:
        name: the approach it belongs to.
        centre_xy_m: centre of the stop line in metres.
        direction_xy: unit driving direction of the lane at the stop line.
        half_width_m: half the lane width in metres.
    """

    name: str
    centre_xy_m: tuple[float, float]
    direction_xy: tuple[float, float]
    half_width_m: float

    def signed_distance_m(self, x_m: float, y_m: float) -> tuple[float, float]:
        """(distance past the line along the driving direction, lateral offset), in metres.

        >>> StopLine("n", (0.0, 0.0), (0.0, -1.0), 1.6).signed_distance_m(0.5, 3.0)
        (-3.0, 0.5)
        """
        dx, dy = x_m - self.centre_xy_m[0], y_m - self.centre_xy_m[1]
        ux, uy = self.direction_xy
        return dx * ux + dy * uy, -dx * uy + dy * ux


def stop_line_of(lane: LaneGeometry) -> StopLine:
    """The stop line at the end of an incoming lane."""
    u = lane.end_direction
    c = lane.stop_point_m
    return StopLine(
        lane.name, (float(c[0]), float(c[1])), (float(u[0]), float(u[1])), lane.width_m / 2.0
    )


def crossing_time_s(t0_s: float, d0_m: float, t1_s: float, d1_m: float) -> float:
    """Linear interpolation of the time the front bumper reached the line (distance 0).

    >>> crossing_time_s(10.0, -1.0, 10.2, 3.0)
    10.05
    """
    if d1_m == d0_m:
        return t1_s
    return round(t0_s + (0.0 - d0_m) / (d1_m - d0_m) * (t1_s - t0_s), 9)


@dataclass(frozen=True)
class CrossingEvent:
    """A vehicle's front bumper crossed a stop line.

    Attributes:
        camera: the camera / approach whose stop line was crossed.
        vehicle_id: the pose's id.
        t_s: interpolated crossing time.
    """

    camera: str
    vehicle_id: str
    t_s: float


class StopLineCounter:
    """Finds stop-line crossings in a stream of poses (call it every simulation step).

    A crossing is the front bumper going from behind the line (< 0) to on or past it (>= 0)
    between two updates, within the lane's width (plus ``lateral_margin_m``).
    """

    def __init__(
        self, stop_line: StopLine, *, lateral_margin_m: float = 0.8, max_jump_m: float = 30.0
    ) -> None:
        self.stop_line = stop_line
        self.lateral_margin_m = lateral_margin_m
        self.max_jump_m = max_jump_m
        self.reset()

    def reset(self) -> None:
        self._last: dict[str, tuple[float, float]] = {}
        self._t_s: float | None = None

    def update(self, t_s: float, poses: Iterable[VehiclePose]) -> list[CrossingEvent]:
        """Crossings since the previous update, in time order."""
        if self._t_s is not None and t_s <= self._t_s:
            raise ValueError(f"expected increasing times, got {t_s} after {self._t_s}")
        line = self.stop_line
        limit = line.half_width_m + self.lateral_margin_m
        now: dict[str, tuple[float, float]] = {}
        events = []
        for p in poses:
            along, lateral = line.signed_distance_m(p.x_m, p.y_m)
            now[p.vehicle_id] = (along, lateral)
            prev = self._last.get(p.vehicle_id)
            if (
                prev is not None
                and prev[0] < 0.0 <= along
                and along - prev[0] <= self.max_jump_m
                and abs(lateral) <= limit
                and abs(prev[1]) <= limit
                and self._t_s is not None
            ):
                events.append(
                    CrossingEvent(
                        line.name, p.vehicle_id, crossing_time_s(self._t_s, prev[0], t_s, along)
                    )
                )
        self._last = now
        self._t_s = t_s
        return sorted(events, key=lambda e: e.t_s)


@dataclass(frozen=True)
class FrameTruth:
    """Ground truth of one frame of one camera.

    Attributes:
        frame_index: 1-based frame number (MOT convention).
        t_s: simulation time of the frame.
        objects: every vehicle with a visible pixel, nearest first.
        crossings: stop-line crossings since the previous frame (at or before ``t_s``).
    """

    frame_index: int
    t_s: float
    objects: tuple[ObjectTruth, ...]
    crossings: tuple[CrossingEvent, ...] = ()


def mot_line(
    frame_index: int,
    track_id: int,
    box_xyxy: Sequence[float],
    visibility: float,
    class_id: int = MOT_CLASS_CAR,
) -> str:
    """One MOT-challenge ground-truth row.

    >>> mot_line(1, 4, (10, 20, 40, 35), 0.8)
    '1,4,10,20,30,15,1,3,0.8000'
    """
    if frame_index < 1:
        raise ValueError(f"MOT frames are 1-based, got frame {frame_index}")
    x1, y1, x2, y2 = box_xyxy
    return (
        f"{frame_index},{track_id},{_num(x1)},{_num(y1)},{_num(x2 - x1)},{_num(y2 - y1)},"
        f"1,{class_id},{visibility:.4f}"
    )


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() else f"{v:.2f}"


@dataclass
class GroundTruthLog:
    """All frames of one camera; gives each vehicle id a MOT integer id in order of appearance.

    Attributes:
        camera: the camera.
        fps: frame rate.
        frames: the frames so far.
        track_ids: vehicle id -> MOT id (1, 2, ...).
    """

    camera: Camera
    fps: float
    frames: list[FrameTruth] = field(default_factory=list)
    track_ids: dict[str, int] = field(default_factory=dict)

    def add(self, frame: FrameTruth) -> None:
        if self.frames and frame.frame_index <= self.frames[-1].frame_index:
            raise ValueError(
                f"expected frame index > {self.frames[-1].frame_index}, got {frame.frame_index}"
            )
        for obj in frame.objects:
            self.track_id(obj.vehicle_id)
        for ev in frame.crossings:
            self.track_id(ev.vehicle_id)
        self.frames.append(frame)

    def track_id(self, vehicle_id: str) -> int:
        if vehicle_id not in self.track_ids:
            self.track_ids[vehicle_id] = len(self.track_ids) + 1
        return self.track_ids[vehicle_id]

    @property
    def crossings(self) -> list[CrossingEvent]:
        return [ev for f in self.frames for ev in f.crossings]

    def mot_lines(self, min_visibility: float = 0.0) -> list[str]:
        return [
            mot_line(f.frame_index, self.track_ids[o.vehicle_id], o.box_xyxy, o.visibility)
            for f in self.frames
            for o in f.objects
            if o.visibility >= min_visibility
        ]

    def write_mot(self, path: Path, min_visibility: float = 0.0) -> Path:
        path = Path(path)
        path.write_text("\n".join(self.mot_lines(min_visibility)) + "\n", encoding="utf-8")
        return path

    def to_dict(self) -> dict[str, Any]:
        cam = self.camera
        return {
            "camera": {
                "name": cam.name,
                "width_px": cam.intrinsics.width_px,
                "height_px": cam.intrinsics.height_px,
                "hfov_deg": cam.intrinsics.hfov_deg,
                "fx_px": cam.intrinsics.fx_px,
                "pose": {
                    "x_m": cam.pose.x_m,
                    "y_m": cam.pose.y_m,
                    "height_m": cam.pose.height_m,
                    "yaw_deg": cam.pose.yaw_deg,
                    "pitch_deg": cam.pose.pitch_deg,
                },
                "ground_to_image_homography": np.asarray(cam.homography).tolist(),
            },
            "fps": self.fps,
            "box_convention": "xyxy pixels, x1/y1 inclusive, x2/y2 exclusive",
            "track_ids": self.track_ids,
            "crossings": [
                {
                    "vehicle_id": e.vehicle_id,
                    "track_id": self.track_ids[e.vehicle_id],
                    "t_s": e.t_s,
                    "frame_index": f.frame_index,
                }
                for f in self.frames
                for e in f.crossings
            ],
            "frames": [
                {
                    "frame_index": f.frame_index,
                    "t_s": round(f.t_s, 6),
                    "objects": [
                        {"track_id": self.track_ids[o.vehicle_id], **o.to_dict()} for o in f.objects
                    ],
                }
                for f in self.frames
            ],
        }

    def write_json(self, path: Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=1), encoding="utf-8")
        return path
