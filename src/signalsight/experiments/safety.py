"""CLI commands of the safety area: ``signalsight log show RUN``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

__all__ = ["register", "summarize_event"]

_SUMMARY_SKIP = {"seq", "t_s", "kind", "wall_utc"}


def _rounded(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 2)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return value


def summarize_event(event: dict[str, Any], width: int = 100) -> str:
    """One line for an event: its fields as ``key=value``, the plan (greens, cycle) first.

    >>> summarize_event({"seq": 1, "t_s": 2.0, "kind": "plan", "road": 0, "flows_veh_h": [1/3]})
    'road=0 flows_veh_h=[0.33]'
    """
    parts = []
    ordered = sorted(event.items(), key=lambda kv: kv[0] != "plan")
    for key, value in ordered:
        if key in _SUMMARY_SKIP:
            continue
        if key == "plan" and isinstance(value, dict):
            greens = ", ".join(f"{g:.1f}" for g in value.get("greens_s", []))
            parts.append(f"plan=[{greens}] cycle={value.get('cycle_s', 0):.1f}")
            continue
        if key in ("config", "scenario") and isinstance(value, dict):
            value = {k: v for k, v in value.items() if not isinstance(v, (dict, list))}
        if isinstance(value, float):
            text = f"{value:.3f}"
        elif isinstance(value, (dict, list)):
            text = json.dumps(_rounded(value), separators=(",", ":"))
        else:
            text = str(value)
        parts.append(f"{key}={text}")
    line = " ".join(parts)
    return line if len(line) <= width else line[: width - 1] + "…"


def _parse_kinds(text: str | None) -> list[str] | None:
    if text is None:
        return None
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    if not kinds:
        raise ValueError(f"--kind expects names like 'plan,fault,refusal', got {text!r}")
    return kinds


def register(*, log_app: typer.Typer) -> None:
    """Add this area's commands to the given typer apps."""

    @log_app.command("show")
    def show(
        run: Annotated[Path, typer.Argument(help="An event log (.jsonl) or a run directory.")],
        kind: Annotated[
            str | None,
            typer.Option(
                "--kind",
                help="Only these kinds, comma-separated: run, plan, count, fault, sensor, "
                "refusal, mode.",
            ),
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON only.")] = False,
    ) -> None:
        """Print a run's event log (readable after a crash: a truncated last line is skipped).

        Example: signalsight log show runs/80-20/ --kind refusal,fault
        """
        from rich.console import Console
        from rich.table import Table

        from signalsight.control.eventlog import read_events

        read = read_events(run, kinds=_parse_kinds(kind))
        err = Console(stderr=True)
        for number, what in read.skipped:
            err.print(f"warning: {read.path}: skipped {what} {number}")
        if as_json:
            out = {
                "path": str(read.path),
                "skipped_lines": [n for n, _ in read.skipped],
                "kinds": read.kinds(),
                "events": read.events,
            }
            sys.stdout.write(json.dumps(out, indent=2) + "\n")
            return
        table = Table(title=f"{read.path} ({len(read.events)} events)", title_justify="left")
        table.add_column("seq", justify="right")
        table.add_column("t_s", justify="right")
        table.add_column("kind")
        table.add_column("event")
        for e in read.events:
            t = e.get("t_s")
            table.add_row(
                str(e.get("seq", "")),
                f"{t:.1f}" if isinstance(t, (int, float)) else "-",
                str(e["kind"]),
                summarize_event(e),
            )
        console = Console()
        console.width = max(console.width, 140)
        console.print(table)
