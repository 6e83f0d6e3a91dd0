"""The ``signalsight`` command.

Every subcommand turns bad input into one line on stderr and exit status 2 (never a traceback).
With ``--json`` stdout holds only JSON; progress and logs go to stderr.
"""

from __future__ import annotations

import json
import logging
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from typer.exceptions import TyperException

from signalsight import __version__

app = typer.Typer(
    name="signalsight",
    help=(
        "Traffic-camera images to traffic-signal timings. Reproduces 'Intelligent Traffic Signal "
        "Control System by Using Image Information' in Eclipse SUMO (the paper's two-ring map, "
        "fixed-time vs smart Webster control, Tables V-VIII), runs any signalised SUMO junction "
        "under the controllers practitioners use, and compares them over many seeds."
    ),
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

err = Console(stderr=True)
log = logging.getLogger("signalsight")


def _progress() -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=False,
    )


def parse_qmax(spec: str) -> tuple[float, str]:
    """``--qmax``: ``paper`` (1679 veh/h), ``calibrated`` (our Greenshields fit) or a number."""
    from signalsight.experiments.calibrate import resolve_qmax

    choice = resolve_qmax(spec)
    return choice.qmax_veh_h, choice.source


def _parse_greens(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(
            f"--greens expects numbers, one per stage, like '25.3,25.4', got {text!r}"
        ) from None
    if len(values) < 2 or not all(math.isfinite(v) and v > 0 for v in values):
        raise ValueError(
            f"--greens expects green times > 0 s, one per stage, like '25.3,25.4', got {text!r}"
        )
    return values


QmaxOpt = Annotated[
    str,
    typer.Option(
        "--qmax",
        help="Maximum flow per lane for the flow ratios: 'paper' (1679 veh/h, the paper's map), "
        "'calibrated' (our Greenshields fit of this SUMO replica) or a number in veh/h.",
    ),
]
DurationOpt = Annotated[
    float, typer.Option("--duration", help="Simulated seconds per run (same for both controllers).")
]
SeedOpt = Annotated[int, typer.Option("--seed", help="SUMO seed and phase of the even placement.")]
FormulaOpt = Annotated[
    str,
    typer.Option(
        "--formula",
        help="Smart controller's cycle formula: 'paper' (C0 = 1.5L/|1-Y|, eq. 7) or 'webster' "
        "(C0 = (1.5L+5)/(1-Y)).",
    ),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON only.")]
BackendOpt = Annotated[
    str,
    typer.Option(
        "--backend",
        help="Vision sensor's detector: 'bundled' (our small CNN, offline), 'bgsub' (background "
        "subtraction, no weights), 'darknet' or 'onnx' (your weights: give --detector-option).",
    ),
]
DetectorOptionOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--detector-option",
        help="KEY=VALUE passed to the detector backend, e.g. cfg=yolov4-tiny.cfg "
        "weights=yolov4-tiny.weights (darknet) or model=yolov8n.onnx (onnx). Repeatable.",
    ),
]
MissRateOpt = Annotated[
    float,
    typer.Option(
        "--miss-rate",
        help="Vision: lose each detection with this probability (seeded; ablations).",
    ),
]
LatencyOpt = Annotated[
    float,
    typer.Option("--latency", help="Vision: extra seconds between a frame and its processing."),
]
ConditionOpt = Annotated[
    str, typer.Option("--condition", help="Camera light/weather: day, dusk, night, rain, fog.")
]
VideoOpt = Annotated[
    Path | None,
    typer.Option(
        "--video",
        help="Write the annotated camera videos of the vision runs and a signal timeline figure "
        "per smart run into this folder.",
    ),
]


def _vision_config(
    backend: str, options: list[str] | None, condition: str, tracker: str = "bytetrack"
) -> Any:
    from signalsight.vision.render import CONDITION_NAMES
    from signalsight.vision.sensor import VisionConfig

    if condition not in CONDITION_NAMES:
        raise ValueError(
            f"--condition must be one of {', '.join(CONDITION_NAMES)}, got {condition!r}"
        )
    pairs = _parse_pairs(options, "--detector-option")
    return VisionConfig(
        backend=backend, backend_options=pairs, condition=condition, tracker=tracker
    )


@app.command()
def reproduce(
    out: Annotated[
        Path | None, typer.Option("--out", help="Write results.json, results.csv and figures here.")
    ] = None,
    qmax: QmaxOpt = "paper",
    duration: DurationOpt = 900.0,
    seed: SeedOpt = 0,
    formula: FormulaOpt = "paper",
    experiment: Annotated[
        list[int] | None, typer.Option("--experiment", help="Only experiment 1 or 2 (repeatable).")
    ] = None,
    jobs: Annotated[int, typer.Option("--jobs", help="Worker processes (0 = one per core).")] = 0,
    sensor: Annotated[
        str,
        typer.Option(
            "--sensor",
            help="What the smart controller reads: 'both' (a truth-sensor run and a vision run "
            "per group), 'vision' (cameras only) or 'truth' (SUMO counts only: seconds, not "
            "minutes).",
        ),
    ] = "both",
    backend: BackendOpt = "bundled",
    detector_option: DetectorOptionOpt = None,
    condition: ConditionOpt = "day",
    video: VideoOpt = None,
    controllers: Annotated[
        str,
        typer.Option(
            "--controllers",
            help="Also run these controllers (comma-separated, truth sensor) on every group and "
            "print their SUMO time loss per pass beside fixed and smart, e.g. "
            "actuated,delay-based,max-pressure,webster-fixed.",
        ),
    ] = "",
    drivers: Annotated[
        str,
        typer.Option("--drivers", help="'paper' (identical drivers) or 'sumo' (random ones)."),
    ] = "paper",
    ours: Annotated[
        str,
        typer.Option(
            "--ours",
            help="Our controller, run with the same sensor(s) as smart and shown as the tables' "
            "'ours' column; 'none' to leave it out.",
        ),
    ] = "lookahead",
    as_json: JsonOpt = False,
) -> None:
    """Run the paper's experiments 1 and 2 (7 groups x fixed / smart) and print Tables V-VIII.

    By default the smart controller runs twice per group: with the SUMO truth sensor and with
    the paper's vision sensor (four rendered cameras -> detector -> tracker -> two-sector
    counter), and so does our look-ahead controller (--ours), so the tables show paper | fixed |
    smart | ours and the vision runs' counting accuracy. The vision runs take minutes;
    --sensor truth takes seconds.

    Example: signalsight reproduce --out results/
    """
    from signalsight.experiments.report import rich_tables
    from signalsight.experiments.reproduce import reproduce as run_reproduction
    from signalsight.experiments.reproduce import write_outputs
    from signalsight.sim.runner import RunConfig

    experiments = tuple(experiment or (1, 2))
    for e in experiments:
        if e not in (1, 2):
            raise ValueError(f"--experiment must be 1 or 2, got {e}")
    if jobs < 0:
        raise ValueError(f"--jobs must be >= 0, got {jobs}")
    if sensor not in ("both", "truth", "vision"):
        raise ValueError(f"--sensor must be 'both', 'truth' or 'vision', got {sensor!r}")
    qmax_veh_h, source = parse_qmax(qmax)
    from signalsight.sim.controllers import get_controller

    extra = tuple(c.strip() for c in controllers.split(",") if c.strip())
    for name in extra:
        get_controller(name)
    ours_name = None if ours == "none" else get_controller(ours).name
    base = RunConfig(
        duration_s=duration,
        seed=seed,
        qmax_veh_h=qmax_veh_h,
        qmax_source=source,
        formula=formula,
        vision=_vision_config(backend, detector_option, condition),
        video_dir=None if video is None else str(video),
        drivers=drivers,
    )
    sensors = ("truth", "vision") if sensor == "both" else (sensor,)
    with _progress() as progress:
        task = progress.add_task("simulating", total=None)

        def on_done(done: int, total: int, job: Any) -> None:
            progress.update(
                task,
                completed=done,
                total=total,
                description=f"simulated {job.scenario.label} {_run_label(job.config)}",
            )

        rep = run_reproduction(
            base=base,
            experiments=experiments,
            workers=jobs,
            progress=on_done,
            sensors=sensors,
            controllers=extra,
            ours=ours_name,
        )
        progress.update(task, description="simulated")
    if out is not None:
        for path in write_outputs(rep, out):
            err.print(f"wrote {path}")
    if video is not None:
        from signalsight.experiments.reproduce import write_timelines

        for path in write_timelines(rep, video):
            err.print(f"wrote {path}")
    if as_json:
        sys.stdout.write(json.dumps(rep.to_dict(), indent=2) + "\n")
        return
    console = Console()
    console.width = max(console.width, 118)  # Tables VII/VIII have ten columns
    for table in rich_tables(rep.rows):
        console.print(table)
    if extra:
        from signalsight.experiments.report import controller_rich_table

        title = "SUMO time loss per junction pass (s), every controller (smart: its sensor)"
        console.print(controller_rich_table(rep.rows, title))
    console.print(
        f"q_max {rep.qmax_veh_h:.0f} veh/h ({rep.qmax_source}); smart cycle formula "
        f"'{rep.formula}'; {rep.duration_s:.0f} s per run; seed {rep.seed}. "
        "'ours' = eq. 12 from our average speed; 'SUMO' = SUMO's timeLoss per junction pass."
    )
    console.print(f"wall time {rep.wall_s:.1f} s")
    _print_vision_costs(console, rep.rows)


def _run_label(config: Any) -> str:
    return "fixed" if config.controller == "fixed" else f"{config.controller} ({config.sensor})"


def _print_vision_costs(console: Console, rows: list[dict[str, Any]]) -> None:
    """Where the vision runs' time went, summed over runs (each run is one process)."""
    runs = {id(r["vision"]): r["vision"] for r in rows if r.get("vision")}
    if not runs:
        return
    total: dict[str, float] = {}
    for v in runs.values():
        for key, value in v["timings_s"].items():
            total[key] = total.get(key, 0.0) + float(value)
    busy = sum(v for k, v in total.items() if k.endswith("_s"))
    parts = ", ".join(
        f"{k.removesuffix('_s').replace('_', '+')} {v:.0f} s ({100 * v / busy:.0f}%)"
        for k, v in total.items()
        if k.endswith("_s") and busy > 0
    )
    console.print(
        f"vision runs: {int(total.get('frames', 0))} camera frames; CPU time {busy:.0f} s: {parts}"
    )


def _parse_pairs(items: list[str] | None, flag: str) -> tuple[tuple[str, Any], ...]:
    """``KEY=VALUE`` options; values as JSON (numbers, booleans, lists), else text (paths)."""
    pairs = []
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise ValueError(f"{flag} expects KEY=VALUE, got {item!r}")
        try:
            parsed: Any = json.loads(value)
        except json.JSONDecodeError:
            parsed = value.strip()
        pairs.append((key.strip(), parsed))
    return tuple(pairs)


evaluate_app = typer.Typer(
    help="Measure a pipeline stage against rendered ground truth (seeds not used in training).",
    no_args_is_help=True,
)
bench_app = typer.Typer(
    help="Speed benchmarks: medians and frames/s on one core.", no_args_is_help=True
)
log_app = typer.Typer(
    help="Read a run's event log (plans, counts, faults, guard refusals).", no_args_is_help=True
)
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(bench_app, name="bench")
app.add_typer(log_app, name="log")


def _register_commands() -> None:
    from signalsight.experiments import (
        approach_command,
        counting,
        detect_command,
        detection,
        junctions,
        safety,
        simulate_command,
    )
    from signalsight.experiments.calibrate import calibrate_command
    from signalsight.experiments.render import render_command

    simulate_command.register(app=app)
    app.command("calibrate")(calibrate_command)
    app.command("render")(render_command)
    detection.register(evaluate_app=evaluate_app, bench_app=bench_app)
    detect_command.register(app=app)
    counting.register(app=app, evaluate_app=evaluate_app)
    approach_command.register(evaluate_app=evaluate_app)
    safety.register(log_app=log_app)
    junctions.register(app=app)
    from signalsight.experiments.compare import command as compare_cli

    compare_cli.register(app=app)
    from signalsight.serve import command as serve_command

    serve_command.register(app=app)


_register_commands()


@app.command()
def version() -> None:
    """Print the signalsight version."""
    typer.echo(__version__)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turn expected errors into one line and exit status 2."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        rc = app(args=argv, standalone_mode=False)
    except typer.Abort:
        err.print("aborted")
        return 130
    except TyperException as exc:  # usage errors: typer prints them with the usage line
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        return int(getattr(exc, "exit_code", 2) or 2)
    except (ValueError, RuntimeError, OSError) as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"signalsight: error: {message}", file=sys.stderr)
        return 2
    return int(rc) if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
