"""What the health monitor takes from a raw sensor reading: a count checked against what a lane
can carry, and the sensor's view (queues, gaps, approaches) without the lanes it excluded."""

from __future__ import annotations

import math

from signalsight.traffic.measurements import LaneApproach

__all__ = ["check_count", "sensor_view"]


def sensor_view(
    raw: object, excluded: set[str]
) -> tuple[dict[str, int], dict[str, float], dict[str, LaneApproach]]:
    """The sensor's queues, gaps and approach views, without the excluded lanes' (malformed
    values dropped)."""
    queue: dict[str, int] = {}
    for lane, n in (getattr(raw, "queue_veh", None) or {}).items():
        if lane not in excluded and isinstance(n, int) and not isinstance(n, bool) and n >= 0:
            queue[lane] = n
    gap: dict[str, float] = {}
    for lane, g in (getattr(raw, "gap_s", None) or {}).items():
        ok = isinstance(g, (int, float)) and not isinstance(g, bool) and g >= 0
        if lane not in excluded and ok:
            gap[lane] = float(g)
    approach = {
        lane: a
        for lane, a in (getattr(raw, "approach", None) or {}).items()
        if lane not in excluded and isinstance(a, LaneApproach)
    }
    return queue, gap, approach


def check_count(value: object, max_count: float) -> tuple[int | None, str | None]:
    """A raw count as an integer, or ``None`` and why it is rejected.

    >>> check_count(3, 10), check_count(2.0, 10)[0], check_count("3", 10)
    ((3, None), 2, (None, "expected an integer count, got '3'"))
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None, f"expected an integer count, got {value!r}"
    if isinstance(value, float):
        if not math.isfinite(value) or value != int(value):
            return None, f"expected an integer count, got {value!r}"
        value = int(value)
    if value < 0:
        return None, f"expected a count >= 0, got {value}"
    if value > max_count:
        return (
            None,
            f"count {value} is above saturation flow for the interval (max {max_count:.1f})",
        )
    return int(value), None
