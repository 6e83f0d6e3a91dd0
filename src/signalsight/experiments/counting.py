"""``signalsight count`` (any video or stream) and ``signalsight evaluate count`` (rendered truth).

The commands only: counting a video is :func:`signalsight.vision.video.count_video`, the
evaluation :func:`signalsight.experiments.count_eval.evaluate_counting` (its scores and results in
:mod:`signalsight.experiments.count_scoring`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from signalsight.vision.count import LaneSectors, lane_sectors_from_mapping, parse_lane_spec
from signalsight.vision.video import COUNTER_CHOICES

__all__ = ["count_command", "evaluate_count_command", "load_lanes", "register"]


def load_lanes(path: Path) -> list[LaneSectors]:
    """Lanes from a JSON or TOML file: ``{"lanes": [{"name", "sector1", "sector2", "direction"}]}``.

    Raises:
        OSError: the file cannot be read.
        ValueError: bad content or an unknown suffix.
    """
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
    elif path.suffix.lower() == ".toml":
        import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{path}: not valid TOML ({exc})") from None
    else:
        raise ValueError(f"--lanes expects a .json or .toml file, got {path.name!r}")
    items = data.get("lanes") if isinstance(data, dict) else data
    if not isinstance(items, list) or not items:
        raise ValueError(f"{path}: expected a non-empty list 'lanes' of lane objects")
    return [lane_sectors_from_mapping(item, f"lane{k}") for k, item in enumerate(items)]


# --- the commands ------------------------------------------------------------------------------


def _floats(text: str, option: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"{option} expects comma-separated numbers, got {text!r}") from None


def _ints(text: str, option: str) -> tuple[int, ...]:
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                a, b = part.split("-", 1)
                out.extend(range(int(a), int(b) + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        raise ValueError(f"{option} expects integers like '0,1,2' or '0-4', got {text!r}") from None
    return tuple(out)


def _words(text: str) -> tuple[str, ...]:
    return tuple(x.strip() for x in text.split(",") if x.strip())


def count_command(
    source: Annotated[str, typer.Argument(help="Video file or stream URL (rtsp://, http://).")],
    backend: Annotated[
        str, typer.Option("--backend", help="Detector: bundled, bgsub, darknet or onnx.")
    ] = "bundled",
    lane: Annotated[
        list[str] | None,
        typer.Option(
            "--lane",
            help="A lane as '[NAME=]x1,y1 x2,y2 ...;x1,y1 ...': sector 1 (before the junction) "
            "and sector 2 (entering it), image pixels. Repeatable.",
        ),
    ] = None,
    lanes: Annotated[
        Path | None, typer.Option("--lanes", help="Lanes from a .json or .toml file.")
    ] = None,
    fps: Annotated[
        float | None,
        typer.Option("--fps", help="Processing rate (a faster file is subsampled to it)."),
    ] = None,
    interval: Annotated[
        float, typer.Option("--interval", help="Counting interval of counts.csv, s.")
    ] = 60.0,
    tracker: Annotated[
        str, typer.Option("--tracker", help="bytetrack, sort, ocsort or deepsort.")
    ] = "bytetrack",
    counter: Annotated[
        str,
        typer.Option(
            "--counter",
            help=f"Counter: {', '.join(COUNTER_CHOICES)} ('paper' is the paper's exactly; "
            "'robust' adds every robustness option).",
        ),
    ] = "robust",
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("count-out"),
    no_video: Annotated[bool, typer.Option("--no-video", help="Skip the annotated video.")] = False,
    max_frames: Annotated[
        int | None, typer.Option("--max-frames", help="Stop after this many frames.")
    ] = None,
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON only.")
    ] = False,
) -> None:
    """Count vehicles per lane in a video or stream: counts.csv, crossings.csv, annotated.mp4.

    Example: signalsight count clip.mp4 --backend bgsub --lane "north=300,100 340,100 460,285
    360,288;360,288 460,285 540,360 400,360" --out counts/
    """
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    specs = [parse_lane_spec(s, f"lane{k}") for k, s in enumerate(lane or [])]
    if lanes is not None:
        specs.extend(load_lanes(lanes))
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1, got {max_frames}")
    if not specs:
        raise ValueError("expected at least one --lane or a --lanes file, got none")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be > 0 frames/s, got {fps}")
    err = Console(stderr=True)
    # the bar starts with the first frame, so that bad input gives one line and no bar
    bar: dict[str, Any] = {}

    def on_frame(done: int, total: int | None) -> None:
        if not bar:
            bar["p"] = Progress(
                TextColumn("[bold]counting"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=err,
                transient=as_json,
            )
            bar["p"].start()
            bar["task"] = bar["p"].add_task("count", total=total)
        bar["p"].update(bar["task"], completed=done, total=total)

    from signalsight.vision.video import count_video

    try:
        summary = count_video(
            source,
            specs,
            backend=backend,
            tracker=tracker,
            counter=counter,
            fps=fps,
            interval_s=interval,
            out=out,
            video=not no_video,
            max_frames=max_frames,
            on_frame=on_frame,
        )
    finally:
        if bar:
            bar["p"].stop()
    if as_json:
        sys.stdout.write(json.dumps(summary.to_dict(), indent=2) + "\n")
        return
    for name, n in summary.totals.items():
        err.print(f"{name}: {n} vehicles")
    err.print(
        f"{summary.frames} frames at {summary.fps:g} fps ({summary.duration_s:.1f} s) in "
        f"{summary.wall_s:.1f} s; wrote {', '.join(summary.files.values())}"
    )


def evaluate_count_command(
    fps: Annotated[str, typer.Option("--fps", help="Frame rates, e.g. '2,5,10'.")] = "2,5,10",
    conditions: Annotated[
        str, typer.Option("--conditions", help="day, dusk, night, rain, fog (comma list).")
    ] = "day",
    detector: Annotated[
        str,
        typer.Option(
            "--detector",
            help="Detectors (comma list): bundled, bgsub, ..., truth-boxes (the renderer's "
            "boxes in place of detections) and truth-noisy (those boxes with seeded misses, "
            "jitter and merges).",
        ),
    ] = "truth-boxes,bundled",
    tracker: Annotated[
        str,
        typer.Option("--tracker", help="Trackers (comma list): bytetrack, sort, ocsort, deepsort."),
    ] = "bytetrack",
    counters: Annotated[
        str,
        typer.Option("--counters", help=f"Counters (comma list): {', '.join(COUNTER_CHOICES)}."),
    ] = ",".join(COUNTER_CHOICES),
    duration: Annotated[float, typer.Option("--duration", help="Filmed seconds per seed.")] = 120.0,
    seeds: Annotated[str, typer.Option("--seeds", help="Eval seeds, e.g. '0,1' or '0-4'.")] = "0",
    warmup: Annotated[float, typer.Option("--warmup", help="SUMO seconds before filming.")] = 30.0,
    out: Annotated[Path | None, typer.Option("--out", help="Also write the JSON here.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON only.")] = False,
) -> None:
    """Tracking (HOTA, MOTA, IDF1, id switches) and counting accuracy on rendered SUMO runs.

    Example: signalsight evaluate count --fps 5 --conditions day,night,rain --json
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from signalsight.experiments.count_eval import evaluate_counting
    from signalsight.experiments.count_scoring import CountingConfig

    config = CountingConfig(
        fps=_floats(fps, "--fps"),
        conditions=_words(conditions),
        detectors=_words(detector),
        trackers=_words(tracker),
        counters=_words(counters),
        seeds=_ints(seeds, "--seeds"),
        duration_s=duration,
        warmup_s=warmup,
    )
    err = Console(stderr=True)
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=as_json,
    )
    with progress:
        task = progress.add_task("simulating", total=1.0)
        report = evaluate_counting(
            config, progress=lambda what, f: progress.update(task, completed=f, description=what)
        )
        progress.update(task, completed=1.0, description="evaluated")
    data = report.to_dict()
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        Path(out).write_text(json.dumps(data, indent=2), encoding="utf-8")
    if as_json:
        sys.stdout.write(json.dumps(data, indent=2) + "\n")
        return
    table = Table(title="counting and tracking on rendered SUMO runs", title_justify="left")
    for col in (
        "fps",
        "condition",
        "detector",
        "tracker",
        "counter",
        "true",
        "counted",
        "accuracy",
        "over",
        "under",
        "HOTA",
        "MOTA",
        "IDF1",
        "IDSW",
    ):
        table.add_column(
            col,
            justify="right"
            if col not in ("condition", "detector", "tracker", "counter")
            else "left",
        )
    for r in report.rows:
        table.add_row(
            f"{r.fps:g}",
            r.condition,
            r.detector,
            r.tracker,
            r.counter,
            str(r.true),
            str(r.counted),
            f"{100 * r.accuracy:.1f} %" if math.isfinite(r.accuracy) else "-",
            str(r.over),
            str(r.under),
            f"{r.hota:.3f}",
            f"{r.mota:.3f}",
            f"{r.idf1:.3f}",
            str(r.id_switches),
        )
    console = Console()
    console.width = max(console.width, 130)
    console.print(table)
    console.print(
        f"seeds {list(config.seeds)}, {config.duration_s:g} s each, {report.frames} frames, "
        f"wall {report.wall_s:.0f} s. Accuracy = 1 - sum|counted - true| / sum true over lanes' "
        "scoring windows."
    )


def register(*, app: typer.Typer, evaluate_app: typer.Typer) -> None:
    """Add ``count`` and ``evaluate count``."""
    app.command("count")(count_command)
    evaluate_app.command("count")(evaluate_count_command)
