"""Fair baselines: each tuned controller searches a stated grid of the same size on tuning seeds.

The grids (:func:`candidates`), 24 settings each (``best-fixed`` 25):

* ``best-fixed`` — cycle 40, 50, 60, 70, 80, 90, 100, 120 s × three splits of the green time:
  the Webster split of the scenario's demand (the rings: design flows; a net: its routes), and
  that split with its heaviest stage's share × 1.25 and × 0.8 (renormalised); greens held within
  the rules' min and max green; and the scenario's own plan (the paper's Tables III/IV, a net's
  program), so that ``best-fixed`` is never tuned to worse than ``fixed`` on the tuning seeds
  (25 settings).
* ``actuated`` — max-gap 2, 3, 4 s × detector-gap 1, 2 s × min green 5, 8 s × max green 30, 60 s.
* ``delay-based`` — detector range 50, 100, 200 m × minTimeLoss 0.5, 2 s × min green 5, 8 s ×
  max green 30, 60 s.
* ``max-pressure`` — hold 3, 5, 8, 12, 16, 20 s × max green 20, 30, 45, 60 s.
* ``lookahead`` (ours) — arrivals predicted beyond the view 0, 20, 40 s × stop cost 0, 4 s ×
  min green 5, 8 s × max green 30, 60 s.
* ``sotl`` (ours) — theta 10, 20, 40, 80 vehicle-seconds × mu 1, 3, 5 × r 15, 30 m.

A setting's score is the mean of the headline metric over the tuning seeds (``--tune-seeds M``:
seeds 1000 … 1000 + M − 1, never evaluation seeds); the lowest wins. ``fixed``, ``webster-fixed``
and the paper's ``smart`` are not tuned: they are the plans and the method as given.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

from signalsight.experiments.compare.scenarios import ScenarioSpec
from signalsight.experiments.compare.tasks import BEST_FIXED

__all__ = ["TUNED", "TUNE_SEED_BASE", "Candidate", "JunctionFacts", "candidates"]

TUNE_SEED_BASE = 1000
TUNED = (BEST_FIXED, "actuated", "delay-based", "max-pressure", "lookahead", "sotl")
CYCLES_S = (40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 120.0)


@dataclass(frozen=True)
class Candidate:
    """One setting of a tuned controller: controller options, or the greens of a fixed plan."""

    options: tuple[tuple[str, Any], ...] = ()
    greens_s: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.options)
        if self.greens_s is not None:
            out["greens_s"] = list(self.greens_s)
        return out


@dataclass(frozen=True)
class JunctionFacts:
    """What a fixed-plan grid needs of a scenario: stages, lost time, the demand's split, bounds."""

    n_stages: int
    lost_time_s: float
    demand_greens_s: tuple[float, ...]
    own_greens_s: tuple[float, ...] | None = None
    min_green_s: float = 5.0
    max_green_s: float = 60.0

    @classmethod
    def of(cls, spec: ScenarioSpec, workdir: Any) -> JunctionFacts:
        from pathlib import Path

        from signalsight.control.timing import TimingRules
        from signalsight.sim.network import build_two_ring_network
        from signalsight.sim.setup import design_greens_s, prepare_net

        scenario = spec.build(Path(workdir) / "facts")
        rules = TimingRules()
        if spec.is_ring:
            net = build_two_ring_network(Path(workdir) / "rings")
            greens = tuple(design_greens_s(scenario, net, 1679.0, rules))  # type: ignore[arg-type]
            group = spec.paper_group
            own = group.fixed_greens_s if group is not None else greens
            return cls(2, rules.lost_time_s, greens, tuple(own))
        prepared = prepare_net(
            scenario,  # type: ignore[arg-type]
            qmax_veh_h=1800.0,
            min_amber_s=3.0,
            min_all_red_s=0.0,
            fixed_greens_s=None,
        )
        return cls(
            prepared.junction.n_stages,
            prepared.junction.lost_time_s,
            prepared.demand_greens_s,
            prepared.fixed_greens_s,
        )


def _fixed_plans(facts: JunctionFacts) -> list[Candidate]:
    total = sum(facts.demand_greens_s)
    webster = [g / total for g in facts.demand_greens_s]
    k = webster.index(max(webster))
    shares = []
    for tilt in (1.0, 1.25, 0.8):
        w = list(webster)
        w[k] *= tilt
        shares.append([x / sum(w) for x in w])
    out = []
    for cycle in CYCLES_S:
        usable = cycle - facts.lost_time_s
        for share in shares:
            greens = tuple(
                round(min(max(x * usable, facts.min_green_s), facts.max_green_s), 1) for x in share
            )
            out.append(Candidate(greens_s=greens))
    if facts.own_greens_s is not None:
        out.append(Candidate(greens_s=tuple(facts.own_greens_s)))
    return out


def candidates(controller: str, facts: JunctionFacts | None = None) -> list[Candidate]:
    """The grid of ``controller`` (see the module docstring); ``best-fixed`` needs ``facts``."""
    if controller == BEST_FIXED:
        if facts is None:
            raise ValueError("best-fixed's grid needs the scenario's junction facts")
        return _fixed_plans(facts)
    greens: dict[str, tuple[float, ...]] = {"min_green_s": (5.0, 8.0), "max_green_s": (30.0, 60.0)}
    axes: dict[str, tuple[float, ...]]
    if controller == "actuated":
        axes = {"max_gap_s": (2.0, 3.0, 4.0), "detector_gap_s": (1.0, 2.0), **greens}
    elif controller == "delay-based":
        axes = {"detector_range_m": (50.0, 100.0, 200.0), "min_time_loss_s": (0.5, 2.0), **greens}
    elif controller == "max-pressure":
        axes = {
            "hold_s": (3.0, 5.0, 8.0, 12.0, 16.0, 20.0),
            "max_green_s": (20.0, 30.0, 45.0, 60.0),
        }
    elif controller == "lookahead":
        axes = {"predict_s": (0.0, 20.0, 40.0), "stop_s": (0.0, 4.0), **greens}
    elif controller == "sotl":
        axes = {"theta": (10.0, 20.0, 40.0, 80.0), "mu": (1, 3, 5), "r_m": (15.0, 30.0)}
    else:
        raise ValueError(
            f"controller {controller!r} is not tuned: expected one of {', '.join(TUNED)}"
        )
    return [
        Candidate(tuple(zip(axes, values, strict=True)))
        for values in itertools.product(*axes.values())
    ]
