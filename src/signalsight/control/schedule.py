"""The look-ahead controller's model of the next greens: vehicles in view as jobs with arrival
times, a schedule of stage windows, and the delay the vehicles in view would suffer under it.

This is the queue model of schedule-driven control (Xie, Smith and Barlow, "Schedule-driven
intersection control", ICAPS 2012, Sec. 3): each vehicle in view is a job that arrives at the stop
line at a known time (0 for a queued vehicle, its distance over its speed for a moving one); in a
green window of a stage that serves its lane, the lane discharges its jobs in arrival order, one
per saturation headway, the first of a queue after a start-up lost time. A job's delay is its
departure minus its arrival. We write this by hand because it is the controller: it is small,
pure, and tested on hand-worked cases.

>>> w = [Window(0.0, 10.0, continuing=True)]
>>> lane_delay([0.0, 0.0, 5.0], w, headway_s=2.0, start_lost_s=2.0, end_s=10.0)
(2.0, 3)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["UNSERVED_PENALTY_S", "Window", "lane_clear_s", "lane_delay"]

UNSERVED_PENALTY_S = 30.0  # a job not served within the schedule waits at least this much more


@dataclass(frozen=True)
class Window:
    """A green of a lane, in seconds from now; ``continuing``: the lane is green now and stays
    green (no start-up lost time)."""

    start_s: float
    end_s: float
    continuing: bool = False


def lane_delay(
    arrivals_s: Sequence[float],
    windows: Sequence[Window],
    *,
    headway_s: float,
    start_lost_s: float,
    end_s: float,
    stop_s: float = 0.0,
) -> tuple[float, int]:
    """Total delay of a lane's jobs (sorted arrival times) under its green ``windows``, and how
    many are served. A job not served by the last window waits until ``end_s`` and then
    :data:`UNSERVED_PENALTY_S` more, plus one headway per job ahead of it. A moving job (arrival
    > 0) that has to wait also costs ``stop_s``: the time lost braking to a halt and pulling away.

    >>> lane_delay([0.0, 1.0], [Window(4.0, 20.0)], headway_s=2.0, start_lost_s=2.0, end_s=20.0)
    (13.0, 2)
    >>> lane_delay([0.0], [], headway_s=2.0, start_lost_s=2.0, end_s=20.0)
    (50.0, 0)
    """
    total = 0.0
    i = 0
    n = len(arrivals_s)
    for w in windows:
        free = w.start_s if w.continuing else w.start_s + start_lost_s
        while i < n:
            a = arrivals_s[i]
            d = a if a > free else free
            if d > w.end_s:
                break
            total += d - a
            if stop_s and a > 0 and d - a > 0.5:
                total += stop_s
            free = d + headway_s
            i += 1
        if i == n:
            return total, n
    served = i
    for rank, a in enumerate(arrivals_s[i:]):
        total += max(end_s - a, 0.0) + UNSERVED_PENALTY_S + rank * headway_s
        if a > 0:
            total += stop_s
    return total, served


def lane_clear_s(
    arrivals_s: Sequence[float], start_s: float, *, headway_s: float, start_lost_s: float
) -> float:
    """When a green starting at ``start_s`` (not continuing) has discharged every job: the last
    departure plus one headway (``start_s`` for a lane without jobs).

    >>> lane_clear_s([0.0, 0.0, 9.0], 3.0, headway_s=2.0, start_lost_s=2.0)
    11.0
    """
    if not arrivals_s:
        return start_s
    free = start_s + start_lost_s
    d = free
    for a in arrivals_s:
        d = a if a > free else free
        free = d + headway_s
    return d + headway_s
