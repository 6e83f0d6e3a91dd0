"""The paper's performance measures, eqs. (9)–(12), and its counting accuracy.

The paper derives time lost from average speed (eq. 9): vehicles only slow at the junction, so the
share of time "missing" from free driving is time lost (eq. 10); dividing the remaining time by a
fixed lap time of 3 minutes gives junction passes (eq. 11) and their ratio the time lost per pass
(eq. 12). :func:`counting_accuracy` scores the vision counts against the truth.

Each is a pure function of numbers; :mod:`signalsight.sim.metrics` feeds them from SUMO.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "PaperMeasures",
    "average_passes",
    "average_speed_kmh",
    "counting_accuracy",
    "paper_measures",
    "time_lost_per_pass_s",
    "total_time_lost_s",
]


def average_speed_kmh(speed_sum_m_s: float, samples: int) -> float:
    """Eq. (9): the mean of every vehicle's speed at every sample, ``Σ v / N``, in km/h.

    ``speed_sum_m_s`` is the sum of the sampled speeds (m/s), ``samples`` how many there were
    (one per vehicle per sample); ``0.0`` where nothing was sampled.

    >>> average_speed_kmh(30.0, 2)  # one car at 10 m/s, one at 20 m/s
    54.0
    >>> average_speed_kmh(0.0, 0)
    0.0
    """
    if samples < 0:
        raise ValueError(f"samples must be >= 0, got {samples}")
    return speed_sum_m_s / samples * 3.6 if samples else 0.0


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


def time_lost_per_pass_s(total_time_lost_s: float, average_passes: float) -> float:
    """Eq. (12): average time lost per pass = total time lost (eq. 10) / average passes (eq. 11).

    >>> time_lost_per_pass_s(60.0, 3.0)  # 54 km/h for 10 min: 60 s lost over 3 passes
    20.0
    """
    if not average_passes > 0:
        raise ValueError(f"average passes must be > 0, got {average_passes}")
    return total_time_lost_s / average_passes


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
    return PaperMeasures(lost, passes, time_lost_per_pass_s(lost, passes))


def counting_accuracy(
    counted: dict[str, int], true: dict[str, int]
) -> tuple[float | None, dict[str, float | None]]:
    """The paper's counting accuracy, ``1 − |counted − true| / true``, overall and per lane.

    Overall it is ``1 − Σ|counted − true| / Σ true`` (over- and under-counts in different lanes
    do not cancel). ``None`` where nothing passed.

    >>> counting_accuracy({"a": 99, "b": 50}, {"a": 100, "b": 50})
    (0.9933333333333333, {'a': 0.99, 'b': 1.0})
    """
    per_lane: dict[str, float | None] = {}
    errors = 0
    total = 0
    for lane, n_true in true.items():
        n = counted.get(lane, 0)
        per_lane[lane] = 1.0 - abs(n - n_true) / n_true if n_true > 0 else None
        errors += abs(n - n_true)
        total += n_true
    return (1.0 - errors / total if total > 0 else None), per_lane
