"""``signalsight evaluate approach``: parse, call
:func:`~signalsight.experiments.approach.evaluate_approach`, print."""

# no `from __future__ import annotations`: typer reads the option annotations

import json
import sys
from typing import Annotated

import typer

__all__ = ["register"]


def register(*, evaluate_app: typer.Typer) -> None:
    from signalsight.cli.app import LatencyOpt, MissRateOpt
    from signalsight.vision.render import CONDITION_NAMES

    @evaluate_app.command("approach")
    def evaluate_approach_command(
        groups: Annotated[
            str, typer.Option("--groups", help="Paper groups, comma-separated.")
        ] = "0.150,80/20",
        conditions: Annotated[
            str,
            typer.Option(
                "--conditions", help=f"Comma-separated, of: {', '.join(CONDITION_NAMES)}."
            ),
        ] = "day,night,rain,fog",
        seeds: Annotated[
            str, typer.Option("--seeds", help="Eval seeds (never the detector's), e.g. '0-2'.")
        ] = "0,1",
        duration: Annotated[
            float, typer.Option("--duration", help="Simulated seconds per run.")
        ] = 300.0,
        controller: Annotated[
            str, typer.Option("--controller", help="A controller that reads the approach view.")
        ] = "lookahead",
        miss_rate: MissRateOpt = 0.0,
        latency: LatencyOpt = 0.0,
        jobs: Annotated[
            int, typer.Option("--jobs", help="Worker processes (0: one per core).")
        ] = 0,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON only.")] = False,
    ) -> None:
        """How well the cameras see each approach: MAE of the queue (vehicles, metres), of the
        arrival times (s), of the stop-zone occupancy, per condition, against SUMO's truth.

        Example: signalsight evaluate approach --conditions day,night --seeds 0-2
        """
        from rich.console import Console
        from rich.table import Table

        from signalsight.cli.app import _progress, err
        from signalsight.experiments.approach import evaluate_approach
        from signalsight.experiments.detection import parse_seeds
        from signalsight.experiments.paper import find_group
        from signalsight.provenance import provenance
        from signalsight.sim.controllers import get_controller
        from signalsight.vision.sensor import VisionConfig

        names = [g.strip() for g in groups.split(",") if g.strip()]
        for name in names:
            find_group(name)
        conds = [c.strip() for c in conditions.split(",") if c.strip()]
        for c in conds:
            if c not in CONDITION_NAMES:
                raise ValueError(
                    f"--conditions: expected some of {', '.join(CONDITION_NAMES)}, got {c!r}"
                )
        if not get_controller(controller).needs_queues:
            raise ValueError(
                f"--controller {controller!r} reads no approach view: expected one that does, "
                "e.g. lookahead, sotl, max-pressure"
            )
        vision = VisionConfig(miss_rate=miss_rate, latency_s=latency)
        seed_list = parse_seeds(seeds)
        with _progress() as bar:
            task = bar.add_task("simulating", total=None)

            def on_done(done: int, total: int, job: object) -> None:
                bar.update(task, completed=done, total=total)

            rows = evaluate_approach(
                names,
                conds,
                seed_list,
                duration_s=duration,
                controller=controller,
                vision=vision,
                workers=jobs,
                progress=on_done,
            )
        if as_json:
            body = {"rows": rows, "provenance": provenance(sys.argv), "seeds": list(seed_list)}
            sys.stdout.write(json.dumps(body, indent=2) + "\n")
            return
        t = Table(title="The cameras' view of the approaches against SUMO (pooled per condition)")
        cols = [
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
        ]
        for label, _ in cols:
            t.add_column(label, justify="left" if label == "condition" else "right")
        for r in rows:
            t.add_row(*["—" if r.get(k) is None else str(r[k]) for _, k in cols])
        Console().print(t)
        err.print(
            f"groups {', '.join(names)}; seeds {list(seed_list)}; {duration:g} s per run; "
            f"controller {controller}; sampled once a second"
        )
