"""``signalsight compare``: parse, call :func:`~signalsight.experiments.compare.core.compare`,
print and write."""

# no `from __future__ import annotations`: typer reads the option annotations, built in register()

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

__all__ = ["register"]


def register(*, app: typer.Typer) -> None:
    from signalsight.experiments.compare.tuning import TUNED
    from signalsight.sim.controllers import CONTROLLERS

    names = ", ".join([*CONTROLLERS, "best-fixed"])

    @app.command("compare")
    def compare_command(
        scenarios: Annotated[
            str,
            typer.Option(
                "--scenarios",
                help="Comma-separated: 'paper' (the eight groups), 'four-arm' (the test junction, "
                "1800 s, 300 s warm-up), 'four-arm-balanced' / 'four-arm-peak' (its roads alike; "
                "a peak that rises and falls), paper group names, or FILE.toml ([[scenario]] "
                "tables).",
            ),
        ] = "paper",
        controllers: Annotated[
            str, typer.Option("--controllers", help=f"Comma-separated, of: {names}.")
        ] = "fixed,best-fixed,actuated,delay-based,max-pressure,smart,sotl,lookahead",
        seeds: Annotated[int, typer.Option("--seeds", help="Evaluation seeds 0 .. K-1.")] = 10,
        tune_seeds: Annotated[
            int,
            typer.Option(
                "--tune-seeds",
                help=f"Tuning seeds 1000 .. 1000+M-1 for {', '.join(TUNED)} (each searches a "
                "24-setting grid); 0: no tuning.",
            ),
        ] = 2,
        sensor: Annotated[
            str, typer.Option("--sensor", help="'truth' or 'vision' for the evaluation runs.")
        ] = "truth",
        reference: Annotated[
            str, typer.Option("--reference", help="The controller differences are taken to.")
        ] = "fixed",
        metric: Annotated[
            str | None,
            typer.Option(
                "--metric",
                help="Row key to compare (default: sumo_time_loss_per_pass_s on the rings, "
                "mean_time_loss_s elsewhere).",
            ),
        ] = None,
        duration: Annotated[
            float, typer.Option("--duration", help="Simulated seconds per ring run.")
        ] = 900.0,
        workers: Annotated[
            int,
            typer.Option(
                "--workers", help="Local Dask worker processes (0: one per core; 1: this process)."
            ),
        ] = 0,
        address: Annotated[
            str | None,
            typer.Option("--address", help="A running Dask scheduler, e.g. tcp://10.0.0.5:8786."),
        ] = None,
        out: Annotated[
            Path | None,
            typer.Option(
                "--out",
                help="Write comparison.json/.csv/.png here and keep every run under runs/ (a "
                "rerun with the same --out skips stored runs).",
            ),
        ] = None,
        vision_option: Annotated[
            list[str] | None,
            typer.Option(
                "--vision-option",
                help="KEY=VALUE of the cameras under --sensor vision, e.g. miss_rate=0.1, "
                "latency_s=0.5, condition=night. Repeatable.",
            ),
        ] = None,
        controller_option: Annotated[
            list[str] | None,
            typer.Option(
                "--controller-option",
                help="NAME:KEY=VALUE set on top of NAME's tuned setting in the evaluation runs, "
                "e.g. lookahead:inputs=counts (an ablation). Repeatable.",
            ),
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON only.")] = False,
    ) -> None:
        """Every controller on every scenario over many seeds: tuned baselines, bootstrap CIs,
        paired differences to a reference with Holm's correction, on Dask.

        Example: signalsight compare --scenarios paper,four-arm --seeds 10 --out cmp/
        """
        from dataclasses import fields, replace

        from rich.console import Console

        from signalsight.cli.app import _progress, err
        from signalsight.experiments.compare.core import check_request, compare
        from signalsight.experiments.compare.report import rich_table, write_outputs
        from signalsight.experiments.compare.scenarios import parse_scenarios
        from signalsight.experiments.compare.tasks import Store
        from signalsight.experiments.parsing import parse_pairs as _parse_pairs
        from signalsight.sim.controllers import get_controller
        from signalsight.vision.sensor import VisionConfig

        names_list = [c.strip() for c in controllers.split(",") if c.strip()]
        vision = _parse_pairs(vision_option, "--vision-option")
        known = {f.name for f in fields(VisionConfig)}
        for key, _ in vision:
            if key not in known:
                raise ValueError(
                    f"--vision-option {key!r} is not a camera setting: expected one of "
                    f"{', '.join(sorted(known))}"
                )
        replace(VisionConfig(), **dict(vision))  # a bad value fails here, in one line
        fixed_options: dict[str, tuple[tuple[str, Any], ...]] = {}
        for item in controller_option or ():
            name, sep, pair = item.partition(":")
            if not sep or name not in names_list:
                raise ValueError(
                    f"--controller-option expects NAME:KEY=VALUE with NAME one of --controllers, "
                    f"got {item!r}"
                )
            ((key, value),) = _parse_pairs([pair], "--controller-option")
            get_controller(name).check_options({key: value})
            fixed_options[name] = (*fixed_options.get(name, ()), (key, value))
        check_request(  # before anything is written to --out
            names_list,
            reference,
            seeds=seeds,
            tune_seeds=tune_seeds,
            sensor=sensor,
            workers=workers,
        )
        specs = parse_scenarios(scenarios)
        store = Store(out) if out is not None else None
        with _progress() as bar:
            task_ids: dict[str, Any] = {}

            def progress(label: str, done: int, total: int, task: Any) -> None:
                if label not in task_ids:
                    task_ids[label] = bar.add_task(label, total=total)
                bar.update(
                    task_ids[label],
                    completed=done,
                    total=total,
                    description=f"{label} {task.describe()}",
                )

            result = compare(
                specs,
                names_list,
                seeds=seeds,
                tune_seeds=tune_seeds,
                sensor=sensor,
                reference=reference,
                metric=metric,
                duration_s=duration,
                workers=workers,
                address=address,
                store=store,
                progress=progress,
                vision=vision,
                fixed_options=fixed_options,
            )
        for f in result.failures:
            err.print(
                f"failed: {f.scenario} / {f.controller} / seed {f.seed} ({f.phase}): {f.error}"
            )
        if out is not None:
            for path in write_outputs(result, out):
                err.print(f"wrote {path}")
        if as_json:
            from signalsight.provenance import provenance

            sys.stdout.write(
                json.dumps({**result.to_dict(), "provenance": provenance()}, indent=2) + "\n"
            )
            return
        console = Console()
        console.width = max(console.width, 140)
        console.print(rich_table(result))
        for key, info in result.tuning.items():
            console.print(
                f"tuned {key}: {info['setting']} (score {info['score']:.2f}, "
                f"{info['tried']} of {info['grid_size']} settings)"
            )
        console.print(f"wall time {result.wall_s:.1f} s")
