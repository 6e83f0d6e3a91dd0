"""The service's events: into the store and onto the live stream (numbered updates)."""

from __future__ import annotations

import json
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from signalsight.serve.store import Store

__all__ = ["Broadcaster", "LiveEventLog"]


class Broadcaster:
    """The updates of the event stream, numbered; the newest kept for late readers (a client
    resuming with ``Last-Event-ID``), at most ``keep`` of them and ``keep_bytes`` of their text.
    Each is kept as the JSON text the stream sends: 1.5 kB for a ``state`` update, where its dict
    took 10 kB. The earlier buffer of 5000 dicts (up to 50 MB) was what grew the service's memory
    by 0.6 MB a simulated minute while it filled.

    >>> b = Broadcaster(keep=2)
    >>> for k in range(3):
    ...     _ = b.publish("event", {"k": k})
    >>> [(seq, text) for seq, _, text in b.since(0)], b.oldest
    ([(2, '{"k":1}'), (3, '{"k":2}')], 2)
    """

    def __init__(self, keep: int = 1000, keep_bytes: int = 2_000_000) -> None:
        self._items: deque[tuple[int, str, str]] = deque()
        self.keep = keep
        self.keep_bytes = keep_bytes
        self._bytes = 0
        self._seq = 0
        self._lock = threading.Lock()
        # called with each update as it is numbered (the control process sends them on)
        self.listener: Callable[[int, str, str], None] | None = None

    def publish(self, kind: str, data: dict[str, Any]) -> int:
        text = json.dumps(data, separators=(",", ":"))
        with self._lock:
            self._seq += 1
            seq = self._seq
            self._append(seq, kind, text)
        if self.listener is not None:
            self.listener(seq, kind, text)
        return seq

    def put(self, seq: int, kind: str, text: str) -> None:
        """An update numbered elsewhere (the control process's), kept under its number."""
        with self._lock:
            if seq <= self._seq:
                return  # already here
            self._seq = seq
            self._append(seq, kind, text)

    def _append(self, seq: int, kind: str, text: str) -> None:
        self._items.append((seq, kind, text))
        self._bytes += len(text)
        while len(self._items) > self.keep or (
            self._bytes > self.keep_bytes and len(self._items) > 1
        ):
            self._bytes -= len(self._items.popleft()[2])

    @property
    def last(self) -> int:
        return self._seq

    @property
    def oldest(self) -> int:
        with self._lock:
            return self._items[0][0] if self._items else self._seq + 1

    def since(self, seq: int) -> list[tuple[int, str, str]]:
        """Updates numbered after ``seq`` (number, kind, JSON text), oldest first."""
        with self._lock:
            if not self._items or self._items[-1][0] <= seq:
                return []
            return [item for item in self._items if item[0] > seq]


class LiveEventLog:
    """The :class:`~signalsight.control.eventlog.EventLog` of the service: each event into the
    store and onto the stream. Per-tick ``count`` events are left out: counts are stored per
    interval."""

    def __init__(self, store: Store, broadcaster: Broadcaster) -> None:
        self.store = store
        self.broadcaster = broadcaster
        self.run_id = 0

    def write(self, kind: str, t_s: float, **fields: Any) -> None:
        if kind == "count":
            return
        record = self.store.add_event(self.run_id, kind, t_s, fields)
        self.broadcaster.publish("event", record)
