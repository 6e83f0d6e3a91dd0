"""What every command prints with: the stderr console, progress bars, JSON on stdout.

With ``--json`` stdout holds only JSON; progress and logs go to stderr (:data:`err`).
"""

from __future__ import annotations

import json
import sys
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

__all__ = ["Bars", "err", "picked", "print_json", "spinner", "wide_console"]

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
