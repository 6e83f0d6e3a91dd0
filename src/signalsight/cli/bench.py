"""``signalsight bench detect``: parse, call
:func:`~signalsight.experiments.evaluate.bench_detect.bench_detect_from_options`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import err, print_json
from signalsight.experiments.evaluate.bench_detect import BENCH_BACKENDS

__all__ = ["bench_detect_command"]

ALL_BACKENDS = ",".join(BENCH_BACKENDS)

Backends = Annotated[
    str,
    typer.Option(
        "--backends",
        help="Comma-separated, of: "
        + ", ".join(BENCH_BACKENDS)
        + " (darknet: 416x416; darknet-416x256: the 16:9 frame letterboxed).",
    ),
]


def bench_detect_command(
    backends: Backends = ALL_BACKENDS,
    frames: Annotated[int, typer.Option("--frames", help="Timed calls per backend.")] = 200,
    batch: Annotated[
        int, typer.Option("--batch", help="Frames per forward pass in the batched run.")
    ] = 4,
    onnx_size: Annotated[
        int, typer.Option("--onnx-size", help="Input side of the YOLOv8n ONNX graph.")
    ] = 640,
    as_json: opt.Json = False,
) -> None:
    """Median ms per frame and frames/s of each detector backend on one core.

    Threads are limited to one (cv2.setNumThreads(1), onnxruntime intra_op 1); pin the process
    as well for clean numbers: taskset -c 0 signalsight bench detect. Real time for the paper's
    junction = four cameras at 5 frames/s = 20 frames/s.

    Example: taskset -c 0 signalsight bench detect --backends darknet,bgsub --frames 100 --json
    """
    from signalsight.cli.parsing import split_names
    from signalsight.experiments.evaluate.bench_detect import bench_detect_from_options

    result = bench_detect_from_options(
        split_names(backends, BENCH_BACKENDS, "--backends"),
        frames=frames,
        batch=batch,
        onnx_size=onnx_size,
        log=err.print,
    )
    if as_json:
        print_json(result)
        return
    Console().print(_table(result["results"], batch, result["cpu_affinity"]))


def _table(rows: list[dict[str, Any]], batch: int, affinity: Any) -> Table:
    t = Table(title=f"detector speed, one thread (CPUs allowed: {affinity})", title_justify="left")
    cols = ("backend", "model", "input", "ms/frame", "CPU ms", "frames/s", f"ms/frame x{batch}",
            f"CPU ms x{batch}", f"frames/s x{batch}", "4 cams @ 5 fps (wall/CPU)")  # fmt: skip
    for col in cols:
        t.add_column(col, justify="left" if col in ("backend", "model") else "right")

    def num(r: dict[str, Any], key: str, fmt: str) -> str:
        return format(r[key], fmt) if key in r else "-"

    yes = {True: "yes", False: "no"}
    for r in rows:
        if "skipped" in r:
            t.add_row(r["backend"], f"skipped: {r['skipped']}", *[""] * (len(cols) - 2))
            continue
        t.add_row(
            r["backend"], r["model"], str(r["input_px"]), num(r, "ms_per_frame", ".2f"),
            num(r, "cpu_ms_per_frame", ".2f"), num(r, "frames_per_s", ".1f"),
            num(r, "batch_ms_per_frame", ".2f"), num(r, "batch_cpu_ms_per_frame", ".2f"),
            num(r, "batch_frames_per_s", ".1f"),
            f"{yes[r['realtime_4_cameras_5_fps']]}/{yes[r['realtime_4_cameras_5_fps_cpu']]}",
        )  # fmt: skip
    return t
