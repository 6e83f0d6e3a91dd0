"""The paper's whole measurement chain on the simulated junction: cameras → pipeline → counts.

:func:`build_vision` wires, for the two-ring map's junction: one rendered camera per approach
(:class:`~signalsight.sim.camera_feed.SumoCameraFeed`, pixels only), one shared detector, a
tracker and the paper's two-sector counter per camera (sectors from the camera's stop line), and
the :class:`~signalsight.vision.sensor.VisionSensor` the controller reads. The feed is the run
loop's ``on_step`` hook; the sensor is the controller's sensor.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.sim.camera_feed import SumoCameraFeed
from signalsight.sim.cameras import CameraRig, build_camera_rig
from signalsight.sim.network import JUNCTION_ID, TwoRingNetwork
from signalsight.vision.camera import CameraIntrinsics
from signalsight.vision.count import create_counter, sectors_for_lane
from signalsight.vision.detect.base import create_detector
from signalsight.vision.pipeline import CameraPipeline, FrameResult, JunctionPipeline
from signalsight.vision.sensor import CameraFrames, TimedDetector, VisionConfig, VisionSensor
from signalsight.vision.track import create_tracker

__all__ = ["AnnotatedVideos", "VisionLoop", "build_vision", "counting_accuracy"]


@dataclass
class VisionLoop:
    """The pieces of one vision-in-the-loop run."""

    config: VisionConfig
    rig: CameraRig
    sensor: VisionSensor
    feed: SumoCameraFeed
    videos: AnnotatedVideos | None = None

    def close(self) -> None:
        if self.videos is not None:
            self.videos.close()

    def timings(self) -> dict[str, float]:
        t = self.sensor.timings
        return {
            "frames": t.frames,
            "render_s": round(self.feed.render_s, 3),
            "detect_s": round(t.detect_s, 3),
            "track_count_s": round(t.track_count_s, 3),
        }


class AnnotatedVideos:
    """Observer of the vision sensor: one annotated mp4 per camera (boxes, ids, sectors, counts).

    Args:
        pipeline: the junction pipeline (for each camera's sectors and running counts).
        out_dir: where ``<prefix><camera>.mp4`` go.
        fps: the camera frame rate.
    """

    def __init__(
        self, pipeline: JunctionPipeline, out_dir: Path, fps: float, *, prefix: str = ""
    ) -> None:
        self.pipeline = pipeline
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.fps = fps
        self.prefix = prefix
        self._writers: dict[str, Any] = {}
        self.paths: list[Path] = []

    def __call__(self, frames: CameraFrames, results: Mapping[str, FrameResult]) -> None:
        from signalsight.experiments.counting import annotate_frame
        from signalsight.experiments.render import VideoWriter

        for name, image in zip(frames.names, frames.images, strict=True):
            camera = self.pipeline.cameras[name]
            writer = self._writers.get(name)
            if writer is None:
                path = self.out_dir / f"{self.prefix}{name}.mp4"
                writer = self._writers[name] = VideoWriter(
                    path, self.fps, image.shape[1], image.shape[0]
                )
                self.paths.append(path)
            sectors = [c.sectors for c in camera.counters]
            writer.write(annotate_frame(image, results[name].detections, sectors, camera.totals))

    def close(self) -> None:
        for writer in self._writers.values():
            writer.close()
        self._writers.clear()


def build_vision(
    network: TwoRingNetwork,
    config: VisionConfig,
    *,
    seed: int = 0,
    video_dir: Path | None = None,
    video_prefix: str = "",
) -> VisionLoop:
    """Cameras, detector, trackers, counters and the sensor for ``network``'s junction.

    With ``video_dir`` the sensor also writes one annotated video per camera there.
    """
    rig = build_camera_rig(
        network.net_file,
        JUNCTION_ID,
        intrinsics=CameraIntrinsics(config.width_px, config.height_px),
        lane_names={a.lane_id: a.name for a in network.approaches},
    )
    lane_of = {a.name: a.lane_id for a in network.approaches}
    try:
        inner = create_detector(config.backend, **dict(config.backend_options))
    except TypeError as exc:  # an option the backend's config does not have
        raise ValueError(f"detector backend {config.backend!r}: {exc}") from None
    detector = TimedDetector(inner)
    cameras = {}
    for camera, lane in zip(rig.cameras, rig.lanes, strict=True):
        counter = create_counter(sectors_for_lane(camera, lane, name=camera.name), config.counter)
        tracker = create_tracker(config.tracker, fps=config.fps)
        cameras[camera.name] = CameraPipeline(detector, tracker, [counter], name=camera.name)
    pipeline = JunctionPipeline(cameras)
    videos = None
    if video_dir is not None:
        videos = AnnotatedVideos(pipeline, Path(video_dir), config.fps, prefix=video_prefix)
    sensor = VisionSensor(pipeline, {c.name: lane_of[c.name] for c in rig.cameras}, on_frame=videos)
    feed = SumoCameraFeed(
        rig,
        sensor.push,
        config.condition,
        fps=config.fps,
        seed=seed,
        jitter_seed=config.jitter_seed,
    )
    return VisionLoop(config, rig, sensor, feed, videos)


def counting_accuracy(
    counted: dict[str, int], true: dict[str, int]
) -> tuple[float | None, dict[str, float | None]]:
    """The paper's counting accuracy, ``1 − |counted − true| / true``, overall and per lane.

    Overall it is ``1 − Σ|counted − true| / Σ true`` (over- and under-counts in different lanes
    do not cancel). ``None`` where nothing passed.

    >>> counting_accuracy({"a": 99, "b": 50}, {"a": 100, "b": 50})
    (0.9933333333333333, {'a': 0.99, 'b': 1.0})
    """
    per_lane: dict[str, float | None] = {}
    errors = 0
    total = 0
    for lane, n_true in true.items():
        n = counted.get(lane, 0)
        per_lane[lane] = 1.0 - abs(n - n_true) / n_true if n_true > 0 else None
        errors += abs(n - n_true)
        total += n_true
    return (1.0 - errors / total if total > 0 else None), per_lane
