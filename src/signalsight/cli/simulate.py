"""``signalsight simulate``: parse, call
:func:`~signalsight.experiments.commands.simulate.simulate_from_options`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from signalsight.cli import options as opt
from signalsight.cli.common import err, picked, print_json, spinner

__all__ = ["simulate"]

Left = Annotated[int | None, typer.Option("--left", help="Vehicles on the left ring.")]
Right = Annotated[int | None, typer.Option("--right", help="Vehicles on the right ring.")]
Group = Annotated[
    str | None,
    typer.Option(
        "--group", help="One of the paper's groups instead: 0.100 ... 0.175, 50/50 ... 80/20."
    ),
]
Sumocfg = Annotated[
    Path | None,
    typer.Option("--sumocfg", help="Your junction: a SUMO configuration (net, routes, period)."),
]
Net = Annotated[
    Path | None, typer.Option("--net", help="Your junction: a SUMO .net.xml (with --routes).")
]
Routes = Annotated[
    list[Path] | None, typer.Option("--routes", help="Route file(s) for --net. Repeatable.")
]
Additional = Annotated[
    list[Path] | None,
    typer.Option(
        "--additional",
        help="SUMO additional file(s) (vTypes, detectors, outputs such as edgeData): with --net, "
        "or beside a --sumocfg's own. Repeatable.",
    ),
]
Tls = Annotated[
    str | None,
    typer.Option("--tls", help="Traffic light id (optional when the net has exactly one)."),
]
Begin = Annotated[
    float | None,
    typer.Option("--begin", help="Simulation begin, s (default: the sumocfg's, else 0)."),
]
End = Annotated[
    float | None,
    typer.Option("--end", help="Simulation end, s (default: the sumocfg's, else 3600)."),
]
Warmup = Annotated[
    float,
    typer.Option("--warmup", help="Vehicles departing in the first S seconds are not measured."),
]
Greens = Annotated[
    str | None,
    typer.Option(
        "--greens",
        help="Fixed / initial greens 'A,B[,C...]' in s, one per stage (default: the paper's "
        "table for a paper group, Webster from design flows for other ring amounts, the "
        "traffic light's program for a net).",
    ),
]
Duration = Annotated[
    float | None,
    typer.Option(
        "--duration",
        help="Simulated seconds (rings: default 900; a net: end = begin + S when --end is not "
        "given).",
    ),
]
MinAmber = Annotated[
    float, typer.Option("--min-amber", help="A net's shortest amber, s (rule; rings: 4).")
]
MinAllRed = Annotated[
    float, typer.Option("--min-all-red", help="A net's shortest all-red, s (rule; rings: 2).")
]
EventLog = Annotated[
    Path | None,
    typer.Option(
        "--log",
        help="Append the run's events (plans, counts, faults, guard refusals) to this "
        "JSON-lines file; read it with 'signalsight log show FILE'.",
    ),
]

CheckTlsStates = Annotated[
    bool,
    typer.Option(
        "--check-tls-states",
        help="Have SUMO record the signal states it displayed and check them after the run, "
        "independently of the guard and against the guard's log; one summary line on stderr, "
        "exit status 1 on a problem.",
    ),
]
TlsStates = Annotated[
    Path | None,
    typer.Option(
        "--tls-states",
        help="Keep SUMO's record of the displayed signal states (SaveTLSStates) in this file "
        "(implies --check-tls-states).",
    ),
]
Metric = Annotated[
    str | None,
    typer.Option(
        "--metric",
        help="The headline measure, printed first and as 'metric' in --json: "
        + opt.METRIC_HELP
        + " (default: sumo_time_loss_per_pass_s on the rings, mean_time_loss_s on a net).",
    ),
]
HiresLog = Annotated[
    Path | None,
    typer.Option(
        "--hires-log",
        help="Write the run's hi-res event log here (.csv or .parquet): the Indiana / Purdue "
        "enumerations (phase events 1, 4-11, calls 43/44, detectors 81/82) that ATSPM tools "
        "read; 'signalsight atspm FILE' computes the measures.",
    ),
]


def simulate(
    left: Left = None,
    right: Right = None,
    group: Group = None,
    sumocfg: Sumocfg = None,
    net: Net = None,
    routes: Routes = None,
    additional: Additional = None,
    tls: Tls = None,
    begin: Begin = None,
    end: End = None,
    warmup: Warmup = 0.0,
    controller: opt.Controller = "smart",
    controller_option: opt.ControllerOption = None,
    greens: Greens = None,
    qmax: opt.QmaxOrDefault = None,
    duration: Duration = None,
    seed: opt.Seed = 0,
    formula: opt.Formula = "paper",
    drivers: opt.Drivers = "paper",
    min_amber: MinAmber = 3.0,
    min_all_red: MinAllRed = 0.0,
    event_log: EventLog = None,
    sensor: opt.Sensor = "vision",
    backend: opt.Backend = "bundled",
    detector_option: opt.DetectorOption = None,
    condition: opt.Condition = "day",
    miss_rate: opt.MissRate = 0.0,
    latency: opt.Latency = 0.0,
    video: opt.Video = None,
    check_tls_states: CheckTlsStates = False,
    tls_states: TlsStates = None,
    hires_log: HiresLog = None,
    rules: opt.Rules = "paper",
    metric: Metric = None,
    as_json: opt.Json = False,
) -> None:
    """Simulate one scenario under one controller: the paper's rings or your SUMO junction.

    Examples: signalsight simulate --group 80/20 --controller actuated --sensor truth --json;
    signalsight simulate --sumocfg my.sumocfg --controller max-pressure --warmup 300;
    signalsight simulate --sumocfg my.sumocfg --additional detectors.add.xml --check-tls-states;
    signalsight simulate --group 80/20 --controller smart --sensor truth --hires-log run.csv;
    signalsight simulate --sumocfg cologne1.sumocfg --controller max-pressure --sensor truth
    --rules resco --metric resco-delay

    Safety: every signal change passes the guard. Every link that loses its right of way \
(including protected to permitted, G to g) shows yellow (>= 4 s), then red; a green starts \
only after the red clearance (>= 2 s); every stage's green starts within the max cycle \
(120 s) of its previous one, whatever the controller asks; under SUMO's own logics each phase \
SUMO may switch to is judged before it reaches the lights. guard_violations counts every \
refusal and fault, service_overrides each next stage the guard replaced to keep that bound.
    """
    from signalsight.cli.parsing import parse_greens, parse_pairs
    from signalsight.experiments.commands.simulate import SimulateOptions, simulate_from_options
    from signalsight.provenance import provenance

    parsed = {
        "greens": parse_greens(greens),
        "controller_option": parse_pairs(controller_option, "--controller-option"),
        "detector_option": parse_pairs(detector_option, "--detector-option"),
    }
    options = picked(SimulateOptions, {**locals(), **parsed})
    with spinner() as say:
        run = simulate_from_options(options, on_start=say)
    for path in run.written:
        err.print(f"wrote {path}")
    if run.result.hires is not None:
        err.print(f"wrote {run.result.hires['log']} ({run.result.hires['events']} hi-res events)")
    check = run.result.tls_check
    if check is not None:
        err.print(tls_check_line(check), highlight=False, soft_wrap=True)
    if as_json:
        print_json({**run.row, "provenance": provenance()})
    else:
        _print_row(run.row, run.choice.is_ring)
    if check is not None and (check["n_problems"] or check["agrees_with_guard"] is False):
        raise typer.Exit(1)


def tls_check_line(check: dict[str, Any]) -> str:
    """One line on the independent check of the displayed signal states."""
    line = f"tls-state check: {check['n_states']} states SUMO displayed, "
    line += f"{check['n_problems']} problem{'' if check['n_problems'] == 1 else 's'}"
    if check["problems"]:
        line += f" (first: {check['problems'][0]})"
    if check["agrees_with_guard"] is None:
        line += "; the guard kept no log to compare with"
    elif check["agrees_with_guard"]:
        line += "; agrees with the guard's log"
    else:
        line += (
            f"; {check['n_disagreements']} disagreement(s) with the guard's log "
            f"(first: {check['disagreements'][0]})"
        )
    if check.get("record"):
        line += f"; record {check['record']}"
    return line


_RING_KEYS = (
    "avg_speed_kmh",
    "time_lost_per_pass_s",
    "sumo_time_loss_per_pass_s",
    "stops_per_pass",
    "waiting_time_per_pass_s",
    "passes",
    "mean_cycle_s",
    "n_cycles",
    "guard_violations",
    "service_overrides",
    "counting_accuracy",
    "initial_greens_s",
    "qmax_veh_h",
    "wall_s",
    "paper_avg_speed_kmh",
    "paper_time_lost_per_pass_s",
)
_NET_KEYS = (
    "vehicles_departed",
    "vehicles_arrived",
    "vehicles_waiting_to_enter",
    "mean_time_loss_s",
    "p95_time_loss_s",
    "resco_delay_s",
    "mean_waiting_time_s",
    "mean_stops",
    "mean_speed_kmh",
    "throughput_veh_h",
    "mean_cycle_s",
    "n_cycles",
    "guard_violations",
    "service_overrides",
    "counting_accuracy",
    "initial_greens_s",
    "qmax_veh_h",
    "wall_s",
)


def _print_row(row: dict[str, Any], ring: bool) -> None:
    title = (
        f"{row['left']} / {row['right']} vehicles" if ring else f"scenario {row['scenario']}"
    ) + f", {row['controller']} control"
    t = Table(title=title, title_justify="left")
    t.add_column("measure")
    t.add_column("value", justify="right")
    headline = row.get("metric")
    if headline:  # the --metric first, then the rest
        value = row.get("metric_value")
        t.add_row(
            f"[bold]{headline}[/bold]", f"{value:.3f}" if isinstance(value, float) else str(value)
        )
    for key in _RING_KEYS if ring else _NET_KEYS:
        if key == headline:
            continue
        value = row.get(key)
        if value is None and key.startswith("paper_"):
            continue
        t.add_row(key, f"{value:.3f}" if isinstance(value, float) else str(value))
    Console().print(t)
