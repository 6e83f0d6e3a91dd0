"""Signal states and the sequencer: the one place where the signal head is changed.

A two-phase junction cycles ``green(0) → amber(0) → all-red → green(1) → amber(1) → all-red → …``.
Controllers only decide when a green ends; the sequencer times the clearance (amber, all-red), holds
a green to its minimum, ends it at its maximum, and is the only caller of ``SignalHead.apply`` —
the seat of the safety guard.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

from signalsight.control.timing import TimingRules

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
        head: receives every new state (and nothing else changes the lights).
        rules: clearance times and green bounds.
    """

    def __init__(self, head: SignalHead, rules: TimingRules) -> None:
        self._head = head
        self._rules = rules
        self._state: SignalState | None = None
        self.transitions: list[Transition] = []

    @property
    def rules(self) -> TimingRules:
        return self._rules

    @property
    def state(self) -> SignalState:
        if self._state is None:
            raise RuntimeError("the sequencer has not been started: call start(t_s) first")
        return self._state

    def start(self, t_s: float, stage: int = 0) -> SignalState:
        """Begin with ``stage``'s green at ``t_s``."""
        self.transitions.clear()
        self._set(SignalState(stage, Interval.GREEN, t_s))
        return self.state

    def step(self, t_s: float, decision: Decision) -> SignalState:
        """Apply ``decision`` at ``t_s`` and return the state that holds from ``t_s`` on."""
        s = self.state
        r = self._rules
        elapsed = s.elapsed_s(t_s)
        if s.interval is Interval.GREEN:
            at_max = elapsed >= r.max_green_s - _EPS
            may_end = elapsed >= r.min_green_s - _EPS
            if at_max or (decision.end_green and may_end):
                self._set(SignalState(s.stage, Interval.AMBER, t_s))
        elif s.interval is Interval.AMBER:
            if elapsed >= r.amber_s - _EPS:
                self._set(SignalState(s.stage, Interval.ALL_RED, t_s))
        elif elapsed >= r.all_red_s - _EPS:
            self._set(SignalState((s.stage + 1) % r.n_phases, Interval.GREEN, t_s))
        return self.state

    def _set(self, state: SignalState) -> None:
        self._state = state
        self.transitions.append(Transition(state.since_s, state))
        self._head.apply(state)
