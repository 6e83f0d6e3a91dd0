"""``signalsight detect``: parse, call
:func:`~signalsight.experiments.commands.detect_source.detect_source`,
print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import Bars, err, print_json

__all__ = ["detect_command"]

Source = Annotated[Path, typer.Argument(help="A photo (PNG, JPG, ...) or a video (mp4, avi, ...).")]
Conf = Annotated[
    float | None, typer.Option("--conf", help="Confidence threshold (default: the backend's).")
]
Out = Annotated[
    Path | None,
    typer.Option("--out", help="Write the annotated copy here (<name>_<backend>.png/.jpg/.mp4)."),
]
MaxFrames = Annotated[
    int, typer.Option("--max-frames", help="Video: stop after this many frames (0: all).")
]
Json = Annotated[
    bool,
    typer.Option(
        "--json",
        help='Print only {"source", "backend", "detections": [{"frame", "class_name", "score", '
        '"xyxy"}]}.',
    ),
]


def detect_command(
    source: Source,
    backend: opt.Backend = "bundled",
    detector_option: opt.DetectorOption = None,
    conf: Conf = None,
    out: Out = None,
    max_frames: MaxFrames = 0,
    as_json: Json = False,
) -> None:
    """The boxes, classes and scores a detector finds in a photo or each frame of a video.

    Boxes are in the source's pixels (x1, y1, x2, y2); --out writes an annotated copy.

    Example: signalsight detect street.jpg --conf 0.4 --out annotated/ --json
    """
    from signalsight.cli.parsing import parse_pairs
    from signalsight.experiments.commands.detect_source import detect_source

    pairs = parse_pairs(detector_option, "--detector-option")

    with Bars() as bars:  # videos only, from the first frame on
        rows, n_frames, written = detect_source(
            source,
            backend,
            pairs,
            conf,
            out=out,
            max_frames=max_frames,
            on_frame=lambda done, total: bars.update(
                description=f"detecting ({backend})", completed=done, total=total or None
            ),
        )
    if written is not None:
        err.print(f"wrote {written}")
    if as_json:
        print_json({"source": str(source), "backend": backend, "detections": rows}, allow_nan=False)
        return
    frames = "1 frame" if n_frames == 1 else f"{n_frames} frames"
    console = Console()
    # the line on its own: a table's title wraps to the table's width (narrow with no rows)
    console.print(f"{backend} on {source.name}: {len(rows)} boxes in {frames}", soft_wrap=True)
    if rows:
        console.print(_summary(rows, n_frames))


def _summary(rows: list[dict[str, Any]], n_frames: int) -> Table:
    t = Table()
    if n_frames == 1:
        for col in ("class", "score", "x1", "y1", "x2", "y2"):
            t.add_column(col, justify="left" if col == "class" else "right")
        for r in rows:
            t.add_row(r["class_name"], f"{r['score']:.3f}", *(f"{v:.0f}" for v in r["xyxy"]))
        return t
    for col in ("class", "boxes", "frames with one", "mean score", "max score"):
        t.add_column(col, justify="left" if col == "class" else "right")
    for name in sorted({r["class_name"] for r in rows}):
        mine = [r for r in rows if r["class_name"] == name]
        scores = [r["score"] for r in mine]
        t.add_row(
            name,
            str(len(mine)),
            str(len({r["frame"] for r in mine})),
            f"{sum(scores) / len(scores):.3f}",
            f"{max(scores):.3f}",
        )
    return t
