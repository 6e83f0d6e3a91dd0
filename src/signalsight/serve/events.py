"""The service's events: into the store and onto the live stream (numbered updates)."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

from signalsight.serve.store import Store

__all__ = ["Broadcaster", "LiveEventLog"]


class Broadcaster:
    """The updates of the event stream, numbered, the newest ``keep`` kept for late readers.

    >>> b = Broadcaster(keep=2)
    >>> for k in range(3):
    ...     _ = b.publish("event", {"k": k})
    >>> [seq for seq, _, _ in b.since(0)], b.oldest
    ([2, 3], 2)
    """

    def __init__(self, keep: int = 5000) -> None:
        self._items: deque[tuple[int, str, dict[str, Any]]] = deque(maxlen=keep)
        self._seq = 0
        self._lock = threading.Lock()

    def publish(self, kind: str, data: dict[str, Any]) -> int:
        with self._lock:
            self._seq += 1
            self._items.append((self._seq, kind, data))
            return self._seq

    @property
    def last(self) -> int:
        return self._seq

    @property
    def oldest(self) -> int:
        with self._lock:
            return self._items[0][0] if self._items else self._seq + 1

    def since(self, seq: int) -> list[tuple[int, str, dict[str, Any]]]:
        """Updates numbered after ``seq``, oldest first."""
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
