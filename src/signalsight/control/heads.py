"""Signal heads besides SUMO's: the dry-run head, for cameras watching a real junction.

A :class:`~signalsight.control.state.SignalHead` shows what the guard hands it. With real cameras
no controller cabinet is attached here, so :class:`DryRunSignalHead` records what it *would* have
switched (time, stage, interval and the per-link string the guard checked) and writes each switch
to the event log. A real head (NTCIP 1202, a vendor's API) implements the same one verb.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.state import SignalState

__all__ = ["DryRunSignalHead", "Switch"]


@dataclass(frozen=True)
class Switch:
    """One state the head was told to show."""

    t_s: float
    stage: int
    interval: str
    links: str


class DryRunSignalHead:
    """Records the switches it would make; drives no hardware.

    Args:
        log: where each switch is written (kind ``switch``).
        keep: how many recent switches :attr:`switches` keeps (the log has them all).

    >>> from signalsight.control.state import Interval
    >>> head = DryRunSignalHead()
    >>> head.apply(SignalState(0, Interval.GREEN, 0.0), "GGrr")
    >>> head.shown(), head.switches[-1].interval
    ('GGrr', 'green')
    """

    name = "dry-run"

    def __init__(self, *, log: EventLog = NULL_LOG, keep: int = 1000) -> None:
        self._log = log
        self.switches: deque[Switch] = deque(maxlen=keep)

    def apply(self, state: SignalState, links: str) -> None:
        switch = Switch(state.since_s, state.stage, state.interval.value, links)
        self.switches.append(switch)
        self._log.write(
            "switch", state.since_s, stage=state.stage, interval=switch.interval, links=links
        )

    def shown(self) -> str:
        return self.switches[-1].links if self.switches else ""
