"""Signal value types: the interval a junction is in, a controller's decision, the head contract.

They live apart from the sequencer and the guard so that both import them and neither imports the
other for its types.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

__all__ = ["END_GREEN", "HOLD", "Decision", "Interval", "SignalHead", "SignalState", "Transition"]


class Interval(StrEnum):
    GREEN = "green"
    AMBER = "amber"
    ALL_RED = "all_red"


@dataclass(frozen=True)
class SignalState:
    """Where the junction is.

    Attributes:
        stage: the stage whose green, amber or following all-red it is.
        interval: green, amber or all-red.
        since_s: when the interval began.
        next_stage: in an amber or all-red, the stage whose green follows; ``None`` means the next
            stage in program order (``(stage + 1) % n``).

    >>> SignalState(0, Interval.AMBER, 10.0).target(3)
    1
    >>> SignalState(2, Interval.AMBER, 0.0, next_stage=0).target(3)
    0
    """

    stage: int
    interval: Interval
    since_s: float
    next_stage: int | None = None

    def elapsed_s(self, t_s: float) -> float:
        return t_s - self.since_s

    def is_green(self, stage: int) -> bool:
        return self.interval is Interval.GREEN and self.stage == stage

    def target(self, n_stages: int) -> int:
        """The stage whose green comes next (after this amber / all-red), of ``n_stages``."""
        return (self.stage + 1) % n_stages if self.next_stage is None else self.next_stage


@dataclass(frozen=True)
class Decision:
    """A controller's answer at one tick.

    Attributes:
        end_green: end the current green now (the sequencer holds it to the minimum green).
        next_stage: the stage to serve after this green, whenever the green ends (by this
            decision or at its maximum); ``None`` serves the stages in program order.
    """

    end_green: bool = False
    next_stage: int | None = None


HOLD = Decision(False)
END_GREEN = Decision(True)


class SignalHead(Protocol):
    """What shows the lights: SUMO's traffic light, or a real cabinet.

    ``apply`` gets the state and the per-link string (SUMO's ``rRyYgG`` characters) that the
    guard checked; a head shows exactly that string."""

    def apply(self, state: SignalState, links: str) -> None:  # pragma: no cover - protocol
        ...


@dataclass(frozen=True)
class Transition:
    t_s: float
    state: SignalState
