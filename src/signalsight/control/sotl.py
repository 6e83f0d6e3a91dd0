"""Self-organising traffic lights (SOTL-platoon): the simpler rival of the look-ahead controller.

The rules of Gershenson ("Self-organizing traffic lights", Complex Systems 16, 2005) as refined by
Cools, Gershenson and D'Hooghe ("Self-organizing traffic lights: a realistic simulation", 2008),
on the camera's view of each approach (``Measurements.approach``):

1. every tick, add the vehicles waiting or approaching on red (in view) times the tick to a
   counter ``kappa``; when ``kappa >= theta`` and the green has run its minimum, request a switch;
2. but do not switch while a few vehicles (1 .. ``mu``) of the green are within ``r_m`` of the
   stop line (let a platoon's tail pass; more than ``mu`` is a platoon worth cutting);
3. switch at once if nothing of the green is in view and something waits on red;
4. the counter restarts at every switch. The stage served next is the next in program order with
   a vehicle in view (a stage nobody waits for is skipped).

Rules 5-6 of Cools et al. (blocked exits) are left out: our junctions' exits do not block. The
sequencer's maximum green bounds every green, so a waiting vehicle is never starved.
"""

from __future__ import annotations

from dataclasses import dataclass

from signalsight.control.state import HOLD, Decision, Interval, SignalState
from signalsight.traffic.measurements import Measurements

__all__ = ["SotlConfig", "SotlController"]


@dataclass(frozen=True)
class SotlConfig:
    """Settings of SOTL-platoon.

    Attributes:
        stage_lanes: per stage, the approach lanes its green serves.
        theta: vehicle-seconds on red that ask for a switch.
        mu: at most this many green vehicles near the line hold the green (rule 2).
        r_m: "near the line", metres.
        min_green_s: shortest green before rule 1 or 3 acts.
    """

    stage_lanes: tuple[tuple[str, ...], ...]
    theta: float = 40.0
    mu: int = 3
    r_m: float = 25.0
    min_green_s: float = 5.0

    def __post_init__(self) -> None:
        if len(self.stage_lanes) < 2 or any(not lanes for lanes in self.stage_lanes):
            raise ValueError(
                f"SOTL needs the approach lanes of each of >= 2 stages, got {self.stage_lanes}"
            )
        if not self.theta > 0 or not self.r_m > 0 or self.mu < 0 or not self.min_green_s >= 0:
            raise ValueError(
                f"expected theta > 0, mu >= 0, r_m > 0 and min_green_s >= 0, got {self.theta}, "
                f"{self.mu}, {self.r_m}, {self.min_green_s}"
            )


class SotlController:
    """SOTL-platoon over the vehicles in view (see the module)."""

    name = "sotl"

    def __init__(self, config: SotlConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        self.kappa = 0.0
        self._t: float | None = None
        self._stage: int | None = None

    def _in_view(self, m: Measurements, stage: int, within_m: float | None = None) -> int:
        n = 0
        for lane in self.config.stage_lanes[stage]:
            a = m.approach.get(lane)
            if a is None:
                continue
            if within_m is None:
                n += a.halted_veh + len(a.approaching)
            else:
                n += a.halted_veh + sum(v.distance_m <= within_m for v in a.approaching)
        return n

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        dt = 0.0 if self._t is None else max(t_s - self._t, 0.0)
        self._t = t_s
        if state.interval is not Interval.GREEN:
            self.kappa = 0.0
            return HOLD
        cfg = self.config
        if self._stage != state.stage:
            self._stage, self.kappa = state.stage, 0.0
        n = len(cfg.stage_lanes)
        others = [(state.stage + i) % n for i in range(1, n)]
        red = {k: self._in_view(measurements, k) for k in others}
        waiting = [k for k in others if red[k] > 0]
        nxt = waiting[0] if waiting else others[0]
        self.kappa += sum(red.values()) * dt
        if state.elapsed_s(t_s) < cfg.min_green_s or not waiting:
            return Decision(False, nxt)
        if self._in_view(measurements, state.stage) == 0:
            return Decision(True, nxt)  # rule 3
        near = self._in_view(measurements, state.stage, cfg.r_m)
        if 0 < near <= cfg.mu:
            return Decision(False, nxt)  # rule 2: let the tail pass
        return Decision(self.kappa >= cfg.theta, nxt)  # rule 1
