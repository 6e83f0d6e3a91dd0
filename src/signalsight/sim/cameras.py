"""SUMO glue for the synthetic cameras: lane geometry in, vehicle poses out, frames at camera rate.

The vision side never sees SUMO: this module turns a ``.net.xml`` into plain
:class:`~signalsight.vision.camera.LaneGeometry` / :class:`~signalsight.vision.render.RoadScene`
and libsumo's vehicle state into :class:`~signalsight.vision.render.VehiclePose` lists.
:class:`CameraRecorder` is an ``on_step`` callback for :func:`signalsight.sim.runner.run_ring`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    LaneGeometry,
    PlacementConfig,
    place_cameras,
)
from signalsight.vision.groundtruth import (
    CrossingEvent,
    FrameTruth,
    GroundTruthLog,
    StopLineCounter,
    stop_line_of,
)
from signalsight.vision.render import (
    DEFAULT_HEIGHT_M,
    DEFAULT_WIDTH_M,
    Condition,
    RenderedFrame,
    Renderer,
    RoadScene,
    VehiclePose,
    seeded_color_rgb,
)

__all__ = [
    "CameraRecorder",
    "CameraRig",
    "approach_lanes",
    "build_camera_rig",
    "compass_side",
    "road_scene",
    "vehicle_poses",
]

SUMO_DEFAULT_COLOR = (255, 255, 0, 255)  # what getColor returns for a vehicle without a colour


def compass_side(direction_xy: Sequence[float]) -> str:
    """The compass side traffic driving along ``direction_xy`` comes FROM.

    >>> compass_side((0.0, -1.0)), compass_side((1.0, 0.1))
    ('north', 'west')
    """
    dx, dy = -float(direction_xy[0]), -float(direction_xy[1])
    bearing = math.degrees(math.atan2(dx, dy)) % 360.0
    return ("north", "east", "south", "west")[int(((bearing + 45.0) % 360.0) // 90.0)]


def _read_net(net_file: Path):
    import sumolib

    return sumolib.net.readNet(str(net_file), withInternal=True)


def approach_lanes(
    net_file: Path, junction_id: str, lane_names: dict[str, str] | None = None
) -> list[LaneGeometry]:
    """Incoming (signal-controlled where there is a signal) lanes of ``junction_id`` as geometry.

    Args:
        net_file: the SUMO network.
        junction_id: the junction's node id.
        lane_names: optional lane id -> name (e.g. from ``TwoRingNetwork.approaches``); by default
            lanes are named by the compass side their traffic comes from, with ``_<index>`` where
            an approach has several lanes.

    Raises:
        ValueError: unknown junction or no incoming lanes.
    """
    net = _read_net(Path(net_file))
    if not net.hasNode(junction_id):
        raise ValueError(f"expected a junction id of {Path(net_file).name}, got {junction_id!r}")
    node = net.getNode(junction_id)
    lanes = []
    for edge in node.getIncoming():
        if edge.getFunction() == "internal" or edge.getID().startswith(":"):
            continue
        for lane in edge.getLanes():
            shape = tuple((float(x), float(y)) for x, y in lane.getShape())
            lanes.append(
                (lane.getID(), lane.getIndex(), len(edge.getLanes()), shape, float(lane.getWidth()))
            )
    if not lanes:
        raise ValueError(f"junction {junction_id!r} has no incoming lanes")
    out = []
    for lane_id, index, n_lanes, shape, width in sorted(lanes):
        end = np.subtract(shape[-1], shape[-2])
        name = (lane_names or {}).get(lane_id) or (
            compass_side((float(end[0]), float(end[1]))) + (f"_{index}" if n_lanes > 1 else "")
        )
        out.append(LaneGeometry(name, shape, width, lane_id))
    return out


def road_scene(
    net_file: Path,
    junction_id: str,
    *,
    stop_lanes: Sequence[LaneGeometry] = (),
    radius_m: float = 400.0,
    lamps_xy_m: Sequence[tuple[float, float]] = (),
) -> RoadScene:
    """All normal lanes within ``radius_m`` of the junction, its outline, stop lines and lamps."""
    net = _read_net(Path(net_file))
    node = net.getNode(junction_id)
    cx, cy = node.getCoord()[:2]
    lanes = []
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            shape = np.array(lane.getShape())[:, :2]
            if np.min(np.hypot(shape[:, 0] - cx, shape[:, 1] - cy)) <= radius_m or _near_segment(
                shape, (cx, cy), radius_m
            ):
                lanes.append(
                    LaneGeometry(
                        lane.getID(), tuple(map(tuple, shape)), float(lane.getWidth()), lane.getID()
                    )
                )
    outline = tuple((float(x), float(y)) for x, y, *_ in node.getShape())
    return RoadScene(
        lanes=tuple(lanes),
        stop_lines=tuple(stop_lanes),
        junction_xy_m=outline if len(outline) >= 3 else (),
        lamp_xy_m=tuple(lamps_xy_m),
    )


def _near_segment(shape: np.ndarray, c: tuple[float, float], r: float) -> bool:
    p = np.asarray(c)
    for a, b in itertools.pairwise(shape):
        d = b - a
        t = np.clip(np.dot(p - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
        if np.hypot(*(a + t * d - p)) <= r:
            return True
    return False


def vehicle_poses(
    sumo: ModuleType,
    *,
    seed: int = 0,
    width_m: float = DEFAULT_WIDTH_M,
    height_m: float = DEFAULT_HEIGHT_M,
    near_xy_m: tuple[float, float] | None = None,
    radius_m: float = 400.0,
) -> list[VehiclePose]:
    """Every vehicle's pose from libsumo (optionally only those within ``radius_m`` of a point).

    SUMO's default width and height (1.8 m x 1.5 m for passenger cars) are replaced by the
    paper's car (Giulia: 1.87 m x 1.45 m); SUMO's default colour (yellow) by a seeded colour per id.
    """
    poses = []
    veh = sumo.vehicle
    for vid in veh.getIDList():
        x, y = veh.getPosition(vid)
        if near_xy_m is not None and math.hypot(x - near_xy_m[0], y - near_xy_m[1]) > radius_m:
            continue
        colour = tuple(veh.getColor(vid))
        rgb = seeded_color_rgb(vid, seed) if colour == SUMO_DEFAULT_COLOR else colour[:3]
        poses.append(
            VehiclePose(
                vid,
                float(x),
                float(y),
                float(veh.getAngle(vid)),
                float(veh.getLength(vid)),
                width_m,
                height_m,
                (int(rgb[0]), int(rgb[1]), int(rgb[2])),
            )
        )
    return poses


@dataclass(frozen=True)
class CameraRig:
    """The cameras of one junction, the road they see, and each camera's own stop-line lane."""

    junction_xy_m: tuple[float, float]
    cameras: tuple[Camera, ...]
    lanes: tuple[LaneGeometry, ...]
    scene: RoadScene

    def select(self, names: Sequence[str]) -> CameraRig:
        """Only the named cameras (``all`` or an empty list keeps every camera).

        Raises:
            ValueError: an unknown camera name.
        """
        if not names or "all" in names:
            return self
        known = [c.name for c in self.cameras]
        for name in names:
            if name not in known:
                raise ValueError(f"unknown camera {name!r}: expected one of {known} or 'all'")
        keep = [i for i, c in enumerate(self.cameras) if c.name in names]
        return CameraRig(
            self.junction_xy_m,
            tuple(self.cameras[i] for i in keep),
            tuple(self.lanes[i] for i in keep),
            self.scene,
        )


def build_camera_rig(
    net_file: Path,
    junction_id: str,
    *,
    intrinsics: CameraIntrinsics | None = None,
    placement: PlacementConfig | None = None,
    lane_names: dict[str, str] | None = None,
) -> CameraRig:
    """One camera per incoming lane of ``junction_id`` (paper Sec. III-C), and the road scene."""
    lanes = approach_lanes(net_file, junction_id, lane_names)
    cameras = place_cameras(lanes, intrinsics, placement)
    net = _read_net(Path(net_file))
    cx, cy = net.getNode(junction_id).getCoord()[:2]
    lamps = tuple((c.pose.x_m, c.pose.y_m) for c in cameras)
    scene = road_scene(net_file, junction_id, stop_lanes=lanes, lamps_xy_m=lamps)
    return CameraRig((float(cx), float(cy)), cameras, tuple(lanes), scene)


FrameSink = Callable[[Camera, int, float, RenderedFrame], None]


class CameraRecorder:
    """``on_step`` callback: renders every camera at ``fps`` and keeps the ground truth.

    Stop-line crossings are detected at every simulation step (finer than the frame rate) and
    attached to the first frame at or after them.

    Args:
        rig: the cameras.
        condition: lighting / weather (a :class:`Condition` or its name).
        fps: camera frame rate (the paper's 5 frames/s).
        seed: seeds colours, textures and sensor noise (camera ``i`` uses ``seed + i``).
        on_frame: called with ``(camera, frame_index, t_s, frame)`` for every rendered frame.
    """

    def __init__(
        self,
        rig: CameraRig,
        condition: Condition | str = "day",
        *,
        fps: float = 5.0,
        seed: int = 0,
        on_frame: FrameSink | None = None,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be > 0 frames/s, got {fps}")
        self.rig = rig
        self.fps = fps
        self.seed = seed
        self.on_frame = on_frame
        self.renderers = [
            Renderer(c, rig.scene, condition, seed=seed + i) for i, c in enumerate(rig.cameras)
        ]
        self.logs = {c.name: GroundTruthLog(c, fps) for c in rig.cameras}
        self._counters = [StopLineCounter(stop_line_of(lane)) for lane in rig.lanes]
        self._pending: list[list[CrossingEvent]] = [[] for _ in rig.cameras]
        self._frame = 0

    @property
    def frames_rendered(self) -> int:
        return self._frame

    def __call__(self, t_s: float, sumo: ModuleType) -> None:
        poses = vehicle_poses(sumo, seed=self.seed, near_xy_m=self.rig.junction_xy_m)
        self.observe(t_s, poses)

    def observe(self, t_s: float, poses: Sequence[VehiclePose]) -> None:
        """Feed one step's poses (also usable with recorded trajectories)."""
        for i, counter in enumerate(self._counters):
            self._pending[i].extend(counter.update(t_s, poses))
        # frame k is due at k / fps; small tolerance for the float sum of steps
        if t_s + 1e-6 < self._frame / self.fps:
            return
        self._frame += 1
        for i, (camera, renderer) in enumerate(zip(self.rig.cameras, self.renderers, strict=True)):
            frame = renderer.render(poses)
            truth = FrameTruth(self._frame, t_s, frame.objects, tuple(self._pending[i]))
            self._pending[i] = []
            self.logs[camera.name].add(truth)
            if self.on_frame is not None:
                self.on_frame(camera, self._frame, t_s, frame)
