"""Webster's signal timing: flow ratios to cycle length and green splits.

Two cycle formulas, selectable by name:

* ``"paper"`` — the paper's eq. (7): ``C0 = 1.5 L / |1 − Y|``, greens eq. (8):
  ``G_i = y_i / Y · |C0 − L|`` (the absolute values are the paper's own addition). The smart
  controller uses this one by default, as the paper does.
* ``"webster"`` — Webster (1958), Road Research Technical Paper 39: ``C0 = (1.5 L + 5) / (1 − Y)``.
  The paper's fixed-time Tables III/IV match this formula within about 3 %.

The raw formulas are pure; :func:`plan_greens` wraps them with limits (minimum and maximum green,
maximum cycle, a saturation threshold) so that ``Y → 1`` never yields absurd or negative times.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

__all__ = [
    "CYCLE_FORMULAS",
    "WebsterLimits",
    "WebsterPlan",
    "cycle_paper_s",
    "cycle_webster_s",
    "flow_ratio",
    "green_splits_s",
    "lost_time_s",
    "plan_greens",
]

CycleFormula = Literal["paper", "webster"]
CYCLE_FORMULAS: tuple[str, ...] = ("paper", "webster")


def lost_time_s(phases: int, amber_s: float, all_red_s: float) -> float:
    """Lost time per cycle, the paper's eq. (6): ``L = phases × (amber + all-red)``.

    >>> lost_time_s(2, 4.0, 2.0)
    12.0
    """
    if phases < 1:
        raise ValueError(f"phases must be >= 1, got {phases}")
    if amber_s < 0 or all_red_s < 0:
        raise ValueError(f"amber and all-red must be >= 0 s, got {amber_s} and {all_red_s}")
    return float(phases * (amber_s + all_red_s))


def flow_ratio(flow_veh_h: float, qmax_veh_h: float) -> float:
    """Flow ratio ``y = q / q_max``, the paper's eq. (5).

    >>> round(flow_ratio(360.0, 1679.0), 4)
    0.2144
    """
    if not qmax_veh_h > 0 or not math.isfinite(qmax_veh_h):
        raise ValueError(f"maximum flow must be a finite number > 0 veh/h, got {qmax_veh_h}")
    if not math.isfinite(flow_veh_h) or flow_veh_h < 0:
        raise ValueError(f"flow must be a finite number >= 0 veh/h, got {flow_veh_h}")
    return flow_veh_h / qmax_veh_h


def cycle_paper_s(y_sum: float, lost_s: float) -> float:
    """The paper's ideal cycle, eq. (7): ``C0 = 1.5 L / |1 − Y|``.

    Infinite at ``Y = 1``; for ``Y > 1`` the absolute value makes it finite but meaningless
    (the intersection is oversaturated) — :func:`plan_greens` never lets that through.

    >>> round(cycle_paper_s(0.5, 12.0), 6)
    36.0
    """
    denom = abs(1.0 - y_sum)
    return math.inf if denom == 0 else 1.5 * lost_s / denom


def cycle_webster_s(y_sum: float, lost_s: float) -> float:
    """Webster's (1958) optimum cycle: ``C0 = (1.5 L + 5) / (1 − Y)``.

    >>> round(cycle_webster_s(0.5, 12.0), 6)
    46.0
    """
    if y_sum >= 1.0:
        raise ValueError(f"flow ratio sum Y must be < 1 for a finite Webster cycle, got {y_sum}")
    return (1.5 * lost_s + 5.0) / (1.0 - y_sum)


def green_splits_s(ratios: Sequence[float], cycle_s: float, lost_s: float) -> tuple[float, ...]:
    """Effective greens in proportion to flow ratios, eq. (8): ``G_i = y_i / Y · |C0 − L|``.

    >>> green_splits_s([0.2, 0.3], 42.0, 12.0)
    (12.0, 18.0)
    """
    total = sum(ratios)
    if total <= 0:
        raise ValueError(f"green splits need a flow ratio sum Y > 0, got {total}")
    usable = abs(cycle_s - lost_s)
    return tuple(y / total * usable for y in ratios)


@dataclass(frozen=True)
class WebsterLimits:
    """Bounds that keep a Webster plan sane. Defaults are documented in the README.

    Attributes:
        min_green_s: shortest green any phase gets (also what a phase with zero flow gets).
        max_green_s: longest green of one phase.
        max_cycle_s: longest cycle; used whole when the junction is oversaturated.
        saturation_y: a flow ratio sum at or above this is treated as oversaturated (the paper's
            formula would give a cycle of hundreds of seconds or, past 1, nonsense).
    """

    min_green_s: float = 5.0
    max_green_s: float = 60.0
    max_cycle_s: float = 120.0
    saturation_y: float = 0.95

    def __post_init__(self) -> None:
        if not 0 < self.min_green_s <= self.max_green_s:
            raise ValueError(
                f"expected 0 < min_green_s <= max_green_s, got {self.min_green_s} and "
                f"{self.max_green_s}"
            )
        if not self.max_cycle_s > 0:
            raise ValueError(f"max_cycle_s must be > 0, got {self.max_cycle_s}")
        if not 0 < self.saturation_y <= 1:
            raise ValueError(f"saturation_y must be in (0, 1], got {self.saturation_y}")


@dataclass(frozen=True)
class WebsterPlan:
    """A computed signal plan.

    Attributes:
        greens_s: green time per phase, after limits.
        cycle_s: the resulting cycle, ``sum(greens) + lost time``.
        ideal_cycle_s: the formula's cycle before limits (``inf`` when ``Y = 1``).
        ratios: the flow ratios it was computed from.
        formula: ``"paper"`` or ``"webster"``.
        oversaturated: ``Y`` reached the saturation threshold; the cycle was set to its maximum.
        no_demand: every ratio was zero; each phase got its minimum green.
        clamped: the cycle was capped at its maximum or a green was moved to a limit.
    """

    greens_s: tuple[float, ...]
    cycle_s: float
    ideal_cycle_s: float
    ratios: tuple[float, ...]
    formula: str
    oversaturated: bool = False
    no_demand: bool = False
    clamped: bool = False
    notes: tuple[str, ...] = field(default=())

    @property
    def y_sum(self) -> float:
        return sum(self.ratios)

    def to_dict(self) -> dict[str, object]:
        return {
            "greens_s": list(self.greens_s),
            "cycle_s": self.cycle_s,
            "ideal_cycle_s": self.ideal_cycle_s if math.isfinite(self.ideal_cycle_s) else None,
            "ratios": list(self.ratios),
            "y_sum": self.y_sum,
            "formula": self.formula,
            "oversaturated": self.oversaturated,
            "no_demand": self.no_demand,
            "clamped": self.clamped,
        }


def _fill_to_budget(
    greens: tuple[float, ...], ratios: tuple[float, ...], budget_s: float, max_green_s: float
) -> tuple[float, ...]:
    """Give green time that max-green clamping freed to the phases still under their maximum,
    in proportion to their ratios, until the greens fill ``budget_s`` (an oversaturated junction
    uses its whole maximum cycle) or every phase is at its maximum."""
    g = list(greens)
    for _ in range(len(g)):
        spare = budget_s - sum(g)
        open_ = [i for i, x in enumerate(g) if x < max_green_s - 1e-9]
        weight = sum(ratios[i] for i in open_)
        if spare <= 1e-9 or not open_ or weight <= 0:
            break
        for i in open_:
            g[i] = min(g[i] + spare * ratios[i] / weight, max_green_s)
    return tuple(g)


def plan_greens(
    ratios: Sequence[float],
    lost_s: float,
    *,
    formula: str = "paper",
    limits: WebsterLimits | None = None,
) -> WebsterPlan:
    """Green times for each phase from its flow ratio, within limits.

    Args:
        ratios: critical flow ratio ``y_i`` of each phase (≥ 0, finite).
        lost_s: lost time per cycle ``L`` in seconds.
        formula: ``"paper"`` (eq. 7) or ``"webster"`` (Webster 1958).
        limits: bounds; :class:`WebsterLimits` defaults when omitted.

    Returns:
        The plan. ``Y = 0`` gives minimum greens; ``Y`` at or above ``limits.saturation_y`` gives
        the maximum cycle split by ratio and sets ``oversaturated``; never NaN or negative.

    Raises:
        ValueError: a ratio that is negative, NaN or infinite; an unknown formula.

    >>> p = plan_greens([0.2144, 0.2144], 12.0, formula="webster")
    >>> round(p.cycle_s, 1)
    40.3
    """
    lim = limits or WebsterLimits()
    if formula not in CYCLE_FORMULAS:
        raise ValueError(f"cycle formula must be one of {CYCLE_FORMULAS}, got {formula!r}")
    if len(ratios) == 0:
        raise ValueError("expected at least one phase flow ratio, got none")
    ys = tuple(float(y) for y in ratios)
    for i, y in enumerate(ys):
        if not math.isfinite(y) or y < 0:
            raise ValueError(f"flow ratio of phase {i} must be finite and >= 0, got {y}")
    y_sum = sum(ys)
    n = len(ys)

    if y_sum == 0:
        greens = tuple(lim.min_green_s for _ in ys)
        return WebsterPlan(greens, sum(greens) + lost_s, math.nan, ys, formula, no_demand=True)

    oversaturated = y_sum >= lim.saturation_y
    if not math.isfinite(y_sum):  # absurd ratios overflow the sum: split by proportion only
        top = max(ys)
        ys_split = tuple(y / top for y in ys)
        y_sum = math.inf
    else:
        ys_split = ys
    if oversaturated:
        ideal = cycle_paper_s(y_sum, lost_s) if formula == "paper" else math.inf
        cycle = lim.max_cycle_s
    else:
        ideal = (
            cycle_paper_s(y_sum, lost_s) if formula == "paper" else cycle_webster_s(y_sum, lost_s)
        )
        cycle = min(ideal, lim.max_cycle_s)
    raw = green_splits_s(ys_split, cycle, lost_s) if cycle > lost_s else tuple(0.0 for _ in ys)
    greens = tuple(min(max(g, lim.min_green_s), lim.max_green_s) for g in raw)
    if oversaturated:
        greens = _fill_to_budget(greens, ys_split, lim.max_cycle_s - lost_s, lim.max_green_s)
    # a cycle that the maximum cannot hold once minimum greens are added: trim the longest greens
    budget = lim.max_cycle_s - lost_s
    if sum(greens) > budget and n * lim.min_green_s <= budget:
        excess = sum(greens) - budget
        flexible = [g - lim.min_green_s for g in greens]
        total_flex = sum(flexible)
        greens = tuple(g - excess * f / total_flex for g, f in zip(greens, flexible, strict=True))
    clamped = (not oversaturated and ideal > cycle + 1e-9) or any(
        abs(a - b) > 1e-9 for a, b in zip(raw, greens, strict=True)
    )
    return WebsterPlan(
        greens_s=greens,
        cycle_s=sum(greens) + lost_s,
        ideal_cycle_s=ideal,
        ratios=ys,
        formula=formula,
        oversaturated=oversaturated,
        clamped=clamped,
    )
