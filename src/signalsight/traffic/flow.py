"""Real-time flow: vehicles counted over a time window, the paper's eq. (4).

The paper's window for a road runs from the start of its amber to the end of its next green
(Sec. III-C, Fig. "definition of a time length"). Amber starts the instant green ends, so one
road's windows are back to back: each closes at a green end and the next opens there.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = ["LaneWindow", "WindowFlow", "window_flow_veh_s"]


def window_flow_veh_s(count: int, duration_s: float) -> float:
    """Flow over a window, eq. (4): vehicles passed / window length.

    >>> window_flow_veh_s(9, 60.0)
    0.15
    """
    if not duration_s > 0:
        raise ValueError(f"a flow window must last > 0 s, got {duration_s}")
    if count < 0:
        raise ValueError(f"a vehicle count must be >= 0, got {count}")
    return count / duration_s


@dataclass(frozen=True)
class WindowFlow:
    """One closed window: per-lane counts, duration and flows."""

    start_s: float
    end_s: float
    counts: dict[str, int]

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    def flows_veh_s(self) -> dict[str, float]:
        return {lane: window_flow_veh_s(c, self.duration_s) for lane, c in self.counts.items()}

    def max_flow_veh_s(self) -> float:
        """The road's flow: the larger of its lanes' flows (paper Sec. III-D)."""
        flows = self.flows_veh_s()
        return max(flows.values()) if flows else 0.0


class LaneWindow:
    """Accumulates counts for a set of lanes between window marks.

    ``open(t)`` starts a window; ``add(counts)`` adds counts; ``close(t)`` returns the
    :class:`WindowFlow` and opens the next window at ``t``.
    """

    def __init__(self, lanes: Iterable[str]) -> None:
        self._lanes = tuple(lanes)
        if not self._lanes:
            raise ValueError("a flow window needs at least one lane, got none")
        self._start_s: float | None = None
        self._counts = dict.fromkeys(self._lanes, 0)

    @property
    def is_open(self) -> bool:
        return self._start_s is not None

    def reset(self) -> None:
        self._start_s = None
        self._counts = dict.fromkeys(self._lanes, 0)

    def open(self, t_s: float) -> None:
        self._start_s = t_s
        self._counts = dict.fromkeys(self._lanes, 0)

    def add(self, counts: Mapping[str, int]) -> None:
        if self._start_s is None:
            return
        for lane in self._lanes:
            self._counts[lane] += counts.get(lane, 0)

    def close(self, t_s: float) -> WindowFlow | None:
        """Close the open window at ``t_s`` (None if none was open) and open the next one."""
        result = None
        if self._start_s is not None and t_s > self._start_s:
            result = WindowFlow(self._start_s, t_s, dict(self._counts))
        self.open(t_s)
        return result
