"""Signal states and the sequencer: the one place where the signal head is changed.

A two-phase junction cycles ``green(0) → amber(0) → all-red → green(1) → amber(1) → all-red → …``.
Controllers only decide when a green ends; the sequencer times the clearance (amber, all-red), holds
a green to its minimum, ends it at its maximum (or earlier where the maximum cycle needs it), and
sends every state through its :class:`~signalsight.control.guard.SignalGuard` — the conflict
monitor and the only caller of ``SignalHead.apply``. The state the guard puts in force is the
sequencer's state, so a refused request can never leave the two apart.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Protocol

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.timing import TimingRules

if TYPE_CHECKING:
    from signalsight.control.guard import GuardConfig, SignalGuard

__all__ = [
    "END_GREEN",
    "HOLD",
    "Decision",
    "Interval",
    "SignalHead",
    "SignalSequencer",
    "SignalState",
]

_EPS = 1e-9


class Interval(StrEnum):
    GREEN = "green"
    AMBER = "amber"
    ALL_RED = "all_red"


@dataclass(frozen=True)
class SignalState:
    """Where the junction is: the stage (phase whose green, amber or following all-red it is),
    the interval and when it began."""

    stage: int
    interval: Interval
    since_s: float

    def elapsed_s(self, t_s: float) -> float:
        return t_s - self.since_s

    def is_green(self, stage: int) -> bool:
        return self.interval is Interval.GREEN and self.stage == stage


@dataclass(frozen=True)
class Decision:
    """A controller's answer: keep the current green, or end it now."""

    end_green: bool = False


HOLD = Decision(False)
END_GREEN = Decision(True)


class SignalHead(Protocol):
    """What shows the lights: SUMO's traffic light, or a real cabinet."""

    def apply(self, state: SignalState) -> None:  # pragma: no cover - protocol
        ...


@dataclass(frozen=True)
class Transition:
    t_s: float
    state: SignalState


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
        from signalsight.control.guard import SignalGuard  # guard.py builds on this module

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

    def step(self, t_s: float, decision: Decision) -> SignalState:
        """Apply ``decision`` at ``t_s`` and return the state that holds from ``t_s`` on.

        A ``decision`` that is not a :class:`Decision` (a controller that answered nothing) is a
        fault: the guard's fallback plan takes over.
        """
        s = self.state
        r = self._rules
        if not isinstance(decision, Decision):
            self._guard.fault(t_s, f"expected a Decision from the controller, got {decision!r}")
            decision = HOLD
        elapsed = s.elapsed_s(t_s)
        requested = s
        if s.interval is Interval.GREEN:
            at_max = t_s >= self._guard.green_deadline_s(s) - _EPS
            may_end = elapsed >= r.min_green_s - _EPS
            if at_max or (decision.end_green and may_end):
                requested = SignalState(s.stage, Interval.AMBER, t_s)
        elif s.interval is Interval.AMBER:
            if elapsed >= r.amber_s - _EPS:
                requested = SignalState(s.stage, Interval.ALL_RED, t_s)
        elif elapsed >= r.all_red_s - _EPS:
            requested = SignalState((s.stage + 1) % r.n_phases, Interval.GREEN, t_s)
        self._state = self._guard.step(t_s, requested)
        if self._state != s:
            self.transitions.append(Transition(self._state.since_s, self._state))
        return self.state
