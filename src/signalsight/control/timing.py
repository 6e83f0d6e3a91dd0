"""Timing rules of a signalised junction: clearance intervals and green bounds."""

from __future__ import annotations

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
