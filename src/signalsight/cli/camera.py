"""``signalsight camera calibrate``: parse, call
:func:`~signalsight.vision.calibration.files.calibrate_from_files`, write, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated

import typer

from signalsight.cli import options as opt
from signalsight.cli.common import err, print_json

__all__ = ["calibrate_camera_command"]

Frame = Annotated[Path, typer.Argument(help="One frame of the camera (PNG or JPEG).")]
Points = Annotated[
    Path,
    typer.Option(
        "--points",
        help="The marks: a TOML file of 'points' tables (px: u, v in the frame; m: x, y on the "
        "road, metres), optionally a 'camera' table (name) and 'lanes' tables (name, centre_px or "
        "centre_m in driving order ending on the stop line, width_m); or a CSV with columns "
        "u_px, v_px, x_m, y_m. Format: docs/calibration.md.",
    ),
]
Out = Annotated[Path, typer.Option("--out", help="The calibration to write (camera.toml).")]
Check = Annotated[
    Path | None,
    typer.Option("--check", help="The check image (default: OUT with _check.png)."),
]
MaxError = Annotated[
    float,
    typer.Option(
        "--max-error-px", help="Refuse a fit whose worst point reprojects farther than this, px."
    ),
]
Grid = Annotated[float, typer.Option("--grid-m", help="Spacing of the check image's grid, m.")]
Name = Annotated[str | None, typer.Option("--name", help="Camera name (default: the file's).")]


def calibrate_camera_command(
    frame: Frame,
    points: Points,
    out: Out,
    check: Check = None,
    max_error_px: MaxError = 4.0,
    grid_m: Grid = 1.0,
    name: Name = None,
    as_json: opt.Json = False,
) -> None:
    """Calibrate a real camera from one frame: at least 4 road points marked in the image with
    their road coordinates in metres. Fits the road homography (OpenCV) and the pinhole camera
    behind it, places the lanes you marked, and writes camera.toml and a check image with a metre
    grid on the road. Bad points (fewer than 4, collinear, a reprojection error over the limit)
    give one line and exit 2.

    Example: signalsight camera calibrate frame.png --points points.toml --out north.toml
    """
    import cv2

    from signalsight.provenance import provenance
    from signalsight.vision.calibration import (
        calibrate_from_files,
        calibration_toml,
        draw_calibration,
    )

    if not grid_m > 0:
        raise ValueError(f"--grid-m must be > 0 m, got {grid_m}")
    cal, image = calibrate_from_files(frame, points, max_error_px=max_error_px, name=name)
    record = provenance()
    out.parent.mkdir(parents=True, exist_ok=True)
    header = [f"written by: {record['command']}", f"versions: {record['versions']}"]
    out.write_text(calibration_toml(cal, header=header))
    check = check or out.with_name(out.stem + "_check.png")
    check.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(check), draw_calibration(image, cal, grid_m=grid_m)):
        raise ValueError(f"--check {check}: could not write the image (expected .png or .jpg)")
    pose = cal.camera.pose
    lane_names = [lane.name for lane in cal.lanes]
    summary = {
        "camera": cal.name,
        "calibration": str(out),
        "check_image": str(check),
        "points": len(cal.road_m),
        "rms_error_px": round(cal.rms_error_px, 3),
        "max_error_px": round(float(cal.errors_px.max()), 3),
        "limit_px": max_error_px,
        "height_m": round(pose.height_m, 3),
        "pitch_deg": round(pose.pitch_deg, 2),
        "roll_deg": round(pose.roll_deg, 2),
        "hfov_deg": round(cal.camera.intrinsics.hfov_deg, 2),
        "lanes": lane_names,
        "provenance": record,
    }
    if as_json:
        print_json(summary)
        return
    err.print(
        f"{cal.name}: {summary['points']} points, reprojection rms {summary['rms_error_px']} px, "
        f"worst {summary['max_error_px']} px (limit {max_error_px:g}); "
        f"camera {pose.height_m:.1f} m up, pitch {pose.pitch_deg:.1f} deg, "
        f"roll {pose.roll_deg:.1f} deg, field of view "
        f"{cal.camera.intrinsics.hfov_deg:.0f} deg; lanes: {', '.join(lane_names) or 'none'}"
    )
    err.print(f"wrote {out} and {check}")
