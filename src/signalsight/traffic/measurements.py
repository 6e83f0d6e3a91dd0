"""What a sensor reports: vehicle counts per approach lane since its last read, and what it sees
at the read: vehicles in view per lane and the time since a vehicle was last over each lane's
detection zone.

The ``Sensor`` contract is shared by the SUMO ground-truth sensor and (later) the vision sensor, so
it lives here, below both ``control`` and ``vision``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, runtime_checkable

__all__ = [
    "HALT_SPEED_M_S",
    "STOP_ZONE_M",
    "Approaching",
    "LaneApproach",
    "Measurements",
    "PendingCounts",
    "Sensor",
]

HALT_SPEED_M_S = 1.0  # slower than this, a vehicle in view is in the queue (both sensors)
STOP_ZONE_M = 6.0  # the zone before the stop line whose occupancy is reported


@dataclass(frozen=True)
class Approaching:
    """A moving vehicle in view of an approach lane.

    Attributes:
        distance_m: from its front to the stop line, metres (>= 0).
        speed_m_s: its speed towards the stop line, m/s (>= ``HALT_SPEED_M_S``).

    >>> Approaching(30.0, 10.0).eta_s
    3.0
    """

    distance_m: float
    speed_m_s: float

    @property
    def eta_s(self) -> float:
        """Estimated arrival at the stop line at the current speed, seconds from the read."""
        return self.distance_m / max(self.speed_m_s, HALT_SPEED_M_S)


@dataclass(frozen=True)
class LaneApproach:
    """What a camera (or the truth sensor) sees of one approach lane at a read.

    Attributes:
        halted_veh: vehicles in view slower than ``HALT_SPEED_M_S`` (the queue).
        queue_m: from the stop line to the far end of the last halted vehicle's position, metres
            (0 without a queue).
        approaching: the moving vehicles in view, nearest first.
        occupancy: fraction of the interval since the previous read during which a vehicle was
            within ``STOP_ZONE_M`` of the stop line (0..1).
        since_crossing_s: seconds since a vehicle last crossed the stop line (``inf``: none yet).
        stopped_veh: vehicles in view that have stopped on their way (queued, or pulling away
            from the queue), as RESCO's max-pressure counts a lane's queue; ``None``: the sensor
            cannot tell (the truth sensor can; the cameras give ``halted_veh`` instead).
    """

    halted_veh: int = 0
    queue_m: float = 0.0
    approaching: tuple[Approaching, ...] = ()
    occupancy: float = 0.0
    since_crossing_s: float = math.inf
    stopped_veh: int | None = None

    def __post_init__(self) -> None:
        if isinstance(self.halted_veh, bool) or not isinstance(self.halted_veh, int):
            raise ValueError(f"halted_veh must be an integer >= 0, got {self.halted_veh!r}")
        if self.halted_veh < 0 or not self.queue_m >= 0:
            raise ValueError(
                f"queue must be >= 0, got {self.halted_veh} vehicles over {self.queue_m} m"
            )
        if not 0.0 <= self.occupancy <= 1.0:
            raise ValueError(f"occupancy must be in [0, 1], got {self.occupancy!r}")
        if not self.since_crossing_s >= 0:
            raise ValueError(f"since_crossing_s must be >= 0, got {self.since_crossing_s!r}")

    @property
    def etas_s(self) -> tuple[float, ...]:
        return tuple(a.eta_s for a in self.approaching)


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
        approach: per approach lane in view, its queue, approaching vehicles, stop-zone
            occupancy and time since the last crossing (:class:`LaneApproach`).
    """

    t_s: float
    since_s: float
    counts: Mapping[str, int] = field(default_factory=dict)
    queue_veh: Mapping[str, int] = field(default_factory=dict)
    gap_s: Mapping[str, float] = field(default_factory=dict)
    approach: Mapping[str, LaneApproach] = field(default_factory=dict)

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
        object.__setattr__(self, "approach", MappingProxyType(dict(self.approach)))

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
        approach: Mapping[str, LaneApproach] | None = None,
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
            approach=approach or {},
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
