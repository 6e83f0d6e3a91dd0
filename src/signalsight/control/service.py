"""The guard's service bound: every stage with demand gets its green in time.

Each stage's green starts within ``max_cycle_s`` of its previous green start, and within its
maximum red after its previous green end where one is set. :class:`ServiceBound` keeps each
stage's last green start and end, and says how late the running green may end and which stage
must follow so that every bound holds: the other stages at their minimum greens, earliest deadline
first (sorted by deadline + minimum green + clearance: Jackson's rule, which keeps every bound
whenever any order can). The :class:`~signalsight.control.guard.SignalGuard` enforces it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from signalsight.control.junction import Junction
from signalsight.control.state import SignalState
from signalsight.control.timing import TimingRules

__all__ = ["ServiceBound"]

_EPS = 1e-6


class ServiceBound:
    """Each stage's last green start and end, and the bounds on the next green they give.

    Raises:
        ValueError: ``max_red_s`` of the wrong length, or one that cannot hold the other
            stages' minimum greens and the clearances.
    """

    def __init__(
        self, junction: Junction, rules: TimingRules, max_red_s: Sequence[float | None] | None
    ) -> None:
        n = junction.n_stages
        max_red = tuple(max_red_s or (None,) * n)
        if len(max_red) != n:
            raise ValueError(f"expected {n} max reds (one per stage), got {max_red_s}")
        # after a stage's green: its clearance, then every other stage's minimum and clearance
        need = sum(rules.min_green_s + st.clearance_s for st in junction.stages) - rules.min_green_s
        for k, m in enumerate(max_red):
            if m is not None and m < need - _EPS:
                raise ValueError(
                    f"max red {m} s of stage {k} cannot hold the other stages' minimum greens "
                    f"and the clearances (= {need} s)"
                )
        self._junction = junction
        self._rules = rules
        self._max_red = max_red
        self.restart(0.0)

    def restart(self, t_s: float) -> None:
        """Every stage's wait counts from ``t_s`` (the start, a take-over)."""
        n = self._junction.n_stages
        self._green_start_s = [t_s] * n
        self._green_end_s = [t_s] * n

    def green_started(self, stage: int, t_s: float) -> None:
        self._green_start_s[stage] = t_s

    def green_ended(self, stage: int, t_s: float) -> None:
        self._green_end_s[stage] = t_s

    def no_demand(self, stage: int, t_s: float) -> None:
        """``stage`` has no demand at ``t_s``: its wait counts from when it has one again."""
        self._green_start_s[stage] = max(self._green_start_s[stage], t_s)
        self._green_end_s[stage] = max(self._green_end_s[stage], t_s)

    def deadline_s(self, stage: int) -> float:
        """Latest start of ``stage``'s next green: ``max_cycle_s`` after its last green start,
        or its max red after its last green end where one is set."""
        due = self._green_start_s[stage] + self._rules.max_cycle_s
        max_red = self._max_red[stage]
        if max_red is not None:
            due = min(due, self._green_end_s[stage] + max_red)
        return due

    def deadlines(self, green: SignalState) -> dict[int, float]:
        """Per stage, the latest start of its next green while ``green`` runs (the green stage's
        own: ``max_cycle_s`` after this green's start)."""
        deadlines = {k: self.deadline_s(k) for k in range(self._junction.n_stages)}
        deadlines[green.stage] = green.since_s + self._rules.max_cycle_s
        return deadlines

    def order(
        self,
        green: SignalState,
        first: int | None = None,
        deadlines: dict[int, float] | None = None,
    ) -> list[int]:
        """Every stage in the order that meets the bounds best after ``green`` ends: ``first``
        (if given), then earliest deadline first (the current stage with its next deadline;
        never first, as a stage cannot follow itself)."""
        r = self._rules
        stages = self._junction.stages
        deadlines = deadlines or self.deadlines(green)
        # a bound on a green's start is one on its end (start + minimum green + clearance):
        # sorted by that, the order is Jackson's, which keeps every bound whenever one can
        due = {k: d + r.min_green_s + stages[k].clearance_s for k, d in deadlines.items()}
        rest = sorted((k for k in deadlines if k != first), key=lambda k: (due[k], k))
        if first is None and rest[0] == green.stage:  # a stage cannot follow itself
            rest[0], rest[1] = rest[1], rest[0]
        return ([first] if first is not None else []) + rest

    def latest_end_s(self, green: SignalState, first: int | None = None) -> float:
        """Latest end of ``green`` that still starts every stage by its deadline when the
        stages follow :meth:`order` with their minimum greens."""
        r = self._rules
        stages = self._junction.stages
        deadlines = self.deadlines(green)
        wait = stages[green.stage].clearance_s
        latest = math.inf
        for k in self.order(green, first, deadlines):
            latest = min(latest, deadlines[k] - wait)
            wait += r.min_green_s + stages[k].clearance_s
        return latest

    def served_target(self, t_s: float, green: SignalState, to: int) -> int:
        """``to``, or, where serving ``to`` next would make a stage miss its bound, the next
        stage that leaves the most time (the latest end of this green; ties in deadline order).
        That is the stage whose bound comes first whenever that order can still keep every
        bound, and another where it cannot: a stage whose demand ended just as the green ended
        may be the one with the short clearance that keeps the others in time."""
        if t_s <= self.latest_end_s(green, first=to) + _EPS:
            return to
        others = [k for k in self.order(green) if k != green.stage]
        return max(others, key=lambda k: self.latest_end_s(green, first=k))
