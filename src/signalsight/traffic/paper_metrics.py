"""The paper's performance measures, eqs. (9)–(12).

The paper derives time lost from average speed: vehicles only slow at the junction, so the share of
time "missing" from free driving is time lost (eq. 10); dividing the remaining time by a fixed lap
time of 3 minutes gives junction passes (eq. 11) and their ratio the time lost per pass (eq. 12).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PaperMeasures", "average_passes", "paper_measures", "total_time_lost_s"]


def total_time_lost_s(avg_speed_kmh: float, speed_limit_kmh: float, sim_time_s: float) -> float:
    """Eq. (10): ``(speed limit − avg speed) / speed limit × simulation time``.

    >>> round(total_time_lost_s(54.0, 60.0, 600.0), 6)
    60.0
    """
    if not speed_limit_kmh > 0:
        raise ValueError(f"speed limit must be > 0 km/h, got {speed_limit_kmh}")
    return (speed_limit_kmh - avg_speed_kmh) / speed_limit_kmh * sim_time_s


def average_passes(sim_time_s: float, time_lost_s: float, lap_time_s: float) -> float:
    """Eq. (11): ``(simulation time − total time lost) / lap ("cycle") time``.

    >>> average_passes(900.0, 0.0, 180.0)
    5.0
    """
    if not lap_time_s > 0:
        raise ValueError(f"lap time must be > 0 s, got {lap_time_s}")
    return (sim_time_s - time_lost_s) / lap_time_s


@dataclass(frozen=True)
class PaperMeasures:
    total_time_lost_s: float
    average_passes: float
    time_lost_per_pass_s: float


def paper_measures(
    avg_speed_kmh: float,
    sim_time_s: float,
    *,
    speed_limit_kmh: float = 60.0,
    lap_time_s: float = 180.0,
) -> PaperMeasures:
    """Eqs. (10)–(12) from an average speed (eq. 9) and a simulation length.

    Eq. (12): average time lost per pass = total time lost / average passes.

    >>> m = paper_measures(53.704, 15.2 * 60)
    >>> round(m.time_lost_per_pass_s, 1)
    21.1
    """
    lost = total_time_lost_s(avg_speed_kmh, speed_limit_kmh, sim_time_s)
    passes = average_passes(sim_time_s, lost, lap_time_s)
    if passes <= 0:
        raise ValueError(
            f"eq. (11) gives {passes:.3f} passes for average speed {avg_speed_kmh} km/h: "
            "the lap-time approximation breaks down"
        )
    return PaperMeasures(lost, passes, lost / passes)
