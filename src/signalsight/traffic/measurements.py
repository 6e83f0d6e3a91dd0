"""What a sensor reports: vehicle counts per approach lane since its last read.

The ``Sensor`` contract is shared by the SUMO ground-truth sensor and (later) the vision sensor, so
it lives here, below both ``control`` and ``vision``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, runtime_checkable

__all__ = ["Measurements", "Sensor"]


@dataclass(frozen=True)
class Measurements:
    """Counts of vehicles that crossed each approach lane's stop line in ``(since_s, t_s]``.

    Attributes:
        t_s: time of the read (simulation or monotonic clock seconds).
        since_s: time of the previous read (``t_s`` of the first read is its own start).
        counts: vehicles counted per lane id.
    """

    t_s: float
    since_s: float
    counts: Mapping[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.t_s < self.since_s:
            raise ValueError(
                f"a measurement interval cannot run backwards, got since {self.since_s} s "
                f"to {self.t_s} s"
            )
        for lane, count in self.counts.items():
            if not isinstance(count, int) or isinstance(count, bool) or count < 0:
                raise ValueError(f"count of lane {lane!r} must be an integer >= 0, got {count!r}")
        object.__setattr__(self, "counts", MappingProxyType(dict(self.counts)))

    @property
    def total(self) -> int:
        return sum(self.counts.values())


@runtime_checkable
class Sensor(Protocol):
    """Anything that counts vehicles at the stop lines: ``read(t_s)`` and ``reset()``."""

    def read(self, t_s: float) -> Measurements:  # pragma: no cover - protocol
        ...

    def reset(self) -> None:  # pragma: no cover - protocol
        ...
