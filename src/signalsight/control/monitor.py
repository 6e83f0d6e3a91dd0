"""The per-link conflict monitor: checks every state string a signal head shows.

Real cabinets carry one (NEMA TS-2 MMU, ATC CMU): it trips on conflicting greens or a short yellow.
:class:`LinkMonitor` does the same on SUMO's ``rRyYgG`` characters, whoever produced them — our
sequencer or SUMO's own actuated logic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from signalsight.control.junction import GREEN_CHARS, ConflictMatrix

__all__ = ["LinkMonitor", "LinkProblem"]

_EPS = 1e-6  # seconds: times are sums of float ticks; a rule is met within a microsecond
_LINK_CHARS = frozenset("Ggyr")


@dataclass(frozen=True)
class LinkProblem:
    t_s: float
    link: int
    reason: str


class LinkMonitor:
    """Checks a sequence of per-link state strings.

    Rules checked at every change, for each link:

    1. no two conflicting links green (``G``/``g``) at once — except a permitted ``g`` beside a
       foe it gives way to (:meth:`ConflictMatrix.may_both_be_green`);
    2. green ends only into amber (``y``), amber lasts ≥ ``amber_s`` and ends into red;
    3. a link turns green only once every conflicting link has been red ≥ ``all_red_s``, and
       never while a foe shows amber.

    Args:
        conflicts: the conflict matrix.
        amber_s: shortest amber (the rule, e.g. 4 s in Taiwan, 3 s in many cities).
        all_red_s: shortest red of a foe before a conflicting green (may be 0).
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

    def check(self, t_s: float, links: str) -> list[LinkProblem]:
        """Problems of showing ``links`` from ``t_s`` on (nothing is recorded)."""
        m = self.conflicts
        if len(links) != m.n_links:
            return [LinkProblem(t_s, -1, f"expected {m.n_links} link states, got {links!r}")]
        bad = [i for i, c in enumerate(links) if c not in _LINK_CHARS]
        if bad:
            return [LinkProblem(t_s, i, f"unexpected link state {links[i]!r}") for i in bad]
        if t_s < self._t_s:
            return [LinkProblem(t_s, -1, f"time went back from {self._t_s} s to {t_s} s")]
        problems = [
            LinkProblem(t_s, i, f"links {i} and {j} conflict, both green")
            for i, j in m.green_conflicts(links)
        ]
        old = self._links
        if old is None:
            return problems
        for i, c in enumerate(links):
            if old[i] == c:
                continue
            held = t_s - self._since[i]
            if old[i] in GREEN_CHARS and c != "y" and c not in GREEN_CHARS:
                problems.append(LinkProblem(t_s, i, f"link {i} went {old[i]!r} -> {c!r}, no amber"))
            if old[i] == "y":
                if c != "r":
                    problems.append(
                        LinkProblem(t_s, i, f"link {i} amber ended into {c!r}, not red")
                    )
                elif held < self.amber_s - _EPS:
                    problems.append(
                        LinkProblem(
                            t_s, i, f"link {i} amber lasted {held:.3f} s < {self.amber_s} s"
                        )
                    )
            if c in GREEN_CHARS and old[i] not in GREEN_CHARS:
                problems.extend(self._check_green_start(t_s, i, c, links, old))
        return problems

    def _check_green_start(
        self, t_s: float, i: int, c: str, links: str, old: str
    ) -> list[LinkProblem]:
        out = []
        for j in self.conflicts.foes[i]:
            if links[j] in GREEN_CHARS and self.conflicts.may_both_be_green(i, c, j, links[j]):
                continue  # a permitted movement starting beside the traffic it yields to
            if links[j] == "y" or (old[j] == "y" and links[j] != "r"):
                out.append(LinkProblem(t_s, i, f"link {i} green while foe {j} amber"))
            elif links[j] == "r" and old[j] == "r":
                red = t_s - self._since[j]
                if red < self.all_red_s - _EPS:
                    out.append(
                        LinkProblem(
                            t_s,
                            i,
                            f"link {i} green {red:.3f} s after foe {j} turned red, "
                            f"all-red must last >= {self.all_red_s} s",
                        )
                    )
            elif links[j] == "r" and old[j] != "r" and self.all_red_s > 0:
                out.append(LinkProblem(t_s, i, f"link {i} green as foe {j} turns red: no all-red"))
        return out

    def observe(self, t_s: float, links: str) -> list[LinkProblem]:
        """Check ``links`` shown from ``t_s`` on and record it; returns (and keeps) the problems."""
        self.n_checked += 1
        problems = self.check(t_s, links)
        self.problems.extend(problems)
        if self._links is None or links != self._links:
            old = self._links
            for i, c in enumerate(links):
                if old is None or old[i] != c:
                    self._since[i] = t_s if old is not None else -math.inf
            self._links = links
        self._t_s = max(self._t_s, t_s)
        return problems
