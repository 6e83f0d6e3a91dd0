"""Named rule sets of a run: whose conventions the simulation and the signal follow.

``paper`` is ours (the paper's 0.2 s step at 5 frames/s, decisions at every step, a net's own
ambers of at least 3 s, SUMO's default teleporting). ``resco`` is the RESCO benchmark's, as its code
(Pi-Star-Lab/RESCO, ``multi_signal.py`` and ``config/map_config.py`` for cologne1 and ingolstadt1)
sets them, so that our controllers can be set beside its published figures:

- SUMO steps 1 s (its default; RESCO sets no step length) and never teleports
  (``--time-to-teleport -1``);
- a controller decides every 10 s (``step_length``); a change shows a 3 s yellow
  (``yellow_length``) at the decision and the new green for the 7 s left, so a green lasts at least
  7 s; there is no all-red;
- every adaptive controller sees 200 m of each approach (``max_distance``);
- ``fixed`` is the scenario's own program with its own ambers (RESCO's fixed-time baseline);
- RESCO has no maximum green; our guard keeps one, at 120 s.

The simulation step matters as much as the signal rules: the same fixed program loses 30 % more
time per vehicle at 1 s than at 0.2 s (docs/compare.md, "RESCO's figures").
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RULE_SETS", "RuleSet", "get_rule_set"]


@dataclass(frozen=True)
class RuleSet:
    """What a rule set fixes; ``None`` leaves the run's own setting.

    Attributes:
        name: ``paper`` or ``resco``.
        step_s: SUMO's step (and the control tick).
        decision_s: a controller's decision to end a green takes effect only at multiples of
            this many seconds from the run's begin (``None``: at every tick).
        amber_s: every stage's amber, exactly (``None``: the program's, at least the minimum).
        all_red_s: every stage's all-red, exactly.
        min_green_s: the guard's shortest green.
        max_green_s: the guard's longest green.
        view_m: metres of each approach the controllers see.
        teleport: let SUMO teleport vehicles stuck for 300 s (its default).
        fixed_keeps_program: ``fixed`` runs the program's own ambers too (the benchmark's
            fixed-time baseline is the scenario's program as it stands).
    """

    name: str
    step_s: float | None = None
    decision_s: float | None = None
    amber_s: float | None = None
    all_red_s: float | None = None
    min_green_s: float | None = None
    max_green_s: float | None = None
    view_m: float | None = None
    teleport: bool = True
    fixed_keeps_program: bool = False

    def to_dict(self) -> dict[str, object]:
        from dataclasses import asdict

        return asdict(self)


RULE_SETS: dict[str, RuleSet] = {
    "paper": RuleSet("paper"),
    "resco": RuleSet(
        "resco",
        step_s=1.0,
        decision_s=10.0,
        amber_s=3.0,
        all_red_s=0.0,
        min_green_s=5.0,  # a program's 6 s green stands; adaptive greens last >= 7 s by the step
        max_green_s=120.0,
        view_m=200.0,
        teleport=False,
        fixed_keeps_program=True,
    ),
}


def get_rule_set(name: str) -> RuleSet:
    """The rule set called ``name``, or a one-line ``ValueError`` listing the known ones."""
    try:
        return RULE_SETS[name]
    except KeyError:
        raise ValueError(f"--rules must be one of {', '.join(RULE_SETS)}, got {name!r}") from None
