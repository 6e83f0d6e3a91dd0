"""How well the cameras see each approach: the vision sensor's queues, arrivals and occupancy
against SUMO's truth at the same instants (evaluation only; no controller reads this).

Per sample and lane: the halted vehicles and the queue's length (absolute errors), the stop-zone
occupancy, and the moving vehicles' estimated arrival times, matched one-to-one to the true
vehicles by distance (nearest first, within ``MATCH_M``): the error of each matched pair, and the
true vehicles the camera missed and its vehicles with no true partner.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from signalsight.traffic.measurements import LaneApproach

__all__ = ["MATCH_M", "ApproachErrors", "match_arrivals"]

MATCH_M = 6.0


def match_arrivals(
    seen: LaneApproach, true: LaneApproach, *, within_m: float = MATCH_M
) -> tuple[list[float], int, int]:
    """Arrival-time errors of matched vehicles, the true vehicles missed, the seen ones unmatched.

    >>> from signalsight.traffic.measurements import Approaching as A
    >>> s = LaneApproach(approaching=(A(10.0, 10.0), A(50.0, 10.0)))
    >>> t = LaneApproach(approaching=(A(12.0, 12.0), A(30.0, 10.0)))
    >>> match_arrivals(s, t)
    ([0.0], 1, 1)
    """
    pairs = sorted(
        (abs(a.distance_m - b.distance_m), i, j)
        for i, a in enumerate(seen.approaching)
        for j, b in enumerate(true.approaching)
        if abs(a.distance_m - b.distance_m) <= within_m
    )
    used_s: set[int] = set()
    used_t: set[int] = set()
    errors = []
    for _, i, j in pairs:
        if i in used_s or j in used_t:
            continue
        used_s.add(i)
        used_t.add(j)
        errors.append(abs(seen.approaching[i].eta_s - true.approaching[j].eta_s))
    return errors, len(true.approaching) - len(used_t), len(seen.approaching) - len(used_s)


@dataclass
class ApproachErrors:
    """Running errors of the camera's approach view over a run."""

    samples: int = 0
    queue_abs: list[float] = field(default_factory=list)
    queue_m_abs: list[float] = field(default_factory=list)
    occupancy_abs: list[float] = field(default_factory=list)
    eta_abs: list[float] = field(default_factory=list)
    true_queued: int = 0
    seen_queued: int = 0
    missed: int = 0
    unmatched: int = 0
    true_moving: int = 0

    def add(self, seen: Mapping[str, LaneApproach], true: Mapping[str, LaneApproach]) -> None:
        self.samples += 1
        for lane, t in true.items():
            s = seen.get(lane, LaneApproach())
            self.queue_abs.append(abs(s.halted_veh - t.halted_veh))
            self.queue_m_abs.append(abs(s.queue_m - t.queue_m))
            self.occupancy_abs.append(abs(s.occupancy - t.occupancy))
            self.true_queued += t.halted_veh
            self.seen_queued += s.halted_veh
            self.true_moving += len(t.approaching)
            errors, missed, unmatched = match_arrivals(s, t)
            self.eta_abs += errors
            self.missed += missed
            self.unmatched += unmatched

    def summary(self) -> dict[str, float | int | None]:
        def mean(xs: list[float]) -> float | None:
            return round(sum(xs) / len(xs), 3) if xs else None

        return {
            "samples": self.samples,
            "queue_veh_mae": mean(self.queue_abs),
            "queue_m_mae": mean(self.queue_m_abs),
            "mean_true_queue_veh": (
                round(self.true_queued / len(self.queue_abs), 3) if self.queue_abs else None
            ),
            "mean_seen_queue_veh": (
                round(self.seen_queued / len(self.queue_abs), 3) if self.queue_abs else None
            ),
            "arrival_s_mae": mean(self.eta_abs),
            "arrivals_matched": len(self.eta_abs),
            "arrivals_missed": self.missed,
            "arrivals_unmatched": self.unmatched,
            "occupancy_mae": mean(self.occupancy_abs),
        }
