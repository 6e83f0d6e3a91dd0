"""Per-vehicle metrics of a junction run, from SUMO's own trip records.

SUMO writes a ``<tripinfo>`` per vehicle (``--tripinfo-output``), also for vehicles still driving
at the end (``write-unfinished``: their time loss so far) and for vehicles that never got into the
network (``write-undeparted``: their departure delay). A vehicle counts when it was due to depart
after the warm-up. Its time loss is SUMO's ``timeLoss`` (time lost against driving at its desired
speed) plus its ``departDelay`` (time it waited to enter), so a controller cannot look good by
keeping vehicles out.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["TripMetrics", "trip_metrics"]


@dataclass(frozen=True)
class TripMetrics:
    """Junction metrics over the vehicles due to depart in the measured period.

    Attributes:
        vehicles_departed: vehicles that entered the network.
        vehicles_arrived: of those, vehicles that finished their trip.
        vehicles_waiting_to_enter: vehicles that never entered (their delay is counted).
        mean_time_loss_s: mean of time loss + departure delay per vehicle.
        p95_time_loss_s: its 95th percentile.
        mean_waiting_time_s: mean time spent below 0.1 m/s.
        mean_stops: mean number of halts.
        mean_speed_kmh: mean of each entered vehicle's distance / time.
        throughput_veh_h: vehicles that crossed a stop line of the junction per hour of the
            measured period.
        measured_s: length of the measured period.
        resco_delay_s: the RESCO benchmark's average trip delay (its ``utils/readXML.py``): over
            every vehicle of the run, warm-up included, ``timeLoss + departDelay``, a vehicle
            that never entered counting the time from its scheduled departure to the end.
        vehicles: the vehicles it averages over.
    """

    vehicles_departed: int
    vehicles_arrived: int
    vehicles_waiting_to_enter: int
    mean_time_loss_s: float
    p95_time_loss_s: float
    mean_waiting_time_s: float
    mean_stops: float
    mean_speed_kmh: float
    throughput_veh_h: float
    measured_s: float
    resco_delay_s: float = 0.0
    vehicles: int = 0

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def _f(attrs: dict[str, str], key: str) -> float:
    try:
        return float(attrs.get(key, "nan"))
    except ValueError:
        return math.nan


def trip_metrics(
    tripinfo: Path, *, measured_from_s: float, end_s: float, stop_line_passes: int
) -> TripMetrics:
    """Read SUMO's tripinfo file and summarise the vehicles due after ``measured_from_s``."""
    losses, waits, stops, speeds = [], [], [], []
    departed = arrived = waiting = 0
    resco_total, resco_n = 0.0, 0
    for _, el in ET.iterparse(tripinfo, events=("end",)):
        if el.tag != "tripinfo":
            continue
        a = dict(el.attrib)
        el.clear()
        depart = _f(a, "depart")
        delay = _f(a, "departDelay")
        delay = 0.0 if not math.isfinite(delay) else max(delay, 0.0)
        entered = depart >= 0
        due = depart - delay if entered else end_s - delay
        loss = _f(a, "timeLoss") if entered else 0.0
        loss = (loss if math.isfinite(loss) else 0.0) + delay
        resco_total, resco_n = resco_total + loss, resco_n + 1  # RESCO: every vehicle
        if due < measured_from_s - 1e-9:
            continue
        losses.append(loss)
        if not entered:
            waiting += 1
            continue
        departed += 1
        if _f(a, "arrival") >= 0:
            arrived += 1
        waits.append(max(_f(a, "waitingTime"), 0.0))
        stops.append(max(_f(a, "waitingCount"), 0.0))
        duration, length = _f(a, "duration"), _f(a, "routeLength")
        if duration > 0 and length >= 0:
            speeds.append(length / duration * 3.6)
    measured = max(end_s - measured_from_s, 1e-9)

    def mean(xs: list[float]) -> float:
        return float(np.mean(xs)) if xs else 0.0

    return TripMetrics(
        vehicles_departed=departed,
        vehicles_arrived=arrived,
        vehicles_waiting_to_enter=waiting,
        mean_time_loss_s=mean(losses),
        p95_time_loss_s=float(np.percentile(losses, 95)) if losses else 0.0,
        mean_waiting_time_s=mean(waits),
        mean_stops=mean(stops),
        mean_speed_kmh=mean(speeds),
        throughput_veh_h=stop_line_passes / measured * 3600.0,
        measured_s=measured,
        resco_delay_s=resco_total / resco_n if resco_n else 0.0,
        vehicles=resco_n,
    )
