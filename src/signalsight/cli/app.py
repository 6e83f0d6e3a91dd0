"""The ``signalsight`` app: its command groups, every command registered in order, and
:func:`main`, which turns bad input into one line on stderr and exit status 2 (never a
traceback). With ``--json`` stdout holds only JSON; progress and logs go to stderr.
"""

from __future__ import annotations

import logging
import sys

import typer
from rich.progress import Progress
from typer.exceptions import TyperException

from signalsight import __version__
from signalsight.cli.common import Bars, err

__all__ = ["app", "main"]

app = typer.Typer(
    name="signalsight",
    help=(
        "Traffic-camera images to traffic-signal timings. Reproduces 'Intelligent Traffic Signal "
        "Control System by Using Image Information' in Eclipse SUMO (the paper's two-ring map, "
        "fixed-time vs smart Webster control, Tables V-VIII), runs any signalised SUMO junction "
        "under the controllers practitioners use, and compares them over many seeds."
    ),
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)
evaluate_app = typer.Typer(
    help="Measure a pipeline stage against rendered ground truth (seeds not used in training).",
    no_args_is_help=True,
)
bench_app = typer.Typer(
    help="Speed benchmarks: medians and frames/s on one core.", no_args_is_help=True
)
log_app = typer.Typer(
    help="Read a run's event log (plans, counts, faults, guard refusals).", no_args_is_help=True
)
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(bench_app, name="bench")
app.add_typer(log_app, name="log")

log = logging.getLogger("signalsight")


def _progress() -> Progress:  # for the command modules not moved into cli/ yet
    return Bars().progress


def version() -> None:
    """Print the signalsight version."""
    typer.echo(__version__)


def _register_commands() -> None:
    from signalsight.cli import (
        bench,
        calibrate,
        count,
        detect,
        evaluate,
        render,
        reproduce,
        simulate,
    )
    from signalsight.experiments import junctions, safety
    from signalsight.experiments.compare import command as compare_cli
    from signalsight.serve import command as serve_command

    app.command("reproduce")(reproduce.reproduce)
    app.command("simulate")(simulate.simulate)
    app.command("calibrate")(calibrate.calibrate_command)
    app.command("render")(render.render_command)
    evaluate_app.command("detect")(evaluate.evaluate_detect_command)
    bench_app.command("detect")(bench.bench_detect_command)
    app.command("detect")(detect.detect_command)
    app.command("count")(count.count_command)
    evaluate_app.command("count")(evaluate.evaluate_count_command)
    evaluate_app.command("approach")(evaluate.evaluate_approach_command)
    safety.register(log_app=log_app)
    junctions.register(app=app)
    compare_cli.register(app=app)
    serve_command.register(app=app)
    app.command("version")(version)


_register_commands()


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turn expected errors into one line and exit status 2."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        rc = app(args=argv, standalone_mode=False)
    except typer.Abort:
        err.print("aborted")
        return 130
    except TyperException as exc:  # usage errors: typer prints them with the usage line
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        return int(getattr(exc, "exit_code", 2) or 2)
    except (ValueError, RuntimeError, OSError) as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"signalsight: error: {message}", file=sys.stderr)
        return 2
    return int(rc) if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
