"""SUMO's own adaptive logics, built from a junction's stages: gap-based ``actuated`` and
``delay_based``.

These are the controllers practitioners compare against, so they run SUMO's code, not ours: we
write a ``<tlLogic>`` with the junction's stages (``minDur`` / ``maxDur`` from the timing rules)
and the clearances the sequencer would show (the same derived amber and all-red strings), SUMO
loads it as an additional file, and the run loop switches the traffic light to it. The guard still
checks every state SUMO shows (:meth:`~signalsight.control.guard.SignalGuard.observe`).

SUMO's parameters (its traffic-light documentation, "Actuated Traffic Lights"):

* ``actuated``: ``max-gap`` — the green is extended while vehicles follow each other at the
  detector with gaps up to this (s); ``detector-gap`` — the induction loop sits this many seconds
  of driving at the lane's speed before the stop line; ``passing-time`` — the time a vehicle
  needs from the detector to the stop line, added to the green at each extension (s).
* ``delay_based``: ``detectorRange`` — lane-area detectors cover this many metres upstream of the
  stop line; ``minTimeLoss`` — a vehicle counts as waiting once its time loss exceeds this (s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from signalsight.control.junction import Junction
from signalsight.control.state import Interval, SignalState
from signalsight.control.timing import TimingRules

__all__ = ["PROGRAM_ID", "ActuatedParams", "DelayBasedParams", "write_program"]

PROGRAM_ID = "signalsight"


def _check_greens(kind: str, min_green_s: float | None, max_green_s: float | None) -> None:
    for name, v in (("min_green_s", min_green_s), ("max_green_s", max_green_s)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"{kind} {name} must be > 0 s, got {v}")
    if min_green_s is not None and max_green_s is not None and min_green_s > max_green_s:
        raise ValueError(f"{kind}: min_green_s {min_green_s} > max_green_s {max_green_s}")


@dataclass(frozen=True)
class ActuatedParams:
    """SUMO ``actuated`` parameters (defaults: SUMO's own), and the green bounds of its phases
    (``minDur`` / ``maxDur``; ``None``: the timing rules')."""

    max_gap_s: float = 3.0
    detector_gap_s: float = 2.0
    passing_time_s: float = 1.9
    min_green_s: float | None = None
    max_green_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("max_gap_s", "detector_gap_s", "passing_time_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"actuated {name} must be >= 0 s, got {v}")
        _check_greens("actuated", self.min_green_s, self.max_green_s)

    def sumo_params(self) -> dict[str, str]:
        return {
            "max-gap": f"{self.max_gap_s:g}",
            "detector-gap": f"{self.detector_gap_s:g}",
            "passing-time": f"{self.passing_time_s:g}",
        }


@dataclass(frozen=True)
class DelayBasedParams:
    """SUMO ``delay_based`` parameters (defaults: SUMO's own)."""

    detector_range_m: float = 100.0
    min_time_loss_s: float = 1.0
    min_green_s: float | None = None
    max_green_s: float | None = None

    def __post_init__(self) -> None:
        _check_greens("delay-based", self.min_green_s, self.max_green_s)
        if not (math.isfinite(self.detector_range_m) and self.detector_range_m > 0):
            raise ValueError(
                f"delay-based detector_range_m must be > 0, got {self.detector_range_m}"
            )
        if not (math.isfinite(self.min_time_loss_s) and self.min_time_loss_s >= 0):
            raise ValueError(
                f"delay-based min_time_loss_s must be >= 0, got {self.min_time_loss_s}"
            )

    def sumo_params(self) -> dict[str, str]:
        return {
            "detectorRange": f"{self.detector_range_m:g}",
            "minTimeLoss": f"{self.min_time_loss_s:g}",
        }


def write_program(
    junction: Junction,
    kind: str,
    rules: TimingRules,
    params: ActuatedParams | DelayBasedParams,
    path: Path,
    *,
    program_id: str = PROGRAM_ID,
) -> Path:
    """Write ``junction``'s stages as a SUMO ``<tlLogic type=kind>`` additional file.

    Each stage becomes a green phase (``minDur`` = min green, ``maxDur`` = max green, the
    program's green as its first duration), then its amber and (if any) all-red towards the next
    stage, with the link strings of :meth:`Junction.links`.
    """
    if kind not in ("actuated", "delay_based"):
        raise ValueError(f"expected a SUMO logic 'actuated' or 'delay_based', got {kind!r}")
    lines = [
        "<additional>",
        f'  <tlLogic id={quoteattr(junction.name)} type="{kind}" '
        f'programID={quoteattr(program_id)} offset="0">',
    ]
    for key, value in params.sumo_params().items():
        lines.append(f"    <param key={quoteattr(key)} value={quoteattr(value)}/>")
    lo = rules.min_green_s if params.min_green_s is None else params.min_green_s
    hi = rules.max_green_s if params.max_green_s is None else params.max_green_s
    if lo < rules.min_green_s - 1e-9 or hi > rules.max_green_s + 1e-9:
        raise ValueError(
            f"{kind} greens {lo:g}-{hi:g} s must lie within the rules' {rules.min_green_s:g}-"
            f"{rules.max_green_s:g} s"
        )
    for k, stage in enumerate(junction.stages):
        first = min(max(stage.green_s or lo, lo), hi)
        lines.append(
            f'    <phase duration="{first:g}" minDur="{lo:g}" maxDur="{hi:g}" '
            f'state="{stage.green}"/>'
        )
        amber = junction.links(SignalState(k, Interval.AMBER, 0.0))
        lines.append(f'    <phase duration="{stage.amber_s:g}" state="{amber}"/>')
        if stage.all_red_s > 0:
            red = junction.links(SignalState(k, Interval.ALL_RED, 0.0))
            lines.append(f'    <phase duration="{stage.all_red_s:g}" state="{red}"/>')
    lines += ["  </tlLogic>", "</additional>"]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
