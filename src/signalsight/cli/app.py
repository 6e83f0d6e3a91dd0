"""The ``signalsight`` app: its command groups, every command registered in order, and
:func:`main`, which turns bad input into one line on stderr and exit status 2 (never a
traceback). With ``--json`` stdout holds only JSON; progress and logs go to stderr.

The commands live one module per group beside this one (:mod:`.reproduce`, :mod:`.simulate`,
:mod:`.evaluate` ...); each parses its options, calls one library function and prints.
"""

from __future__ import annotations

import errno
import logging
import signal
import sys
import threading
from typing import Any

import typer
from typer.exceptions import TyperException

from signalsight import __version__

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
junction_app = typer.Typer(
    help="Inspect a SUMO traffic light as signalsight reads it, or write the test junction.",
    no_args_is_help=True,
)
camera_app = typer.Typer(
    help="A real camera's geometry: calibrate it from road points marked in one frame.",
    no_args_is_help=True,
)
app.add_typer(camera_app, name="camera")
app.add_typer(evaluate_app, name="evaluate")
app.add_typer(bench_app, name="bench")
app.add_typer(log_app, name="log")
app.add_typer(junction_app, name="junction")


def version() -> None:
    """Print the signalsight version."""
    typer.echo(__version__)


def _show_version(value: bool) -> None:
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(
    show_version: bool = typer.Option(
        False,
        "--version",
        callback=_show_version,
        is_eager=True,
        help="Print the signalsight version (from the installed package's metadata) and exit.",
    ),
) -> None:
    """Traffic-camera images to traffic-signal timings."""


def _register_commands() -> None:
    from signalsight.cli import (
        atspm,
        bench,
        calibrate,
        camera,
        compare,
        count,
        detect,
        evaluate,
        junction,
        log,
        render,
        reproduce,
        serve,
        simulate,
    )

    app.command("reproduce")(reproduce.reproduce)
    app.command("simulate")(simulate.simulate)
    app.command("calibrate")(calibrate.calibrate_command)
    app.command("render")(render.render_command)
    app.command("detect")(detect.detect_command)
    app.command("count")(count.count_command)
    app.command("compare")(compare.compare_command)
    app.command("serve")(serve.serve)
    app.command("atspm")(atspm.atspm_command)
    app.command("version")(version)
    evaluate_app.command("detect")(evaluate.evaluate_detect_command)
    evaluate_app.command("count")(evaluate.evaluate_count_command)
    evaluate_app.command("approach")(evaluate.evaluate_approach_command)
    bench_app.command("detect")(bench.bench_detect_command)
    log_app.command("show")(log.show)
    junction_app.command("show")(junction.show)
    junction_app.command("four-arm")(junction.four_arm)
    camera_app.command("calibrate")(camera.calibrate_camera_command)


_register_commands()


_stopped_by: list[int] = []  # the signal that stopped the command, if one did


def _on_signal(signum: int, frame: object) -> None:
    """SIGINT and SIGTERM stop the command the same way: a ``KeyboardInterrupt`` where it is,
    which the long commands turn into kept runs (and typer into exit status 130)."""
    _stopped_by.append(signum)
    raise KeyboardInterrupt()


def _interrupted() -> int:
    """One line for a stop by Ctrl-C or SIGTERM (what was kept, how to resume); 130 / 143."""
    from signalsight.experiments.interrupted import Interrupted

    text = str(Interrupted.last) if Interrupted.last is not None else "interrupted"
    print(f"signalsight: {text}", file=sys.stderr)
    return 143 if signal.SIGTERM in _stopped_by else 130


def os_error_line(exc: OSError) -> str:
    """An OS error as one line with the fix: a full disk, a directory that cannot be written."""
    where = f" {exc.filename}" if exc.filename else ""
    if exc.errno == errno.ENOSPC:
        return (
            f"no space left on the device while writing{where}: free some space, or send "
            "the output (--out) to another disk, and run the command again"
        )
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return (
            f"cannot write{where} ({exc.strerror}): name a directory you can write "
            "(e.g. --out ~/signalsight-results)"
        )
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


SUMO_MODULES = ("libsumo", "sumolib", "sumo", "traci")


def import_error_line(exc: ImportError) -> str:
    """A missing module as one line with the command that installs it."""
    name = (exc.name or str(exc)).split(".")[0]
    if name in SUMO_MODULES:
        return (
            f"SUMO is not installed ({exc}): install it with: "
            "pip install eclipse-sumo libsumo sumolib"
        )
    return f"a dependency is missing ({exc}): reinstall signalsight, e.g. pip install -e ."


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turn expected errors into one line and exit status 2; Ctrl-C
    and SIGTERM into one line and 130 / 143."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, _on_signal)
    _stopped_by.clear()
    try:
        rc = app(args=argv, standalone_mode=False)
    except (typer.Abort, KeyboardInterrupt):
        return _interrupted()
    except TyperException as exc:  # usage errors: typer prints them with the usage line
        show = getattr(exc, "show", None)
        if show is not None:
            show()
        return int(getattr(exc, "exit_code", 2) or 2)
    except OSError as exc:
        print(f"signalsight: error: {os_error_line(exc)}", file=sys.stderr)
        return 2
    except ImportError as exc:  # a dependency missing from the environment
        print(f"signalsight: error: {import_error_line(exc)}", file=sys.stderr)
        return 2
    except (ValueError, RuntimeError) as exc:
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"signalsight: error: {message}", file=sys.stderr)
        return 2
    finally:
        for number, handler in previous.items():
            signal.signal(number, handler)
    if rc == 130 and _stopped_by:  # typer turns an interrupt into exit status 130
        return _interrupted()
    return int(rc) if isinstance(rc, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
