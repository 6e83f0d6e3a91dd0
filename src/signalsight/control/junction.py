"""A signalised junction as plain values: its links, which links conflict, and its stages.

A *link* is one character of SUMO's signal state string (one or more lane-to-lane connections).
A *stage* is a green phase of the junction's program: the links it shows ``G`` (protected), ``g``
(permitted: the movement yields to its foes, e.g. a left turn across oncoming traffic) or ``r``,
and the amber and all-red that follow it. Between two stages the link states are derived, one rule
per link (what a signal engineer's intergreen table says):

* green in both stages: it stays green (no needless amber) — unless it loses its protection
  (``G`` now, ``g`` next: a protected left becoming permissive), which is a loss of right of way
  like any other: amber, then red through the all-red, then ``g``;
* green now, red in the next stage: amber for the stage's amber time, then red;
* red now: red until the next stage's green starts, after the all-red.

Nothing here knows SUMO; :mod:`signalsight.sim.junction` reads a :class:`Junction` from a SUMO
network and its traffic-light program.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

from signalsight.control.state import Interval, SignalState

__all__ = ["GREEN_CHARS", "MAX_STAGES", "ConflictMatrix", "Junction", "Stage"]

GREEN_CHARS = frozenset("Gg")
STAGE_CHARS = frozenset("Ggr")
MAX_STAGES = 8


@dataclass(frozen=True)
class ConflictMatrix:
    """Which signal links conflict, and which of them give way to which.

    Attributes:
        foes: per link, the indices of the links it conflicts with (symmetric).
        yields: per link, the foes it gives way to (SUMO's ``<request response=...>``); a link
            shown ``g`` (permitted) may be green beside a foe it yields to — a permitted left
            beside the oncoming through traffic. Empty: no link yields (every foe is a hard
            conflict).
    """

    foes: tuple[frozenset[int], ...]
    yields: tuple[frozenset[int], ...] = ()

    def __post_init__(self) -> None:
        n = len(self.foes)
        if n == 0:
            raise ValueError("a conflict matrix needs at least one signal link, got none")
        if not self.yields:
            object.__setattr__(self, "yields", tuple(frozenset() for _ in range(n)))
        if len(self.yields) != n:
            raise ValueError(f"expected yields for each of {n} links, got {len(self.yields)}")
        for i, foes in enumerate(self.foes):
            for j in foes:
                if not 0 <= j < n or j == i:
                    raise ValueError(f"link {i} has foe {j}, expected another link in 0..{n - 1}")
                if i not in self.foes[j]:
                    raise ValueError(f"conflicts must be symmetric: {i} conflicts {j} but not back")
            if not self.yields[i] <= foes:
                raise ValueError(
                    f"link {i} yields to {sorted(self.yields[i] - foes)}: not its foes"
                )

    @property
    def n_links(self) -> int:
        return len(self.foes)

    def conflict(self, i: int, j: int) -> bool:
        return j in self.foes[i]

    def may_both_be_green(self, i: int, ci: str, j: int, cj: str) -> bool:
        """Whether links ``i`` and ``j`` may show ``ci`` and ``cj`` (green chars) together."""
        if j not in self.foes[i]:
            return True
        return (ci == "g" and j in self.yields[i]) or (cj == "g" and i in self.yields[j])

    def green_conflicts(self, links: str) -> list[tuple[int, int]]:
        """Pairs ``(i, j)``, ``i < j``, of conflicting links that ``links`` shows green together.

        >>> m = ConflictMatrix.from_pairs(3, [(0, 1)], yields=[(1, 0)])
        >>> m.green_conflicts("GGr"), m.green_conflicts("Ggr")
        ([(0, 1)], [])
        """
        bad = []
        for i, ci in enumerate(links):
            if ci not in GREEN_CHARS:
                continue
            for j in self.foes[i]:
                if (
                    j > i
                    and links[j] in GREEN_CHARS
                    and not self.may_both_be_green(i, ci, j, links[j])
                ):
                    bad.append((i, j))
        return bad

    @classmethod
    def from_pairs(
        cls,
        n_links: int,
        pairs: Iterable[tuple[int, int]],
        *,
        yields: Iterable[tuple[int, int]] = (),
    ) -> ConflictMatrix:
        """A matrix from conflicting pairs ``(i, j)`` (order does not matter) and, optionally,
        ``(minor, major)`` pairs where ``minor`` gives way to ``major``.

        >>> m = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
        >>> m.conflict(1, 0), m.conflict(0, 2)
        (True, False)
        """
        if isinstance(n_links, bool) or not isinstance(n_links, int) or n_links < 0:
            raise ValueError(f"expected a number of links >= 0, got {n_links!r}")
        n = n_links
        foes: list[set[int]] = [set() for _ in range(n)]
        for i, j in pairs:
            if not (0 <= i < n and 0 <= j < n):
                raise ValueError(f"conflict pair ({i}, {j}) names a link outside 0..{n - 1}")
            foes[i].add(j)
            foes[j].add(i)
        ys: list[set[int]] = [set() for _ in range(n)]
        for minor, major in yields:
            if not (0 <= minor < n and 0 <= major < n):
                raise ValueError(f"yield pair ({minor}, {major}) names a link outside 0..{n - 1}")
            ys[minor].add(major)
        return cls(tuple(frozenset(f) for f in foes), tuple(frozenset(y) for y in ys))

    @classmethod
    def all_conflicting(cls, n_links: int) -> ConflictMatrix:
        """Every link conflicts with every other: the strictest matrix."""
        return cls.from_pairs(n_links, itertools.combinations(range(n_links), 2))


@dataclass(frozen=True)
class Stage:
    """One green phase of a junction's program and the clearance after it.

    Attributes:
        green: per-link state during the green: ``G`` protected, ``g`` permitted, ``r`` red.
        amber_s: amber after this green (links losing their green show ``y``).
        all_red_s: all-red after the amber, before the next green (may be 0).
        green_s: the green's length in the junction's own (fixed-time) program, if known.
        name: a label (``"A"``, the program's phase name, ...).
    """

    green: str
    amber_s: float
    all_red_s: float
    green_s: float | None = None
    name: str = ""

    def __post_init__(self) -> None:
        bad = sorted(set(self.green) - STAGE_CHARS)
        if not self.green or bad:
            raise ValueError(
                f"stage {self.name or self.green!r}: expected link states of 'G', 'g', 'r', "
                f"got {self.green!r}"
            )
        if not any(c in GREEN_CHARS for c in self.green):
            raise ValueError(f"stage {self.name or self.green!r} shows no green link")
        if not (math.isfinite(self.amber_s) and self.amber_s > 0):
            raise ValueError(
                f"stage {self.name or self.green!r}: amber must be > 0 s, got {self.amber_s}"
            )
        if not (math.isfinite(self.all_red_s) and self.all_red_s >= 0):
            raise ValueError(
                f"stage {self.name or self.green!r}: all-red must be >= 0 s, got {self.all_red_s}"
            )
        if self.green_s is not None and not (math.isfinite(self.green_s) and self.green_s > 0):
            raise ValueError(
                f"stage {self.name or self.green!r}: green must be > 0 s, got {self.green_s}"
            )

    @property
    def clearance_s(self) -> float:
        return self.amber_s + self.all_red_s

    @property
    def green_links(self) -> frozenset[int]:
        return frozenset(i for i, c in enumerate(self.green) if c in GREEN_CHARS)


@dataclass(frozen=True)
class Junction:
    """A signalised junction: stages in program order, its conflicts and the lanes of its links.

    Attributes:
        stages: the green stages, 2 to :data:`MAX_STAGES`, in program order.
        conflicts: the links' conflict matrix.
        link_lanes: the incoming lane id of each link (``""`` where unknown; none given: all).
        link_out_lanes: the outgoing lane id of each link (``""`` where unknown; none given:
            all, as for a camera site, where no camera watches the exits).
        name: the traffic light's id.
    """

    stages: tuple[Stage, ...]
    conflicts: ConflictMatrix
    link_lanes: tuple[str, ...] = ()
    link_out_lanes: tuple[str, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        n = self.conflicts.n_links
        if not 2 <= len(self.stages) <= MAX_STAGES:
            raise ValueError(
                f"junction {self.name!r}: expected 2 to {MAX_STAGES} green stages, got "
                f"{len(self.stages)}"
            )
        for k, stage in enumerate(self.stages):
            if len(stage.green) != n:
                raise ValueError(
                    f"junction {self.name!r} stage {k}: expected {n} link states, got "
                    f"{stage.green!r}"
                )
            bad = self.conflicts.green_conflicts(stage.green)
            if bad:
                i, j = bad[0]
                raise ValueError(
                    f"junction {self.name!r} stage {k} ({stage.green}) shows conflicting links "
                    f"{i} and {j} green together: the phase plan itself is unsafe"
                )
        for label in ("link_lanes", "link_out_lanes"):
            lanes = getattr(self, label)
            if not lanes:  # none given: every link's lane unknown
                object.__setattr__(self, label, ("",) * n)
            elif len(lanes) != n:
                raise ValueError(f"expected {label} for each of {n} links, got {len(lanes)}")

    # -- shape -----------------------------------------------------------------------------------
    @property
    def n_stages(self) -> int:
        return len(self.stages)

    @property
    def n_links(self) -> int:
        return self.conflicts.n_links

    @property
    def lost_time_s(self) -> float:
        """Lost time per cycle: the sum of every stage's amber and all-red (the paper's eq. 6,
        ``L = phases × (amber + all-red)``, where every stage has the same clearance).

        >>> m = ConflictMatrix.from_pairs(2, [(0, 1)])
        >>> Junction.from_link_stages([0, 1], m, 4.0, 2.0).lost_time_s
        12.0
        """
        return sum(s.clearance_s for s in self.stages)

    @property
    def lanes(self) -> tuple[str, ...]:
        """The distinct incoming lanes of the links, in link order."""
        return tuple(dict.fromkeys(lane for lane in self.link_lanes if lane))

    @property
    def out_lanes(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(lane for lane in self.link_out_lanes if lane))

    def stage_lanes(self, stage: int) -> tuple[str, ...]:
        """Incoming lanes with a green link (``G`` or ``g``) in ``stage``."""
        s = self.stages[stage].green
        return tuple(
            dict.fromkeys(lane for i, lane in enumerate(self.link_lanes) if s[i] in GREEN_CHARS)
        )

    def critical_lanes(self, stage: int) -> tuple[str, ...]:
        """Lanes whose demand a stage serves, for flow ratios: lanes with a protected (``G``) link
        in the stage, and lanes whose links are only ever permitted (``g``) in the stage — the
        rule of SUMO's ``tlsCycleAdaptation.py``."""
        out = []
        for i, lane in enumerate(self.link_lanes):
            c = self.stages[stage].green[i]
            if not lane or c not in GREEN_CHARS:
                continue
            protected_somewhere = any(
                st.green[j] == "G"
                for st in self.stages
                for j, other in enumerate(self.link_lanes)
                if other == lane
            )
            if c == "G" or not protected_somewhere:
                out.append(lane)
        return tuple(dict.fromkeys(out))

    def stage_shares(self) -> dict[str, float]:
        """Per lane, ``1 / (stages whose critical lanes include it)``: a lane served by two
        stages sends half its flow to each (SUMO's ``tlsCycleAdaptation.py`` does the same)."""
        n: dict[str, int] = {}
        for k in range(self.n_stages):
            for lane in self.critical_lanes(k):
                n[lane] = n.get(lane, 0) + 1
        return {lane: 1.0 / c for lane, c in n.items()}

    # -- link states -----------------------------------------------------------------------------
    def links(self, state: SignalState) -> str:
        """The per-link state string shown in ``state``.

        >>> m = ConflictMatrix.from_pairs(4, [(0, 1)])
        >>> j = Junction.from_link_stages([0, 1, 0, 1], m, 4, 2)
        >>> [j.links(SignalState(1, i, 0.0)) for i in Interval]
        ['rGrG', 'ryry', 'rrrr']
        """
        now = self.stages[state.stage].green
        if state.interval is Interval.GREEN:
            return now
        nxt = self.stages[state.target(self.n_stages)].green
        chars = []
        for a, b in zip(now, nxt, strict=True):
            if a in GREEN_CHARS and b in GREEN_CHARS and not (a == "G" and b == "g"):
                chars.append(a)
            elif a in GREEN_CHARS and state.interval is Interval.AMBER:
                chars.append("y")
            else:
                chars.append("r")
        return "".join(chars)

    # -- variants --------------------------------------------------------------------------------
    def with_clearances(self, amber_s: float, all_red_s: float) -> Junction:
        """The same junction with every stage's amber and all-red set (the paper's 4 s and 2 s)."""
        stages = tuple(replace(s, amber_s=amber_s, all_red_s=all_red_s) for s in self.stages)
        return replace(self, stages=stages)

    def with_minimum_clearances(self, min_amber_s: float, min_all_red_s: float) -> Junction:
        """Clearances lengthened where a rule asks more than the program gives."""
        stages = tuple(
            replace(
                s, amber_s=max(s.amber_s, min_amber_s), all_red_s=max(s.all_red_s, min_all_red_s)
            )
            for s in self.stages
        )
        return replace(self, stages=stages)

    @classmethod
    def from_link_stages(
        cls,
        link_stages: Sequence[int],
        conflicts: ConflictMatrix,
        amber_s: float,
        all_red_s: float,
        *,
        link_lanes: Sequence[str] = (),
        name: str = "",
    ) -> Junction:
        """A junction where each link turns green in exactly one stage (the paper's two roads).

        >>> m = ConflictMatrix.from_pairs(4, [(0, 1)])
        >>> j = Junction.from_link_stages([0, 1, 0, 1], m, 4, 2)
        >>> [s.green for s in j.stages]
        ['GrGr', 'rGrG']
        """
        if len(link_stages) != conflicts.n_links:
            raise ValueError(
                f"expected one stage per link ({conflicts.n_links} links), got {len(link_stages)}"
            )
        n_stages = max(link_stages) + 1 if link_stages else 0
        stages = tuple(
            Stage(
                "".join("G" if s == k else "r" for s in link_stages),
                amber_s,
                all_red_s,
                name=chr(ord("A") + k),
            )
            for k in range(n_stages)
        )
        return cls(stages, conflicts, tuple(link_lanes), name=name)

    @classmethod
    def stages_only(cls, n_stages: int, amber_s: float, all_red_s: float) -> Junction:
        """One link per stage, every stage conflicting with every other: used when the
        junction's links are not known."""
        return cls.from_link_stages(
            list(range(n_stages)), ConflictMatrix.all_conflicting(n_stages), amber_s, all_red_s
        )
