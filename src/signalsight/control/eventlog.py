"""A durable event log: plans, counts, faults and guard refusals, one JSON object per line.

Why JSON lines and not SQLite: the log is append-only and written from one process; one
``write`` + ``flush`` per event puts each event in the operating system's hands at once, so a killed
process loses nothing it had logged (with ``fsync=True`` not even a power cut does), and the worst a
crash can leave is a truncated last line, which :func:`read_events` skips with a warning. The file
needs no library to read (``tail -f``, ``jq``), has no journal or lock files beside it, and costs
one ``write`` per event — SQLite would need a commit (and a journal sync) per event for the same
durability.

Each line: ``{"seq": n, "t_s": <control time>, "kind": "...", "wall_utc": "...", ...fields}``.
Kinds used by signalsight: ``run`` (start of a run, its config), ``plan``, ``count``, ``fault``,
``sensor`` (lane health changes), ``refusal`` (the guard refused a request) and ``mode``
(adaptive / fixed / guard fallback changes).
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

__all__ = [
    "EVENTS_FILE",
    "NULL_LOG",
    "EventLog",
    "EventRead",
    "JsonlEventLog",
    "MemoryEventLog",
    "NullEventLog",
    "find_log",
    "read_events",
]

log = logging.getLogger(__name__)

EVENTS_FILE = "events.jsonl"  # the log's name inside a run directory


class EventLog(Protocol):
    """Where events go: ``write(kind, t_s, **fields)``."""

    def write(self, kind: str, t_s: float, **fields: Any) -> None:  # pragma: no cover - protocol
        ...


class NullEventLog:
    """Drops every event (the default when no log is asked for)."""

    def write(self, kind: str, t_s: float, **fields: Any) -> None:
        return None


NULL_LOG = NullEventLog()


def _jsonable(value: Any) -> Any:
    """Plain JSON values; non-finite floats become ``None`` (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        items = sorted(value) if isinstance(value, (set, frozenset)) else value
        return [_jsonable(v) for v in items]
    if value is None or isinstance(value, (bool, int, str)):
        return value
    to_dict = getattr(value, "to_dict", None)
    if callable(to_dict):
        return _jsonable(to_dict())
    return str(value)


def _record(seq: int, kind: str, t_s: float, fields: Mapping[str, Any]) -> dict[str, Any]:
    if not kind or not isinstance(kind, str):
        raise ValueError(f"an event kind must be a non-empty string, got {kind!r}")
    reserved = {"seq", "t_s", "kind", "wall_utc"} & set(fields)
    if reserved:
        raise ValueError(f"event fields may not use the reserved names {sorted(reserved)}")
    return {
        "seq": seq,
        "t_s": _jsonable(float(t_s)),
        "kind": kind,
        "wall_utc": dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds"),
        **{k: _jsonable(v) for k, v in fields.items()},
    }


class MemoryEventLog:
    """Keeps events in a list (tests, and runs that want the events in their result)."""

    def __init__(self) -> None:
        self.events: list[dict[str, Any]] = []

    def write(self, kind: str, t_s: float, **fields: Any) -> None:
        self.events.append(_record(len(self.events), kind, t_s, fields))

    def of_kind(self, *kinds: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e["kind"] in kinds]


class JsonlEventLog:
    """Appends events to a JSON-lines file, flushed after every event.

    Args:
        path: the file; created with its folder; appended to when it exists (a previous run's
            truncated last line is closed with a newline so that it stays one bad line).
        fsync: also ``os.fsync`` after every event (survives power loss, costs a disk sync).
    """

    def __init__(self, path: str | Path, *, fsync: bool = False) -> None:
        self.path = Path(path)
        self.fsync = fsync
        self.path.parent.mkdir(parents=True, exist_ok=True)
        needs_newline = False
        if self.path.exists() and self.path.stat().st_size > 0:
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                needs_newline = f.read(1) != b"\n"
        self._file: IO[str] | None = self.path.open("a", encoding="utf-8")
        if needs_newline:
            log.warning("event log %s ended in a truncated line; appending after it", self.path)
            self._file.write("\n")
            self._file.flush()
        self._seq = 0

    def write(self, kind: str, t_s: float, **fields: Any) -> None:
        if self._file is None:
            raise RuntimeError(f"event log {self.path} is closed")
        line = json.dumps(_record(self._seq, kind, t_s, fields), separators=(",", ":"))
        self._file.write(line + "\n")
        self._file.flush()
        if self.fsync:
            os.fsync(self._file.fileno())
        self._seq += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> JsonlEventLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class EventRead:
    """What :func:`read_events` found: the events, and the lines it had to skip."""

    path: Path
    events: list[dict[str, Any]]
    skipped: list[tuple[int, str]] = field(default_factory=list)

    def kinds(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for e in self.events:
            counts[e["kind"]] = counts.get(e["kind"], 0) + 1
        return counts


def find_log(run: str | Path) -> Path:
    """The event log of ``run``: the file itself, or ``events.jsonl`` (else the only ``*.jsonl``)
    inside a run directory."""
    p = Path(run)
    if p.is_file():
        return p
    if p.is_dir():
        if (p / EVENTS_FILE).is_file():
            return p / EVENTS_FILE
        found = sorted(p.glob("*.jsonl"))
        if len(found) == 1:
            return found[0]
        raise ValueError(
            f"expected {EVENTS_FILE} (or exactly one *.jsonl) in run directory {p}, "
            f"found {[f.name for f in found]}"
        )
    raise ValueError(f"expected an event log file or a run directory, got {str(run)!r} (not found)")


def _lines(path: Path) -> Iterator[tuple[int, str, bool]]:
    with path.open("rb") as f:
        data = f.read()
    text = data.decode("utf-8", errors="replace")
    parts = text.split("\n")
    last = len(parts) - 1
    for i, line in enumerate(parts):
        if line.strip():
            yield i + 1, line, i == last  # the last part has no newline after it


def read_events(run: str | Path, kinds: Iterable[str] | None = None) -> EventRead:
    """Read an event log, skipping (with a warning) lines that do not parse.

    A process killed mid-write leaves a truncated last line; it is skipped, never an error.

    Args:
        run: a log file or a run directory (see :func:`find_log`).
        kinds: keep only these kinds (all when ``None``).
    """
    path = find_log(run)
    wanted = None if kinds is None else set(kinds)
    events: list[dict[str, Any]] = []
    skipped: list[tuple[int, str]] = []
    for number, line, unterminated in _lines(path):
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            event = None
        if not isinstance(event, dict) or "kind" not in event:
            what = "truncated last line" if unterminated else "unreadable line"
            log.warning("%s: skipped %s %d: %.60s", path, what, number, line)
            skipped.append((number, what))
            continue
        if wanted is None or event["kind"] in wanted:
            events.append(event)
    return EventRead(path, events, skipped)
