"""The paper's whole measurement chain on the simulated junction: cameras → pipeline → counts.

:func:`build_vision` wires, for any junction (the two rings' or a SUMO net's traffic light): one
rendered camera per approach
(:class:`~signalsight.sim.camera_feed.SumoCameraFeed`, pixels only), one shared detector, a
tracker and the paper's two-sector counter per camera (sectors from the camera's stop line), and
the :class:`~signalsight.vision.sensor.VisionSensor` the controller reads. The feed is the run
loop's ``on_step`` hook; the sensor is the controller's sensor.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from signalsight.control.nema import DetectorChannel
from signalsight.sim.camera_feed import SumoCameraFeed
from signalsight.sim.cameras import CameraRig, build_camera_rig
from signalsight.traffic.paper_metrics import counting_accuracy  # its old home: re-exported
from signalsight.vision.approach import lane_ruler
from signalsight.vision.camera import CameraIntrinsics, LaneGeometry
from signalsight.vision.count import create_counter, lane_strip_px, sectors_for_lane
from signalsight.vision.detect import create_detector
from signalsight.vision.io import AnnotatedVideo
from signalsight.vision.pipeline import CameraPipeline, JunctionPipeline
from signalsight.vision.sensor import (
    MissingDetector,
    TimedDetector,
    ViewZone,
    VisionConfig,
    VisionSensor,
)
from signalsight.vision.track import create_tracker

__all__ = [
    "VisionLoop",
    "build_vision",
    "counting_accuracy",
    "detector_zone",
    "detector_zones",
    "loop_zones",
    "measuring_rig",
]


@dataclass
class VisionLoop:
    """The pieces of one vision-in-the-loop run."""

    config: VisionConfig
    rig: CameraRig
    sensor: VisionSensor
    feed: SumoCameraFeed
    videos: AnnotatedVideo | None = None
    geometry_rig: CameraRig | None = None  # the cameras as measured (default: ``rig``)

    @property
    def measured(self) -> CameraRig:
        """The rig whose cameras give the sectors, zones and rulers (``VisionConfig.geometry``)."""
        return self.geometry_rig or self.rig

    def close(self) -> None:
        if self.videos is not None:
            self.videos.close()

    def timings(self) -> dict[str, float]:
        t = self.sensor.timings
        return {
            "frames": t.frames,
            "render_s": round(self.feed.render_s, 3),
            "detect_s": round(t.detect_s, 3),
            "track_s": round(t.track_s, 3),
            "count_s": round(t.count_s, 3),
        }


def build_vision(
    net_file: Path,
    config: VisionConfig,
    *,
    junction_id: str | None = None,
    lanes: Sequence[str] | None = None,
    lane_names: dict[str, str] | None = None,
    seed: int = 0,
    video_dir: Path | None = None,
    video_prefix: str = "",
    queue_m: Mapping[str, float] | None = None,
    exit_m: Mapping[str, tuple[tuple[float, float], ...]] | None = None,
    start_s: float = 0.0,
) -> VisionLoop:
    """Cameras, detector, trackers, counters and the sensor for a junction's approaches.

    Args:
        net_file: the network.
        config: cameras and pipeline.
        junction_id: the node whose incoming lanes are watched (the rings), or ...
        lanes: ... the approach lanes to watch (a traffic light's controlled lanes).
        lane_names: lane id -> name of one-lane approaches (the rings' ``north`` ...).
        seed: seeds colours, textures and noise.
        video_dir: also write one annotated video per camera here.
        queue_m: approach lane id -> metres upstream of its stop line whose vehicles the sensor
            reports as the lane's queue.
        exit_m: exit lane id -> its first stretch (shape points in driving order) whose vehicles
            the sensor reports, where a camera sees all of it.
        start_s: simulation time of the first frame.
    """
    rig = build_camera_rig(
        net_file,
        junction_id,
        lanes=lanes,
        intrinsics=CameraIntrinsics(config.width_px, config.height_px),
        lane_names=lane_names,
    )
    try:
        inner = create_detector(config.backend, **dict(config.backend_options))
    except TypeError as exc:  # an option the backend's config does not have
        raise ValueError(f"detector backend {config.backend!r}: {exc}") from None
    if config.miss_rate > 0:
        inner = MissingDetector(inner, config.miss_rate, seed=seed)
    detector = TimedDetector(inner)
    geo = measuring_rig(rig, config.geometry, seed)
    cameras = {}
    counter_lanes: dict[str, str] = {}
    zones: list[ViewZone] = []
    for i, camera in enumerate(geo.cameras):
        counted = rig.lanes_of(i)
        margin = 0.6 if len(counted) == 1 else 0.0  # neighbouring lanes' sectors must not overlap
        counters = []
        for lane in counted:
            sectors = sectors_for_lane(camera, lane, name=lane.name, lateral_margin_m=margin)
            counters.append(create_counter(sectors, config.counter))
            counter_lanes[lane.name] = lane.lane_id
            if queue_m and lane.lane_id in queue_m:
                far = min(queue_m[lane.lane_id], lane.length_m * (1 - 1e-6))
                poly = lane_strip_px(
                    camera, lane, -far, 0.0, n=9, half_width_m=lane.width_m / 2 + margin
                )
                ruler = lane_ruler(camera, lane, far)
                zones.append(ViewZone(camera.name, lane.lane_id, tuple(poly), "queue", ruler))
        tracker = create_tracker(config.tracker, fps=config.fps)
        cameras[camera.name] = CameraPipeline(detector, tracker, counters, name=camera.name)
    for lane_id, shape in (exit_m or {}).items():
        zone = _exit_zone(geo, lane_id, shape)
        if zone is not None:
            zones.append(zone)
    videos = None
    if video_dir is not None:  # one annotated mp4 per camera: boxes, ids, sectors, counts
        videos = AnnotatedVideo(
            {name: Path(video_dir) / f"{video_prefix}{name}.mp4" for name in cameras},
            config.fps,
            {name: [c.sectors for c in p.counters] for name, p in cameras.items()},
        )
    pipeline = JunctionPipeline(cameras, observers=[videos] if videos is not None else [])
    sensor = VisionSensor(pipeline, counter_lanes, zones=zones, latency_s=config.latency_s)
    feed = SumoCameraFeed(
        rig,
        sensor.push,
        config.condition,
        fps=config.fps,
        seed=seed,
        jitter_seed=config.jitter_seed,
        start_s=start_s,
    )
    return VisionLoop(config, rig, sensor, feed, videos, geo)


def measuring_rig(rig: CameraRig, geometry: str, seed: int) -> CameraRig:
    """``rig`` with the cameras its geometry is measured with: the true ones (``exact``), or a
    4-click calibration of each (``clicked``, seeded per camera), what a real camera has."""
    if geometry == "exact":
        return rig
    from signalsight.vision.calibration import clicked_calibration

    fitted = tuple(
        clicked_calibration(camera, rig.lanes_of(i), seed=seed * 100 + i).camera
        for i, camera in enumerate(rig.cameras)
    )
    return replace(rig, cameras=fitted)


def _exit_zone(
    rig: CameraRig, lane_id: str, shape: tuple[tuple[float, float], ...]
) -> ViewZone | None:
    """The first camera that sees all of an exit lane's first stretch, as a queue zone."""
    lane = LaneGeometry(lane_id, shape, 3.2, lane_id)
    for camera in rig.cameras:
        try:
            poly = lane_strip_px(camera, lane, -lane.length_m, 0.0, n=9)
        except ValueError:
            continue
        k = camera.intrinsics
        if all(0 <= x <= k.width_px and 0 <= y <= k.height_px for x, y in poly):
            return ViewZone(camera.name, lane_id, tuple(poly), "queue")
    return None


def loop_zones(
    rig: CameraRig, loops_m: Mapping[str, float], *, length_m: float = 6.0
) -> list[ViewZone]:
    """Virtual induction loops: per approach lane id, the image region of a ``length_m`` strip
    centred ``loops_m[lane]`` metres upstream of its stop line (where SUMO's actuated logic put
    its loop). A strip longer than a car's travel between frames (3.3 m at 60 km/h and 5 frames/s)
    so that no car jumps it."""
    zones = []
    for i, camera in enumerate(rig.cameras):
        for lane in rig.lanes_of(i):
            d = loops_m.get(lane.lane_id)
            if d is None:
                continue
            near = max(d - length_m / 2, 0.0)
            far = min(near + length_m, lane.length_m)
            poly = lane_strip_px(camera, lane, -far, -near, n=3)
            zones.append(ViewZone(camera.name, lane.lane_id, tuple(poly), "loop"))
    return zones


def detector_zones(
    rig: CameraRig, detectors: Sequence[DetectorChannel], *, min_length_m: float = 6.0
) -> list[ViewZone]:
    """The hi-res log's detector channels on the cameras (:func:`detector_zone`). A channel
    whose lane no camera sees gets no zone (and logs nothing)."""
    zones = []
    for i, camera in enumerate(rig.cameras):
        for lane in rig.lanes_of(i):
            for d in detectors:
                if d.lane == lane.lane_id:
                    z = detector_zone(camera.name, camera, lane, d, min_length_m=min_length_m)
                    if z is not None:
                        zones.append(z)
    return zones


def detector_zone(
    name: str,
    camera: Any,
    lane: LaneGeometry,
    d: DetectorChannel,
    *,
    min_length_m: float = 6.0,
    half_width_m: float | None = None,
) -> ViewZone | None:
    """The image region of detector channel ``d``'s stretch of ``lane`` on a camera, at least
    ``min_length_m`` long (centred on the channel's zone) so that a box centre cannot jump it
    between two frames; ``None`` where the stretch is not in the picture."""
    near, far = d.near_m, d.far_m
    if far - near < min_length_m:
        mid = (near + far) / 2
        near = max(mid - min_length_m / 2, 0.0)
        far = near + min_length_m
    far = min(far, lane.length_m)
    if far <= near:
        return None
    try:
        poly = lane_strip_px(camera, lane, -far, -near, n=3, half_width_m=half_width_m)
    except ValueError:  # the stretch is not in this camera's picture
        return None
    return ViewZone(name, d.lane, tuple(poly), "detector", channel=d.channel)
