"""SUMO glue for the synthetic cameras: lane geometry in, vehicle poses out, frames at camera rate.

The vision side never sees SUMO: this module turns a ``.net.xml`` into plain
:class:`~signalsight.vision.camera.LaneGeometry` / :class:`~signalsight.vision.render.RoadScene`
and libsumo's vehicle state into :class:`~signalsight.vision.render.VehiclePose` lists.
:class:`CameraRecorder` is an ``on_step`` callback for :func:`signalsight.sim.runner.run_ring`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from signalsight.sim.junction import read_net
from signalsight.sim.lanes import (
    approach_lanes,
    centre_line,
    compass_side,
    lane_geometries,
    road_scene,
)
from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    LaneGeometry,
    PlacementConfig,
    check_view,
    place_camera,
)
from signalsight.vision.render import (
    DEFAULT_HEIGHT_M,
    DEFAULT_WIDTH_M,
    Condition,
    CrossingEvent,
    FrameTruth,
    GroundTruthLog,
    RenderedFrame,
    Renderer,
    RoadScene,
    StopLineCounter,
    VehiclePose,
    kind_for_vclass,
    seeded_color_rgb,
    stop_line_of,
)

__all__ = [
    "CameraRecorder",
    "CameraRig",
    "approach_lanes",
    "build_camera_rig",
    "compass_side",
    "lane_geometries",
    "road_scene",
    "vehicle_poses",
]

SUMO_DEFAULT_COLOR = (255, 255, 0, 255)  # what getColor returns for a vehicle without a colour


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

    Each vehicle's kind (car, van, truck, bus, motorbike) comes from its SUMO vehicle class
    (:func:`~signalsight.vision.render.vehicles.kind_for_vclass`). A car's SUMO default width and
    height
    (1.8 m x 1.5 m) are replaced by the paper's car (Giulia: 1.87 m x 1.45 m); other kinds keep
    SUMO's. SUMO's default colour (yellow) becomes a seeded colour per id (buses and trucks
    included; a truck's cargo box is drawn light grey).
    """
    poses = []
    veh = sumo.vehicle
    for vid in veh.getIDList():
        x, y = veh.getPosition(vid)
        if near_xy_m is not None and math.hypot(x - near_xy_m[0], y - near_xy_m[1]) > radius_m:
            continue
        colour = tuple(veh.getColor(vid))
        rgb = seeded_color_rgb(vid, seed) if colour == SUMO_DEFAULT_COLOR else colour[:3]
        kind = kind_for_vclass(veh.getVehicleClass(vid), veh.getTypeID(vid))
        w, h = (
            (width_m, height_m)
            if kind == "car"
            else (float(veh.getWidth(vid)), float(veh.getHeight(vid)))
        )
        poses.append(
            VehiclePose(
                vid,
                float(x),
                float(y),
                float(veh.getAngle(vid)),
                float(veh.getLength(vid)),
                w,
                h,
                (int(rgb[0]), int(rgb[1]), int(rgb[2])),
                kind,
            )
        )
    return poses


@dataclass(frozen=True)
class CameraRig:
    """The cameras of one junction, the road they see, and what each camera counts.

    Attributes:
        junction_xy_m: the junction's centre.
        cameras: one per approach (edge).
        lanes: per camera, its approach as one lane: the edge's centre line, as wide as all its
            lanes (the lane itself on a one-lane approach); its end is the approach's stop line.
        scene: the road the renderer draws.
        camera_lanes: per camera, the individual lanes it counts (empty: ``lanes``).
    """

    junction_xy_m: tuple[float, float]
    cameras: tuple[Camera, ...]
    lanes: tuple[LaneGeometry, ...]
    scene: RoadScene
    camera_lanes: tuple[tuple[LaneGeometry, ...], ...] = ()

    def lanes_of(self, index: int) -> tuple[LaneGeometry, ...]:
        """The lanes camera ``index`` counts."""
        return self.camera_lanes[index] if self.camera_lanes else (self.lanes[index],)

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
            tuple(self.lanes_of(i) for i in keep) if self.camera_lanes else (),
        )


# tried in order until the approach fits the picture: (setback m, lateral m, hfov deg)
_PLACEMENTS = (
    (16.0, 4.0, 60.0),
    (24.0, 4.0, 60.0),
    (20.0, 6.0, 75.0),
    (30.0, 6.0, 75.0),
    (26.0, 8.0, 90.0),
    (40.0, 8.0, 90.0),
)


def _place(
    approach: LaneGeometry,
    lanes: Sequence[LaneGeometry],
    intrinsics: CameraIntrinsics | None,
    placement: PlacementConfig | None,
) -> Camera:
    """A camera for ``approach``: the given placement, else the first of :data:`_PLACEMENTS`
    that sees every lane's stop line and the stretch upstream (80 m, or all of an approach that
    is shorter and has no lanes upstream to join)."""
    view_m = min(PlacementConfig().view_length_m, approach.length_m - 0.5)
    if placement is not None or len(lanes) == 1:
        cfg = placement or PlacementConfig(view_length_m=view_m)
        return place_camera(approach, intrinsics, cfg)
    base = intrinsics or CameraIntrinsics()
    last: ValueError | None = None
    for setback, lateral, hfov in _PLACEMENTS:
        cfg = PlacementConfig(
            setback_m=setback, lateral_m=lateral + approach.width_m / 2, view_length_m=view_m
        )
        k = CameraIntrinsics(base.width_px, base.height_px, max(hfov, base.hfov_deg))
        try:
            camera = place_camera(approach, k, cfg)
            for lane in lanes:
                check_view(camera, lane, cfg.view_length_m, margin_px=cfg.margin_px)
        except ValueError as exc:
            last = exc
            continue
        return camera
    raise ValueError(f"no camera placement sees approach {approach.name!r}: {last}")


def build_camera_rig(
    net_file: Path,
    junction_id: str | None = None,
    *,
    lanes: Sequence[str] | None = None,
    intrinsics: CameraIntrinsics | None = None,
    placement: PlacementConfig | None = None,
    lane_names: dict[str, str] | None = None,
) -> CameraRig:
    """One camera per approach of a junction (paper Sec. III-C), every lane of it in view.

    Args:
        net_file: the network.
        junction_id: the node whose incoming lanes are watched (the rings' ``J``), when
            ``lanes`` is not given.
        lanes: the approach lanes to watch (a traffic light's controlled lanes); lanes of one
            edge share a camera.
        intrinsics: the cameras' resolution and field of view.
        placement: lamppost placement; default: :class:`PlacementConfig`, moved back and
            widened where a multi-lane approach does not fit.
        lane_names: lane id -> name for one-lane approaches (the camera takes the name).
    """
    view_m = (placement or PlacementConfig()).view_length_m
    if lanes is None:
        if junction_id is None:
            raise ValueError("build_camera_rig needs a junction id or the approach lanes")
        ids = [g.lane_id for g in approach_lanes(net_file, junction_id, lane_names)]
    else:
        ids = list(lanes)
    if not ids:
        raise ValueError("expected at least one approach lane to watch, got none")
    geoms = lane_geometries(net_file, ids, lane_names, need_m=view_m + 1.0)
    groups: dict[str, list[LaneGeometry]] = {}
    for g in geoms:
        groups.setdefault(g.lane_id.rsplit("_", 1)[0], []).append(g)
    approaches: list[LaneGeometry] = []
    per_camera: list[tuple[LaneGeometry, ...]] = []
    used: dict[str, int] = {}
    for edge_lanes in groups.values():
        edge_lanes.sort(key=lambda g: int(g.lane_id.rsplit("_", 1)[1]))
        if len(edge_lanes) == 1:
            approach = edge_lanes[0]
            base = approach.name
        else:
            shape = centre_line([g.shape_xy_m for g in edge_lanes])
            width = sum(g.width_m for g in edge_lanes)
            end = np.subtract(shape[-1], shape[-2])
            base = compass_side((float(end[0]), float(end[1])))
            approach = LaneGeometry(base, shape, width, edge_lanes[0].lane_id.rsplit("_", 1)[0])
        used[base] = used.get(base, 0) + 1
        name = base if used[base] == 1 else f"{base}{used[base]}"
        if name != approach.name:
            approach = LaneGeometry(name, approach.shape_xy_m, approach.width_m, approach.lane_id)
        if len(edge_lanes) > 1:
            edge_lanes = [
                LaneGeometry(
                    f"{name}_{g.lane_id.rsplit('_', 1)[1]}", g.shape_xy_m, g.width_m, g.lane_id
                )
                for g in edge_lanes
            ]
        else:
            edge_lanes = [approach]
        approaches.append(approach)
        per_camera.append(tuple(edge_lanes))
    cameras = tuple(
        _place(a, lanes_, intrinsics, placement)
        for a, lanes_ in zip(approaches, per_camera, strict=True)
    )
    cameras = tuple(
        Camera(a.name, c.intrinsics, c.pose) for a, c in zip(approaches, cameras, strict=True)
    )
    net = read_net(Path(net_file))
    if junction_id is None or lanes is not None:
        # the node most of the approaches end at (a traffic light may span several)
        ends = [net.getLane(g.lane_id).getEdge().getToNode().getID() for g in geoms]
        junction_id = max(set(ends), key=ends.count)
    cx, cy = net.getNode(junction_id).getCoord()[:2]
    scene = road_scene(
        net_file,
        junction_id,
        stop_lanes=[g for lanes_ in per_camera for g in lanes_]
        if lanes is not None
        else approaches,
        lamps_xy_m=[(c.pose.x_m, c.pose.y_m) for c in cameras],
    )
    multi = any(len(x) > 1 for x in per_camera)
    return CameraRig(
        (float(cx), float(cy)),
        cameras,
        tuple(approaches),
        scene,
        tuple(per_camera) if multi else (),
    )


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
            frame = renderer.render(poses, t_s)
            if frame.dropped:  # a camera fault lost it; its crossings wait for the next frame
                continue
            truth = FrameTruth(self._frame, t_s, frame.objects, tuple(self._pending[i]))
            self._pending[i] = []
            self.logs[camera.name].add(truth)
            if self.on_frame is not None:
                self.on_frame(camera, self._frame, t_s, frame)
