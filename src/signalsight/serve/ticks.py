"""How long the control loop's ticks take: a histogram of every tick of a run, read as
percentiles (what ``/api/v1/state`` shows under ``control.tick_ms``, and what the soak benchmark
holds to its 50 ms p99)."""

from __future__ import annotations

import math

__all__ = ["TickTimes"]


class TickTimes:
    """Every tick's duration in bins of ``bin_ms`` up to ``top_ms`` (longer ones in the last bin,
    their exact maximum kept): O(1) to add, O(bins) to read, flat in memory however long it runs.

    >>> t = TickTimes()
    >>> for ms in [1.0] * 98 + [30.0, 80.0]:
    ...     t.add(ms / 1000)
    >>> t.summary()
    {'n': 100, 'p50_ms': 1.5, 'p99_ms': 30.5, 'max_ms': 80.0}
    """

    def __init__(self, bin_ms: float = 1.0, top_ms: float = 2000.0) -> None:
        self.bin_ms = bin_ms
        self._bins = [0] * (int(top_ms / bin_ms) + 1)
        self.n = 0
        self.max_ms = 0.0

    def add(self, seconds: float) -> None:
        ms = seconds * 1000.0
        self._bins[min(int(ms / self.bin_ms), len(self._bins) - 1)] += 1
        self.n += 1
        self.max_ms = max(self.max_ms, ms)

    def percentile(self, q: float) -> float:
        """The ``q`` (0..100) percentile, nearest rank, as its bin's middle (``nan``: no tick)."""
        if self.n == 0:
            return math.nan
        rank = max(math.ceil(q / 100.0 * self.n), 1)
        seen = 0
        for i, c in enumerate(self._bins):
            seen += c
            if seen >= rank:
                return min((i + 0.5) * self.bin_ms, self.max_ms)
        return self.max_ms  # pragma: no cover - the bins hold all n

    def summary(self) -> dict[str, float | int | None]:
        if self.n == 0:
            return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None}
        return {
            "n": self.n,
            "p50_ms": round(self.percentile(50), 2),
            "p99_ms": round(self.percentile(99), 2),
            "max_ms": round(self.max_ms, 2),
        }
