"""``signalsight log show``: parse, call :func:`~signalsight.experiments.commands.safety.read_log`,
print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import err, print_json, wide_console

__all__ = ["show"]

Run = Annotated[Path, typer.Argument(help="An event log (.jsonl) or a run directory.")]
Kind = Annotated[
    str | None,
    typer.Option(
        "--kind",
        help="Only these kinds, comma-separated: run, plan, count, fault, sensor, refusal, mode.",
    ),
]


def show(run: Run, kind: Kind = None, as_json: opt.Json = False) -> None:
    """Print a run's event log (readable after a crash: a truncated last line is skipped).

    Example: signalsight log show runs/80-20/ --kind refusal,fault
    """
    from signalsight.experiments.commands.safety import read_log, summarize_event

    read = read_log(run, kind)
    for number, what in read.skipped:
        err.print(f"warning: {read.path}: skipped {what} {number}")
    if as_json:
        skipped = [n for n, _ in read.skipped]
        print_json(
            {
                "path": str(read.path),
                "skipped_lines": skipped,
                "kinds": read.kinds(),
                "events": read.events,
            }
        )
        return
    table = Table(title=f"{read.path} ({len(read.events)} events)", title_justify="left")
    table.add_column("seq", justify="right")
    table.add_column("t_s", justify="right")
    table.add_column("kind")
    table.add_column("event")
    for e in read.events:
        t = e.get("t_s")
        time = f"{t:.1f}" if isinstance(t, (int, float)) else "-"
        table.add_row(str(e.get("seq", "")), time, str(e["kind"]), summarize_event(e))
    wide_console(140).print(table)
