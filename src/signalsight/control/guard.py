"""The signal guard: a software conflict monitor, the only path to the signal head.

* It knows the **junction** (:class:`~signalsight.control.junction.Junction`: stages, their
  clearances, the conflict matrix), the **timing rules** (the shortest amber and all-red a link
  may show, min and max green, max cycle) and the state in force with its start time.
* Every requested state change is checked; one that would break a rule is **refused** and replaced
  by the safe sequence — the clearance in progress is finished, then a fixed fallback plan runs —
  and the refusal is counted and logged with its reason.
* It bounds every stage's wait, whatever the controller asks: each stage's green starts within
  ``max_cycle_s`` of its previous green start (and within its maximum red after its previous
  green, where :attr:`GuardConfig.max_red_s` sets one). A green is ended in time for that, and a
  next stage that would make another stage miss its bound is replaced by the stage that leaves
  the most time (the earliest-deadline stage whenever that order can keep every bound; each such
  replacement is counted in :attr:`SignalGuard.service_overrides` and logged). The bound holds
  for every stage with demand (:meth:`SignalGuard.set_calls`, from the detection); without
  detection every stage counts as having demand (a recall on every stage).
* Every per-link state string it emits is checked by a
  :class:`~signalsight.control.monitor.LinkMonitor` and handed to the head together with the
  state, so the head shows exactly the string that was checked. Any problem the monitor sees is a
  refusal: counted in :attr:`SignalGuard.violations` and latched into the fallback.
* Where another logic drives the lights (SUMO's own actuated program), :meth:`SignalGuard.preview`
  judges the states it could show next before they reach the lights, :meth:`SignalGuard.observe`
  checks every string it shows, and :meth:`SignalGuard.take_over` completes the running yellows
  and red clearances and runs the fallback plan.

The :class:`~signalsight.control.signal.SignalSequencer` builds its guard and sends every state
through it; nothing else holds the head.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Collection
from dataclasses import dataclass, replace
from typing import Any

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.junction import GREEN_CHARS, Junction
from signalsight.control.monitor import LinkMonitor, LinkProblem
from signalsight.control.service import ServiceBound
from signalsight.control.state import Interval, SignalHead, SignalState
from signalsight.control.timing import TimingRules

__all__ = ["GuardConfig", "Refusal", "SignalGuard"]

log = logging.getLogger(__name__)

_EPS = 1e-6  # seconds: times are sums of float ticks; a rule is met within a microsecond


@dataclass(frozen=True)
class GuardConfig:
    """What the guard needs besides the timing rules.

    Attributes:
        junction: the junction's stages and conflict matrix; ``None`` means one link per stage,
            every stage in conflict with every other (:meth:`Junction.stages_only`), with the
            rules' clearances.
        fallback_greens_s: the fixed plan run after a refusal, one green per stage; ``None``
            gives every stage the midpoint of min and max green.
        release_after_cycles: complete fallback cycles without a new fault after which the
            requester gets control back at a green start; ``None`` latches the fallback until
            :meth:`SignalGuard.reset` (a hardware monitor's behaviour).
        max_red_s: per stage, the longest it may wait for its green after its previous green
            ended (``None`` for a stage, or for all: only the max cycle bounds it).
    """

    junction: Junction | None = None
    fallback_greens_s: tuple[float, ...] | None = None
    release_after_cycles: int | None = 1
    max_red_s: tuple[float | None, ...] | None = None

    def __post_init__(self) -> None:
        if self.fallback_greens_s is not None and any(
            not (math.isfinite(g) and g > 0) for g in self.fallback_greens_s
        ):
            raise ValueError(
                f"fallback greens must be finite and > 0 s, got {self.fallback_greens_s}"
            )
        if self.max_red_s is not None and any(
            m is not None and not (math.isfinite(m) and m > 0) for m in self.max_red_s
        ):
            raise ValueError(f"max reds must be finite and > 0 s, got {self.max_red_s}")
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
    to = "" if state.next_stage is None else f" -> {state.next_stage}"
    return f"{state.interval.value}({state.stage}{to}) since {state.since_s:.3f} s"


class SignalGuard:
    """The conflict monitor in front of a :class:`SignalHead`.

    ``start(t, stage)`` shows the first green; ``step(t, requested)`` takes the state the
    sequencer wants from ``t`` on and returns the state actually in force (the requested one when
    it is legal, else the safe sequence's). The head is applied only on a change.

    Args:
        head: the signal head; nothing else should hold it.
        rules: the shortest amber and all-red any link may show, green and cycle bounds.
        config: junction, fallback plan, release policy.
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
        junction = cfg.junction or Junction.stages_only(
            rules.n_phases, rules.amber_s, rules.all_red_s
        )
        for k, s in enumerate(junction.stages):
            if s.amber_s < rules.amber_s - _EPS or s.all_red_s < rules.all_red_s - _EPS:
                raise ValueError(
                    f"stage {k} clears with {s.amber_s} s amber and {s.all_red_s} s all-red, "
                    f"below the rules' {rules.amber_s} s and {rules.all_red_s} s"
                )
        n = junction.n_stages
        needed = n * rules.min_green_s + junction.lost_time_s
        if needed > rules.max_cycle_s + _EPS:
            raise ValueError(
                f"max cycle {rules.max_cycle_s} s cannot hold {n} minimum greens of "
                f"{rules.min_green_s} s plus lost time {junction.lost_time_s} s (= {needed} s)"
            )
        fallback = cfg.fallback_greens_s or tuple(
            (rules.min_green_s + rules.max_green_s) / 2 for _ in range(n)
        )
        if len(fallback) != n:
            raise ValueError(f"expected {n} fallback greens, got {fallback}")
        self.service = ServiceBound(junction, rules, cfg.max_red_s)
        self._fallback_greens = tuple(
            min(max(g, rules.min_green_s), rules.max_green_s) for g in fallback
        )
        self._head = head
        self._rules = rules
        self._config = cfg
        self._junction = junction
        self._log = log
        self.monitor = LinkMonitor(junction.conflicts, rules.amber_s, rules.all_red_s)
        self.reset()

    def reset(self) -> None:
        self._state: SignalState | None = None
        self.service.restart(0.0)
        self._fallback = False
        self._fallback_greens_served = 0
        self._fallback_reasons: set[str] = set()
        # a take-over in progress: the state, its string, its yellow and its red clearance
        self._override: tuple[SignalState, str, float, float] | None = None
        self.refusals: list[Refusal] = []
        self.faults: list[Refusal] = []
        self.fallback_entries = 0
        self.service_overrides = 0
        self._tick_s = 0.0  # the interval between step times, learnt from them
        self._last_step_s = -math.inf
        self.last_links = ""
        self.shown_log: list[tuple[float, str]] = []
        self.monitor.reset()

    # -- what others may read ------------------------------------------------------------------
    @property
    def rules(self) -> TimingRules:
        return self._rules

    @property
    def junction(self) -> Junction:
        return self._junction

    @property
    def state(self) -> SignalState:
        if self._state is None:
            raise RuntimeError("the guard has not been started: call start(t_s) first")
        return self._state

    @property
    def violations(self) -> int:
        """Refused requests (each a would-be rule violation), every problem the monitor saw on a
        string at the lights, and controller faults."""
        return len(self.refusals) + len(self.faults)

    @property
    def in_fallback(self) -> bool:
        return self._fallback

    def clearance_s(self, state: SignalState) -> tuple[float, float]:
        """Amber and all-red after ``state``'s stage."""
        s = self._junction.stages[state.stage]
        return s.amber_s, s.all_red_s

    def service_deadline_s(self, stage: int) -> float:
        """Latest start of ``stage``'s next green (the service bound, :class:`ServiceBound`)."""
        return self.service.deadline_s(stage)

    def green_deadline_s(self, state: SignalState) -> float:
        """Latest end of ``state``'s green: its max green, or earlier where another stage's
        service bound needs the time (every stage's minimum green and clearance in
        earliest-deadline order; on the grid of the step times seen, so that the last step
        before the bound ends it) — never before its minimum green."""
        r = self._rules
        latest = self.service.latest_end_s(state)
        if self._tick_s > 0 and math.isfinite(latest):
            ticks = math.floor((latest - state.since_s) / self._tick_s + 1e-6)
            latest = state.since_s + ticks * self._tick_s
        latest = min(state.since_s + r.max_green_s, latest)
        return max(latest, state.since_s + r.min_green_s)

    def check_plan(self, greens_s: object) -> str | None:
        """Why a fixed plan may not run at this junction, or ``None`` (see
        :meth:`TimingRules.plan_problem`): an operator's plan is checked here before it reaches
        the sequencer."""
        clearances = [stage.clearance_s for stage in self._junction.stages]
        return self._rules.plan_problem(greens_s, clearances)

    # -- driving -------------------------------------------------------------------------------
    def start(self, t_s: float, stage: int = 0) -> SignalState:
        n = self._junction.n_stages
        if isinstance(stage, bool) or not isinstance(stage, int) or not 0 <= stage < n:
            raise ValueError(f"stage must be in 0..{n - 1}, got {stage}")
        self.reset()
        state = SignalState(stage, Interval.GREEN, t_s)
        self.service.restart(t_s)  # every stage's wait counts from the start
        links = self._junction.links(state)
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

    def set_calls(self, t_s: float, calls: Collection[int]) -> None:
        """The stages with demand at ``t_s`` (a vehicle waiting or approaching on one of their
        lanes, or a lane whose detection has failed). The service bound holds for a stage while
        it has demand: a stage without one is not forced in, and its wait counts from the first
        moment it has demand again (or its last green, if later). Never called: every stage has
        demand all the time (no detection: a recall on every stage)."""
        cur = self._state
        for k in range(self._junction.n_stages):
            if k in calls or (cur is not None and cur.is_green(k)):
                continue
            self.service.no_demand(k, t_s)

    def step(self, t_s: float, requested: SignalState) -> SignalState:
        cur = self.state
        if t_s > self._last_step_s + _EPS:
            if math.isfinite(self._last_step_s):  # the shortest interval seen
                dt = t_s - self._last_step_s
                self._tick_s = dt if self._tick_s <= 0 else min(self._tick_s, dt)
            self._last_step_s = t_s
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
        nxt = self._within_bounds(t_s, cur, nxt)
        if nxt != cur:
            links = self._links_of(nxt)
            problems = self.monitor.check(t_s, links)
            if problems:
                # cannot happen with a valid junction and the checks above: the lights keep what
                # they show, and the fallback's safe sequence goes on from it
                self._refuse(t_s, cur, nxt, "; ".join(p.reason for p in problems))
                return cur
            self._show(t_s, nxt, links)
        return self.state

    def _within_bounds(self, t_s: float, cur: SignalState, nxt: SignalState) -> SignalState:
        """``nxt``, its next stage replaced where it would make another stage miss its bound."""
        n = self._junction.n_stages
        if not (cur.interval is Interval.GREEN and nxt.interval is Interval.AMBER):
            return nxt
        wanted = nxt.target(n)
        to = self.service.served_target(t_s, cur, wanted)
        if to == wanted:
            return nxt
        self.service_overrides += 1
        self._log.write(
            "service",
            t_s,
            stage=cur.stage,
            requested=wanted,
            served=to,
            reason=f"stage {to} is due by {self.service_deadline_s(to):.1f} s",
        )
        return replace(nxt, next_stage=to)

    # -- another logic at the lights -----------------------------------------------------------
    def preview(self, t_s: float, links: str) -> list[LinkProblem]:
        """Judge a string another logic (SUMO's own program) could show from ``t_s`` on, before
        it reaches the lights. Each problem is a refusal (counted in :attr:`violations`); the
        caller must then keep it off the lights with :meth:`take_over`. Nothing is shown."""
        if links == self.last_links:
            return []
        problems = self.monitor.check(t_s, links)
        for p in problems:
            record = Refusal(t_s, "external program (next state)", links, f"{p.kind}: {p.reason}")
            self.refusals.append(record)
            self._log.write("refusal", t_s, **record.fields())
            log.warning(
                "guard: the external program would show %s at %.1f s: %s", links, t_s, p.reason
            )
        return problems

    def observe(self, t_s: float, links: str) -> list[LinkProblem]:
        """Check a state string another logic (SUMO's own program) shows from ``t_s`` on.

        Each problem is a refusal (counted in :attr:`violations`); the caller should then hand the
        lights to :meth:`take_over`."""
        if links == self.last_links:
            return []
        problems = self.monitor.observe(t_s, links)
        self.last_links = links
        self.shown_log.append((t_s, links))
        self._count(t_s, "external program", links, problems)
        return problems

    def take_over(self, t_s: float, reason: str) -> SignalState:
        """Take the lights from another logic, with no cut clearance: every green link turns
        yellow; a link already yellow stays yellow until its minimum yellow is complete; all
        yellows end together, then every link is red for the red clearance (counted from the
        last yellow's end), then the fallback plan runs from the stage after the one that was
        green. With nothing green or yellow, the red clearance left over runs first."""
        shown = self.monitor.links or ""
        r = self._rules
        greens = {i for i, c in enumerate(shown) if c in GREEN_CHARS}
        yellows = [i for i, c in enumerate(shown) if c == "y"]
        overlap = [len(greens & s.green_links) for s in self._junction.stages]
        stage = overlap.index(max(overlap))
        self._enter_fallback(t_s, reason)
        # the service bounds count from the take-over
        self.service.restart(t_s)
        if greens or yellows:
            # a running yellow finishes its minimum; new yellows get the whole one
            ends = [self.monitor.since_s(i) + r.amber_s for i in yellows]
            if greens:
                ends.append(t_s + r.amber_s)
            amber_s = max(max(ends) - t_s, 0.0)
            state = SignalState(stage, Interval.AMBER, t_s)
            links = "".join("y" if c in GREEN_CHARS or c == "y" else "r" for c in shown)
            if amber_s <= _EPS:  # the yellows are done: red clearance from now
                state = SignalState(stage, Interval.ALL_RED, t_s)
                links = self._all_red_from(shown)
                amber_s = 0.0
        else:
            # all red already: whatever red clearance is left since the last yellow ended
            amber_s = 0.0
            state = SignalState(stage, Interval.ALL_RED, t_s)
            links = self._all_red_from(shown)
        self._override = (state, links, amber_s, self._red_left_s(t_s, shown))
        self._show(t_s, state, links)
        return state

    def _red_left_s(self, t_s: float, shown: str) -> float:
        """The red clearance still owed at ``t_s``: all of it after a yellow, or what is left
        since the last link turned red."""
        r = self._rules
        if any(c != "r" for c in shown):
            return r.all_red_s
        last_red = max((self.monitor.since_s(i) for i in range(len(shown))), default=-math.inf)
        return min(max(last_red + r.all_red_s - t_s, 0.0), r.all_red_s)

    # -- internals -----------------------------------------------------------------------------
    def _all_red_from(self, shown: str) -> str:
        return "r" * (len(shown) or self._junction.n_links)

    def _check(self, t_s: float, cur: SignalState, req: SignalState) -> str | None:
        r = self._rules
        n = self._junction.n_stages
        if abs(req.since_s - t_s) > _EPS:
            return f"a new state must start now ({t_s} s), requested start {req.since_s} s"
        elapsed = t_s - cur.since_s
        amber_s, all_red_s = self.clearance_s(cur)
        target = cur.target(n)
        if cur.interval is Interval.GREEN:
            if req.interval is not Interval.AMBER or req.stage != cur.stage:
                return f"green of stage {cur.stage} may only be followed by its amber"
            to = req.target(n)
            if not 0 <= to < n or to == cur.stage:
                return f"green of stage {cur.stage} cannot clear towards stage {to}"
            if elapsed < r.min_green_s - _EPS:
                return (
                    f"green of stage {cur.stage} ended after {elapsed:.3f} s "
                    f"< min {r.min_green_s} s"
                )
        elif cur.interval is Interval.AMBER:
            straight_to_green = all_red_s <= _EPS and req.interval is Interval.GREEN
            if straight_to_green:
                if req.stage != target:
                    return f"amber of stage {cur.stage} may only be followed by stage {target}"
            elif (
                req.interval is not Interval.ALL_RED
                or req.stage != cur.stage
                or req.target(n) != target
            ):
                return f"amber of stage {cur.stage} may only be followed by all-red"
            if elapsed < amber_s - _EPS:
                return f"amber of stage {cur.stage} cut at {elapsed:.3f} s < {amber_s} s"
        else:
            if req.interval is not Interval.GREEN or req.stage != target:
                return (
                    f"all-red after stage {cur.stage} may only be followed by stage "
                    f"{target}'s green"
                )
            if elapsed < all_red_s - _EPS:
                return f"all-red after stage {cur.stage} cut at {elapsed:.3f} s < {all_red_s} s"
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
        n = self._junction.n_stages
        elapsed = t_s - cur.since_s
        amber_s, all_red_s = self.clearance_s(cur)
        override = self._override
        taken_over = override is not None and override[0] == cur
        if override is not None and taken_over:  # clearing another logic's state
            _, _, amber_s, all_red_s = override  # its yellows completed, then red
        if cur.interval is Interval.GREEN:
            target = self._fallback_greens[cur.stage]
            due = elapsed >= target - _EPS or t_s >= self.green_deadline_s(cur) - _EPS
            if due and elapsed >= r.min_green_s - _EPS:
                return SignalState(cur.stage, Interval.AMBER, t_s)
            return cur
        if cur.interval is Interval.AMBER:
            if elapsed < amber_s - _EPS:
                return cur
            if all_red_s <= _EPS:
                return SignalState(cur.target(n), Interval.GREEN, t_s)
            return SignalState(cur.stage, Interval.ALL_RED, t_s, cur.next_stage)
        if elapsed >= all_red_s - _EPS:
            return SignalState(cur.target(n), Interval.GREEN, t_s)
        return cur

    def _links_of(self, state: SignalState) -> str:
        """The string ``state`` shows: the junction's, or during a take-over the clearance of
        whatever the other logic had shown."""
        if self._override is not None:
            shown, links, _, _ = self._override
            if state == shown:
                return links
            if (
                shown.interval is Interval.AMBER
                and state.interval is Interval.ALL_RED
                and state.stage == shown.stage
            ):
                return self._all_red_from(links)
        return self._junction.links(state)

    def _count(self, t_s: float, current: str, links: str, problems: list[LinkProblem]) -> None:
        """Every problem the monitor saw at the lights: a refusal, latched into the fallback."""
        for p in problems:
            record = Refusal(t_s, current, links, f"{p.kind}: {p.reason}")
            self.refusals.append(record)
            self._log.write("refusal", t_s, **record.fields())
            log.warning("guard: %s shown at %.1f s: %s", links, t_s, p.reason)
        if problems:
            self._enter_fallback(t_s, problems[0].reason)

    def _show(self, t_s: float, state: SignalState, links: str) -> None:
        if self._override is not None and self._override[0] != state:
            if state.interval is Interval.ALL_RED:
                self._override = (state, links, self._override[2], self._override[3])
            else:
                self._override = None
        prev = self._state
        if prev is not None and prev.interval is Interval.GREEN and state != prev:
            self.service.green_ended(prev.stage, t_s)
        if state.interval is Interval.GREEN:
            self.service.green_started(state.stage, t_s)
            if self._fallback and self._state is not None:
                self._fallback_greens_served += 1
                release = self._config.release_after_cycles
                if (
                    release is not None
                    and self._fallback_greens_served > release * self._junction.n_stages
                ):
                    self._fallback = False
                    self._fallback_reasons.clear()
                    self._log.write("mode", t_s, mode="guard_normal", reason="fallback served")
        problems = self.monitor.observe(t_s, links)
        self._state = state
        if links != self.last_links:
            self.shown_log.append((t_s, links))
        self.last_links = links
        self._head.apply(state, links)
        self._count(t_s, _describe(state), links, problems)
