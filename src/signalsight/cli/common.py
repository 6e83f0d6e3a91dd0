"""What every command prints with: the stderr console, progress bars, JSON on stdout.

With ``--json`` stdout holds only JSON; progress and logs go to stderr (:data:`err`).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import fields
from typing import Any, TypeVar

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
)

__all__ = [
    "Bars",
    "RunProgress",
    "err",
    "format_s",
    "picked",
    "print_json",
    "spinner",
    "wide_console",
]

err = Console(stderr=True)
T = TypeVar("T")


DEFAULT_COLUMNS = (
    TextColumn("[bold]{task.description}"),
    BarColumn(),
    MofNCompleteColumn(),
    TimeElapsedColumn(),
)


class Bars:
    """Progress bars on stderr that appear with their first update, so that bad input (raised
    before any work is done) gives one line and no bar. One bar per ``key``.

    >>> with Bars() as bars:
    ...     bars.update("run", completed=1, total=2)
    """

    def __init__(self, *columns: ProgressColumn | str, transient: bool = False) -> None:
        self.progress = Progress(*(columns or DEFAULT_COLUMNS), console=err, transient=transient)
        self._tasks: dict[str, Any] = {}

    def update(self, key: str = "", *, description: str | None = None, **fields: Any) -> None:
        """Set ``completed``, ``total`` (``None``: unchanged), ``advance`` or ``description`` of
        the bar ``key`` (made on first use, described as ``key`` until told otherwise)."""
        first = not self._tasks
        if key not in self._tasks:
            total = fields.get("total")
            self._tasks[key] = self.progress.add_task(description or key, total=total)
        self.progress.update(self._tasks[key], description=description, **fields)
        if first:
            self.progress.start()

    def __enter__(self) -> Bars:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._tasks:
            self.progress.stop()


def format_s(seconds: float) -> str:
    """``73`` -> ``1:13``, ``3725`` -> ``1:02:05`` (a wall time or an ETA)."""
    s = max(round(seconds), 0)
    h, rest = divmod(s, 3600)
    m, sec = divmod(rest, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class RunProgress:
    """Progress over runs that everyone sees: ``reproduce``, ``compare`` and ``evaluate``.

    * On a terminal: a bar per phase with the runs done, the runs left and an ETA.
    * Otherwise (a pipe, a log file, CI, ``nohup``): one line per finished run on stderr, with the
      run, its wall time, the runs left and the ETA.
    * ``quiet``: nothing.

    The ETA weighs the runs: ``weight`` says what a run costs compared with the others (a
    vision run costs some three hundred truth runs), so that the first fast runs do not set the
    pace.
    ``min_interval_s`` keeps the lines of a fine-grained count (frames) to one per interval.

    >>> p = RunProgress("reproduce", terminal=False)
    >>> p.start("runs", total=2, total_weight=2.0)
    >>> p.finished("runs", "0.100 fixed", wall_s=1.5)  # one line on stderr
    """

    def __init__(
        self,
        command: str,
        *,
        quiet: bool = False,
        terminal: bool | None = None,
        min_interval_s: float = 0.0,
        console: Console | None = None,
    ) -> None:
        self.command = command
        self.quiet = quiet
        self.console = console or err
        self.terminal = self.console.is_terminal if terminal is None else terminal
        self.min_interval_s = float(min_interval_s)
        self._phases: dict[str, dict[str, Any]] = {}
        self._bars: Bars | None = None
        if self.terminal and not quiet:
            self._bars = Bars(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[left]}"),
                TimeElapsedColumn(),
                TextColumn("{task.fields[eta]}"),
            )

    def start(self, phase: str, *, total: int, total_weight: float | None = None) -> None:
        """A phase of ``total`` runs begins (again: its count is kept)."""
        state = self._phases.setdefault(
            phase,
            {"done": 0, "weight_done": 0.0, "started": time.monotonic(), "last_line": -1e9},
        )
        state["total"] = int(total)
        state["total_weight"] = float(total if total_weight is None else total_weight)
        self._show(phase, None, None)

    def finished(
        self,
        phase: str,
        what: str,
        *,
        wall_s: float | None = None,
        weight: float = 1.0,
        done: int | None = None,
    ) -> None:
        """One run of ``phase`` finished (``done``: the count, where the caller keeps it)."""
        state = self._phases[phase]
        state["done"] = state["done"] + 1 if done is None else int(done)
        state["weight_done"] += float(weight)
        self._show(phase, what, wall_s)

    def eta_s(self, phase: str) -> float | None:
        """Seconds left in ``phase`` at the pace so far (``None`` before the first run)."""
        s = self._phases[phase]
        if s["weight_done"] <= 0 or s["done"] <= 0:
            return None
        elapsed = time.monotonic() - s["started"]
        left = max(s["total_weight"] - s["weight_done"], 0.0)
        if s["done"] >= s["total"]:
            return 0.0
        return elapsed * left / s["weight_done"]

    def _show(self, phase: str, what: str | None, wall_s: float | None) -> None:
        if self.quiet:
            return
        s = self._phases[phase]
        left = max(s["total"] - s["done"], 0)
        eta = self.eta_s(phase)
        eta_text = "ETA --:--" if eta is None else f"ETA {format_s(eta)}"
        if self._bars is not None:
            desc = f"{self.command} {phase}" + (f": {what}" if what else "")
            self._bars.update(
                phase,
                description=desc,
                completed=s["done"],
                total=s["total"] or None,
                left=f"{left} left",
                eta=eta_text,
            )
            return
        if what is None:
            return
        now = time.monotonic()
        if s["done"] < s["total"] and now - s["last_line"] < self.min_interval_s:
            return
        s["last_line"] = now
        took = "" if wall_s is None else f" in {wall_s:.1f} s"
        elapsed = format_s(now - s["started"])
        print(
            f"{self.command}: {phase} {s['done']}/{s['total']} done, {left} left: {what}{took}; "
            f"elapsed {elapsed}, {eta_text}",
            file=sys.stderr,
            flush=True,
        )

    def close(self) -> None:
        if self._bars is not None:
            self._bars.__exit__()

    def __enter__(self) -> RunProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextmanager
def spinner() -> Iterator[Callable[[str], None]]:
    """``say(text)``: a spinner on stderr showing ``text`` from the first call on."""
    status = err.status("")
    started: list[bool] = []

    def say(text: str) -> None:
        status.update(text)
        if not started:
            status.start()
            started.append(True)

    try:
        yield say
    finally:
        if started:
            status.stop()


def print_json(data: Any, *, allow_nan: bool = True) -> None:
    """``data`` as indented JSON, the only thing on stdout."""
    sys.stdout.write(json.dumps(data, indent=2, allow_nan=allow_nan) + "\n")


def wide_console(width: int) -> Console:
    """A stdout console at least ``width`` columns wide (the wide tables)."""
    console = Console()
    console.width = max(console.width, width)
    return console


def picked(cls: type[T], values: Mapping[str, Any]) -> T:
    """A dataclass ``cls`` of the command's options: its fields taken by name from ``values``
    (the command's ``locals()``); a field the command lacks is a ``KeyError`` at once."""
    return cls(**{f.name: values[f.name] for f in fields(cls)})  # type: ignore[arg-type]
