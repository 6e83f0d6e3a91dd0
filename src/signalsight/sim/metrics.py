"""Run metrics: the paper's (eqs. 9–12) and direct ones read from SUMO.

* ``avg_speed_kmh`` — eq. (9): mean of every vehicle's speed at every sample (every step).
* ``time_lost_per_pass_s`` — eqs. (10)–(12) from that average speed, with the paper's 3-minute lap.

The equations themselves are the pure functions of :mod:`signalsight.traffic.paper_metrics`; this
module samples SUMO and feeds them.
* ``sumo_time_loss_per_pass_s`` — SUMO's own per-vehicle ``timeLoss`` (time lost against driving at
  the desired speed), summed over vehicles and divided by junction passes: the direct measure that
  needs no lap-time approximation.
* ``stops_per_pass`` — halts (speed falling below 0.1 m/s) per pass; ``waiting_time_per_pass_s`` —
  time spent below 0.1 m/s per pass; ``passes`` — stop-line crossings (throughput).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from types import ModuleType

from signalsight.sim.network import SPEED_LIMIT_MS
from signalsight.traffic.paper_metrics import average_speed_kmh, paper_measures

__all__ = [
    "HALT_SPEED_MS",
    "METRIC_ALIASES",
    "PAPER_LAP_TIME_S",
    "MetricsCollector",
    "RunMetrics",
    "metric_key",
]

HALT_SPEED_MS = 0.1  # SUMO's own halting threshold (e.g. lane.getLastStepHaltingNumber)
PAPER_LAP_TIME_S = 180.0  # paper eq. (11): "we define the cycle time as 3 minutes"


@dataclass(frozen=True)
class RunMetrics:
    avg_speed_kmh: float
    time_lost_per_pass_s: float
    total_time_lost_s: float
    average_passes: float
    sumo_time_loss_per_pass_s: float
    stops_per_pass: float
    waiting_time_per_pass_s: float
    passes: int
    passes_per_lane: dict[str, int]
    vehicles: int
    sim_time_s: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class MetricsCollector:
    """Samples every vehicle's speed after each step and reads SUMO's time loss at the end."""

    def __init__(self, sumo: ModuleType, step_s: float) -> None:
        self._sumo = sumo
        self._step_s = step_s
        self._speed_sum = 0.0
        self._samples = 0
        self._halted: set[str] = set()
        self._stops = 0
        self._waiting_s = 0.0

    def sample(self) -> None:
        v = self._sumo.vehicle
        halted_now = set()
        for vid in v.getIDList():
            speed = v.getSpeed(vid)
            self._speed_sum += speed
            self._samples += 1
            if speed < HALT_SPEED_MS:
                halted_now.add(vid)
        self._stops += len(halted_now - self._halted)
        self._waiting_s += len(halted_now) * self._step_s
        self._halted = halted_now

    def finish(
        self, *, passes: int, passes_per_lane: dict[str, int], duration_s: float
    ) -> RunMetrics:
        v = self._sumo.vehicle
        ids = v.getIDList()
        time_loss = sum(v.getTimeLoss(vid) for vid in ids)
        avg_kmh = average_speed_kmh(self._speed_sum, self._samples)
        paper = paper_measures(
            avg_kmh, duration_s, speed_limit_kmh=SPEED_LIMIT_MS * 3.6, lap_time_s=PAPER_LAP_TIME_S
        )
        per = max(passes, 1)
        return RunMetrics(
            avg_speed_kmh=avg_kmh,
            time_lost_per_pass_s=paper.time_lost_per_pass_s,
            total_time_lost_s=paper.total_time_lost_s,
            average_passes=paper.average_passes,
            sumo_time_loss_per_pass_s=time_loss / per,
            stops_per_pass=self._stops / per,
            waiting_time_per_pass_s=self._waiting_s / per,
            passes=passes,
            passes_per_lane=dict(passes_per_lane),
            vehicles=len(ids),
            sim_time_s=duration_s,
        )


METRIC_ALIASES = {"resco-delay": "resco_delay_s"}


def metric_key(metric: str | None) -> str | None:
    """The row key ``--metric`` names (an alias such as ``resco-delay``, or the key itself).

    >>> metric_key("resco-delay"), metric_key("mean_stops"), metric_key(None)
    ('resco_delay_s', 'mean_stops', None)
    """
    return None if metric is None else METRIC_ALIASES.get(metric, metric)
