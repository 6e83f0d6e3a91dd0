"""Labelled frames for training and evaluating detectors: seeded SUMO runs filmed by the cameras.

Every frame comes from a real SUMO run of the paper's two-ring map (queues at red, platoons at
green), filmed by the four junction cameras with the renderer's exact ground truth beside it. The
``seed`` decides everything: the vehicle amounts on each ring (20-90), SUMO's seed, the renderer's
seed (body colours, textures, sensor noise), each camera's pose (height, setback, lateral offset,
field of view, a small aiming error) and the light levels of the condition (``jitter_condition``).

Seeds are split once and for all: training uses only :data:`TRAIN_SEEDS`, evaluation and tests only
:data:`EVAL_SEEDS` (:func:`check_split` raises on misuse), so no evaluated scene, pose or colour set
was ever seen in training.

Evaluation convention (shared by every backend and ``evaluate detect``):

- A vehicle is a **target** when at least 50 % of it is visible and its visible box is at least
  1/45 of the frame height tall (8 px in a 640x360 frame, 4 px at 320x180: about 70 m away for the
  default camera, :func:`is_target`); any other vehicle is **ignore**: a prediction matched to it
  is neither a true nor a false positive, and missing it is no error. (The size floor keeps the
  2-6 px specks on the horizon, on the far ring, out of the score, as KITTI's minimum height does.)
- Predictions are matched to the **visible box** (``ObjectTruth.box_xyxy``: the bounding box of
  the vehicle's visible pixels), not the un-occluded ``full_box_xyxy``, at IoU >= 0.5.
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
from typing import TYPE_CHECKING

import numpy as np

from signalsight.vision.camera import (
    Camera,
    CameraIntrinsics,
    LaneGeometry,
    PlacementConfig,
    check_view,
    place_camera,
)
from signalsight.vision.render import (
    CONDITIONS,
    Condition,
    ObjectTruth,
    Renderer,
    VehiclePose,
    resolve_condition,
)

if TYPE_CHECKING:
    from signalsight.sim.network import TwoRingNetwork

__all__ = [
    "CONDITIONS_EVAL",
    "CONDITIONS_TRAIN",
    "EVAL_SEEDS",
    "MIN_HEIGHT_FRACTION",
    "MIN_VISIBILITY",
    "TRAIN_SEEDS",
    "LabelledFrame",
    "SceneSpec",
    "check_split",
    "is_target",
    "labelled_frames",
    "scene_spec",
]

TRAIN_SEEDS = range(1000, 1_000_000)
EVAL_SEEDS = range(0, 1000)
SPLITS = {"train": TRAIN_SEEDS, "eval": EVAL_SEEDS}
CONDITIONS_TRAIN = ("day", "dusk", "night", "rain", "fog")
CONDITIONS_EVAL = ("day", "dusk", "night", "rain", "fog")
MIN_VISIBILITY = 0.5
MIN_HEIGHT_FRACTION = 1.0 / 45.0  # of the frame height: 8 px at 360 rows
CAMERA_NAMES = ("north", "south", "east", "west")
VEHICLES_PER_RING = (20, 90)  # inclusive range of the seeded amounts
STEP_S = 0.2  # SUMO step: the paper's 5 frames/s


def check_split(seed: int, split: str) -> int:
    """Return ``seed`` if it belongs to ``split`` (``train`` or ``eval``); else ``ValueError``.

    >>> check_split(3, "eval"), check_split(1000, "train")
    (3, 1000)
    """
    if split not in SPLITS:
        raise ValueError(f"split must be 'train' or 'eval', got {split!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be an integer, got {seed!r}")
    seeds = SPLITS[split]
    if int(seed) not in seeds:
        raise ValueError(
            f"{split} seeds are {seeds.start}..{seeds.stop - 1}, got {seed}: "
            "training and evaluation must never share a seed"
        )
    return int(seed)


def is_target(
    obj: ObjectTruth,
    min_visibility: float = MIN_VISIBILITY,
    *,
    image_height_px: int = 360,
    min_height_fraction: float = MIN_HEIGHT_FRACTION,
) -> bool:
    """Whether ``obj`` counts in precision/recall; otherwise it is *ignore*.

    A target is at least ``min_visibility`` visible and its visible box is at least
    ``min_height_fraction * image_height_px`` pixels tall (pass the frame's height).
    """
    _, y1, _, y2 = obj.box_xyxy
    return (
        obj.visibility >= min_visibility
        and (y2 - y1) >= min_height_fraction * image_height_px - 1e-9
    )


@dataclass(frozen=True)
class LabelledFrame:
    """One camera frame and the renderer's truth of every vehicle with a visible pixel.

    Attributes:
        image: BGR ``uint8`` ``H x W x 3``.
        objects: per vehicle the visible box, full box and visibility (nearest first).
        condition: the condition's name (``day``, ``dusk``, ``night``, ``rain``, ``fog``).
        camera: the camera's name.
        seed: the scene seed.
        t_s: simulation time of the frame.
        frame_index: 0-based index of the frame within this call (per camera).
    """

    image: np.ndarray
    objects: tuple[ObjectTruth, ...]
    condition: str
    camera: str
    seed: int
    t_s: float
    frame_index: int

    @property
    def targets(self) -> tuple[ObjectTruth, ...]:
        """The vehicles that count (:func:`is_target` at this frame's height)."""
        h = self.image.shape[0]
        return tuple(o for o in self.objects if is_target(o, image_height_px=h))

    @property
    def ignored(self) -> tuple[ObjectTruth, ...]:
        """The vehicles that neither count as found nor as missed."""
        h = self.image.shape[0]
        return tuple(o for o in self.objects if not is_target(o, image_height_px=h))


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
    from signalsight.sim.network import build_two_ring_network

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
    if condition != "random" and condition not in CONDITIONS:
        raise ValueError(
            f"condition must be one of {', '.join((*CONDITIONS, 'random'))}, got {condition!r}"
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
    from signalsight.sim.cameras import approach_lanes, road_scene, vehicle_poses
    from signalsight.sim.network import JUNCTION_ID
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario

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
        RunConfig(controller="fixed", duration_s=duration, step_s=STEP_S, seed=seed),
        on_step=on_step,
    )
    renderers = [
        Renderer(cam, scene, cond, seed=spec.render_seed + CAMERA_NAMES.index(cam.name))
        for cam in rig
    ]
    for index, (t_s, poses) in enumerate(snapshots):
        for cam, renderer in zip(rig, renderers, strict=True):
            frame = renderer.render(poses)
            yield LabelledFrame(
                image=frame.image,
                objects=frame.objects,
                condition=cond.name,
                camera=cam.name,
                seed=seed,
                t_s=round(t_s, 6),
                frame_index=index,
            )
