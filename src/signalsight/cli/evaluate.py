"""``signalsight evaluate approach|count|detect``: parse, call the evaluation in
:mod:`signalsight.experiments`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import RunProgress, err, picked, print_json, wide_console
from signalsight.experiments.evaluate.detection import EVAL_CONDITION_CHOICES, EVAL_CONDITIONS

__all__ = ["evaluate_approach_command", "evaluate_count_command", "evaluate_detect_command"]

EVAL_DETECT_CONDITIONS = ",".join(EVAL_CONDITIONS)
DetectConditions = Annotated[
    str,
    typer.Option(
        "--conditions",
        help=f"Comma-separated: {', '.join(EVAL_CONDITION_CHOICES)} ('hard': seeded camera "
        "faults).",
    ),
]
Frames = Annotated[
    int, typer.Option("--frames", help="Scored frames per camera and seed (5 frames/s).")
]
MinHeight = Annotated[
    float | None,
    typer.Option(
        "--min-height-px",
        help="Targets are >= this many px tall (smaller vehicles become ignore regions); "
        "default 1/45 of the frame height (8 px at 360 rows).",
    ),
]
Settings = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="A backend config field, KEY=VALUE (repeatable), e.g. --set warmup_s=30 "
        "--set method=knn for bgsub, --set input_size_px=320 for darknet.",
    ),
]
DetectOut = Annotated[
    Path | None, typer.Option("--out", help="Also write detect_<backend>.json here.")
]
Cfg = Annotated[Path | None, typer.Option("--cfg", help="darknet: the .cfg file.")]
Weights = Annotated[Path | None, typer.Option("--weights", help="darknet: the .weights file.")]
Model = Annotated[Path | None, typer.Option("--model", help="onnx: the .onnx file.")]
Names = Annotated[Path | None, typer.Option("--names", help="darknet/onnx: class names file.")]
Conf = Annotated[
    float | None, typer.Option("--conf", help="Confidence threshold (backend default).")
]


Dataset = Annotated[
    Path | None,
    typer.Option(
        "--dataset",
        help="Score on a labelled dataset instead of rendered scenes: a folder with "
        "annotations.json (COCO, with scenes and ignore regions), e.g. data/real-cameras. "
        "Targets are then >= 32 px tall by default.",
    ),
]
Scenes = Annotated[
    str | None, typer.Option("--scenes", help="With --dataset: only these scenes, comma-separated.")
]


def evaluate_detect_command(
    backend: opt.Backend = "bundled",
    conditions: DetectConditions = EVAL_DETECT_CONDITIONS,
    seeds: opt.Seeds = "0-1",
    frames: Frames = 60,
    iou: Annotated[float, typer.Option("--iou", help="IoU for a true positive.")] = 0.5,
    min_height_px: MinHeight = None,
    as_json: opt.Json = False,
    out: DetectOut = None,
    cfg: Cfg = None,
    weights: Weights = None,
    model: Model = None,
    names: Names = None,
    conf: Conf = None,
    settings: Settings = None,
    dataset: Dataset = None,
    scenes: Scenes = None,
    quiet: opt.Quiet = False,
) -> None:
    """Precision, recall and AP50 of a detector per condition on unseen rendered SUMO scenes,
    or per scene and height band on a labelled dataset of real frames (--dataset).

    Each seed is a SUMO run of the two-ring map filmed by the four cameras (60 s warm-up, then
    --frames frames at 5 frames/s; the 'urban' vehicle mix). Vehicles < 50 % visible or < 8 px
    tall (--min-height-px) are ignore regions. Recall is also given per height band and class.
    With --dataset, the conditions, seeds and frames do not apply.

    Examples: signalsight evaluate detect --backend bgsub --seeds 0-1 --frames 60 --json;
    signalsight evaluate detect --dataset data/real-cameras --backend bundled
    """
    from signalsight.cli.parsing import parse_seeds, parse_settings, split_names
    from signalsight.experiments.evaluate.detection import (
        DetectEvalOptions,
        evaluate_detect_from_options,
    )

    rendered = dataset is None  # with --dataset, the conditions and seeds do not apply
    parsed = {
        "conditions": split_names(conditions, EVAL_CONDITION_CHOICES, "--conditions")
        if rendered else EVAL_CONDITIONS,
        "seeds": parse_seeds(seeds) if rendered else (0,),
        "settings": parse_settings(settings or []),
        "scenes": None if scenes is None else split_names(scenes, None, "--scenes"),
    }  # fmt: skip
    options = picked(DetectEvalOptions, {**locals(), **parsed})
    unit = "images" if dataset is not None else "frames"
    with RunProgress(f"evaluate detect {backend}", quiet=quiet, min_interval_s=10) as shown:

        def progress(done: int, total: int) -> None:
            if unit not in started:
                started.add(unit)
                shown.start(unit, total=total)
            if done:
                shown.finished(unit, f"{done} {unit} scored", done=done)

        started: set[str] = set()
        result, path = evaluate_detect_from_options(options, progress=progress)
    if path is not None:
        err.print(f"wrote {path}")
    if as_json:
        print_json(result, allow_nan=False)
        return
    console = Console()
    if dataset is not None:
        console.print(_dataset_table(result, backend))
        console.print(f"wall time {result['wall_s']:.1f} s")
        return
    title = f"{backend}: detection at IoU {iou} (seeds {seeds}, {frames} frames x 4 cameras each)"
    console.print(_detect_table(result["results"], title))
    for line in _recall_lines(result["results"]):
        console.print(line)
    console.print(f"wall time {result['wall_s']:.1f} s")


_DETECT_COLUMNS = ("condition", "precision", "recall", "ap50", "n_frames", "n_vehicles", "fp")


def _detect_table(rows: list[dict[str, Any]], title: str) -> Table:
    t = Table(title=title, title_justify="left")
    for col in _DETECT_COLUMNS:
        t.add_column(col, justify="left" if col == "condition" else "right")
    for r in rows:
        t.add_row(
            *(
                ("-" if r[c] is None else f"{r[c]:.3f}")
                if c in ("precision", "recall", "ap50")
                else str(r[c])
                for c in _DETECT_COLUMNS
            )
        )
    return t


def _dataset_table(result: dict[str, Any], backend: str) -> Table:
    rows = result["results"]
    bands = list(rows[0]["by_height_px"])
    t = Table(
        title=f"{backend} on {result['dataset']}: IoU {result['iou']}, vehicles >= "
        f"{result['min_height_px']:g} px tall (P / R / AP50 per height band)",
        title_justify="left",
    )
    for col in ("scene", "images", "vehicles", "precision", "recall", "ap50", "fp", *bands):
        t.add_column(col, justify="left" if col == "scene" else "right")

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.2f}"

    for r in rows:
        cells = [
            f"{f(b['precision'])} / {f(b['recall'])} / {f(b['ap50'])} ({b['targets']})"
            for b in r["by_height_px"].values()
        ]
        t.add_row(
            r["scene"], str(r["images"]), str(r["n_vehicles"]), f(r["precision"]),
            f(r["recall"]), f(r["ap50"]), str(r["fp"]), *cells,
        )  # fmt: skip
    return t


def _recall_lines(rows: list[dict[str, Any]]) -> list[str]:
    lines = []
    for r in rows:
        bands = ", ".join(
            f"{k} px {v['recall']:.2f} ({v['targets']})"
            for k, v in r["recall_by_height_px"].items()
            if v["targets"]
        )
        kinds = ", ".join(
            f"{k} {v['recall']:.2f} ({v['targets']})" for k, v in r["recall_by_kind"].items()
        )
        lines.append(f"{r['condition']}: recall by height {bands}; by class {kinds}")
    return lines


Groups = Annotated[str, typer.Option("--groups", help="Paper groups, comma-separated.")]
Conditions = Annotated[str, typer.Option("--conditions", help=opt.CONDITIONS_HELP)]
ApproachController = Annotated[
    str,
    typer.Option(
        "--controller",
        help=f"A controller that reads the approach view: {', '.join(opt.APPROACH_CONTROLLERS)}.",
    ),
]


def evaluate_approach_command(
    groups: Groups = "0.150,80/20",
    conditions: Conditions = "day,night,rain,fog",
    seeds: opt.Seeds = "0,1",
    duration: opt.Duration = 300.0,
    controller: ApproachController = "lookahead",
    miss_rate: opt.MissRate = 0.0,
    latency: opt.Latency = 0.0,
    geometry: Annotated[
        str,
        typer.Option(
            "--geometry",
            help="The cameras' sectors, zones and rulers from their exact model ('exact') or "
            "from a calibration of 4 clicked road points per camera ('clicked'), as a real "
            "camera has.",
        ),
    ] = "exact",
    jobs: opt.Jobs = 0,
    quiet: opt.Quiet = False,
    as_json: opt.Json = False,
) -> None:
    """How well the cameras see each approach: MAE of the queue (vehicles, metres), of the
    arrival times (s), of the stop-zone occupancy, and the mean queue seen beside the true one,
    per condition, against SUMO's truth.

    Example: signalsight evaluate approach --conditions day,night --seeds 0-2 --geometry clicked
    """
    import sys

    from signalsight.cli.parsing import parse_seeds, parse_words
    from signalsight.cli.reproduce import JobsShown
    from signalsight.experiments.evaluate.approach import approach_from_options
    from signalsight.provenance import provenance

    with RunProgress("evaluate approach", quiet=quiet) as shown:
        run = approach_from_options(
            parse_words(groups),
            parse_words(conditions),
            parse_seeds(seeds),
            duration=duration,
            controller=controller,
            miss_rate=miss_rate,
            latency=latency,
            geometry=geometry,
            jobs=jobs,
            progress=JobsShown(shown),
        )
    if as_json:
        print_json({"rows": run.rows, "provenance": provenance(sys.argv), "seeds": list(run.seeds)})
        return
    Console().print(_approach_table(run.rows))
    err.print(
        f"groups {', '.join(run.groups)}; seeds {list(run.seeds)}; {duration:g} s per run; "
        f"controller {controller}; sampled once a second"
    )


_APPROACH_COLUMNS = (
    ("condition", "condition"),
    ("queue MAE (veh)", "queue_veh_mae"),
    ("mean true queue (veh)", "mean_true_queue_veh"),
    ("mean seen queue (veh)", "mean_seen_queue_veh"),
    ("queue MAE (m)", "queue_m_mae"),
    ("arrival MAE (s)", "arrival_s_mae"),
    ("arrivals matched", "arrivals_matched"),
    ("missed", "arrivals_missed"),
    ("unmatched", "arrivals_unmatched"),
    ("occupancy MAE", "occupancy_mae"),
    ("counting acc.", "counting_accuracy"),
)


def _approach_table(rows: list[dict[str, Any]]) -> Table:
    t = Table(title="The cameras' view of the approaches against SUMO (pooled per condition)")
    for label, _ in _APPROACH_COLUMNS:
        t.add_column(label, justify="left" if label == "condition" else "right")
    for r in rows:
        t.add_row(*["—" if r.get(k) is None else str(r[k]) for _, k in _APPROACH_COLUMNS])
    return t


ALL_COUNTERS = ",".join(opt.COUNTER_CHOICES)
CountDetectors = Annotated[
    str,
    typer.Option(
        "--detector",
        help="Detectors (comma list): "
        + ", ".join(opt.BACKENDS)
        + ", truth-boxes (the renderer's boxes in place of detections) and truth-noisy (those "
        "boxes with seeded misses, jitter and merges).",
    ),
]
CountTrackers = Annotated[
    str,
    typer.Option("--tracker", help=f"Trackers (comma list): {', '.join(opt.TRACKER_NAMES)}."),
]
CountCounters = Annotated[
    str,
    typer.Option("--counters", help=f"Counters (comma list): {', '.join(opt.COUNTER_CHOICES)}."),
]


def evaluate_count_command(
    fps: Annotated[str, typer.Option("--fps", help="Frame rates, e.g. '2,5,10'.")] = "2,5,10",
    conditions: Conditions = "day",
    detector: CountDetectors = "truth-boxes,bundled",
    tracker: CountTrackers = "bytetrack",
    counters: CountCounters = ALL_COUNTERS,
    duration: opt.Duration = 120.0,
    seeds: opt.Seeds = "0",
    warmup: Annotated[float, typer.Option("--warmup", help="SUMO seconds before filming.")] = 30.0,
    out: Annotated[Path | None, typer.Option("--out", help="Also write the JSON here.")] = None,
    quiet: opt.Quiet = False,
    as_json: opt.Json = False,
) -> None:
    """Tracking (HOTA, MOTA, IDF1, id switches) and counting accuracy on rendered SUMO runs.

    Example: signalsight evaluate count --fps 5 --conditions day,night,rain --json
    """
    from signalsight.cli.parsing import parse_floats, parse_ints, parse_words
    from signalsight.experiments.evaluate.count_scoring import CountingConfig
    from signalsight.experiments.evaluate.counting import evaluate_count_from_options

    config = CountingConfig(
        fps=parse_floats(fps, "--fps"),
        conditions=parse_words(conditions),
        detectors=parse_words(detector),
        trackers=parse_words(tracker),
        counters=parse_words(counters),
        seeds=parse_ints(seeds, "--seeds"),
        duration_s=duration,
        warmup_s=warmup,
    )
    with RunProgress("evaluate count", quiet=quiet, min_interval_s=10) as shown:
        shown.start("percent", total=100)
        last = [0]

        def progress(what: str, fraction: float) -> None:
            percent = round(100 * min(max(fraction, 0.0), 1.0))
            weight, last[0] = percent - last[0], percent
            shown.finished("percent", what, done=percent, weight=float(weight))

        report = evaluate_count_from_options(config, out=out, progress=progress)
        progress("evaluated", 1.0)
    if as_json:
        print_json(report.to_dict())
        return
    console = wide_console(130)
    console.print(_count_table(report.rows))
    console.print(
        f"seeds {list(report.config.seeds)}, {report.config.duration_s:g} s each, "
        f"{report.frames} frames, wall {report.wall_s:.0f} s. Accuracy = 1 - sum|counted - "
        "true| / sum true over lanes' scoring windows."
    )


_COUNT_COLUMNS = ("fps", "condition", "detector", "tracker", "counter", "true", "counted",
                  "accuracy", "over", "under", "HOTA", "MOTA", "IDF1", "IDSW")  # fmt: skip


def _count_table(rows: Any) -> Table:
    import math

    table = Table(title="counting and tracking on rendered SUMO runs", title_justify="left")
    for col in _COUNT_COLUMNS:
        left = col in ("condition", "detector", "tracker", "counter")
        table.add_column(col, justify="left" if left else "right")
    for r in rows:
        table.add_row(
            f"{r.fps:g}", r.condition, r.detector, r.tracker, r.counter, str(r.true),
            str(r.counted), f"{100 * r.accuracy:.1f} %" if math.isfinite(r.accuracy) else "-",
            str(r.over), str(r.under), f"{r.hota:.3f}", f"{r.mota:.3f}", f"{r.idf1:.3f}",
            str(r.id_switches),
        )  # fmt: skip
    return table
