"""The sequencer: the one place where the signal head is changed.

A junction runs ``green(i) → amber(i) → all-red(i) → green(j) → …``, with ``j`` the next stage in
program order unless the controller names another. Controllers only decide when a green ends (and,
optionally, which stage follows); the sequencer times the clearance (each stage's amber and
all-red, from the junction), holds a green to its minimum, ends it at its maximum (or earlier where
the maximum cycle needs it), and sends every state through its
:class:`~signalsight.control.guard.SignalGuard` — the conflict monitor and the only caller of
``SignalHead.apply``. The state the guard puts in force is the sequencer's state, so a refused
request can never leave the two apart.
"""

from __future__ import annotations

from collections.abc import Collection

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.guard import GuardConfig, SignalGuard
from signalsight.control.state import (
    END_GREEN,
    HOLD,
    Decision,
    Interval,
    SignalHead,
    SignalState,
    Transition,
)
from signalsight.control.timing import TimingRules

__all__ = [
    "END_GREEN",
    "HOLD",
    "Decision",
    "Interval",
    "SignalHead",
    "SignalSequencer",
    "SignalState",
    "Transition",
]

_EPS = 1e-9


class SignalSequencer:
    """Advances the signal from controller decisions within the timing rules.

    Args:
        head: receives every new state, through the guard (nothing else changes the lights).
        rules: clearance times and green bounds.
        guard: the guard's conflict matrix, fallback plan and release policy (defaults: every
            stage conflicts with every other).
        log: event log for the guard's refusals.
    """

    def __init__(
        self,
        head: SignalHead,
        rules: TimingRules,
        guard: GuardConfig | None = None,
        *,
        log: EventLog = NULL_LOG,
    ) -> None:
        self._guard = SignalGuard(head, rules, guard, log=log)
        self._rules = rules
        self._state: SignalState | None = None
        self.transitions: list[Transition] = []

    @property
    def rules(self) -> TimingRules:
        return self._rules

    @property
    def guard(self) -> SignalGuard:
        return self._guard

    @property
    def state(self) -> SignalState:
        if self._state is None:
            raise RuntimeError("the sequencer has not been started: call start(t_s) first")
        return self._state

    def start(self, t_s: float, stage: int = 0) -> SignalState:
        """Begin with ``stage``'s green at ``t_s``."""
        self.transitions.clear()
        self._state = self._guard.start(t_s, stage)
        self.transitions.append(Transition(t_s, self._state))
        return self.state

    def step(
        self, t_s: float, decision: Decision, calls: Collection[int] | None = None
    ) -> SignalState:
        """Apply ``decision`` at ``t_s`` and return the state that holds from ``t_s`` on.

        A ``decision`` that is not a :class:`Decision` (a controller that answered nothing) is a
        fault: the guard's fallback plan takes over. ``calls``: the stages with demand now, for the
        guard's service bound (:meth:`SignalGuard.set_calls`); ``None``: every stage.
        """
        s = self.state
        if calls is not None:
            self._guard.set_calls(t_s, calls)
        r = self._rules
        if not isinstance(decision, Decision):
            self._guard.fault(t_s, f"expected a Decision from the controller, got {decision!r}")
            decision = HOLD
        elapsed = s.elapsed_s(t_s)
        requested = s
        junction = self._guard.junction
        n = junction.n_stages
        if s.interval is Interval.GREEN:
            at_max = t_s >= self._guard.green_deadline_s(s) - _EPS
            may_end = elapsed >= r.min_green_s - _EPS
            if at_max or (decision.end_green and may_end):
                nxt = decision.next_stage
                if nxt is not None and (
                    not isinstance(nxt, int)
                    or isinstance(nxt, bool)
                    or nxt == s.stage
                    or not 0 <= nxt < n
                ):
                    self._guard.fault(
                        t_s, f"controller asked for stage {nxt!r} after stage {s.stage}"
                    )
                    nxt = None
                requested = SignalState(s.stage, Interval.AMBER, t_s, nxt)
        elif s.interval is Interval.AMBER:
            amber_s, all_red_s = self._guard.clearance_s(s)
            if elapsed >= amber_s - _EPS:
                if all_red_s <= _EPS:  # no all-red: the next green follows the amber at once
                    requested = SignalState(s.target(n), Interval.GREEN, t_s)
                else:
                    requested = SignalState(s.stage, Interval.ALL_RED, t_s, s.next_stage)
        elif elapsed >= self._guard.clearance_s(s)[1] - _EPS:
            requested = SignalState(s.target(n), Interval.GREEN, t_s)
        self._state = self._guard.step(t_s, requested)
        if self._state != s:
            self.transitions.append(Transition(self._state.since_s, self._state))
        return self.state

    def take_over(self, t_s: float, reason: str) -> SignalState:
        """Take the lights from another logic (SUMO's own program): clear, then the fallback plan
        (see :meth:`SignalGuard.take_over`)."""
        self._state = self._guard.take_over(t_s, reason)
        self.transitions.append(Transition(t_s, self._state))
        return self._state

    def resume(self, t_s: float, shown: str, reason: str) -> SignalState:
        """Take the lights back after a restart from a saved simulation: what they show there is
        taken as shown from ``t_s`` (its yellows from now, so each gets its whole minimum), then
        cleared as a take-over clears (:meth:`take_over`): yellow, red clearance, then the
        fallback plan for a cycle before the controller decides again."""
        self.transitions.clear()
        self._guard.monitor.observe(t_s, shown)
        self._guard.last_links = shown
        return self.take_over(t_s, reason)
