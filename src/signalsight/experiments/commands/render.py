"""What ``signalsight render`` does: simulate the rings in SUMO and film the junction with the
four cameras (:func:`render_rings`).

Writes, per camera, ``<camera>.mp4`` (H.264 through PyAV when installed, else OpenCV's MPEG-4),
``<camera>_gt.txt`` (MOT-challenge ground truth) and ``<camera>_gt.json``; and one
``contact_sheet.png`` (rows: cameras, columns: moments of the run). With all four cameras also,
per camera, ``<camera>_camera.toml`` (the calibration a user would make by clicking four road
points in its picture, :func:`~signalsight.vision.calibration.from_points.clicked_calibration`) and
a
``serve.toml`` that plays the videos as calibrated real cameras.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np

from signalsight.vision.camera import Camera, CameraIntrinsics, LaneGeometry, lane_point_from_end
from signalsight.vision.io import VideoWriter
from signalsight.vision.render import CONDITION_NAMES, RenderedFrame, resolve_condition

if TYPE_CHECKING:
    from signalsight.sim.cameras import CameraRig

__all__ = ["CAMERA_CHOICES", "contact_sheet", "render_rings"]

CAMERA_CHOICES = ("north", "south", "east", "west", "all")
SHEET_COLUMNS = 4


def contact_sheet(
    tiles: dict[str, list[tuple[float, np.ndarray]]], tile_width: int = 320
) -> np.ndarray:
    """A grid of frames: one row per camera, labelled with camera and time."""
    rows = []
    for name, frames in tiles.items():
        row = []
        for t_s, image in frames:
            h, w = image.shape[:2]
            tile = cv2.resize(
                image, (tile_width, round(h * tile_width / w)), interpolation=cv2.INTER_AREA
            )
            cv2.putText(
                tile,
                f"{name}  t={t_s:.1f}s",
                (6, 16),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (255, 255, 255),
                1,
                cv2.LINE_AA,
            )
            row.append(tile)
        while len(row) < SHEET_COLUMNS and row:
            row.append(np.zeros_like(row[0]))
        if row:
            rows.append(np.hstack(row))
    if not rows:
        raise RuntimeError("no frames were rendered: expected a duration of at least one frame")
    return np.vstack(rows)


def render_rings(
    left: int,
    right: int,
    *,
    camera: str = "all",
    duration: float = 60.0,
    out: Path = Path("render"),
    condition: str = "day",
    seed: int = 0,
    fps: float = 5.0,
    width: int = 640,
    height: int = 360,
    vehicle_mix: str = "cars",
    progress: Callable[[str, float, float], None] | None = None,
) -> tuple[list[Path], list[str]]:
    """Simulate the two rings (fixed-time control) and film them with ``camera`` (or all four):
    per camera ``<camera>.mp4``, ``<camera>_gt.txt``, ``<camera>_gt.json``, then
    ``contact_sheet.png`` and, for all cameras, ``<camera>_camera.toml`` (a four-click
    calibration of each camera, seeded by ``seed``) and ``serve.toml``. ``progress(what, t_s,
    duration)`` per simulated frame.

    Returns the files written and a line per camera and per other file for the user. Raises
    ``ValueError`` on bad options.
    """
    from signalsight.sim.cameras import CameraRecorder, build_camera_rig
    from signalsight.sim.network import JUNCTION_ID, build_two_ring_network
    from signalsight.sim.runner import RunConfig, run_ring
    from signalsight.sim.scenario import RingScenario

    if camera not in CAMERA_CHOICES:
        raise ValueError(f"--camera must be one of {', '.join(CAMERA_CHOICES)}, got {camera!r}")
    if condition not in CONDITION_NAMES:
        raise ValueError(
            f"--condition must be one of {', '.join(CONDITION_NAMES)}, got {condition!r}"
        )
    if not duration > 0:
        raise ValueError(f"--duration must be > 0 s, got {duration}")
    if not fps > 0:
        raise ValueError(f"--fps must be > 0 frames/s, got {fps}")
    if left < 0 or right < 0:
        raise ValueError(f"--left and --right must be >= 0 vehicles, got {left} and {right}")
    intrinsics = CameraIntrinsics(width, height)
    config = RunConfig(controller="fixed", duration_s=duration, seed=seed, vehicle_mix=vehicle_mix)
    cond = resolve_condition(condition, seed)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    network = build_two_ring_network()
    names = {a.lane_id: a.name for a in network.approaches}
    rig = build_camera_rig(
        network.net_file, JUNCTION_ID, intrinsics=intrinsics, lane_names=names
    ).select([camera])
    n_frames = int(duration * fps)
    sheet_at = {max(1, round(n_frames * (k + 1) / SHEET_COLUMNS)) for k in range(SHEET_COLUMNS)}
    writers = {c.name: VideoWriter(out / f"{c.name}.mp4", fps, width, height) for c in rig.cameras}
    tiles: dict[str, list[tuple[float, np.ndarray]]] = {c.name: [] for c in rig.cameras}
    what = f"rendering {len(rig.cameras)} camera(s), {cond.name}"
    if progress is not None:
        progress(what, 0.0, duration)

    def on_frame(cam: Camera, index: int, t_s: float, frame: RenderedFrame) -> None:
        writers[cam.name].write(frame.image)
        if index in sheet_at:
            tiles[cam.name].append((t_s, frame.image.copy()))
        if cam is rig.cameras[-1] and progress is not None:
            progress(what, t_s, duration)

    recorder = CameraRecorder(rig, cond, fps=fps, seed=seed, on_frame=on_frame)
    try:
        run_ring(RingScenario(left, right), network, config, on_step=recorder)
    finally:
        for w in writers.values():
            w.close()
    written: list[Path] = []
    lines: list[str] = []
    for cam in rig.cameras:
        logbook = recorder.logs[cam.name]
        logbook.write_mot(out / f"{cam.name}_gt.txt")
        logbook.write_json(out / f"{cam.name}_gt.json")
        written += [out / f"{cam.name}{end}" for end in (".mp4", "_gt.txt", "_gt.json")]
        lines.append(
            f"{cam.name}: {len(logbook.frames)} frames, {len(logbook.track_ids)} vehicles, "
            f"{len(logbook.crossings)} stop-line crossings -> {out / (cam.name + '.mp4')}"
        )
    cv2.imwrite(str(out / "contact_sheet.png"), contact_sheet(tiles))
    written.append(out / "contact_sheet.png")
    lines.append(f"wrote {out / 'contact_sheet.png'}")
    if camera == "all":
        command = (
            f"signalsight render --left {left} --right {right} --camera all --duration "
            f"{duration:g} --seed {seed} --width {width} --height {height}"
        )
        calibrations = _write_calibrations(out, rig, seed, command)
        written += calibrations
        lines.append(
            f"wrote {', '.join(str(p) for p in calibrations)} (each camera calibrated from 4 "
            "clicked road points)"
        )
        path = _write_serve_config(out, network.net_file, rig, width, height, calibrations)
        written.append(path)
        lines.append(
            f"wrote {path} (serve the videos as cameras: signalsight serve --config {path})"
        )
    return written, lines


def _marked_lane(lane: LaneGeometry, length_m: float) -> LaneGeometry:
    """The last ``length_m`` of ``lane`` up to its stop line: the stretch a user marks in the
    picture (the whole ring would run out of it)."""
    if lane.length_m <= length_m:
        return lane
    pts = lane.shape_xy_m
    seg = [float(np.hypot(b[0] - a[0], b[1] - a[1])) for a, b in itertools.pairwise(pts)]
    from_end = [sum(seg[i:]) for i in range(len(pts))]
    x, y = lane_point_from_end(lane, length_m)
    kept = [p for p, d in zip(pts, from_end, strict=True) if d < length_m - 1e-6]
    return LaneGeometry(lane.name, ((float(x), float(y)), *kept), lane.width_m, lane.lane_id)


def _write_calibrations(out: Path, rig: CameraRig, seed: int, command: str) -> list[Path]:
    """Per camera ``<camera>_camera.toml``: what ``signalsight camera calibrate`` would write for
    it from four clicked road points (the lane corners at the stop line and 60 m up, each click
    off by about half a pixel), its lanes marked over the stretch the camera watches."""
    from signalsight.vision.calibration import calibration_toml, clicked_calibration
    from signalsight.vision.camera import PlacementConfig

    view_m = PlacementConfig().view_length_m
    paths = []
    for i, cam in enumerate(rig.cameras):
        lanes = tuple(_marked_lane(lane, view_m) for lane in rig.lanes_of(i))
        cal = clicked_calibration(cam, lanes, seed=seed)
        header = [
            command,
            f"a 4-click calibration of the rendered camera {cam.name!r}, as signalsight camera",
            "calibrate writes it: the lane corners at the stop line and 60 m upstream clicked with",
            "N(0, 0.5 px) errors, rounded to whole pixels; the lanes marked in road metres",
        ]
        path = out / f"{cam.name}_camera.toml"
        path.write_text(calibration_toml(cal, header=header), encoding="utf-8")
        paths.append(path)
    return paths


def _write_serve_config(
    out: Path,
    net_file: Path,
    rig: CameraRig,
    width: int,
    height: int,
    calibrations: list[Path],
) -> Path:
    """A ``serve`` configuration for the rendered videos: the rings' junction, each camera's
    video and calibration, its lane taken from the calibration (and the paper's sectors of the
    exact camera, in pixels, as comments)."""
    from signalsight.experiments.commands.camera_toml import cameras_config_toml
    from signalsight.sim.junction import read_junction
    from signalsight.sim.network import JUNCTION_ID
    from signalsight.vision.count import LaneSectors, clip_to_image, sectors_for_lane

    junction = read_junction(net_file, JUNCTION_ID).with_clearances(4.0, 2.0)
    cameras = []
    calibrated: dict[str, str] = {}
    for i, cam in enumerate(rig.cameras):
        lanes = rig.lanes_of(i)
        margin = 0.6 if len(lanes) == 1 else 0.0
        sectors = []
        for lane in lanes:
            s = sectors_for_lane(cam, lane, name=lane.lane_id, lateral_margin_m=margin)
            clipped = LaneSectors(
                s.name,
                clip_to_image(s.sector1_px, width, height),
                clip_to_image(s.sector2_px, width, height),
            )
            sectors.append((lane.lane_id, clipped))
            calibrated[lane.lane_id] = lane.name
        cameras.append((cam.name, f"{cam.name}.mp4", width, height, sectors))
    files = {cam.name: p.name for cam, p in zip(rig.cameras, calibrations, strict=True)}
    path = out / "serve.toml"
    text = cameras_config_toml(
        "rendered-rings", junction, cameras, calibrations=files, calibrated=calibrated
    )
    path.write_text(text, encoding="utf-8")
    return path
