"""``signalsight atspm``: parse, call
:func:`~signalsight.experiments.evaluate.atspm_measures.compute`,
write, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import err, print_json, wide_console

__all__ = ["atspm_command"]

Log = Annotated[
    Path,
    typer.Argument(
        help="A hi-res event log (.csv or .parquet; TimeStamp, DeviceId, EventId, Parameter): "
        "one that signalsight simulate / compare / serve wrote, or a controller's."
    ),
]
Detectors = Annotated[
    Path | None,
    typer.Option(
        "--detectors",
        help="The detector configuration: atspm's CSV / Parquet (DeviceId, Phase, Parameter, "
        "Function: Advance, Presence, Yellow_Red) or signalsight's map JSON. Default: the "
        "LOG.nema.json signalsight writes beside each log.",
    ),
]
Out = Annotated[
    Path | None,
    typer.Option(
        "--out",
        help="Write atspm's tables (CSV), atspm.json, the Purdue Coordination Diagram (pcd.png) "
        "and the split monitor (split_monitor.png) here.",
    ),
]
Bin = Annotated[int, typer.Option("--bin", help="Aggregation bin, minutes (atspm's bin_size).")]
Travel = Annotated[
    float | None,
    typer.Option(
        "--travel",
        help="Advance detector to stop line travel time, s (arrivals are shifted this much "
        "later). Default: from the log's map (distance / speed limit), else 0.",
    ),
]
Label = Annotated[str, typer.Option("--label", help="A title for the figures.")]
Phases = Annotated[
    str | None,
    typer.Option(
        "--phases", help="Draw only these phases in the figures, e.g. 2,6 (default: all)."
    ),
]


def atspm_command(
    log: Log,
    detectors: Detectors = None,
    out: Out = None,
    bin_min: Bin = 15,
    travel: Travel = None,
    label: Label = "",
    phases: Phases = None,
    as_json: opt.Json = False,
) -> None:
    """ATSPM measures of a hi-res event log, computed by the atspm package (pip install
    'signalsight\\[atspm]'): arrivals on green, platoon ratio, split failures, terminations
    (gap-out / max-out / force-off), splits, yellow and red actuations; with --out, the Purdue
    Coordination Diagram and a split monitor.

    Examples: signalsight simulate --group 80/20 --controller actuated --sensor truth
    --hires-log run.csv; signalsight atspm run.csv --out atspm/ --json
    """
    from signalsight.cli.parsing import parse_ints
    from signalsight.experiments.evaluate.atspm_figures import write_outputs
    from signalsight.experiments.evaluate.atspm_measures import AtspmOptions, compute
    from signalsight.provenance import provenance

    drawn = None if phases is None else parse_ints(phases, "--phases")
    result = compute(log, AtspmOptions(bin_min=bin_min, travel_s=travel), detectors=detectors)
    if out is not None:
        for path in write_outputs(result, out, label=label or log.stem, phases=drawn):
            err.print(f"wrote {path}")
    if as_json:
        print_json({**result.to_dict(), "provenance": provenance()})
        return
    _print_table(result.to_dict())


def _pct(v: Any) -> str:
    return "-" if v is None else f"{100 * v:.1f}"


def _print_table(doc: dict[str, Any]) -> None:
    o = doc["options"]
    table = Table(
        title=f"{doc['log']}: {doc['events']} events, {doc['period'][0]} … {doc['period'][1]}; "
        f"arrivals shifted {o['travel_s']:g} s",
        title_justify="left",
    )
    for col in (
        "phase",
        "AoG %",
        "platoon ratio",
        "split failures",
        "gap / max / force",
        "green s (mean)",
        "yellow / red actuations",
    ):
        table.add_column(col, justify="right")
    for phase, r in doc["phases"].items():
        term = r.get("terminations", {})
        sf = "-" if "cycles" not in r else f"{r['split_failures']} / {r['cycles']}"
        green = r.get("green_s", {}).get("mean")
        table.add_row(
            phase,
            _pct(r.get("aog")),
            "-" if r.get("platoon_ratio") is None else f"{r['platoon_ratio']:.2f}",
            sf,
            f"{term.get('GapOut', 0)} / {term.get('MaxOut', 0)} / {term.get('ForceOff', 0)}",
            "-" if green is None else f"{green:.1f}",
            f"{r.get('yellow_actuations', 0)} / {r.get('red_actuations', 0)}",
        )
    console = wide_console(140)
    console.print(table)
    check = doc.get("cross_check")
    if check and check.get("aog") is not None:
        sf = check.get("split_failure_diff_pp")
        console.print(
            f"against SUMO's truth of this run: arrivals on green {_pct(check['aog'])} % "
            f"(truth {_pct(check['aog_truth'])} %, {check['aog_diff_pp']:+.2f} points); split "
            f"failures {_pct(check['split_failure_rate'])} % of cycles (truth "
            f"{_pct(check['split_failure_rate_truth'])} %"
            + ("" if sf is None else f", {sf:+.2f} points")
            + ")",
            highlight=False,
        )
