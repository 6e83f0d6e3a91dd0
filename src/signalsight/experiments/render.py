"""``signalsight render``: simulate the rings in SUMO and film the junction with the four cameras.

Writes, per camera, ``<camera>.mp4`` (H.264 through PyAV when installed, else OpenCV's MPEG-4),
``<camera>_gt.txt`` (MOT-challenge ground truth) and ``<camera>_gt.json``; and one
``contact_sheet.png`` (rows: cameras, columns: moments of the run).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import cv2
import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from signalsight.vision.camera import Camera, CameraIntrinsics
from signalsight.vision.render import CONDITION_NAMES, RenderedFrame, resolve_condition
from signalsight.vision.video import VideoWriter

__all__ = ["contact_sheet", "render_command"]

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


def render_command(
    left: Annotated[int, typer.Option("--left", help="Vehicles on the left ring.")],
    right: Annotated[int, typer.Option("--right", help="Vehicles on the right ring.")],
    camera: Annotated[
        str, typer.Option("--camera", help="north, south, east, west or all.")
    ] = "all",
    duration: Annotated[float, typer.Option("--duration", help="Simulated seconds.")] = 60.0,
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("render"),
    condition: Annotated[
        str, typer.Option("--condition", help="day, dusk, night, rain, fog, random or hard.")
    ] = "day",
    seed: Annotated[int, typer.Option("--seed", help="SUMO seed, colours, noise.")] = 0,
    fps: Annotated[float, typer.Option("--fps", help="Camera frames per second.")] = 5.0,
    width: Annotated[int, typer.Option("--width", help="Frame width in pixels.")] = 640,
    height: Annotated[int, typer.Option("--height", help="Frame height in pixels.")] = 360,
    vehicle_mix: Annotated[
        str,
        typer.Option(
            "--vehicle-mix",
            help="cars (the paper's: every vehicle a Giulia) or urban (82 % cars, 8 % vans, "
            "4 % trucks, 3 % buses, 3 % motorbikes).",
        ),
    ] = "cars",
) -> None:
    """Simulate the two rings (fixed-time control) and film the junction cameras, with ground truth.

    Example: signalsight render --left 40 --right 40 --camera all --duration 60 --out render/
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
    err = Console(stderr=True)

    network = build_two_ring_network()
    names = {a.lane_id: a.name for a in network.approaches}
    rig = build_camera_rig(
        network.net_file, JUNCTION_ID, intrinsics=intrinsics, lane_names=names
    ).select([camera])
    n_frames = int(duration * fps)
    sheet_at = {max(1, round(n_frames * (k + 1) / SHEET_COLUMNS)) for k in range(SHEET_COLUMNS)}
    writers = {c.name: VideoWriter(out / f"{c.name}.mp4", fps, width, height) for c in rig.cameras}
    tiles: dict[str, list[tuple[float, np.ndarray]]] = {c.name: [] for c in rig.cameras}
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} s"),
        TimeElapsedColumn(),
        console=err,
    )
    with progress:
        task = progress.add_task(
            f"rendering {len(rig.cameras)} camera(s), {cond.name}", total=duration
        )

        def on_frame(cam: Camera, index: int, t_s: float, frame: RenderedFrame) -> None:
            writers[cam.name].write(frame.image)
            if index in sheet_at:
                tiles[cam.name].append((t_s, frame.image.copy()))
            if cam is rig.cameras[-1]:
                progress.update(task, completed=t_s)

        recorder = CameraRecorder(rig, cond, fps=fps, seed=seed, on_frame=on_frame)
        try:
            run_ring(RingScenario(left, right), network, config, on_step=recorder)
        finally:
            for w in writers.values():
                w.close()
    for cam in rig.cameras:
        logbook = recorder.logs[cam.name]
        logbook.write_mot(out / f"{cam.name}_gt.txt")
        logbook.write_json(out / f"{cam.name}_gt.json")
        err.print(
            f"{cam.name}: {len(logbook.frames)} frames, {len(logbook.track_ids)} vehicles, "
            f"{len(logbook.crossings)} stop-line crossings -> {out / (cam.name + '.mp4')}"
        )
    cv2.imwrite(str(out / "contact_sheet.png"), contact_sheet(tiles))
    err.print(f"wrote {out / 'contact_sheet.png'}")
