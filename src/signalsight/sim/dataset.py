"""Labelled frames for training and evaluating detectors: seeded SUMO runs filmed by the cameras.

Every frame comes from a real SUMO run of the paper's two-ring map (queues at red, platoons at
green), filmed by the four junction cameras with the renderer's exact ground truth beside it. The
``seed`` decides everything: the vehicle amounts on each ring (20-90), SUMO's seed, the renderer's
seed (body colours, textures, sensor noise), each camera's pose (height, setback, lateral offset,
field of view, a small aiming error) and the light levels of the condition (``jitter_condition``).

The seed split (:data:`~signalsight.vision.render.labels.TRAIN_SEEDS`,
:data:`~signalsight.vision.render.labels.EVAL_SEEDS`,
:func:`~signalsight.vision.render.labels.check_split`), the
evaluation convention (:func:`~signalsight.vision.render.labels.is_target`) and
:class:`~signalsight.vision.render.labels.LabelledFrame` live in
:mod:`signalsight.vision.render.labels`: they
need no SUMO.
"""

from __future__ import annotations

import math
import os
import tempfile
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType

import numpy as np

from signalsight.sim.cameras import approach_lanes, road_scene, vehicle_poses
from signalsight.sim.network import JUNCTION_ID, TwoRingNetwork, build_two_ring_network
from signalsight.sim.runner import RunConfig, run_ring
from signalsight.sim.scenario import RingScenario
from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    LaneGeometry,
    PlacementConfig,
    check_view,
    place_camera,
)
from signalsight.vision.render import (
    CONDITION_NAMES,
    Condition,
    LabelledFrame,
    Renderer,
    VehiclePose,
    check_split,
    resolve_condition,
)

__all__ = [
    "CAMERA_NAMES",
    "STEP_S",
    "VEHICLES_PER_RING",
    "SceneSpec",
    "labelled_frames",
    "scene_spec",
]

VEHICLE_MIX = "urban"  # the scenes' vehicle classes (sim.scenario.VEHICLE_MIXES)

CAMERA_NAMES = ("north", "south", "east", "west")
VEHICLES_PER_RING = (20, 90)  # inclusive range of the seeded amounts
STEP_S = 0.2  # SUMO step: the paper's 5 frames/s


@dataclass(frozen=True)
class SceneSpec:
    """What a seed decides about a scene (see :func:`scene_spec`)."""

    seed: int
    left: int
    right: int
    render_seed: int
    placements: tuple[PlacementConfig, ...]  # one per camera, in CAMERA_NAMES order
    hfov_deg: tuple[float, ...]
    aim_error_deg: tuple[tuple[float, float], ...]  # (yaw, pitch) per camera


def scene_spec(seed: int, *, pose_jitter: bool = True) -> SceneSpec:
    """The seeded choices of a scene: vehicle amounts, renderer seed and camera poses.

    >>> scene_spec(3) == scene_spec(3), scene_spec(3, pose_jitter=False).placements[0].height_m
    (True, 8.0)
    """
    rng = np.random.default_rng([int(seed), zlib.crc32(b"signalsight.dataset")])
    lo, hi = VEHICLES_PER_RING
    left, right = (int(v) for v in rng.integers(lo, hi + 1, 2))
    render_seed = int(rng.integers(0, 2**31 - 1))
    placements, fovs, aims = [], [], []
    for _ in CAMERA_NAMES:
        draws = (
            float(rng.uniform(6.0, 10.0)),  # height on the lamppost
            float(rng.uniform(10.0, 22.0)),  # setback beyond the stop line
            float(rng.uniform(2.5, 6.0)),  # lateral offset to the driver's right
            float(rng.uniform(50.0, 70.0)),  # horizontal field of view
            float(rng.uniform(-3.0, 3.0)),  # yaw aiming error
            float(rng.uniform(-1.5, 1.5)),  # pitch aiming error
        )
        if pose_jitter:
            placements.append(PlacementConfig(draws[0], draws[1], draws[2]))
            fovs.append(draws[3])
            aims.append((draws[4], draws[5]))
        else:
            placements.append(PlacementConfig())
            fovs.append(CameraIntrinsics().hfov_deg)
            aims.append((0.0, 0.0))
    return SceneSpec(
        int(seed), left, right, render_seed, tuple(placements), tuple(fovs), tuple(aims)
    )


_NETWORK_CACHE: dict[int, TwoRingNetwork] = {}


def _network() -> TwoRingNetwork:
    """The two-ring network, built once per process in a temporary folder."""
    pid = os.getpid()
    if pid not in _NETWORK_CACHE:
        folder = Path(tempfile.mkdtemp(prefix=f"signalsight-dataset-{pid}-"))
        _NETWORK_CACHE[pid] = build_two_ring_network(folder)
    return _NETWORK_CACHE[pid]


def _place(
    lane: LaneGeometry,
    width: int,
    height: int,
    placement: PlacementConfig,
    hfov_deg: float,
    aim_error_deg: tuple[float, float],
) -> Camera:
    """The jittered camera for ``lane``; falls back to less jitter where the view does not fit."""
    attempts = (
        (placement, hfov_deg, aim_error_deg),
        (placement, hfov_deg, (0.0, 0.0)),
        (PlacementConfig(), CameraIntrinsics().hfov_deg, (0.0, 0.0)),
    )
    error: ValueError | None = None
    for config, fov, (dyaw, dpitch) in attempts:
        intrinsics = CameraIntrinsics(width, height, fov)
        try:
            camera = place_camera(lane, intrinsics, config)
            if dyaw or dpitch:
                p = camera.pose
                pose = replace(
                    p, yaw_deg=(p.yaw_deg + dyaw) % 360.0, pitch_deg=p.pitch_deg + dpitch
                )
                camera = Camera(camera.name, intrinsics, pose)
                check_view(camera, lane, config.view_length_m, margin_px=0.0)
            return camera
        except ValueError as exc:
            error = exc
    raise ValueError(f"no camera pose fits lane {lane.name!r}: {error}")


def labelled_frames(
    seed: int,
    condition: str,
    *,
    split: str,
    n_frames: int,
    fps: float = 5.0,
    width: int = 640,
    height: int = 360,
    cameras: Sequence[str] = CAMERA_NAMES,
    warmup_s: float = 60.0,
    pose_jitter: bool = True,
) -> Iterator[LabelledFrame]:
    """Frames of ``cameras`` from one seeded SUMO run, with ground truth, camera by camera per time.

    SUMO runs first (``warmup_s`` + ``n_frames / fps`` simulated seconds at 0.2 s steps, fixed-time
    control), keeping only the vehicle poses at frame times; the frames are rendered lazily as the
    iterator is consumed: for each frame time, one frame per camera in the order of ``cameras``.
    Frame ``k`` is taken at the first 0.2 s step at or after ``warmup_s + k / fps``.

    Args:
        seed: scene seed; must belong to ``split``.
        condition: ``day``, ``dusk``, ``night``, ``rain`` or ``fog`` (light levels jittered by
            the seed) or ``random`` (a seeded pick).
        split: ``train`` or ``eval``.
        n_frames: frames per camera (>= 1).
        fps: frames per simulated second.
        width, height: frame size in pixels.
        cameras: which cameras (``north``, ``south``, ``east``, ``west``).
        warmup_s: simulated time before the first frame (queues and platoons form).
        pose_jitter: jitter each camera's pose by the seed (else the default placement).

    Raises:
        ValueError: a seed outside the split, an unknown condition or camera, bad sizes.
    """
    check_split(seed, split)
    if condition not in CONDITION_NAMES:
        raise ValueError(
            f"condition must be one of {', '.join(CONDITION_NAMES)}, got {condition!r}"
        )
    if isinstance(n_frames, bool) or not isinstance(n_frames, int) or n_frames < 1:
        raise ValueError(f"n_frames must be an integer >= 1, got {n_frames!r}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0 frames/s, got {fps}")
    if not (math.isfinite(warmup_s) and warmup_s >= 0):
        raise ValueError(f"warmup_s must be >= 0 s, got {warmup_s}")
    if not cameras:
        raise ValueError("expected at least one camera name, got none")
    for name in cameras:
        if name not in CAMERA_NAMES:
            raise ValueError(f"unknown camera {name!r}: expected one of {', '.join(CAMERA_NAMES)}")
    # CameraIntrinsics validates the size
    CameraIntrinsics(width, height)
    return _frames(
        seed, condition, n_frames, fps, width, height, tuple(cameras), warmup_s, pose_jitter
    )


def _frames(
    seed: int,
    condition_name: str,
    n_frames: int,
    fps: float,
    width: int,
    height: int,
    cameras: tuple[str, ...],
    warmup_s: float,
    pose_jitter: bool,
) -> Iterator[LabelledFrame]:
    spec = scene_spec(seed, pose_jitter=pose_jitter)
    network = _network()
    names = {a.lane_id: a.name for a in network.approaches}
    lanes = {lane.name: lane for lane in approach_lanes(network.net_file, JUNCTION_ID, names)}
    all_cams = [
        _place(lanes[n], width, height, spec.placements[k], spec.hfov_deg[k], spec.aim_error_deg[k])
        for k, n in enumerate(CAMERA_NAMES)
    ]
    rig = [all_cams[CAMERA_NAMES.index(name)] for name in cameras]
    lamps = tuple((c.pose.x_m, c.pose.y_m) for c in all_cams)
    scene = road_scene(
        network.net_file,
        JUNCTION_ID,
        stop_lanes=tuple(lanes[n] for n in CAMERA_NAMES),
        lamps_xy_m=lamps,
    )
    cond: Condition = resolve_condition(condition_name, seed, randomize=True)

    junction = np.mean([lane.stop_point_m for lane in lanes.values()], axis=0)
    snapshots: list[tuple[float, list[VehiclePose]]] = []

    def on_step(t_s: float, sumo: ModuleType) -> None:
        k = len(snapshots)
        if k < n_frames and t_s + 1e-6 >= warmup_s + k / fps:
            snapshots.append(
                (
                    t_s,
                    vehicle_poses(
                        sumo,
                        seed=spec.render_seed,
                        near_xy_m=(float(junction[0]), float(junction[1])),
                    ),
                )
            )

    duration = warmup_s + (n_frames - 1) / fps + 2 * STEP_S
    run_ring(
        RingScenario(spec.left, spec.right),
        network,
        RunConfig(
            controller="fixed",
            duration_s=duration,
            step_s=STEP_S,
            seed=seed,
            vehicle_mix=VEHICLE_MIX,
        ),
        on_step=on_step,
    )
    renderers = [
        Renderer(cam, scene, cond, seed=spec.render_seed + CAMERA_NAMES.index(cam.name))
        for cam in rig
    ]
    for index, (t_s, poses) in enumerate(snapshots):
        for cam, renderer in zip(rig, renderers, strict=True):
            frame = renderer.render(poses, t_s)
            if frame.dropped:  # a camera fault lost it: no frame, no labels
                continue
            yield LabelledFrame(
                image=frame.image,
                objects=frame.objects,
                condition=cond.name,
                camera=cam.name,
                seed=seed,
                t_s=round(t_s, 6),
                frame_index=index,
            )
