"""What a sensor reports: vehicle counts per approach lane since its last read, and what it sees
at the read: vehicles in view per lane and the time since a vehicle was last over each lane's
detection zone.

The ``Sensor`` contract is shared by the SUMO ground-truth sensor and (later) the vision sensor, so
it lives here, below both ``control`` and ``vision``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, runtime_checkable

__all__ = ["Measurements", "PendingCounts", "Sensor"]


@dataclass(frozen=True)
class Measurements:
    """Counts of vehicles that crossed each approach lane's stop line in ``(since_s, t_s]``.

    Attributes:
        t_s: time of the read (simulation or monotonic clock seconds).
        since_s: time of the previous read (``t_s`` of the first read is its own start).
        counts: vehicles counted per lane id.
        queue_veh: vehicles in view at ``t_s`` per lane id — on an approach lane within the
            camera's view upstream of the stop line, on an exit lane within that distance after
            the junction (the max-pressure controller's queues); lanes not seen are absent.
        gap_s: per approach lane, seconds since a vehicle was last over the lane's detection
            zone (0 while one is on it; a virtual induction loop for gap-based actuation).
    """

    t_s: float
    since_s: float
    counts: Mapping[str, int] = field(default_factory=dict)
    queue_veh: Mapping[str, int] = field(default_factory=dict)
    gap_s: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.t_s < self.since_s:
            raise ValueError(
                f"a measurement interval cannot run backwards, got since {self.since_s} s "
                f"to {self.t_s} s"
            )
        for lane, count in self.counts.items():
            if not isinstance(count, int) or isinstance(count, bool) or count < 0:
                raise ValueError(f"count of lane {lane!r} must be an integer >= 0, got {count!r}")
        for lane, n in self.queue_veh.items():
            if not isinstance(n, int) or isinstance(n, bool) or n < 0:
                raise ValueError(f"queue of lane {lane!r} must be an integer >= 0, got {n!r}")
        for lane, gap in self.gap_s.items():
            if not isinstance(gap, (int, float)) or isinstance(gap, bool) or not gap >= 0:
                raise ValueError(f"gap of lane {lane!r} must be >= 0 s, got {gap!r}")
        object.__setattr__(self, "counts", MappingProxyType(dict(self.counts)))
        object.__setattr__(self, "queue_veh", MappingProxyType(dict(self.queue_veh)))
        object.__setattr__(self, "gap_s", MappingProxyType(dict(self.gap_s)))

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class PendingCounts:
    """What a counting sensor holds between reads: counts per lane since the last read, the
    running totals, and the time of the last read. Both the truth and the vision sensor use it.

    >>> p = PendingCounts(["a", "b"])
    >>> p.add("a", 2)
    >>> m = p.take(1.0)
    >>> dict(m.counts), p.totals
    ({'a': 2, 'b': 0}, {'a': 2, 'b': 0})
    """

    def __init__(self, lanes: Iterable[str]) -> None:
        self.lanes = tuple(lanes)
        self.reset()

    def reset(self) -> None:
        self._pending = dict.fromkeys(self.lanes, 0)
        self.totals = dict.fromkeys(self.lanes, 0)
        self._last_read_s: float | None = None

    def add(self, lane: str, n: int) -> None:
        self._pending[lane] += n
        self.totals[lane] += n

    def take(
        self,
        t_s: float,
        *,
        queue_veh: Mapping[str, int] | None = None,
        gap_s: Mapping[str, float] | None = None,
    ) -> Measurements:
        """The counts since the previous take (the first take's interval is empty), with the
        sensor's view at ``t_s``."""
        since = t_s if self._last_read_s is None else self._last_read_s
        m = Measurements(
            t_s=t_s,
            since_s=since,
            counts=self._pending,
            queue_veh=queue_veh or {},
            gap_s=gap_s or {},
        )
        self._pending = dict.fromkeys(self.lanes, 0)
        self._last_read_s = t_s
        return m


@runtime_checkable
class Sensor(Protocol):
    """Anything that counts vehicles at the stop lines: ``read(t_s)`` and ``reset()``."""

    def read(self, t_s: float) -> Measurements:  # pragma: no cover - protocol
        ...

    def reset(self) -> None:  # pragma: no cover - protocol
        ...
