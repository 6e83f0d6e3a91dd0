"""The ``signalsight simulate`` command: one scenario (a paper group, any ring amounts, or a SUMO
junction) under one controller; the work is
:func:`signalsight.experiments.simulate.simulate_one`."""

# no `from __future__ import annotations`: typer reads the option annotations at definition time

import json
import sys
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console

__all__ = ["register"]


def _controller_help() -> str:
    from signalsight.sim.controllers import controller_help

    return "Controller: " + controller_help() + "."


def register(*, app: typer.Typer) -> None:
    from signalsight.cli.app import (
        BackendOpt,
        ConditionOpt,
        DetectorOptionOpt,
        FormulaOpt,
        JsonOpt,
        LatencyOpt,
        MissRateOpt,
        SeedOpt,
        VideoOpt,
        _parse_greens,
        _parse_pairs,
        _vision_config,
        err,
        parse_qmax,
    )

    @app.command("simulate")
    def simulate(
        left: Annotated[
            int | None, typer.Option("--left", help="Vehicles on the left ring.")
        ] = None,
        right: Annotated[
            int | None, typer.Option("--right", help="Vehicles on the right ring.")
        ] = None,
        group: Annotated[
            str | None,
            typer.Option(
                "--group",
                help="One of the paper's groups instead: 0.100 ... 0.175, 50/50 ... 80/20.",
            ),
        ] = None,
        sumocfg: Annotated[
            Path | None,
            typer.Option(
                "--sumocfg", help="Your junction: a SUMO configuration (net, routes, period)."
            ),
        ] = None,
        net: Annotated[
            Path | None,
            typer.Option("--net", help="Your junction: a SUMO .net.xml (with --routes)."),
        ] = None,
        routes: Annotated[
            list[Path] | None, typer.Option("--routes", help="Route file(s) for --net. Repeatable.")
        ] = None,
        additional: Annotated[
            list[Path] | None,
            typer.Option("--additional", help="Additional file(s) for --net. Repeatable."),
        ] = None,
        tls: Annotated[
            str | None,
            typer.Option("--tls", help="Traffic light id (optional when the net has exactly one)."),
        ] = None,
        begin: Annotated[
            float | None,
            typer.Option("--begin", help="Simulation begin, s (default: the sumocfg's, else 0)."),
        ] = None,
        end: Annotated[
            float | None,
            typer.Option("--end", help="Simulation end, s (default: the sumocfg's, else 3600)."),
        ] = None,
        warmup: Annotated[
            float,
            typer.Option(
                "--warmup", help="Vehicles departing in the first S seconds are not measured."
            ),
        ] = 0.0,
        controller: Annotated[str, typer.Option("--controller", help=_controller_help())] = "smart",
        controller_option: Annotated[
            list[str] | None,
            typer.Option(
                "--controller-option",
                help="KEY=VALUE for the controller, e.g. max_gap_s=2.5 (actuated), hold_s=8 "
                "(max-pressure). Repeatable.",
            ),
        ] = None,
        greens: Annotated[
            str | None,
            typer.Option(
                "--greens",
                help="Fixed / initial greens 'A,B[,C...]' in s, one per stage (default: the "
                "paper's table for a paper group, Webster from design flows for other ring "
                "amounts, the traffic light's program for a net).",
            ),
        ] = None,
        qmax: Annotated[
            str | None,
            typer.Option(
                "--qmax",
                help="Saturation flow per lane: 'paper' (1679 veh/h, the rings' default), "
                "'calibrated' (our Greenshields fit) or a number in veh/h (a net's default: 1800).",
            ),
        ] = None,
        duration: Annotated[
            float | None,
            typer.Option(
                "--duration",
                help="Simulated seconds (rings: default 900; a net: end = "
                "begin + S when --end is not given).",
            ),
        ] = None,
        seed: SeedOpt = 0,
        formula: FormulaOpt = "paper",
        drivers: Annotated[
            str,
            typer.Option(
                "--drivers",
                help="Ring drivers: 'paper' (identical, deterministic) or 'sumo' (SUMO's default "
                "sigma 0.5 and speedDev 0.1).",
            ),
        ] = "paper",
        min_amber: Annotated[
            float, typer.Option("--min-amber", help="A net's shortest amber, s (rule; rings: 4).")
        ] = 3.0,
        min_all_red: Annotated[
            float,
            typer.Option("--min-all-red", help="A net's shortest all-red, s (rule; rings: 2)."),
        ] = 0.0,
        event_log: Annotated[
            Path | None,
            typer.Option(
                "--log",
                help="Append the run's events (plans, counts, faults, guard refusals) to this "
                "JSON-lines file; read it with 'signalsight log show FILE'.",
            ),
        ] = None,
        sensor: Annotated[
            str,
            typer.Option(
                "--sensor",
                help="What the controller reads: 'vision' (the cameras: detector, tracker, "
                "counter) or 'truth' (SUMO).",
            ),
        ] = "vision",
        backend: BackendOpt = "bundled",
        detector_option: DetectorOptionOpt = None,
        condition: ConditionOpt = "day",
        miss_rate: MissRateOpt = 0.0,
        latency: LatencyOpt = 0.0,
        video: VideoOpt = None,
        as_json: JsonOpt = False,
    ) -> None:
        """Simulate one scenario under one controller: the paper's rings or your SUMO junction.

        Examples: signalsight simulate --group 80/20 --controller actuated --sensor truth --json;
        signalsight simulate --sumocfg my.sumocfg --controller max-pressure --warmup 300
        """
        from signalsight.experiments.simulate import (
            DEFAULT_NET_QMAX_VEH_H,
            scenario_from_options,
            simulate_one,
        )
        from signalsight.sim.runner import RunConfig

        choice = scenario_from_options(
            group=group,
            left=left,
            right=right,
            sumocfg=sumocfg,
            net=net,
            routes=routes or (),
            additional=additional or (),
            tls=tls,
            begin=begin,
            end=end,
            warmup=warmup,
            duration=duration,
        )
        if not choice.is_ring and drivers != "paper":
            raise ValueError("--drivers applies to the rings only; a net's drivers are its vTypes")
        fixed = _parse_greens(greens) or (choice.group.fixed_greens_s if choice.group else None)
        if qmax is None and not choice.is_ring:
            qmax_veh_h, source = DEFAULT_NET_QMAX_VEH_H, "default (1800 veh/h per lane)"
        else:
            qmax_veh_h, source = parse_qmax(qmax or "paper")
        config = RunConfig(
            controller=controller,
            duration_s=900.0 if duration is None else duration,
            seed=seed,
            fixed_greens_s=fixed,
            qmax_veh_h=qmax_veh_h,
            qmax_source=source,
            formula=formula,
            event_log=None if event_log is None else str(event_log),
            sensor=sensor,
            vision=replace(
                _vision_config(backend, detector_option, condition),
                miss_rate=miss_rate,
                latency_s=latency,
            ),
            video_dir=None if video is None else str(video),
            drivers=drivers,
            controller_options=_parse_pairs(controller_option, "--controller-option"),
            min_amber_s=min_amber,
            min_all_red_s=min_all_red,
        )
        with err.status(f"simulating {choice.title}, {controller} control, {sensor} sensor"):
            result, row = simulate_one(choice, config)
        if video is not None and result.transitions:
            from signalsight.experiments.timeline import timeline_figure

            tag = (
                f"{result.left}-{result.right}" if choice.is_ring else str(result.label)
            ) + f"_{controller}_{sensor}"
            path = timeline_figure(
                {
                    **result.to_dict(),
                    "transitions": result.transitions,
                    "plans": result.plans,
                    "cycles": result.cycles,
                },
                video / f"timeline_{tag}.png",
                title=f"{row.get('group') or row.get('scenario')}: {controller} control ({sensor} "
                "sensor)",
            )
            err.print(f"wrote {path}")
        if as_json:
            from signalsight.provenance import provenance

            sys.stdout.write(json.dumps({**row, "provenance": provenance()}, indent=2) + "\n")
            return
        _print_row(row, choice.is_ring)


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
    "mean_waiting_time_s",
    "mean_stops",
    "mean_speed_kmh",
    "throughput_veh_h",
    "mean_cycle_s",
    "n_cycles",
    "guard_violations",
    "counting_accuracy",
    "initial_greens_s",
    "qmax_veh_h",
    "wall_s",
)


def _print_row(row: dict[str, Any], ring: bool) -> None:
    from rich.table import Table

    title = (
        f"{row['left']} / {row['right']} vehicles" if ring else f"scenario {row['scenario']}"
    ) + f", {row['controller']} control"
    t = Table(title=title, title_justify="left")
    t.add_column("measure")
    t.add_column("value", justify="right")
    for key in _RING_KEYS if ring else _NET_KEYS:
        value = row.get(key)
        if value is None and key.startswith("paper_"):
            continue
        t.add_row(key, f"{value:.3f}" if isinstance(value, float) else str(value))
    Console().print(t)
