"""Timing rules of a signalised junction: clearance intervals and green bounds."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from signalsight.traffic.webster import WebsterLimits, lost_time_s

__all__ = ["TimingRules"]


@dataclass(frozen=True)
class TimingRules:
    """Clearance and green bounds for an ``n_phases`` junction.

    Attributes:
        amber_s: amber after every green (paper Sec. III-D, Taiwan's rules: 4 s).
        all_red_s: all-red before the next green (paper: 2 s).
        min_green_s: shortest green; a request to end a green earlier is held.
        max_green_s: longest green; a green is ended there whatever the controller says.
        max_cycle_s: longest cycle a plan may use.
        saturation_y: flow-ratio sum treated as oversaturated by Webster planning.
        n_phases: number of green phases (the paper: 2, one per road).
    """

    amber_s: float = 4.0
    all_red_s: float = 2.0
    min_green_s: float = 5.0
    max_green_s: float = 60.0
    max_cycle_s: float = 120.0
    saturation_y: float = 0.95
    n_phases: int = 2

    def __post_init__(self) -> None:
        if self.amber_s <= 0 or self.all_red_s < 0:
            raise ValueError(
                f"expected amber > 0 s and all-red >= 0 s, got {self.amber_s} and {self.all_red_s}"
            )
        if self.n_phases < 2:
            raise ValueError(f"a signalised junction needs >= 2 phases, got {self.n_phases}")
        self.webster_limits()  # validates the green bounds

    @property
    def lost_time_s(self) -> float:
        """``L = phases × (amber + all-red)``, the paper's eq. (6)."""
        return lost_time_s(self.n_phases, self.amber_s, self.all_red_s)

    def webster_limits(self) -> WebsterLimits:
        return WebsterLimits(
            min_green_s=self.min_green_s,
            max_green_s=self.max_green_s,
            max_cycle_s=self.max_cycle_s,
            saturation_y=self.saturation_y,
        )

    def plan_problem(self, greens_s: object, clearances_s: Sequence[float]) -> str | None:
        """Why a fixed plan (one green per stage, in stage order) breaks these rules at a
        junction whose stages have ``clearances_s`` (amber + all-red each), or ``None``: one
        finite green per stage, each within min and max green, and the cycle (greens plus
        clearances) within the max cycle.

        >>> rules = TimingRules()
        >>> rules.plan_problem([30, 30], [6, 6]) is None
        True
        >>> rules.plan_problem([2, 30], [6, 6])
        'green of stage 0 is 2 s, below the min green 5.0 s'
        >>> print(rules.plan_problem([60, 60], [6, 6]))
        the plan's cycle is 132 s, above the max cycle 120.0 s
        """
        n = len(clearances_s)
        if not isinstance(greens_s, (list, tuple)) or len(greens_s) != n:
            return f"expected {n} greens (one per stage), got {greens_s!r}"
        eps = 1e-6
        for k, g in enumerate(greens_s):
            if isinstance(g, bool) or not isinstance(g, (int, float)) or not math.isfinite(g):
                return f"green of stage {k} must be a finite number of seconds, got {g!r}"
            if g < self.min_green_s - eps:
                return f"green of stage {k} is {g:g} s, below the min green {self.min_green_s} s"
            if g > self.max_green_s + eps:
                return f"green of stage {k} is {g:g} s, above the max green {self.max_green_s} s"
        cycle = sum(greens_s) + sum(clearances_s)
        if cycle > self.max_cycle_s + eps:
            return f"the plan's cycle is {cycle:g} s, above the max cycle {self.max_cycle_s} s"
        return None
