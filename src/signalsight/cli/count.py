"""``signalsight count``: parse, call
:func:`~signalsight.experiments.evaluate.counting.count_from_options`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated

import typer

from signalsight.cli import options as opt
from signalsight.cli.common import Bars, err, print_json

__all__ = ["count_command"]

Source = Annotated[str, typer.Argument(help="Video file or stream URL (rtsp://, http://).")]
Lane = Annotated[
    list[str] | None,
    typer.Option(
        "--lane",
        help="A lane as '[NAME=]x1,y1 x2,y2 ...;x1,y1 ...': sector 1 (before the junction) "
        "and sector 2 (entering it), image pixels. Repeatable.",
    ),
]
Lanes = Annotated[Path | None, typer.Option("--lanes", help="Lanes from a .json or .toml file.")]
Calibration = Annotated[
    Path | None,
    typer.Option(
        "--calibration",
        help="Count the lanes of a camera calibration (signalsight camera calibrate): its "
        "sectors, and the road plane for the 'predict' option.",
    ),
]
Fps = Annotated[
    float | None,
    typer.Option("--fps", help="Processing rate (a faster file is subsampled to it)."),
]
Interval = Annotated[float, typer.Option("--interval", help="Counting interval of counts.csv, s.")]
Counter = Annotated[
    str,
    typer.Option(
        "--counter",
        help=f"Counter: {', '.join(opt.COUNTER_CHOICES)} ('paper' is the paper's exactly; "
        "'robust' adds every robustness option).",
    ),
]
MaxFrames = Annotated[int | None, typer.Option("--max-frames", help="Stop after this many frames.")]


def count_command(
    source: Source,
    backend: opt.Backend = "bundled",
    lane: Lane = None,
    lanes: Lanes = None,
    calibration: Calibration = None,
    fps: Fps = None,
    interval: Interval = 60.0,
    tracker: opt.Tracker = "bytetrack",
    counter: Counter = "robust",
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("count-out"),
    no_video: Annotated[bool, typer.Option("--no-video", help="Skip the annotated video.")] = False,
    max_frames: MaxFrames = None,
    detector_option: opt.DetectorOption = None,
    as_json: opt.Json = False,
) -> None:
    """Count vehicles per lane in a video or stream: counts.csv, crossings.csv, annotated.mp4.

    Example: signalsight count clip.mp4 --backend bgsub --lane "north=300,100 340,100 460,285
    360,288;360,288 460,285 540,360 400,360" --out counts/
    """
    from signalsight.cli.parsing import parse_pairs
    from signalsight.experiments.evaluate.counting import count_from_options

    pairs = parse_pairs(detector_option, "--detector-option")

    with Bars(transient=as_json) as bars:  # from the first frame on: bad input, one line
        summary = count_from_options(
            source,
            lane=lane,
            lanes=lanes,
            backend=backend,
            fps=fps,
            interval=interval,
            tracker=tracker,
            counter=counter,
            out=out,
            no_video=no_video,
            max_frames=max_frames,
            detector_options=pairs,
            calibration=calibration,
            on_frame=lambda done, total: bars.update(
                description="counting", completed=done, total=total
            ),
        )
    if as_json:
        print_json(summary.to_dict())
        return
    for name, n in summary.totals.items():
        err.print(f"{name}: {n} vehicle{'' if n == 1 else 's'}")
    err.print(
        f"{summary.frames} frames at {summary.fps:g} fps ({summary.duration_s:.1f} s) in "
        f"{summary.wall_s:.1f} s; wrote {', '.join(summary.files.values())}"
    )
