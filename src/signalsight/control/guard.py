"""The signal guard: a software conflict monitor, the only path to the signal head.

Real cabinets carry a conflict monitor (NEMA TS-2 MMU, ATC CMU) that trips to flash on conflicting
greens or a short yellow. The guard does the same in software, before anything is shown:

* it knows the **conflict matrix** — which signal links (one character of SUMO's state string each)
  may not be green together — read from SUMO's junction foes (:meth:`ConflictMatrix.from_sumo_net`)
  or given (:meth:`ConflictMatrix.from_pairs`);
* it knows the **timing rules** (:class:`~signalsight.control.timing.TimingRules`: amber, all-red,
  min and max green, max cycle) and the state in force with its start time (monotonic sim time);
* every requested state change is checked; one that would break a rule is **refused** and replaced
  by the safe sequence — the clearance in progress is finished, then a fixed fallback plan runs —
  and the refusal is counted and logged with its reason;
* every per-link state string it emits is checked by a :class:`LinkMonitor`: no two conflicting
  links green, every green → red through amber ≥ ``amber_s`` and then all-red ≥ ``all_red_s``
  before a conflicting green.

The :class:`~signalsight.control.signal.SignalSequencer` builds its guard and sends every state
through it; nothing else holds the head.
"""

from __future__ import annotations

import concurrent.futures
import itertools
import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.signal import HOLD, Decision, Interval, SignalHead, SignalState
from signalsight.control.timing import TimingRules
from signalsight.traffic.measurements import Measurements

__all__ = [
    "ConflictMatrix",
    "GuardConfig",
    "LinkMonitor",
    "Refusal",
    "SignalGuard",
    "WatchedController",
]

log = logging.getLogger(__name__)

_EPS = 1e-6  # seconds: times are sums of float ticks; a rule is met within a microsecond
_GREEN = frozenset("Gg")
_LINK_CHARS = frozenset("Ggyr")


@dataclass(frozen=True)
class ConflictMatrix:
    """Which signal links conflict, and which stage (phase) shows each link green.

    Attributes:
        link_stages: stage index of each link, in the order of the head's state string.
        foes: per link, the indices of the links it conflicts with (symmetric).
    """

    link_stages: tuple[int, ...]
    foes: tuple[frozenset[int], ...]

    def __post_init__(self) -> None:
        n = len(self.link_stages)
        if n == 0:
            raise ValueError("a conflict matrix needs at least one signal link, got none")
        if len(self.foes) != n:
            raise ValueError(f"expected foes for each of {n} links, got {len(self.foes)}")
        for i, foes in enumerate(self.foes):
            for j in foes:
                if not 0 <= j < n or j == i:
                    raise ValueError(f"link {i} has foe {j}, expected another link in 0..{n - 1}")
                if i not in self.foes[j]:
                    raise ValueError(f"conflicts must be symmetric: {i} conflicts {j} but not back")
                if self.link_stages[i] == self.link_stages[j]:
                    raise ValueError(
                        f"links {i} and {j} conflict but both turn green in stage "
                        f"{self.link_stages[i]}: the phase plan itself shows conflicting greens"
                    )

    @property
    def n_links(self) -> int:
        return len(self.link_stages)

    @property
    def n_stages(self) -> int:
        return max(self.link_stages) + 1

    def conflict(self, i: int, j: int) -> bool:
        return j in self.foes[i]

    def state_string(self, state: SignalState) -> str:
        """The per-link characters for ``state``: ``G`` green, ``y`` amber, ``r`` red."""
        chars = []
        for stage in self.link_stages:
            if stage != state.stage or state.interval is Interval.ALL_RED:
                chars.append("r")
            else:
                chars.append("G" if state.interval is Interval.GREEN else "y")
        return "".join(chars)

    @classmethod
    def from_pairs(
        cls, link_stages: Sequence[int], pairs: Iterable[tuple[int, int]]
    ) -> ConflictMatrix:
        """A matrix from explicit conflicting pairs ``(i, j)`` (order does not matter).

        >>> m = ConflictMatrix.from_pairs([0, 1, 0, 1], [(0, 1), (0, 3), (2, 1), (2, 3)])
        >>> m.conflict(1, 0), m.conflict(0, 2)
        (True, False)
        """
        n = len(link_stages)
        foes: list[set[int]] = [set() for _ in range(n)]
        for i, j in pairs:
            if not (0 <= i < n and 0 <= j < n):
                raise ValueError(f"conflict pair ({i}, {j}) names a link outside 0..{n - 1}")
            foes[i].add(j)
            foes[j].add(i)
        return cls(tuple(int(s) for s in link_stages), tuple(frozenset(f) for f in foes))

    @classmethod
    def stages_only(cls, n_stages: int) -> ConflictMatrix:
        """One link per stage, every stage conflicting with every other: the strictest matrix,
        used when the junction's links are not known."""
        pairs = itertools.combinations(range(n_stages), 2)
        return cls.from_pairs(list(range(n_stages)), pairs)

    @classmethod
    def from_sumo_net(
        cls, net_file: str | Path, tls_id: str, link_stages: Sequence[int]
    ) -> ConflictMatrix:
        """Conflicts of traffic light ``tls_id`` read from a SUMO ``.net.xml``.

        Two links conflict when any of their connections are foes in the junction's ``<request
        foes=...>`` rows (SUMO's own conflict data, the same it uses for right of way).

        Args:
            link_stages: stage of each controlled link, in SUMO's link index order.
        """
        import sumolib

        net = sumolib.net.readNet(str(net_file), withInternal=True)
        if not net.hasNode(tls_id):
            raise ValueError(f"expected a junction {tls_id!r} in {net_file}, found none")
        node = net.getNode(tls_id)
        # tl link index -> junction link indices of its connections
        junction_links: dict[int, list[int]] = {}
        for conn in node.getConnections():
            if conn.getTLSID() != tls_id or conn.getTLLinkIndex() < 0:
                continue
            junction_links.setdefault(conn.getTLLinkIndex(), []).append(node.getLinkIndex(conn))
        n = len(link_stages)
        if sorted(junction_links) != list(range(n)):
            raise ValueError(
                f"traffic light {tls_id!r} controls links {sorted(junction_links)}, expected "
                f"0..{n - 1} (one stage given per link)"
            )
        pairs = [
            (i, j)
            for i, j in itertools.combinations(range(n), 2)
            if any(node.areFoes(a, b) for a in junction_links[i] for b in junction_links[j])
        ]
        return cls.from_pairs(link_stages, pairs)


@dataclass(frozen=True)
class LinkProblem:
    t_s: float
    link: int
    reason: str


class LinkMonitor:
    """Checks a sequence of per-link state strings (SUMO's ``rRyYgG`` characters).

    Rules checked at every change, for each link:

    1. no two conflicting links green (``G``/``g``) at once;
    2. green ends only into amber (``y``), amber lasts ≥ ``amber_s`` and ends into red;
    3. a link turns green only once every conflicting link has been red ≥ ``all_red_s``.

    Args:
        conflicts: the conflict matrix (its ``link_stages`` are not used here).
        amber_s: shortest amber.
        all_red_s: shortest red of a foe before a conflicting green.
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
        problems: list[LinkProblem] = []
        old = self._links
        for i, c in enumerate(links):
            if c in _GREEN:
                for j in m.foes[i]:
                    if links[j] in _GREEN and i < j:
                        problems.append(
                            LinkProblem(t_s, i, f"links {i} and {j} conflict, both green")
                        )
            if old is None or old[i] == c:
                continue
            held = t_s - self._since[i]
            if old[i] in _GREEN and c != "y" and c not in _GREEN:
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
            if c in _GREEN and old[i] not in _GREEN:
                for j in m.foes[i]:
                    if links[j] == "y" or (old[j] == "y" and links[j] != "r"):
                        problems.append(LinkProblem(t_s, i, f"link {i} green while foe {j} amber"))
                    elif links[j] == "r" and old[j] == "r":
                        red = t_s - self._since[j]
                        if red < self.all_red_s - _EPS:
                            problems.append(
                                LinkProblem(
                                    t_s,
                                    i,
                                    f"link {i} green {red:.3f} s after foe {j} turned red, "
                                    f"all-red must last >= {self.all_red_s} s",
                                )
                            )
                    elif links[j] == "r" and old[j] != "r" and self.all_red_s > 0:
                        problems.append(
                            LinkProblem(t_s, i, f"link {i} green as foe {j} turns red: no all-red")
                        )
        return problems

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


@dataclass(frozen=True)
class GuardConfig:
    """What the guard needs besides the timing rules.

    Attributes:
        conflicts: the junction's conflict matrix; ``None`` means one link per stage, all stages
            in conflict (:meth:`ConflictMatrix.stages_only`).
        fallback_greens_s: the fixed plan run after a refusal; ``None`` gives every stage the
            midpoint of min and max green.
        release_after_cycles: complete fallback cycles without a new fault after which the
            requester gets control back at a green start; ``None`` latches the fallback until
            :meth:`SignalGuard.reset` (a hardware monitor's behaviour).
    """

    conflicts: ConflictMatrix | None = None
    fallback_greens_s: tuple[float, ...] | None = None
    release_after_cycles: int | None = 1

    def __post_init__(self) -> None:
        if self.fallback_greens_s is not None and any(
            not (math.isfinite(g) and g > 0) for g in self.fallback_greens_s
        ):
            raise ValueError(
                f"fallback greens must be finite and > 0 s, got {self.fallback_greens_s}"
            )
        if self.release_after_cycles is not None and self.release_after_cycles < 1:
            raise ValueError(
                f"release_after_cycles must be >= 1 or None, got {self.release_after_cycles}"
            )


@dataclass(frozen=True)
class Refusal:
    """One refused request: when, what was in force, what was asked, and why not."""

    t_s: float
    current: str
    requested: str
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"t_s": self.t_s, **self.fields()}

    def fields(self) -> dict[str, Any]:
        return {"current": self.current, "requested": self.requested, "reason": self.reason}


def _describe(state: SignalState | None) -> str:
    if state is None:
        return "none"
    return f"{state.interval.value}({state.stage}) since {state.since_s:.3f} s"


class SignalGuard:
    """The conflict monitor in front of a :class:`SignalHead`.

    ``start(t, stage)`` shows the first green; ``step(t, requested)`` takes the state the
    sequencer wants from ``t`` on and returns the state actually in force (the requested one when
    it is legal, else the safe sequence's). The head is applied only on a change.

    Args:
        head: the signal head; nothing else should hold it.
        rules: amber, all-red, green and cycle bounds.
        config: conflict matrix, fallback plan, release policy.
        log: event log for refusals and fallback changes.
    """

    def __init__(
        self,
        head: SignalHead,
        rules: TimingRules,
        config: GuardConfig | None = None,
        *,
        log: EventLog = NULL_LOG,
    ) -> None:
        cfg = config or GuardConfig()
        n = rules.n_phases
        conflicts = cfg.conflicts or ConflictMatrix.stages_only(n)
        if conflicts.n_stages > n:
            raise ValueError(
                f"conflict matrix names {conflicts.n_stages} stages, the rules have {n} phases"
            )
        needed = n * rules.min_green_s + rules.lost_time_s
        if needed > rules.max_cycle_s + _EPS:
            raise ValueError(
                f"max cycle {rules.max_cycle_s} s cannot hold {n} minimum greens of "
                f"{rules.min_green_s} s plus lost time {rules.lost_time_s} s (= {needed} s)"
            )
        fallback = cfg.fallback_greens_s or tuple(
            (rules.min_green_s + rules.max_green_s) / 2 for _ in range(n)
        )
        if len(fallback) != n:
            raise ValueError(f"expected {n} fallback greens, got {fallback}")
        self._fallback_greens = tuple(
            min(max(g, rules.min_green_s), rules.max_green_s) for g in fallback
        )
        self._head = head
        self._rules = rules
        self._config = cfg
        self._conflicts = conflicts
        self._log = log
        self.monitor = LinkMonitor(conflicts, rules.amber_s, rules.all_red_s)
        self.reset()

    def reset(self) -> None:
        self._state: SignalState | None = None
        self._cycle_start_s = 0.0
        self._fallback = False
        self._fallback_greens_served = 0
        self._fallback_reasons: set[str] = set()
        self.refusals: list[Refusal] = []
        self.faults: list[Refusal] = []
        self.fallback_entries = 0
        self.last_links = ""
        self.monitor.reset()

    # -- what others may read ------------------------------------------------------------------
    @property
    def rules(self) -> TimingRules:
        return self._rules

    @property
    def conflicts(self) -> ConflictMatrix:
        return self._conflicts

    @property
    def state(self) -> SignalState:
        if self._state is None:
            raise RuntimeError("the guard has not been started: call start(t_s) first")
        return self._state

    @property
    def violations(self) -> int:
        """Refused requests (each a would-be rule violation) plus controller faults."""
        return len(self.refusals) + len(self.faults)

    @property
    def in_fallback(self) -> bool:
        return self._fallback

    def green_deadline_s(self, state: SignalState) -> float:
        """Latest end of ``state``'s green: its max green, or earlier where the max cycle needs
        the time for the remaining stages' minimum greens and clearances — never before its
        minimum green."""
        r = self._rules
        n = r.n_phases
        clearance = r.amber_s + r.all_red_s
        later = n - 1 - state.stage
        cycle_end = self._cycle_start_s + r.max_cycle_s - later * r.min_green_s
        cycle_end -= (later + 1) * clearance
        latest = min(state.since_s + r.max_green_s, cycle_end)
        return max(latest, state.since_s + r.min_green_s)

    # -- driving -------------------------------------------------------------------------------
    def start(self, t_s: float, stage: int = 0) -> SignalState:
        if not 0 <= stage < self._rules.n_phases:
            raise ValueError(f"stage must be in 0..{self._rules.n_phases - 1}, got {stage}")
        self.reset()
        state = SignalState(stage, Interval.GREEN, t_s)
        r = self._rules
        # a run that starts mid-cycle counts the earlier stages as if they had their minimums
        self._cycle_start_s = t_s - stage * (r.min_green_s + r.amber_s + r.all_red_s)
        links = self._conflicts.state_string(state)
        problems = self.monitor.check(t_s, links)
        if problems:
            raise RuntimeError(f"the first state is unsafe: {problems[0].reason}")
        self._show(t_s, state, links)
        return state

    def fault(self, t_s: float, reason: str) -> None:
        """A fault outside the guard's own checks (a controller that raised or did not answer):
        the safe sequence and the fallback plan take over."""
        first = reason not in self._fallback_reasons or not self._fallback
        record = Refusal(t_s, _describe(self._state), "-", reason)
        if first:
            self.faults.append(record)
            self._log.write("fault", t_s, source="controller", **record.fields())
            log.warning("guard: fault at %.1f s: %s", t_s, reason)
        self._enter_fallback(t_s, reason)

    def step(self, t_s: float, requested: SignalState) -> SignalState:
        cur = self.state
        if t_s < cur.since_s - _EPS:
            self._refuse(t_s, cur, requested, f"time {t_s} s is before the state start")
            return cur
        if self._fallback:
            nxt = self._safe_next(t_s)
        elif requested == cur:
            nxt = cur
            if cur.interval is Interval.GREEN and t_s > self.green_deadline_s(cur) + _EPS:
                self._refuse(
                    t_s,
                    cur,
                    requested,
                    f"green held past its deadline {self.green_deadline_s(cur):.3f} s",
                )
                nxt = self._safe_next(t_s)
        else:
            reason = self._check(t_s, cur, requested)
            if reason is None:
                nxt = requested
            else:
                self._refuse(t_s, cur, requested, reason)
                nxt = self._safe_next(t_s)
        if nxt != cur:
            links = self._conflicts.state_string(nxt)
            problems = self.monitor.check(t_s, links)
            if problems:
                # cannot happen with a valid matrix and the checks above: show all red
                self._refuse(t_s, cur, nxt, "; ".join(p.reason for p in problems))
                nxt = SignalState(cur.stage, Interval.ALL_RED, t_s)
                links = self._conflicts.state_string(nxt)
            self._show(t_s, nxt, links)
        return self.state

    # -- internals -----------------------------------------------------------------------------
    def _check(self, t_s: float, cur: SignalState, req: SignalState) -> str | None:
        r = self._rules
        n = r.n_phases
        if abs(req.since_s - t_s) > _EPS:
            return f"a new state must start now ({t_s} s), requested start {req.since_s} s"
        elapsed = t_s - cur.since_s
        if cur.interval is Interval.GREEN:
            if req.interval is not Interval.AMBER or req.stage != cur.stage:
                return f"green of stage {cur.stage} may only be followed by its amber"
            if elapsed < r.min_green_s - _EPS:
                return (
                    f"green of stage {cur.stage} ended after {elapsed:.3f} s "
                    f"< min {r.min_green_s} s"
                )
        elif cur.interval is Interval.AMBER:
            if req.interval is not Interval.ALL_RED or req.stage != cur.stage:
                return f"amber of stage {cur.stage} may only be followed by all-red"
            if elapsed < r.amber_s - _EPS:
                return f"amber of stage {cur.stage} cut at {elapsed:.3f} s < {r.amber_s} s"
        else:
            if req.interval is not Interval.GREEN or req.stage != (cur.stage + 1) % n:
                return (
                    f"all-red after stage {cur.stage} may only be followed by stage "
                    f"{(cur.stage + 1) % n}'s green"
                )
            if elapsed < r.all_red_s - _EPS:
                return f"all-red after stage {cur.stage} cut at {elapsed:.3f} s < {r.all_red_s} s"
        return None

    def _refuse(self, t_s: float, cur: SignalState, req: SignalState, reason: str) -> None:
        record = Refusal(t_s, _describe(cur), _describe(req), reason)
        self.refusals.append(record)
        self._log.write("refusal", t_s, **record.fields())
        log.warning("guard: refused at %.1f s: %s", t_s, reason)
        self._enter_fallback(t_s, reason)

    def _enter_fallback(self, t_s: float, reason: str) -> None:
        if not self._fallback:
            self.fallback_entries += 1
            self._log.write("mode", t_s, mode="guard_fallback", reason=reason)
        self._fallback = True
        self._fallback_reasons.add(reason)
        self._fallback_greens_served = 0

    def _safe_next(self, t_s: float) -> SignalState:
        """The safe sequence from the current state: finish the green at its fallback length
        (never under min green, never past its deadline), then amber, all-red, next green."""
        cur = self.state
        r = self._rules
        elapsed = t_s - cur.since_s
        if cur.interval is Interval.GREEN:
            target = self._fallback_greens[cur.stage]
            due = elapsed >= target - _EPS or t_s >= self.green_deadline_s(cur) - _EPS
            if due and elapsed >= r.min_green_s - _EPS:
                return SignalState(cur.stage, Interval.AMBER, t_s)
            return cur
        if cur.interval is Interval.AMBER:
            return (
                SignalState(cur.stage, Interval.ALL_RED, t_s)
                if elapsed >= r.amber_s - _EPS
                else cur
            )
        if elapsed >= r.all_red_s - _EPS:
            return SignalState((cur.stage + 1) % r.n_phases, Interval.GREEN, t_s)
        return cur

    def _show(self, t_s: float, state: SignalState, links: str) -> None:
        if state.interval is Interval.GREEN:
            if state.stage == 0:
                self._cycle_start_s = t_s
            if self._fallback and self._state is not None:
                self._fallback_greens_served += 1
                release = self._config.release_after_cycles
                if (
                    release is not None
                    and self._fallback_greens_served > release * self._rules.n_phases
                ):
                    self._fallback = False
                    self._fallback_reasons.clear()
                    self._log.write("mode", t_s, mode="guard_normal", reason="fallback served")
        self.monitor.observe(t_s, links)
        self._state = state
        self.last_links = links
        self._head.apply(state)


class WatchedController:
    """Wraps a controller so that one that raises, answers nonsense or stops answering hands
    the signal to the guard's fallback instead of stalling or crashing the control loop.

    Args:
        controller: any :class:`~signalsight.control.controllers.Controller`.
        guard: told of every fault (:meth:`SignalGuard.fault`).
        deadline_s: wall-clock seconds a decision may take; ``None`` calls the controller inline
            (a hang then hangs the caller). With a deadline the controller runs in one worker
            thread; a late answer is discarded and, while it is still busy, every tick is a fault.
    """

    def __init__(
        self, controller: Any, guard: SignalGuard, *, deadline_s: float | None = None
    ) -> None:
        if deadline_s is not None and not deadline_s > 0:
            raise ValueError(f"deadline must be > 0 s or None, got {deadline_s}")
        self.controller = controller
        self.guard = guard
        self.deadline_s = deadline_s
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._busy: concurrent.futures.Future[Any] | None = None

    @property
    def name(self) -> str:
        return str(getattr(self.controller, "name", type(self.controller).__name__))

    def __getattr__(self, item: str) -> Any:
        # history, next_greens_s, mode, ... of the wrapped controller
        return getattr(self.controller, item)

    def reset(self) -> None:
        self.controller.reset()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None

    def decide(self, t_s: float, measurements: Measurements, state: SignalState) -> Decision:
        try:
            decision = self._call(t_s, measurements, state)
        except TimeoutError as exc:
            self.guard.fault(t_s, f"controller {self.name!r} did not answer: {exc}")
            return HOLD
        except Exception as exc:  # any failure of a controller must not reach the lights
            self.guard.fault(t_s, f"controller {self.name!r} raised {type(exc).__name__}: {exc}")
            return HOLD
        if not isinstance(decision, Decision):
            self.guard.fault(
                t_s, f"controller {self.name!r} answered {decision!r}, expected a Decision"
            )
            return HOLD
        return decision

    def _call(self, t_s: float, measurements: Measurements, state: SignalState) -> Any:
        if self.deadline_s is None:
            return self.controller.decide(t_s, measurements, state)
        if self._busy is not None and not self._busy.done():
            raise TimeoutError(f"still busy with an earlier decision (> {self.deadline_s} s)")
        if self._pool is None:
            self._pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="controller")
        self._busy = self._pool.submit(self.controller.decide, t_s, measurements, state)
        try:
            return self._busy.result(timeout=self.deadline_s)
        except concurrent.futures.TimeoutError:
            raise TimeoutError(f"no decision within {self.deadline_s} s") from None
