"""The service's durable store: runs, counts per interval, plans and events in SQLite.

Why SQLite here, where the batch runs log JSON lines (:mod:`signalsight.control.eventlog`): the
service must answer history queries (page through intervals, plans and events, newest last) while
it writes, from several threads, and survive being killed. SQLite in WAL mode gives both: readers
never block the writer, and a committed transaction survives a killed process (``synchronous =
NORMAL`` loses committed transactions only on a power cut; ``durable=True`` syncs every commit).

What is written when:

* an **interval** (counts per lane over ``interval_s`` of control time) is one transaction when it
  closes, with the hi-res log's events of that interval (``hires``: Indiana enumerations,
  :mod:`signalsight.control.hires`) — a crash loses at most the interval in progress;
* a **plan** (a controller's new greens, an operator's fixed plan) and an **event** are committed
  as they happen.

:class:`Store` is the interface (a server database can come later behind it); :class:`SqliteStore`
is the embedded default.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import sqlite3
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple, Protocol

__all__ = ["HIRES_MAX", "PAGE_MAX", "HiResRow", "SqliteStore", "Store"]

PAGE_MAX = 1000  # the most rows one history page returns
HIRES_MAX = 1_000_000  # the most hi-res events one read returns

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    run_id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_utc TEXT NOT NULL,
    info TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS intervals (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL,
    start_s REAL NOT NULL,
    end_s REAL NOT NULL,
    counts TEXT NOT NULL,
    flows_veh_h TEXT NOT NULL,
    excluded TEXT NOT NULL,
    wall_utc TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS plans (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL,
    t_s REAL NOT NULL,
    greens_s TEXT NOT NULL,
    source TEXT NOT NULL,
    detail TEXT NOT NULL,
    wall_utc TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS events (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL,
    t_s REAL,
    kind TEXT NOT NULL,
    fields TEXT NOT NULL,
    wall_utc TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS hires (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    run_id INTEGER NOT NULL,
    timestamp TEXT NOT NULL,
    device_id INTEGER NOT NULL,
    event_id INTEGER NOT NULL,
    parameter INTEGER NOT NULL,
    t_s REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS hires_timestamp ON hires (timestamp);
"""


class HiResRow(NamedTuple):
    """One event of the hi-res log.

    Attributes:
        timestamp: ``YYYY-MM-DD HH:MM:SS.f``, UTC, to the tenth of a second (as controllers log
            it, and as ``atspm`` reads it).
        device_id: the controller's ``DeviceId``.
        event_id: the Indiana event code (:class:`~signalsight.control.hires.Code`).
        parameter: its phase or detector channel.
        t_s: the control clock's seconds.
    """

    timestamp: str
    device_id: int
    event_id: int
    parameter: int
    t_s: float


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="milliseconds")


def _json(value: Any) -> str:
    from signalsight.control.eventlog import _jsonable

    return json.dumps(_jsonable(value), separators=(",", ":"))


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


class Store(Protocol):
    """Where the service keeps what it must not lose."""

    def start_run(self, info: Mapping[str, Any]) -> int: ...  # pragma: no cover - protocol

    def add_interval(
        self,
        run_id: int,
        start_s: float,
        end_s: float,
        counts: Mapping[str, int],
        excluded: list[str],
        hires: Sequence[HiResRow] = (),
    ) -> dict[str, Any]: ...  # pragma: no cover - protocol

    def add_plan(
        self, run_id: int, t_s: float, greens_s: list[float], source: str, detail: Mapping[str, Any]
    ) -> dict[str, Any]: ...  # pragma: no cover - protocol

    def add_event(
        self, run_id: int, kind: str, t_s: float | None, fields: Mapping[str, Any]
    ) -> dict[str, Any]: ...  # pragma: no cover - protocol

    def intervals(
        self, *, before: int | None = None, limit: int = 100, run_id: int | None = None
    ) -> list[dict[str, Any]]: ...  # pragma: no cover - protocol

    def plans(
        self, *, before: int | None = None, limit: int = 100
    ) -> list[dict[str, Any]]: ...  # pragma: no cover - protocol

    def events(
        self, *, after: int | None = None, before: int | None = None, limit: int = 100
    ) -> list[dict[str, Any]]: ...  # pragma: no cover - protocol

    def hires_events(
        self, *, since: str | None = None, until: str | None = None, limit: int = 100_000
    ) -> list[HiResRow]: ...  # pragma: no cover - protocol

    def runs(self) -> list[dict[str, Any]]: ...  # pragma: no cover - protocol

    def close(self) -> None: ...  # pragma: no cover - protocol


class SqliteStore:
    """The embedded store: one SQLite file in WAL mode, shared by the engine and the API threads.

    Args:
        path: the database file (created with its folder); ``":memory:"`` for tests.
        durable: ``synchronous = FULL`` (every commit survives a power cut) instead of
            ``NORMAL`` (every commit survives a killed process).

    Raises:
        ValueError: the file is not a signalsight database (or not SQLite at all).
    """

    def __init__(self, path: str | Path, *, durable: bool = False) -> None:
        self.path = str(path)
        if self.path != ":memory:":
            Path(self.path).parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        try:
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={'FULL' if durable else 'NORMAL'}")
            self._db.execute("PRAGMA busy_timeout=5000")
            self._db.executescript(_SCHEMA)
        except sqlite3.DatabaseError as exc:
            raise ValueError(f"--db {self.path}: expected a SQLite database, got: {exc}") from None

    # -- writes (each its own transaction) ---------------------------------------------------
    def _insert(self, sql: str, args: tuple[Any, ...]) -> int:
        with self._lock:
            cur = self._db.execute(sql, args)
            return int(cur.lastrowid or 0)

    def start_run(self, info: Mapping[str, Any]) -> int:
        return self._insert(
            "INSERT INTO runs (started_utc, info) VALUES (?, ?)", (_now(), _json(info))
        )

    def add_interval(
        self,
        run_id: int,
        start_s: float,
        end_s: float,
        counts: Mapping[str, int],
        excluded: list[str],
        hires: Sequence[HiResRow] = (),
    ) -> dict[str, Any]:
        """Store an interval's counts and the hi-res events of the interval (one transaction)."""
        if not end_s > start_s:
            raise ValueError(f"an interval must end after it starts, got {start_s} .. {end_s} s")
        span_h = (end_s - start_s) / 3600.0
        flows = {lane: round(n / span_h, 1) for lane, n in counts.items()}
        wall = _now()
        with self._lock:
            self._db.execute("BEGIN")
            try:
                cur = self._db.execute(
                    "INSERT INTO intervals (run_id, start_s, end_s, counts, flows_veh_h, "
                    "excluded, wall_utc) VALUES (?, ?, ?, ?, ?, ?, ?)",
                    (
                        run_id,
                        start_s,
                        end_s,
                        _json(counts),
                        _json(flows),
                        _json(sorted(excluded)),
                        wall,
                    ),
                )
                self._db.executemany(
                    "INSERT INTO hires (run_id, timestamp, device_id, event_id, parameter, t_s) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    [(run_id, *row) for row in hires],
                )
                self._db.execute("COMMIT")
            except BaseException:
                self._db.execute("ROLLBACK")
                raise
            seq = int(cur.lastrowid or 0)
        return {
            "seq": seq,
            "run_id": run_id,
            "start_s": start_s,
            "end_s": end_s,
            "counts": dict(counts),
            "flows_veh_h": flows,
            "excluded": sorted(excluded),
            "wall_utc": wall,
        }

    def add_plan(
        self, run_id: int, t_s: float, greens_s: list[float], source: str, detail: Mapping[str, Any]
    ) -> dict[str, Any]:
        wall = _now()
        seq = self._insert(
            "INSERT INTO plans (run_id, t_s, greens_s, source, detail, wall_utc) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (run_id, t_s, _json(greens_s), source, _json(detail), wall),
        )
        return {
            "seq": seq,
            "run_id": run_id,
            "t_s": t_s,
            "greens_s": list(greens_s),
            "source": source,
            "detail": json.loads(_json(detail)),
            "wall_utc": wall,
        }

    def add_event(
        self, run_id: int, kind: str, t_s: float | None, fields: Mapping[str, Any]
    ) -> dict[str, Any]:
        wall = _now()
        t = None if t_s is None else _finite(float(t_s))
        seq = self._insert(
            "INSERT INTO events (run_id, t_s, kind, fields, wall_utc) VALUES (?, ?, ?, ?, ?)",
            (run_id, t, kind, _json(fields), wall),
        )
        return {
            "seq": seq,
            "run_id": run_id,
            "t_s": t,
            "kind": kind,
            "wall_utc": wall,
            **json.loads(_json(fields)),
        }

    # -- reads (pages, newest last) ------------------------------------------------------------
    def _rows(self, sql: str, args: tuple[Any, ...]) -> list[dict[str, Any]]:
        with self._lock:
            cur = self._db.execute(sql, args)
            names = [d[0] for d in cur.description]
            return [dict(zip(names, row, strict=True)) for row in cur.fetchall()]

    @staticmethod
    def _page(limit: int) -> int:
        return max(1, min(int(limit), PAGE_MAX))

    def intervals(
        self, *, before: int | None = None, limit: int = 100, run_id: int | None = None
    ) -> list[dict[str, Any]]:
        """Up to ``limit`` intervals with ``seq < before`` (the newest when ``None``), oldest
        first."""
        where, args = ["seq < ?"], [before if before is not None else 2**62]
        if run_id is not None:
            where.append("run_id = ?")
            args.append(run_id)
        rows = self._rows(
            f"SELECT * FROM intervals WHERE {' AND '.join(where)} ORDER BY seq DESC LIMIT ?",
            (*args, self._page(limit)),
        )
        out = []
        for r in reversed(rows):
            r = dict(r)
            for key in ("counts", "flows_veh_h", "excluded"):
                r[key] = json.loads(r[key])
            out.append(r)
        return out

    def plans(self, *, before: int | None = None, limit: int = 100) -> list[dict[str, Any]]:
        rows = self._rows(
            "SELECT * FROM plans WHERE seq < ? ORDER BY seq DESC LIMIT ?",
            (before if before is not None else 2**62, self._page(limit)),
        )
        out = []
        for r in reversed(rows):
            r = dict(r)
            r["greens_s"] = json.loads(r["greens_s"])
            r["detail"] = json.loads(r["detail"])
            out.append(r)
        return out

    def events(
        self, *, after: int | None = None, before: int | None = None, limit: int = 100
    ) -> list[dict[str, Any]]:
        """Events with ``after < seq < before``, oldest first: the first ``limit`` after
        ``after`` when it is given (following the log), else the newest ``limit``."""
        lo = after if after is not None else -1
        hi = before if before is not None else 2**62
        order = "ASC" if after is not None else "DESC"
        rows = self._rows(
            f"SELECT * FROM events WHERE seq > ? AND seq < ? ORDER BY seq {order} LIMIT ?",
            (lo, hi, self._page(limit)),
        )
        if order == "DESC":
            rows.reverse()
        out = []
        for r in rows:
            fields = json.loads(r.pop("fields"))
            out.append({**r, **{k: v for k, v in fields.items() if k not in r}})
        return out

    def hires_events(
        self, *, since: str | None = None, until: str | None = None, limit: int = 100_000
    ) -> list[HiResRow]:
        """Hi-res events with ``since <= timestamp < until`` (strings of :class:`HiResRow`'s
        format; ``None``: open), oldest first, at most ``limit`` (up to :data:`HIRES_MAX`)."""
        where, args = [], []
        if since is not None:
            where.append("timestamp >= ?")
            args.append(since)
        if until is not None:
            where.append("timestamp < ?")
            args.append(until)
        cond = f"WHERE {' AND '.join(where)}" if where else ""
        with self._lock:
            cur = self._db.execute(
                "SELECT timestamp, device_id, event_id, parameter, t_s FROM hires "
                f"{cond} ORDER BY timestamp, seq LIMIT ?",
                (*args, max(1, min(int(limit), HIRES_MAX))),
            )
            return [HiResRow(*row) for row in cur.fetchall()]

    def runs(self) -> list[dict[str, Any]]:
        rows = self._rows("SELECT * FROM runs ORDER BY run_id", ())
        return [{**r, "info": json.loads(r["info"])} for r in rows]

    def close(self) -> None:
        with self._lock:
            self._db.close()
