"""``signalsight reproduce``: parse, call
:func:`~signalsight.experiments.paper.reproduce_run.reproduce_from_options`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated

import typer

from signalsight.cli import options as opt
from signalsight.cli.common import RunProgress, err, picked, print_json, wide_console
from signalsight.experiments.paper.reproduce import Job, job_weight
from signalsight.experiments.paper.reproduce_run import ReproduceRun
from signalsight.sim.runner import RunResult

__all__ = ["JobsShown", "job_label", "reproduce"]


def job_label(job: Job) -> str:
    """``80/20 smart (vision)``, ``0.100 fixed``: a run as the progress names it."""
    c = job.config
    what = "fixed" if c.controller == "fixed" else f"{c.controller} ({c.sensor})"
    return f"{job.scenario.label} {what}"


class JobsShown:
    """The reproduction's runs on a :class:`RunProgress` (weighted ETA, kept runs named)."""

    def __init__(self, shown: RunProgress, phase: str = "runs") -> None:
        self.shown = shown
        self.phase = phase

    def start(self, total: int, total_weight: float) -> None:
        self.shown.start(self.phase, total=total, total_weight=total_weight)

    def finished(self, job: Job, result: RunResult, done: int, *, cached: bool) -> None:
        label = job_label(job) + (" (kept from an earlier run)" if cached else "")
        self.shown.finished(
            self.phase,
            label,
            wall_s=None if cached else result.wall_s,
            weight=0.0 if cached else job_weight(job),
            done=done,
        )


Experiment = Annotated[
    list[int] | None, typer.Option("--experiment", help="Only experiment 1 or 2 (repeatable).")
]
Controllers = Annotated[
    str,
    typer.Option(
        "--controllers",
        help="Also run these controllers (comma-separated, truth sensor) on every group and "
        f"print their SUMO time loss per pass beside fixed and smart; of: {opt.CONTROLLER_NAMES}.",
    ),
]
Ours = Annotated[
    str,
    typer.Option(
        "--ours",
        help="Our controller, run with the same sensor(s) as smart and shown as the tables' "
        f"'ours' column (one of: {opt.CONTROLLER_NAMES}); 'none' to leave it out.",
    ),
]
Out = Annotated[
    Path | None, typer.Option("--out", help="Write results.json, results.csv and figures here.")
]


def reproduce(
    out: Out = None,
    qmax: opt.Qmax = "paper",
    duration: opt.Duration = 900.0,
    seed: opt.Seed = 0,
    formula: opt.Formula = "paper",
    experiment: Experiment = None,
    jobs: opt.Jobs = 0,
    sensor: opt.SensorOrBoth = "both",
    backend: opt.Backend = "bundled",
    detector_option: opt.DetectorOption = None,
    condition: opt.Condition = "day",
    video: opt.Video = None,
    controllers: Controllers = "",
    drivers: opt.Drivers = "paper",
    ours: Ours = "lookahead",
    quiet: opt.Quiet = False,
    as_json: opt.Json = False,
) -> None:
    """Run the paper's experiments 1 and 2 (7 groups x fixed / smart) and print Tables V-VIII.

    By default the smart controller runs twice per group: with the SUMO truth sensor and with
    the paper's vision sensor (four rendered cameras -> detector -> tracker -> two-sector
    counter), and so does our look-ahead controller (--ours), so the tables show paper | fixed |
    smart | ours and the vision runs' counting accuracy. The vision runs take minutes;
    --sensor truth takes seconds.

    With --out DIR each finished run is kept in DIR/runs/: stopped with Ctrl-C or SIGTERM, the
    command exits non-zero, and the same command run again resumes where it stopped.

    Example: signalsight reproduce --out results/
    """
    from signalsight.cli.parsing import parse_pairs, parse_words
    from signalsight.experiments.paper.reproduce_run import ReproduceOptions, reproduce_from_options

    parsed = {
        "detector_option": parse_pairs(detector_option, "--detector-option"),
        "controllers": parse_words(controllers),
    }
    options = picked(ReproduceOptions, {**locals(), **parsed})
    with RunProgress("reproduce", quiet=quiet) as shown:
        run = reproduce_from_options(options, progress=JobsShown(shown))
    for path in run.written:
        err.print(f"wrote {path}")
    if as_json:
        print_json(run.rep.to_dict())
        return
    _print_tables(run)


def _print_tables(run: ReproduceRun) -> None:
    from signalsight.experiments.paper.report import controller_rich_table, rich_tables
    from signalsight.experiments.paper.reproduce_run import vision_cost_line

    rep = run.rep
    console = wide_console(118)  # Tables VII/VIII have ten columns
    for table in rich_tables(rep.rows):
        console.print(table)
    if run.extra:
        title = "SUMO time loss per junction pass (s), every controller (smart: its sensor)"
        console.print(controller_rich_table(rep.rows, title))
    console.print(
        f"q_max {rep.qmax_veh_h:.0f} veh/h ({rep.qmax_source}); smart cycle formula "
        f"'{rep.formula}'; {rep.duration_s:.0f} s per run; seed {rep.seed}. "
        "'ours' = eq. 12 from our average speed; 'SUMO' = SUMO's timeLoss per junction pass."
    )
    console.print(f"wall time {rep.wall_s:.1f} s")
    if (line := vision_cost_line(rep.rows)) is not None:
        console.print(line)
