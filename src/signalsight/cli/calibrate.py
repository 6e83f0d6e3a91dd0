"""``signalsight calibrate``: parse, call
:func:`~signalsight.experiments.paper.calibrate.calibrate_from_options`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import Bars, print_json
from signalsight.traffic.greenshields import GreenshieldsFit

__all__ = ["calibrate_command"]

Csv = Annotated[
    Path | None,
    typer.Option(
        "--csv",
        help="Fit this CSV (columns speed_kmh and spacing_m or density_veh_km) instead of "
        "running the SUMO ring sweep.",
    ),
]
Out = Annotated[
    Path, typer.Option("--out", help="Folder for speed_density.png and flow_density.png.")
]
Amounts = Annotated[
    str | None,
    typer.Option("--amounts", help="Comma-separated vehicle amounts on the ring (default sweep)."),
]
Duration = Annotated[
    float | None, typer.Option("--duration", help="Sampling time per amount, simulated s.")
]


def calibrate_command(
    csv_file: Csv = None,
    out: Out = Path("results/calibration"),
    json_output: opt.Json = False,
    seed: opt.Seed = 0,
    amounts: Amounts = None,
    duration: Duration = None,
) -> None:
    """Fit Greenshields' speed-density line to our ring (or a CSV) and derive the maximum flow.

    The SUMO result is stored in the calibration cache, where ``--qmax calibrated`` finds it.
    """
    from signalsight.cli.parsing import parse_amounts
    from signalsight.experiments.paper.calibrate import calibrate_from_options

    columns = (
        TextColumn("SUMO ring sweep"),
        BarColumn(),
        TextColumn("{task.percentage:>3.0f}%"),
        TimeElapsedColumn(),
    )
    with Bars(*columns, transient=True) as bars:
        run = calibrate_from_options(
            csv_file,
            out,
            seed=seed,
            amounts=None if amounts is None else parse_amounts(amounts),
            duration=duration,
            progress=lambda done, total: bars.update(completed=done, total=total),
        )
    if json_output:
        print_json(run.to_dict())
        return
    console = Console()
    console.print(_summary_table(run.fit, run.source))
    console.print(f"figures: {run.figures[0]}, {run.figures[1]}")
    if run.record is not None:
        console.print(
            f"stored for --qmax calibrated: {run.cache_file} (key {run.record.key}), "
            f"sweep {run.record.wall_s:.1f} s"
        )


def _summary_table(fit: GreenshieldsFit, source: str) -> Table:
    from signalsight.experiments.paper.qmax import paper_qmax_veh_h

    table = Table(title="Greenshields calibration", caption=source)
    table.add_column("quantity")
    table.add_column("ours", justify="right")
    table.add_column("paper", justify="right")
    table.add_row("free-flow speed v_f", f"{fit.v_f_kmh:.2f} km/h", "")
    table.add_row("jam density k_j", f"{fit.k_j_veh_km:.2f} veh/km", "")
    table.add_row("critical density k_c", f"{fit.k_c_veh_km:.2f} veh/km", "")
    table.add_row(
        "maximum flow q_max", f"{fit.q_max_veh_h:.0f} veh/h", f"{paper_qmax_veh_h():.0f} veh/h"
    )
    table.add_row("R²", f"{fit.r2:.4f}", "")
    table.add_row("residual std", f"{fit.residual_std_kmh:.2f} km/h", "")
    table.add_row("points", f"{fit.n_points}", "")
    return table
