"""``signalsight evaluate approach|count|detect``: parse, call the evaluation in
:mod:`signalsight.experiments`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import Bars, err, print_json

__all__ = ["evaluate_approach_command"]


def evaluate_approach_command(
    groups: Annotated[
        str, typer.Option("--groups", help="Paper groups, comma-separated.")
    ] = "0.150,80/20",
    conditions: Annotated[
        str, typer.Option("--conditions", help=opt.CONDITIONS_HELP)
    ] = "day,night,rain,fog",
    seeds: opt.Seeds = "0,1",
    duration: opt.Duration = 300.0,
    controller: Annotated[
        str,
        typer.Option(
            "--controller",
            help="A controller that reads the approach view: "
            + ", ".join(opt.APPROACH_CONTROLLERS)
            + ".",
        ),
    ] = "lookahead",
    miss_rate: opt.MissRate = 0.0,
    latency: opt.Latency = 0.0,
    jobs: opt.Jobs = 0,
    as_json: opt.Json = False,
) -> None:
    """How well the cameras see each approach: MAE of the queue (vehicles, metres), of the
    arrival times (s), of the stop-zone occupancy, per condition, against SUMO's truth.

    Example: signalsight evaluate approach --conditions day,night --seeds 0-2
    """
    import sys

    from signalsight.experiments.approach import approach_from_options
    from signalsight.provenance import provenance

    with Bars() as bars:
        run = approach_from_options(
            groups,
            conditions,
            seeds,
            duration=duration,
            controller=controller,
            miss_rate=miss_rate,
            latency=latency,
            jobs=jobs,
            progress=lambda done, total, job: bars.update(
                description="simulating", completed=done, total=total or None
            ),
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
