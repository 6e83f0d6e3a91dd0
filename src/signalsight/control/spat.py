"""Signal phase and timing (SPaT): per signal group, its SAE J2735 movement state and the window
in which it next changes.

A *signal group* is one signal link (one character of the junction's link string), numbered
``1 … n`` in link order; each also carries its NEMA phase (:class:`~signalsight.control.nema.
NemaMap`'s ``link_phase``), so that a receiver keyed on phases can group them. Its state is
J2735's ``MovementPhaseState`` (SAE J2735 (2016), DE_MovementPhaseState): ``G`` is
``protected-Movement-Allowed`` (6), ``g`` ``permissive-Movement-Allowed`` (5), ``y`` after ``G``
``protected-clearance`` (8), ``y`` after ``g`` ``permissive-clearance`` (7), ``r``
``stop-And-Remain`` (3).

The window ``[minEndTime, maxEndTime]`` of the group's next change is what the sequencer and the
guard enforce, whatever the controller decides (any end of a green past the minimum, any next
stage):

* **green** — the earliest end is the stage's minimum green (or now, once past it); the latest is
  the guard's green deadline (max green, or earlier where another stage's service bound needs the
  time: Jackson's order over the stages, :class:`~signalsight.control.service.ServiceBound`) —
  where a following stage can keep the group green, the bound is instead the earliest service
  deadline of the stages that do not (the first of them to start has ended it);
* **amber** — its end, exactly (the amber is never cut nor lengthened);
* **red** — the earliest and latest start of a stage that shows the group green: after the
  clearance left, and, at the latest, that stage's service deadline (the guard starts every stage
  with demand by it) — or, where every stage that can follow shows the group green, the latest
  end of the green before it plus its clearance.

Times are the control clock's seconds, rounded up to the control tick where the bound is a latest
time (a change happens on a tick). A bound that depends on demand holds while every stage that
has a call keeps it until served (a vehicle waiting at its red); a stage without a call is not
bounded — the guard need not serve it — and its groups' ``maxEndTime`` is unknown (J2735's
36001). :func:`guard_deadlines` reads the bounds from the guard.

>>> from signalsight.control.junction import ConflictMatrix
>>> from signalsight.control.timing import TimingRules
>>> j = Junction.from_link_stages([0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4.0, 2.0)
>>> rules = TimingRules(min_green_s=5.0, max_green_s=40.0, max_cycle_s=120.0)
>>> s = spat(j, SignalState(0, Interval.GREEN, 0.0), 2.0, rules, (120.0, 100.0), tick_s=0.5)
>>> [(g.signal_group, int(g.state), g.min_end_s, g.max_end_s) for g in s.groups]
[(1, 6, 5.0, 40.0), (2, 3, 11.0, 46.0)]
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Protocol

from signalsight.control.junction import GREEN_CHARS, Junction
from signalsight.control.state import Interval, SignalState
from signalsight.control.timing import TimingRules

__all__ = [
    "TIMEMARK_UNKNOWN",
    "GroupClock",
    "GroupTiming",
    "MovementPhaseState",
    "Spat",
    "guard_deadlines",
    "movement_state",
    "spat",
    "time_mark",
]

TIMEMARK_UNKNOWN = 36001  # J2735 DE_TimeMark: "time > 3600 s" (or unknown)
_EPS = 1e-6


class MovementPhaseState(IntEnum):
    """SAE J2735 DE_MovementPhaseState."""

    UNAVAILABLE = 0
    DARK = 1
    STOP_THEN_PROCEED = 2
    STOP_AND_REMAIN = 3
    PRE_MOVEMENT = 4
    PERMISSIVE_MOVEMENT_ALLOWED = 5
    PROTECTED_MOVEMENT_ALLOWED = 6
    PERMISSIVE_CLEARANCE = 7
    PROTECTED_CLEARANCE = 8
    CAUTION_CONFLICTING_TRAFFIC = 9

    @property
    def j2735_name(self) -> str:
        """The ASN.1 identifier, e.g. ``protected-Movement-Allowed``."""
        return _NAMES[self]


_NAMES = {
    MovementPhaseState.UNAVAILABLE: "unavailable",
    MovementPhaseState.DARK: "dark",
    MovementPhaseState.STOP_THEN_PROCEED: "stop-Then-Proceed",
    MovementPhaseState.STOP_AND_REMAIN: "stop-And-Remain",
    MovementPhaseState.PRE_MOVEMENT: "pre-Movement",
    MovementPhaseState.PERMISSIVE_MOVEMENT_ALLOWED: "permissive-Movement-Allowed",
    MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED: "protected-Movement-Allowed",
    MovementPhaseState.PERMISSIVE_CLEARANCE: "permissive-clearance",
    MovementPhaseState.PROTECTED_CLEARANCE: "protected-clearance",
    MovementPhaseState.CAUTION_CONFLICTING_TRAFFIC: "caution-Conflicting-Traffic",
}


def movement_state(char: str, green_before: str = "G") -> MovementPhaseState:
    """A link character's J2735 state; ``green_before``: the link's green before an amber.

    >>> [int(movement_state(c, b)) for c, b in [("G", ""), ("g", ""), ("y", "G"), ("y", "g"),
    ...     ("r", "")]]
    [6, 5, 8, 7, 3]
    """
    if char == "G":
        return MovementPhaseState.PROTECTED_MOVEMENT_ALLOWED
    if char == "g":
        return MovementPhaseState.PERMISSIVE_MOVEMENT_ALLOWED
    if char in "yY":
        if green_before == "g":
            return MovementPhaseState.PERMISSIVE_CLEARANCE
        return MovementPhaseState.PROTECTED_CLEARANCE
    if char in "rs":
        return MovementPhaseState.STOP_AND_REMAIN
    if char == "O":
        return MovementPhaseState.DARK
    raise ValueError(f"expected a link state of 'G', 'g', 'y', 'r', got {char!r}")


def time_mark(at: dt.datetime | None, now: dt.datetime) -> int:
    """J2735 DE_TimeMark of ``at``: tenths of a second since the start of its UTC hour
    (``0 … 35999``); :data:`TIMEMARK_UNKNOWN` for ``None`` or more than an hour after ``now``.

    >>> now = dt.datetime(2026, 1, 5, 7, 59, 50, tzinfo=dt.UTC)
    >>> time_mark(now + dt.timedelta(seconds=12.34), now), time_mark(now, now)
    (23, 35900)
    >>> time_mark(now + dt.timedelta(hours=2), now), time_mark(None, now)
    (36001, 36001)
    """
    if at is None or (at - now).total_seconds() > 3600.0:
        return TIMEMARK_UNKNOWN
    utc = at.astimezone(dt.UTC) if at.tzinfo is not None else at
    seconds = utc.minute * 60 + utc.second + utc.microsecond / 1e6
    return round(seconds * 10) % 36000


@dataclass(frozen=True)
class GroupTiming:
    """One signal group's state and its next change (control-clock seconds).

    Attributes:
        signal_group: 1 … n, the link's index plus one.
        link: the link's index in the link string.
        lane: its approach lane (``""`` where unknown).
        nema_phase: the NEMA phase it belongs to (``None``: no map given, or in no phase).
        char: what it shows (``G``, ``g``, ``y``, ``r``).
        state: J2735's movement state.
        start_s: since when it shows ``char`` (``None``: not known).
        min_end_s: earliest change (``None``: never — no stage changes it).
        max_end_s: latest change (``None``: no bound — a stage without a call may never come).
        likely_s: the change on the controller's plan, where known, else on minimum greens, in
            program order (``None``: not on that path).
    """

    signal_group: int
    link: int
    lane: str
    nema_phase: int | None
    char: str
    state: MovementPhaseState
    start_s: float | None
    min_end_s: float | None
    max_end_s: float | None
    likely_s: float | None

    def to_dict(self, origin: dt.datetime | None = None, now_s: float = 0.0) -> dict[str, Any]:
        """Seconds (``*_time_s``) and, with ``origin`` (the UTC time of control second 0), the
        TimeMarks (``min_end_time``, ...) as J2735 carries them."""
        out: dict[str, Any] = {
            "signal_group": self.signal_group,
            "link": self.link,
            "lane": self.lane,
            "nema_phase": self.nema_phase,
            "link_state": self.char,
            "event_state": int(self.state),
            "event_state_name": self.state.j2735_name,
            "start_time_s": _round(self.start_s),
            "min_end_time_s": _round(self.min_end_s),
            "max_end_time_s": _round(self.max_end_s),
            "likely_time_s": _round(self.likely_s),
        }
        if origin is not None:
            now = origin + dt.timedelta(seconds=now_s)
            for key, t in (
                ("start_time", self.start_s),
                ("min_end_time", self.min_end_s),
                ("max_end_time", self.max_end_s),
                ("likely_time", self.likely_s),
            ):
                out[key] = time_mark(None if t is None else origin + dt.timedelta(seconds=t), now)
        return out


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


@dataclass(frozen=True)
class Spat:
    """The junction's SPaT at ``t_s``: the signal state and every group's timing."""

    t_s: float
    stage: int
    interval: Interval
    groups: tuple[GroupTiming, ...]

    def key(self) -> tuple[tuple[int, int | None], ...]:
        """Per group its state and latest change, to the tenth: what tells a new message from
        a repeat (the earliest and the likely change of a green past its minimum move with the
        clock)."""
        return tuple(
            (int(g.state), None if g.max_end_s is None else round(g.max_end_s * 10))
            for g in self.groups
        )

    def to_dict(self, origin: dt.datetime | None = None) -> dict[str, Any]:
        """The message: control time, J2735's ``moy`` (minute of the UTC year) and ``timeStamp``
        (milliseconds in the minute) where ``origin`` is given, and the groups."""
        out: dict[str, Any] = {
            "t_s": round(self.t_s, 3),
            "stage": self.stage,
            "interval": self.interval.value,
        }
        if origin is not None:
            now = (origin + dt.timedelta(seconds=self.t_s)).astimezone(dt.UTC)
            year = dt.datetime(now.year, 1, 1, tzinfo=dt.UTC)
            out["utc"] = now.isoformat(timespec="milliseconds")
            out["moy"] = int((now - year).total_seconds() // 60)
            out["time_stamp_ms"] = now.second * 1000 + now.microsecond // 1000
        out["groups"] = [g.to_dict(origin, self.t_s) for g in self.groups]
        return out


class GroupClock:
    """Since when each link shows what it shows: fed every displayed link string.

    >>> c = GroupClock()
    >>> c.update(0.0, "Gr"); c.update(5.0, "yr"); c.since_s
    (5.0, 0.0)
    """

    def __init__(self) -> None:
        self._links = ""
        self._since: list[float] = []

    def update(self, t_s: float, links: str) -> None:
        if len(links) != len(self._links):
            self._since = [t_s] * len(links)
        else:
            for i, (a, b) in enumerate(zip(self._links, links, strict=True)):
                if a != b:
                    self._since[i] = t_s
        self._links = links

    @property
    def since_s(self) -> tuple[float, ...]:
        return tuple(self._since)


class _Guard(Protocol):
    @property
    def rules(self) -> TimingRules: ...  # pragma: no cover - protocol

    @property
    def junction(self) -> Junction: ...  # pragma: no cover - protocol

    def service_deadline_s(self, stage: int) -> float: ...  # pragma: no cover - protocol


def guard_deadlines(
    guard: _Guard, state: SignalState, t_s: float, calls: Sequence[int] | None = None
) -> tuple[float | None, ...]:
    """Per stage, the latest start of its next green that the guard enforces at ``t_s``, or
    ``None`` where it enforces none (a stage without a call).

    ``calls``: the stages with demand now (what the sequencer was given), or ``None`` to read it
    off the guard: a stage without a call has its wait counted from now, so its deadline is a
    whole max cycle away (this reading assumes no ``GuardConfig.max_red_s``; no site sets one).
    The guard counts a stage's calls from the step after its green ends, so the stage whose amber
    starts now is read as without a call. The green stage's own: ``max_cycle_s`` after its green
    started.
    """
    mc = guard.rules.max_cycle_s
    out: list[float | None] = []
    just_ended = state.interval is Interval.AMBER and state.since_s >= t_s - _EPS
    for k in range(guard.junction.n_stages):
        d = guard.service_deadline_s(k)
        if state.is_green(k):
            out.append(d)
        elif calls is not None:
            out.append(d if k in calls else None)
        elif just_ended and k == state.stage:
            out.append(None)
        else:
            out.append(None if d >= t_s + mc - _EPS else d)
    return tuple(out)


def _edf_latest_end_s(
    stage: int, deadlines: Sequence[float | None], clearances: Sequence[float], min_green_s: float
) -> float:
    """An upper bound on the guard's latest end of ``stage``'s green: the stages with a bound in
    Jackson's order (by deadline + minimum green + clearance), each at its minimum green. With no
    constraint on the order this is the most any order allows, so no later recomputation by the
    guard (with these bounds, and others only added) can exceed it."""
    items = sorted(
        (d + min_green_s + clearances[k], k, d) for k, d in enumerate(deadlines) if d is not None
    )
    wait = clearances[stage]
    latest = math.inf
    for _, k, d in items:
        latest = min(latest, d - wait)
        wait += min_green_s + clearances[k]
    return latest


def spat(
    junction: Junction,
    state: SignalState,
    t_s: float,
    rules: TimingRules,
    deadlines_s: Sequence[float | None],
    *,
    tick_s: float = 0.0,
    planned_greens_s: Sequence[float] | None = None,
    link_phases: Sequence[int] | None = None,
    since_s: Sequence[float] | None = None,
) -> Spat:
    """Every signal group's state and next-change window at ``t_s`` (the module docstring says
    what the bounds are and what they assume).

    Args:
        junction: stages, clearances and the links' lanes.
        state: the sequencer's state (in force from ``state.since_s``, ``t_s`` or before).
        t_s: now, control seconds.
        rules: min and max green.
        deadlines_s: per stage, the latest start of its next green the guard enforces, ``None``
            for none (:func:`guard_deadlines`).
        tick_s: the control step; latest times are rounded up to it (``0``: continuous time).
        planned_greens_s: per stage the controller's planned green, for ``likely``; ``None``:
            the minimum greens.
        link_phases: per link its NEMA phase (``0``: none).
        since_s: per link since when it shows its state (:class:`GroupClock`).

    Raises:
        ValueError: ``deadlines_s`` or ``planned_greens_s`` not one per stage, ``link_phases``
            or ``since_s`` not one per link.
    """
    n, n_links = junction.n_stages, junction.n_links
    for label, seq, want in (
        ("deadlines_s", deadlines_s, n),
        ("planned_greens_s", planned_greens_s, n),
        ("link_phases", link_phases, n_links),
        ("since_s", since_s, n_links),
    ):
        if seq is not None and len(seq) != want:
            raise ValueError(f"expected {label} for each of {want}, got {len(seq)}")
    shown = junction.links(state)
    bounds = _Bounds(junction, state, t_s, rules, deadlines_s, tick_s)
    likely = _likely_changes(junction, state, shown, bounds, rules, planned_greens_s)
    groups = []
    before = junction.stages[state.stage].green
    for i, c in enumerate(shown):
        lo, hi = bounds.link(i, c)
        guess = likely[i]
        if guess is not None and lo is not None:
            guess = max(guess, lo) if hi is None else min(max(guess, lo), hi)
        phase = None if link_phases is None else (int(link_phases[i]) or None)
        groups.append(
            GroupTiming(
                signal_group=i + 1,
                link=i,
                lane=junction.link_lanes[i],
                nema_phase=phase,
                char=c,
                state=movement_state(c, before[i]),
                start_s=None if since_s is None else float(since_s[i]),
                min_end_s=lo,
                max_end_s=None if lo is None else hi,
                likely_s=None if lo is None else guess,
            )
        )
    return Spat(t_s, state.stage, state.interval, tuple(groups))


class _Bounds:
    """The stage-level windows of one state, and each link's from them."""

    def __init__(
        self,
        junction: Junction,
        state: SignalState,
        t_s: float,
        rules: TimingRules,
        deadlines: Sequence[float | None],
        tick_s: float,
    ) -> None:
        self.j, self.state, self.rules, self.deadlines = junction, state, rules, deadlines
        self.origin, self.tick = state.since_s, tick_s
        stages = junction.stages
        s = state.stage
        self.clear = [st.clearance_s for st in stages]
        mg, xg = rules.min_green_s, rules.max_green_s
        if state.interval is Interval.GREEN:
            self.green_stage = s
            self.end_min = max(t_s, state.since_s + mg)
            latest = _edf_latest_end_s(s, deadlines, self.clear, mg)
            raw = max(min(state.since_s + xg, latest), state.since_s + mg)
            self.end_max = max(self.up(raw), self.end_min)
        else:
            # the clearance towards the target is fixed; the target's green is in the future
            target = state.target(junction.n_stages)
            amber, all_red = stages[s].amber_s, stages[s].all_red_s
            if state.interval is Interval.AMBER:
                self.amber_end = state.since_s + amber
                start, start_max = (
                    self.amber_end + all_red,
                    self.up(self.up(self.amber_end) + all_red),
                )
            else:
                start = state.since_s + all_red
                start_max = self.up(start)
            self.target_start, self.target_start_max = start, start_max
            self.green_stage = target
            self.end_min = start + mg
            self.end_max = self.up(start_max + xg)

    def up(self, x: float) -> float:
        """``x`` rounded up to the control tick (a change happens on a tick)."""
        if self.tick <= 0 or not math.isfinite(x):
            return x
        return self.origin + math.ceil((x - self.origin) / self.tick - _EPS) * self.tick

    def _after(self, end: float, stage: int) -> float:
        """The latest start of the green after ``stage``'s green ends by ``end``."""
        st = self.j.stages[stage]
        amber_end = self.up(end + st.amber_s)
        return self.up(amber_end + st.all_red_s) if st.all_red_s > 0 else amber_end

    def _deadlines(self, stages: list[int], lo: float) -> list[float]:
        """The service deadlines of ``stages`` that bound a change no earlier than ``lo``: one
        already out of reach (the minimum green and clearances cannot meet it) is no promise
        the guard can keep, so it bounds nothing."""
        out = []
        for k in stages:
            d = self.deadlines[k]
            if d is not None and self.up(d) >= lo - _EPS:
                out.append(self.up(d))
        return out

    def link(self, i: int, c: str) -> tuple[float | None, float | None]:
        state = self.state
        if state.interval is not Interval.GREEN:
            target = self.green_stage
            tc = self.j.stages[target].green[i]
            if c == "y" and state.interval is Interval.AMBER:
                return self.amber_end, self.up(self.amber_end)
            if c == "r" and tc not in GREEN_CHARS:
                return self._red(i, target)
            if c == "r" or tc != c:  # turns green (or g -> G) when the target's green starts
                return self.target_start, self.target_start_max
        if c in GREEN_CHARS:
            return self._green(i, c, self.green_stage)
        return self._red(i, self.green_stage)

    def _green(self, i: int, c: str, g: int) -> tuple[float | None, float | None]:
        """Link ``i`` shows ``c`` through stage ``g``'s green (now or next): it changes at that
        green's end if the next stage drops it (or takes its protection), at the next green's
        start if that protects it (``g`` → ``G``), or later if the next stage shows it the same."""
        stages = self.j.stages
        others = [k for k in range(self.j.n_stages) if k != g]
        at_end = [
            k for k in others if stages[k].green[i] == "r" or (c, stages[k].green[i]) == ("G", "g")
        ]
        at_start = [k for k in others if (c, stages[k].green[i]) == ("g", "G")]
        keeps = [k for k in others if stages[k].green[i] == c]
        if at_end:
            lo = self.end_min
        elif at_start:
            lo = self.end_min + self.clear[g]
        else:
            return None, None  # every stage shows it so: it never changes
        highs = self._deadlines(at_end + at_start, lo)
        if not keeps:
            highs.append(self._after(self.end_max, g) if at_start else self.end_max)
        return lo, min(highs) if highs else None

    def _red(self, i: int, g: int) -> tuple[float | None, float | None]:
        """Link ``i`` red through stage ``g``'s green (now or next): green when a stage that shows
        it green starts."""
        stages = self.j.stages
        serving = [k for k in range(self.j.n_stages) if stages[k].green[i] in GREEN_CHARS]
        if not serving:
            return None, None
        lo = self.end_min + self.clear[g]
        highs = self._deadlines(serving, lo)
        if all(k in serving for k in range(self.j.n_stages) if k != g):
            highs.append(self._after(self.end_max, g))
        return lo, min(highs) if highs else None


def _likely_changes(
    junction: Junction,
    state: SignalState,
    shown: str,
    bounds: _Bounds,
    rules: TimingRules,
    planned: Sequence[float] | None,
) -> list[float | None]:
    """Each link's first change on the likely path: the greens on the plan (else at their
    minimum), the stages in program order after the current target."""
    n = junction.n_stages

    def green_s(k: int) -> float:
        if planned is None:
            return rules.min_green_s
        return min(max(float(planned[k]), rules.min_green_s), rules.max_green_s)

    st = state
    if state.interval is Interval.GREEN:
        end = min(max(state.since_s + green_s(state.stage), bounds.end_min), bounds.end_max)
    elif state.interval is Interval.AMBER:
        end = bounds.amber_end
    else:
        end = bounds.target_start
    out: list[float | None] = [None] * len(shown)
    left = set(range(len(shown)))
    for _ in range(3 * (n + 1)):
        stage = junction.stages[st.stage]
        if st.interval is Interval.GREEN:
            nxt, dur = SignalState(st.stage, Interval.AMBER, end), stage.amber_s
        elif st.interval is Interval.AMBER and stage.all_red_s > 0:
            nxt, dur = SignalState(st.stage, Interval.ALL_RED, end, st.next_stage), stage.all_red_s
        else:
            target = st.target(n)
            nxt, dur = SignalState(target, Interval.GREEN, end), green_s(target)
        links = junction.links(nxt)
        for i in list(left):
            if links[i] != shown[i]:
                out[i] = end
                left.discard(i)
        if not left:
            break
        st, end = nxt, end + dur
    return out
