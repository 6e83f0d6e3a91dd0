"""The two kinds of site the service runs, built from the simulation's own classes.

* :class:`SimulatedSite` — a SUMO junction (the paper's rings or a net): the run loop's
  :class:`~signalsight.sim.wiring.Wiring` (SUMO head, sequencer, guard, health monitor, the
  synthetic cameras and the vision sensor), one tick per simulation step;
* :class:`CameraSite` — real cameras: a reader thread per camera (a video file paced at its own
  frame rate, or a stream), the same pipeline, vision sensor, health monitor, sequencer and guard,
  and the dry-run head, or an NTCIP 1202 controller in the cabinet
  (:class:`~signalsight.control.ntcip.NtcipSignalHead`: the guard checks what it reads back
  every tick). A calibrated camera's lanes get the queue zones and rulers the
  simulation's cameras get (``sim.vision_loop.build_vision``), so the controllers that read
  queues and approaching vehicles see them, and its picture the calibration's overlay.

Both expose what the engine (:mod:`signalsight.serve.engine`) needs: ``open()``, ``tick(k, t)``
returning the controller's reading, ``sequencer``, ``health``, ``watched`` (the controller behind
its watchdog), ``make_controller(name, options)``, ``cameras`` (latest frame per camera) and
``camera_health()``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from signalsight.control.controllers import Controller
from signalsight.control.eventlog import EventLog
from signalsight.control.guard import GuardConfig
from signalsight.control.heads import DryRunSignalHead
from signalsight.control.health import CheckedMeasurements, HealthConfig, HealthMonitor
from signalsight.control.junction import Junction
from signalsight.control.nema import DEFAULT_ADVANCE_M, DEFAULT_PRESENCE_M, NemaMap
from signalsight.control.ntcip import NtcipSignalHead, supervise
from signalsight.control.signal import SignalSequencer
from signalsight.control.watchdog import WatchedController
from signalsight.serve.camera_config import CameraConfig, missing_camera_input
from signalsight.serve.config import ServeConfig
from signalsight.serve.readers import CameraReader, FrameTimes
from signalsight.vision.count import LaneSectors
from signalsight.vision.pipeline import FrameResult
from signalsight.vision.sensor import CameraFrames, ViewZone, VisionConfig, VisionSensor

__all__ = [
    "CameraSite",
    "LatestFrame",
    "Overlay",
    "SimulatedSite",
    "build_site",
    "calibrated_detector_zones",
    "calibrated_zones",
    "camera_nema",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Overlay:
    """A layer blended over every picture of a camera (its calibration: lanes, sectors, metre
    grid), premultiplied once: ``out = image * keep + add``.

    Attributes:
        keep: ``H x W x 1`` float32, 1 - the layer's opacity.
        add: ``H x W x 3`` float32, the layer times its opacity.
    """

    keep: np.ndarray
    add: np.ndarray

    @classmethod
    def from_layer(cls, layer: np.ndarray, alpha: np.ndarray) -> Overlay:
        a = alpha.astype(np.float32)[..., None]
        return cls(1.0 - a, layer.astype(np.float32) * a)

    def blend(self, image: np.ndarray) -> np.ndarray:
        """``image`` (BGR uint8, the overlay's size) with the layer over it."""
        return np.clip(image * self.keep + self.add + 0.5, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class LatestFrame:
    """A camera's newest processed frame: what the dashboard's JPEG is drawn from (``overlay``:
    the camera's calibration drawn under the annotations, if it has one)."""

    index: int
    t_s: float
    image: np.ndarray
    result: FrameResult | None
    sectors: tuple[LaneSectors, ...]
    overlay: Overlay | None = None


def _vision_config(config: ServeConfig, width_px: int = 640, height_px: int = 360) -> VisionConfig:
    v = dict(config.vision)
    options = tuple(dict(v.pop("backend_options", {})).items())
    try:
        return VisionConfig(backend_options=options, width_px=width_px, height_px=height_px, **v)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{config.source}: [vision]: {exc}") from None


class _SiteBase:
    """What both sites share: the controller registry, the latest frames, the health view."""

    junction: Junction
    sequencer: SignalSequencer
    health: HealthMonitor
    watched: WatchedController
    fixed_greens_s: tuple[float, ...]

    def __init__(self, config: ServeConfig, events: EventLog) -> None:
        self.config = config
        self.events = events
        self.cameras: dict[str, LatestFrame] = {}
        self._sectors: dict[str, tuple[LaneSectors, ...]] = {}
        self._overlays: dict[str, Overlay] = {}
        self.controller_name = config.controller

    def camera_s(self) -> float:
        """Wall seconds the ticks have spent on the cameras so far (rendering, detecting,
        tracking, counting): what the engine takes from a tick's time to time its control."""
        return 0.0

    def _on_frame(self, frames: CameraFrames, results: Mapping[str, FrameResult]) -> None:
        for name, image in zip(frames.names, frames.images, strict=True):
            self.cameras[name] = LatestFrame(
                frames.index,
                frames.t_s,
                image,
                results.get(name),
                self._sectors.get(name, ()),
                self._overlays.get(name),
            )

    def _context(self, name: str, options: dict[str, Any]) -> Any:
        from signalsight.sim.controllers import ControllerContext

        return ControllerContext(
            junction=self.junction,
            rules=self.sequencer.rules,
            fixed_greens_s=self.fixed_greens_s,
            demand_greens_s=self.demand_greens_s,
            qmax_veh_h=self.config.qmax_veh_h,
            formula="paper",
            tick_s=self.config.step_s,
            log=self.events,
            options=options,
        )

    demand_greens_s: tuple[float, ...]

    def make_controller(self, name: str, options: dict[str, Any]) -> Controller:
        """A controller of ours from the registry, built for this junction.

        Raises:
            ValueError: an unknown name, SUMO's own logic, bad options, or a controller whose
                inputs the cameras cannot give (:func:`missing_camera_input`).
        """
        from signalsight.serve.config import live_controllers
        from signalsight.sim.controllers import get_controller

        if name not in live_controllers():
            raise ValueError(
                f"expected a controller in {', '.join(live_controllers())}, got {name!r}"
            )
        lacking = missing_camera_input(name, self.config.cameras)
        if lacking is not None:
            raise ValueError(lacking)
        spec = get_controller(name)
        spec.check_options(options)
        return spec.make(self._context(name, options))  # type: ignore[misc]

    def use(self, controller: Controller, name: str) -> None:
        """Hand the lights to ``controller`` (behind its watchdog and the guard)."""
        self.watched = WatchedController(controller, self.sequencer.guard)
        self.controller_name = name

    def camera_health(self) -> dict[str, dict[str, Any]]:
        return {
            name: {"ok": True, "last_frame_s": f.t_s, "frames": f.index, "error": None}
            for name, f in self.cameras.items()
        }

    def close(self) -> None:  # pragma: no cover - overridden
        return None


class SimulatedSite(_SiteBase):
    """A SUMO junction run live: the batch run loop's wiring, one tick per step."""

    kind = "sumo"

    def __init__(self, config: ServeConfig, events: EventLog, workdir: Path) -> None:
        super().__init__(config, events)
        from signalsight.sim.netscenario import NetScenario
        from signalsight.sim.run_types import RunConfig
        from signalsight.sim.runner import prepare
        from signalsight.sim.scenario import RingScenario

        site = config.sumo
        assert site is not None
        if site.rings is not None:
            from signalsight.experiments.paper.groups import find_group

            group = find_group(site.rings)
            scenario: RingScenario | NetScenario = RingScenario(
                group.left, group.right, label=group.group
            )
            fixed = config.fixed_greens_s or group.fixed_greens_s
        else:
            assert site.net is not None
            scenario = NetScenario(
                site.net, site.routes, tls_id=site.tls, begin_s=0.0, end_s=site.end_s
            )
            fixed = config.fixed_greens_s  # type: ignore[assignment]
        self.run_config = RunConfig(
            controller=config.controller,
            duration_s=site.end_s,
            step_s=config.step_s,
            seed=site.seed,
            fixed_greens_s=fixed,
            qmax_veh_h=config.qmax_veh_h,
            sensor="vision",
            vision=_vision_config(config),
            controller_options=config.controller_options,
        )
        self.workdir = workdir
        self.prepared = prepare(scenario, self.run_config, workdir=workdir)
        self.junction = self.prepared.junction
        self.fixed_greens_s = self.prepared.fixed_greens_s
        self.demand_greens_s = self.prepared.demand_greens_s
        self.begin_s = self.prepared.begin_s
        self.end_s = self.prepared.end_s
        self.lanes = self.prepared.lanes
        self._sumo: Any = None

    def open(self, resume: tuple[float, Path] | None = None) -> None:
        """Start SUMO and the wiring; ``resume``: (time, state file) of a saved simulation to
        go on from (SUMO's ``loadState``), the guard clearing what the lights show there."""
        from signalsight.sim.runner import sumo_args
        from signalsight.sim.sumo import import_libsumo
        from signalsight.sim.wiring import Wiring, make_controller, make_vision

        sumo = import_libsumo()
        controller, _, extra = make_controller(
            self.prepared, self.run_config, self.events, self.workdir
        )
        vision = make_vision(self.prepared, self.run_config, queues=True)
        assert vision is not None and controller is not None
        sumo.start(sumo_args(self.prepared, self.run_config, self.workdir, extra))
        self._sumo = sumo
        if resume is not None:
            sumo.simulation.loadState(str(resume[1]))
        self.wiring = Wiring(
            sumo,
            self.prepared,
            self.run_config,
            controller,
            vision,
            self.events,
            queues=True,
            resume_s=None if resume is None else resume[0],
        )
        self.sequencer = self.wiring.sequencer
        self.health = self.wiring.checked
        assert self.wiring.watched is not None
        self.watched = self.wiring.watched
        for name, p in vision.sensor.pipeline.cameras.items():
            self._sectors[name] = tuple(c.sectors for c in p.counters)
        vision.sensor.on_frame = self._on_frame
        self.camera_names = tuple(vision.sensor.pipeline.cameras)

    def use(self, controller: Controller, name: str) -> None:
        super().use(controller, name)
        self.wiring.watched = self.watched

    def save_state(self, path: Path) -> None:
        """SUMO's state now (``saveState``): what a restart goes on from."""
        self._sumo.simulation.saveState(str(path))

    def tick(self, k: int, t: float) -> CheckedMeasurements | None:
        return self.wiring.tick(k, t)

    def camera_s(self) -> float:
        vision = self.wiring.vision
        if vision is None:
            return 0.0
        t = vision.sensor.timings
        return vision.feed.render_s + t.detect_s + t.track_s + t.count_s

    def close(self) -> None:
        if self._sumo is not None:
            self._sumo.close()
            self._sumo = None
            if self.wiring.vision is not None:
                self.wiring.vision.close()


class CameraSite(_SiteBase):
    """Real cameras at a junction with the dry-run head or the NTCIP head."""

    kind = "cameras"

    def __init__(self, config: ServeConfig, events: EventLog, *, speed: float = 1.0) -> None:
        super().__init__(config, events)
        # speed 0: video files are read in lockstep with the control clock, as fast as it goes
        self._lockstep = speed == 0
        self._sync: list[CameraReader] = []
        from signalsight.vision.count import create_counter
        from signalsight.vision.detect import create_detector
        from signalsight.vision.pipeline import CameraPipeline, JunctionPipeline
        from signalsight.vision.track import create_tracker

        assert config.junction is not None
        self.junction = config.junction
        rules = config.rules
        self.fixed_greens_s = config.fixed_greens_s or tuple(
            (rules.min_green_s + rules.max_green_s) / 2 for _ in self.junction.stages
        )
        self.demand_greens_s = self.fixed_greens_s
        vision = _vision_config(config)
        try:
            detector = create_detector(vision.backend, **dict(vision.backend_options))
        except TypeError as exc:
            raise ValueError(f"{config.source}: [vision].backend_options: {exc}") from None
        pipelines = {}
        counter_lanes: dict[str, str] = {}
        lane_camera: dict[str, str] = {}
        zones: list[ViewZone] = []
        for cam in config.cameras:
            counters = [create_counter(s, vision.counter) for s in cam.lanes]
            tracker = create_tracker(vision.tracker, fps=vision.fps)
            pipelines[cam.name] = CameraPipeline(detector, tracker, counters, name=cam.name)
            self._sectors[cam.name] = cam.lanes
            for s, lane in zip(cam.lanes, cam.lane_ids, strict=True):
                counter_lanes[s.name] = lane
                lane_camera[lane] = cam.name
            zones += calibrated_zones(cam)
            if cam.calibration is not None:
                from signalsight.vision.calibration import calibration_overlay

                self._overlays[cam.name] = Overlay.from_layer(*calibration_overlay(cam.calibration))
        # the hi-res log's map, and its detector channels on the calibrated lanes
        self.nema = camera_nema(self.junction, config.cameras)
        zones += calibrated_detector_zones(config.cameras, self.nema)
        sensor = VisionSensor(
            JunctionPipeline(pipelines), counter_lanes, zones=zones, on_frame=self._on_frame
        )
        self.sensor = sensor
        self.timed = FrameTimes(sensor, lane_camera)
        self.lanes = sensor.lanes
        self.head: DryRunSignalHead | NtcipSignalHead = _make_head(config, self.junction, events)
        if isinstance(self.head, NtcipSignalHead) and speed != 1:
            log.warning(
                "the NTCIP head drives a cabinet that times on its own clock: at --speed %g the "
                "read-back will not keep step with the control clock (the guard faults)",
                speed,
            )
        self.sequencer = SignalSequencer(
            self.head,
            rules,
            GuardConfig(self.junction, fallback_greens_s=self.fixed_greens_s),
            log=events,
        )
        self.health = HealthMonitor(
            self.timed, self.lanes, HealthConfig(qmax_veh_h=config.qmax_veh_h), log=events
        )
        self.readers = {
            c.name: CameraReader(c.name, c.source, vision.fps, speed or 1.0) for c in config.cameras
        }
        self._sizes = {c.name: (c.height_px, c.width_px) for c in config.cameras}
        self._images: dict[str, np.ndarray] = {
            c.name: np.zeros((c.height_px, c.width_px, 3), np.uint8) for c in config.cameras
        }
        self._seen: dict[str, int] = {}
        self._index = 0
        self.begin_s = 0.0
        self.end_s = math.inf
        self.camera_names = tuple(self.readers)
        self.use(
            self.make_controller(config.controller, dict(config.controller_options)),
            config.controller,
        )

    def open(self) -> None:
        from signalsight.vision.io import is_stream

        for r in self.readers.values():
            if self._lockstep and not is_stream(r.source):
                r.open_sync()
                self._sync.append(r)
            else:
                r.start()
        stage = 0
        if isinstance(self.head, NtcipSignalHead):
            stage = self.head.open(0.0)  # the stage the cabinet shows green: begin there
        self.sequencer.start(0.0, stage)

    def tick(self, k: int, t: float) -> CheckedMeasurements | None:
        fresh = False
        for reader in self._sync:
            reader.pull(t)
        for name, reader in self.readers.items():
            latest = reader.latest
            if latest is not None and latest[0] != self._seen.get(name):
                self._seen[name] = latest[0]
                image = latest[1]
                h, w = self._sizes[name]
                if image.shape[:2] != (h, w):
                    import cv2

                    image = cv2.resize(image, (w, h))
                self._images[name] = image
                self.timed.last_frame_s[name] = t
                fresh = True
        if fresh:
            self._index += 1
            names = tuple(self._images)
            self.sensor.push(
                CameraFrames(t, self._index, names, tuple(self._images[n] for n in names))
            )
        measured = None
        if k > 0:
            measured = self.health.read(t)
            seq = self.sequencer
            seq.step(t, self.watched.decide(t, measured, seq.state))
        if isinstance(self.head, NtcipSignalHead):
            supervise(self.head, self.sequencer, t)  # a failure: fault, the fallback
        return measured

    def camera_s(self) -> float:  # the frames are read by the readers' threads, not here
        t = self.sensor.timings
        return t.detect_s + t.track_s + t.count_s

    def camera_health(self) -> dict[str, dict[str, Any]]:
        out = {}
        for name, r in self.readers.items():
            f = self.cameras.get(name)
            out[name] = {
                "ok": r.error is None and r.latest is not None,
                "last_frame_s": self.timed.last_frame_s.get(name),
                "frames": r.frames,
                "error": r.error or (None if r.latest is not None else "no frame yet"),
                "index": None if f is None else f.index,
            }
        return out

    def close(self) -> None:
        for r in self.readers.values():
            r.stop()
        if isinstance(self.head, NtcipSignalHead):
            self.head.close(release=True)  # the cabinet runs its own timing from now


def _make_head(
    config: ServeConfig, junction: Junction, events: EventLog
) -> DryRunSignalHead | NtcipSignalHead:
    if config.head == "ntcip":
        if config.ntcip is None:
            raise ValueError(f"{config.source}: [head]: kind 'ntcip' needs a target")
        return NtcipSignalHead(config.ntcip, junction, log=events)
    return DryRunSignalHead(log=events)


def calibrated_zones(camera: CameraConfig) -> list[ViewZone]:
    """The queue zone and ruler of each of ``camera``'s calibrated lanes, reported under its
    junction lane id (the simulation's zones, ``sim.vision_loop.build_vision``, from a
    calibration instead of the exact camera)."""
    cal = camera.calibration
    if cal is None:
        return []
    margin = camera.lateral_margin_m
    return [
        ViewZone(
            camera.name,
            lane_id,
            tuple(cal.queue_zone_px(lane, lateral_margin_m=margin)),
            "queue",
            cal.ruler(lane),
        )
        for lane_id, lane in camera.calibrated_lanes()
    ]


def camera_nema(junction: Junction, cameras: Sequence[CameraConfig]) -> NemaMap:
    """The hi-res log's map of a camera site: the junction's stages as NEMA phases and each lane's
    stop-bar and advance channels, the advance zone half way along the shortest calibrated lane
    (far ends of a camera's view see small boxes), at most the truth sensor's distance."""
    marked = [lane.geometry.length_m for cam in cameras for _, lane in cam.calibrated_lanes()]
    advance = min([DEFAULT_ADVANCE_M, *(m / 2 for m in marked)])
    if advance <= DEFAULT_PRESENCE_M:  # too short a view for an advance zone beyond the stop bar
        advance = DEFAULT_PRESENCE_M + 2.0
    return NemaMap.from_junction(junction, advance_m=advance)


def calibrated_detector_zones(cameras: Sequence[CameraConfig], nema: NemaMap) -> list[ViewZone]:
    """The detector channels of ``nema`` on each camera's calibrated lanes (pixels only; a lane
    no camera calibrates logs no detector events)."""
    from signalsight.sim.vision_loop import detector_zone

    zones = []
    for cam in cameras:
        cal = cam.calibration
        if cal is None:
            continue
        for lane_id, lane in cam.calibrated_lanes():
            for d in nema.detectors:
                if d.lane != lane_id:
                    continue
                half = lane.geometry.width_m / 2 + cam.lateral_margin_m
                z = detector_zone(cam.name, cal.camera, lane.geometry, d, half_width_m=half)
                if z is not None:
                    zones.append(z)
    return zones


def build_site(
    config: ServeConfig, events: EventLog, workdir: Path, *, speed: float = 1.0
) -> SimulatedSite | CameraSite:
    if config.simulated:
        return SimulatedSite(config, events, workdir)
    return CameraSite(config, events, speed=speed)
