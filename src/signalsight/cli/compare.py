"""``signalsight compare``: parse, call
:func:`~signalsight.experiments.compare.options.compare_from_options`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from signalsight.cli import options as opt
from signalsight.cli.common import RunProgress, err, picked, print_json, wide_console
from signalsight.experiments.compare.tuning import TUNED

__all__ = ["compare_command"]

CONTROLLERS = "fixed,best-fixed,actuated,delay-based,max-pressure,smart,sotl,lookahead"

Scenarios = Annotated[
    str,
    typer.Option(
        "--scenarios",
        help="Comma-separated: 'paper' (the eight groups), 'four-arm' (the test junction, "
        "1800 s, 300 s warm-up), 'four-arm-balanced' / 'four-arm-peak' (its roads alike; "
        "a peak that rises and falls), paper group names, or FILE.toml ([[scenario]] tables).",
    ),
]
Controllers = Annotated[
    str,
    typer.Option(
        "--controllers",
        help=f"Comma-separated, of: {opt.CONTROLLER_NAMES}, best-fixed. The default under "
        "--sensor vision leaves out delay-based (it reads SUMO's own detectors).",
    ),
]
TuneSeeds = Annotated[
    int,
    typer.Option(
        "--tune-seeds",
        help=f"Tuning seeds 1000 .. 1000+M-1 for {', '.join(TUNED)} (each searches a "
        "24-setting grid); 0: no tuning, each controller runs with its defaults (under "
        "--rules resco, RESCO's settings).",
    ),
]
Reference = Annotated[
    str, typer.Option("--reference", help="The controller differences are taken to.")
]
Metric = Annotated[
    str | None,
    typer.Option(
        "--metric",
        help="What to compare: " + opt.METRIC_HELP + " (default: sumo_time_loss_per_pass_s on "
        "the rings, mean_time_loss_s elsewhere).",
    ),
]
Workers = Annotated[
    int,
    typer.Option(
        "--workers", help="Local Dask worker processes (0: one per core; 1: this process)."
    ),
]
Address = Annotated[
    str | None,
    typer.Option("--address", help="A running Dask scheduler, e.g. tcp://10.0.0.5:8786."),
]
Out = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Write comparison.json/.csv/.png here and keep every run under runs/ (a rerun "
        "with the same --out skips stored runs).",
    ),
]
VisionOption = Annotated[
    list[str] | None,
    typer.Option(
        "--vision-option",
        help="KEY=VALUE of the cameras under --sensor vision, e.g. miss_rate=0.1, "
        "latency_s=0.5, condition=night. Repeatable.",
    ),
]
ControllerOption = Annotated[
    list[str] | None,
    typer.Option(
        "--controller-option",
        help="NAME:KEY=VALUE set on top of NAME's tuned setting in the evaluation runs, e.g. "
        "lookahead:inputs=counts (an ablation). Repeatable.",
    ),
]
HiresDir = Annotated[
    Path | None,
    typer.Option(
        "--hires-log",
        help="Keep each evaluation run's hi-res event log (Indiana enumerations) in this folder, "
        "<scenario>_<controller>_seed<k>.csv with its map; read one with 'signalsight atspm'.",
    ),
]
Atspm = Annotated[
    bool,
    typer.Option(
        "--atspm/--no-atspm",
        help="Add arrivals on green and split failures (the atspm package, from each run's "
        "hi-res log) and SUMO's truth of them to the rows. Default: on when atspm is installed "
        "(pip install 'signalsight\\[atspm]').",
        show_default=False,
    ),
]


def compare_command(
    scenarios: Scenarios = "paper",
    controllers: Controllers = CONTROLLERS,
    seeds: Annotated[int, typer.Option("--seeds", help="Evaluation seeds 0 .. K-1.")] = 10,
    tune_seeds: TuneSeeds = 2,
    sensor: opt.Sensor = "truth",
    reference: Reference = "fixed",
    metric: Metric = None,
    duration: opt.Duration = 900.0,
    workers: Workers = 0,
    address: Address = None,
    out: Out = None,
    vision_option: VisionOption = None,
    controller_option: ControllerOption = None,
    hires_log: HiresDir = None,
    atspm: Atspm = None,  # type: ignore[assignment]
    rules: opt.Rules = "paper",
    quiet: opt.Quiet = False,
    as_json: opt.Json = False,
) -> None:
    """Every controller on every scenario over many seeds: tuned baselines, bootstrap CIs,
    paired differences to a reference with Holm's correction, on Dask.

    Examples: signalsight compare --scenarios paper,four-arm --seeds 10 --out cmp/;
    signalsight compare --scenarios resco.toml --controllers fixed,max-pressure,lookahead
    --rules resco --metric resco-delay --tune-seeds 0 --seeds 10 --out resco/
    """
    from signalsight.cli.parsing import parse_named_pairs, parse_pairs, parse_words
    from signalsight.experiments.compare.options import CompareOptions, compare_from_options
    from signalsight.experiments.compare.report import atspm_rich_table, rich_table
    from signalsight.provenance import provenance

    parsed = {
        "controllers": parse_words(controllers),
        "vision_option": parse_pairs(vision_option, "--vision-option"),
        "controller_option": parse_named_pairs(
            controller_option, "--controller-option", " with NAME one of --controllers"
        ),
    }
    options = picked(CompareOptions, {**locals(), **parsed})
    with RunProgress("compare", quiet=quiet) as shown:

        def progress(label: str, done: int, total: int, task: Any) -> None:
            if label not in seen:
                shown.start(label, total=total)
            # runs read back from --out's store come in one report: no part of the pace
            ran = done == seen.get(label, 0) + 1
            seen[label] = done
            what = task.describe() if ran else f"{done} kept from an earlier run"
            shown.finished(label, what, done=done, weight=1.0 if ran else 0.0)

        seen: dict[str, int] = {}
        result, written = compare_from_options(options, progress=progress)
    for f in result.failures:
        err.print(f"failed: {f.scenario} / {f.controller} / seed {f.seed} ({f.phase}): {f.error}")
    for path in written:
        err.print(f"wrote {path}")
    if as_json:
        print_json({**result.to_dict(), "provenance": provenance()})
        return
    console = wide_console(140)
    console.print(rich_table(result))
    atspm_table = atspm_rich_table(result)
    if atspm_table is not None:
        console.print(atspm_table)
    for key, info in result.tuning.items():
        console.print(
            f"tuned {key}: {info['setting']} (score {info['score']:.2f}, "
            f"{info['tried']} of {info['grid_size']} settings)"
        )
    if result.rules != "paper":
        console.print(f"rules: {result.rules}")
    console.print(f"wall time {result.wall_s:.1f} s")
