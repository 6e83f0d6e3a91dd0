"""The per-link conflict monitor: checks every state string a signal head shows.

Real cabinets carry one (NEMA TS-2 MMU, ATC CMU): it trips on conflicting greens, a dark head, a
short yellow or red clearance, a dual indication or a bad sequence, and the controller goes to
flash. :class:`LinkMonitor` does the same on SUMO's ``rRyYgG`` characters, whoever produced them —
our sequencer or SUMO's own actuated logic — and judges every link transition against one table,
:data:`TRANSITIONS`.

The faults, after the TS-2 monitor unit's (each :class:`LinkProblem` carries one as its ``kind``):

=============  =====================================================================================
``conflict``   two conflicting links green together, unless one is a permitted ``g`` that gives
               way to the other (:meth:`ConflictMatrix.may_both_be_green`)
``red_fail``   a link dark (``O``/``o``) or missing (the string too short or too long)
``dual``       two indications on one link (``u``: red and yellow; ``s``: red with a green arrow)
               or a character that is no indication
``yellow``     a yellow shorter than the minimum yellow change interval
``red``        a green start less than the minimum red clearance after a conflicting link's
               yellow ended, or while it is still yellow
``sequence``   a transition the table forbids: green to red with no yellow, ``G`` → ``g`` (loss of
               protection) with no yellow, yellow back to a protected green, red to yellow
=============  =====================================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from signalsight.control.junction import GREEN_CHARS, ConflictMatrix

__all__ = ["FAULT_KINDS", "TRANSITIONS", "LinkMonitor", "LinkProblem"]

_EPS = 1e-6  # seconds: times are sums of float ticks; a rule is met within a microsecond
_LINK_CHARS = frozenset("Ggyr")
_DARK = frozenset("Oo")
FAULT_KINDS = ("conflict", "red_fail", "dual", "yellow", "red", "sequence")

#: What each change of one link's indication must satisfy: ``None`` (always allowed, the other
#: rules still apply), ``"yellow"`` (the yellow just ended lasted the minimum), ``"start"`` (a
#: green start: every conflicting link red for the minimum red clearance), or a forbidden
#: transition's reason (a ``sequence`` fault).
TRANSITIONS: dict[tuple[str, str], str | None] = {
    ("G", "y"): None,  # yellow change interval begins
    ("g", "y"): None,
    ("g", "G"): None,  # permitted to protected: gains right of way (conflicts still checked)
    ("G", "g"): "loss of protection G -> g with no yellow",
    ("G", "r"): "green -> red with no yellow",
    ("g", "r"): "green -> red with no yellow",
    ("y", "r"): "yellow",
    ("y", "g"): "yellow",  # protected left's yellow, then the permissive display
    ("y", "G"): "yellow -> protected green",
    ("r", "y"): "red -> yellow",
    ("r", "G"): "start",
    ("r", "g"): "start",
}


@dataclass(frozen=True)
class LinkProblem:
    """One fault the monitor saw: when, on which link (``-1``: the whole string), what kind (one
    of :data:`FAULT_KINDS`) and why."""

    t_s: float
    link: int
    reason: str
    kind: str = "sequence"


class LinkMonitor:
    """Checks a sequence of per-link state strings against :data:`TRANSITIONS` and the timing
    minimums.

    Args:
        conflicts: the conflict matrix.
        amber_s: minimum yellow change interval (e.g. 4 s in Taiwan, 3 s in many cities).
        all_red_s: minimum red clearance: how long a link must have been red after its yellow
            before a conflicting link turns green (may be 0).
    """

    def __init__(self, conflicts: ConflictMatrix, amber_s: float, all_red_s: float) -> None:
        self.conflicts = conflicts
        self.amber_s = amber_s
        self.all_red_s = all_red_s
        self.reset()

    def reset(self) -> None:
        self._links: str | None = None
        self._since: list[float] = [-math.inf] * self.conflicts.n_links
        self._t_s = -math.inf
        self.problems: list[LinkProblem] = []
        self.n_checked = 0

    @property
    def links(self) -> str | None:
        """The state string in force (``None`` before the first)."""
        return self._links

    def since_s(self, link: int) -> float:
        """When ``link``'s present indication began (``-inf``: since before the first string)."""
        return self._since[link]

    def check(self, t_s: float, links: str) -> list[LinkProblem]:
        """Problems of showing ``links`` from ``t_s`` on (nothing is recorded)."""
        m = self.conflicts
        if len(links) != m.n_links:
            return [
                LinkProblem(
                    t_s,
                    -1,
                    f"red fail: expected {m.n_links} link states, got {links!r}",
                    "red_fail",
                )
            ]
        problems = []
        for i, c in enumerate(links):
            if c in _DARK:
                problems.append(LinkProblem(t_s, i, f"red fail: link {i} dark ({c!r})", "red_fail"))
            elif c not in _LINK_CHARS:
                problems.append(
                    LinkProblem(t_s, i, f"dual indication: link {i} shows {c!r}", "dual")
                )
        if problems:
            return problems
        if t_s < self._t_s:
            return [LinkProblem(t_s, -1, f"time went back from {self._t_s} s to {t_s} s")]
        problems = [
            LinkProblem(t_s, i, f"conflict: links {i} and {j} both green", "conflict")
            for i, j in m.green_conflicts(links)
        ]
        old = self._links
        if old is None:
            return problems
        for i, c in enumerate(links):
            if old[i] == c:
                continue
            rule = TRANSITIONS.get((old[i], c))
            if rule == "yellow" or rule == "start":
                if rule == "yellow":
                    held = t_s - self._since[i]
                    if held < self.amber_s - _EPS:
                        problems.append(
                            LinkProblem(
                                t_s,
                                i,
                                f"link {i} yellow lasted {held:.3f} s < {self.amber_s} s",
                                "yellow",
                            )
                        )
                if c in GREEN_CHARS:
                    problems.extend(self._check_green_start(t_s, i, c, links, old))
            elif rule is not None:
                problems.append(LinkProblem(t_s, i, f"link {i} {old[i]!r} -> {c!r}: {rule}"))
        return problems

    def _check_green_start(
        self, t_s: float, i: int, c: str, links: str, old: str
    ) -> list[LinkProblem]:
        out = []
        for j in self.conflicts.foes[i]:
            if links[j] in GREEN_CHARS and self.conflicts.may_both_be_green(i, c, j, links[j]):
                if old[j] == "y" and self.all_red_s > _EPS:
                    # a foe leaving its yellow for a permitted green as this link starts: it must
                    # have had its red clearance first
                    out.append(
                        LinkProblem(
                            t_s, i, f"link {i} green as foe {j} leaves its yellow: no red", "red"
                        )
                    )
                continue  # a permitted movement beside the traffic it yields to
            if links[j] == "y" or (old[j] == "y" and links[j] != "r"):
                out.append(LinkProblem(t_s, i, f"link {i} green while foe {j} yellow", "red"))
            elif links[j] == "r" and old[j] == "r":
                red = t_s - self._since[j]
                if red < self.all_red_s - _EPS:
                    out.append(
                        LinkProblem(
                            t_s,
                            i,
                            f"link {i} green {red:.3f} s after foe {j} turned red, "
                            f"red clearance must last >= {self.all_red_s} s",
                            "red",
                        )
                    )
            elif links[j] == "r" and old[j] != "r" and self.all_red_s > _EPS:
                out.append(
                    LinkProblem(t_s, i, f"link {i} green as foe {j} turns red: no red", "red")
                )
        return out

    def observe(self, t_s: float, links: str) -> list[LinkProblem]:
        """Check ``links`` shown from ``t_s`` on and record it; returns (and keeps) the problems."""
        self.n_checked += 1
        problems = self.check(t_s, links)
        self.problems.extend(problems)
        if len(links) == self.conflicts.n_links and (self._links is None or links != self._links):
            old = self._links
            for i, c in enumerate(links):
                if old is None or old[i] != c:
                    self._since[i] = t_s if old is not None else -math.inf
            self._links = links
        self._t_s = max(self._t_s, t_s)
        return problems
