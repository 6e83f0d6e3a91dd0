"""A recorded run of the NTCIP head against the loopback agent: signalsight's sequencer and guard
drive :class:`~signalsight.control.ntcip_agent.NtcipAgent` through
:class:`~signalsight.control.ntcip.NtcipSignalHead`, tick by tick, and the timeline of what was
commanded and what the controller showed (``python -m signalsight.control.ntcip_loopback``,
the table in docs/ntcip.md)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from signalsight.control.junction import Junction
from signalsight.control.nema import NemaMap
from signalsight.control.ntcip_controller import (
    ControllerConfig,
    ManualClock,
    Shown,
)

if TYPE_CHECKING:
    from signalsight.control.controllers import Controller
    from signalsight.control.timing import TimingRules

from signalsight.control.ntcip_agent import NtcipAgent

_EPS = 1e-6

__all__ = [
    "LoopbackRun",
    "TimelineRow",
    "demo_junction",
    "run_loopback",
]


# -- a recorded run: the head against the agent ----------------------------------------------------
@dataclass(frozen=True)
class TimelineRow:
    """One tick: what signalsight commanded (``""`` once it stopped), what the agent showed."""

    t_s: float
    commanded: str
    shown: str
    mode: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class LoopbackRun:
    """A run of :func:`run_loopback`.

    Attributes:
        ticks: every tick, in order.
        shown: the agent's own record of what it showed (each change, with its mode).
        stopped_s: when signalsight stopped talking (no goodbye: as if killed).
        last_set_s: the agent's time of the last SET it received.
        reverted_s: when the agent went back to its own timing (``None``: it did not).
        backup_time_s: the ``unitBackupTime`` the head set.
        own_green_s: the agent's own (maximum) green.
        violations: the guard's refusals and faults while signalsight talked.
        events: the event log of signalsight's side.
    """

    ticks: tuple[TimelineRow, ...]
    shown: tuple[Shown, ...]
    stopped_s: float
    last_set_s: float | None
    reverted_s: float | None
    backup_time_s: int
    own_green_s: float
    violations: int = 0
    events: tuple[dict[str, Any], ...] = field(default=(), repr=False)

    def changes(self) -> list[TimelineRow]:
        """The ticks at which the command, the display or the mode changed."""
        out: list[TimelineRow] = []
        for row in self.ticks:
            last = out[-1] if out else None
            if last is None or (row.commanded, row.shown, row.mode) != (
                last.commanded,
                last.shown,
                last.mode,
            ):
                out.append(row)
        return out

    def greens_s(self, phase: int) -> list[tuple[float, float, str]]:
        """Each complete green of ``phase`` in the agent's record: start, length, mode."""
        out = []
        start: Shown | None = None
        for row in self.shown:
            if phase in row.greens and start is None:
                start = row
            elif phase not in row.greens and start is not None:
                out.append((start.t_s, round(row.t_s - start.t_s, 1), start.mode))
                start = None
        return out

    def table(self) -> str:
        """The changes as a Markdown table."""
        lines = [
            "| t (s) | signalsight commands | agent shows | agent mode |",
            "|---:|---|---|---|",
        ]
        for row in self.changes():
            cmd = f"`{row.commanded}`" if row.commanded else "— (stopped)"
            lines.append(f"| {row.t_s:.1f} | {cmd} | `{row.shown}` | {row.mode} |")
        return "\n".join(lines)


def demo_junction() -> tuple[Junction, TimingRules]:
    """The loopback run's junction: four approaches, north-south then east-west (phases 2 / 6,
    then 4 / 8), amber 3 s, all-red 1 s, minimum green 5 s, maximum green 12 s."""
    from signalsight.control.junction import ConflictMatrix
    from signalsight.control.timing import TimingRules

    rules = TimingRules(amber_s=3, all_red_s=1, min_green_s=5, max_green_s=12, max_cycle_s=60)
    conflicts = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
    lanes = ["n_0", "e_0", "s_0", "w_0"]
    junction = Junction.from_link_stages(
        [0, 1, 0, 1], conflicts, rules.amber_s, rules.all_red_s, link_lanes=lanes
    )
    return junction, rules


def run_loopback(
    *,
    junction: Junction | None = None,
    rules: TimingRules | None = None,
    controller: Controller | None = None,
    greens_s: Sequence[float] = (8.0, 6.0),
    talk_s: float = 30.0,
    after_s: float = 36.0,
    backup_time_s: int = 2,
    step_s: float = 0.2,
) -> LoopbackRun:
    """signalsight through the NTCIP head to the loopback agent (real SNMP on 127.0.0.1, one
    manual clock for both) for ``talk_s``; then signalsight stops talking without a goodbye,
    and the agent runs on for ``after_s``.

    Args:
        junction, rules: default :func:`demo_junction`; the agent is built from them
            (:meth:`ControllerConfig.from_nema`: its own green is the rules' maximum).
        controller: what decides the greens (default: fixed time, ``greens_s``).
        backup_time_s: the ``unitBackupTime`` the head sets.
        step_s: the control tick.
    """
    from signalsight.control.controllers import FixedTimeController
    from signalsight.control.eventlog import MemoryEventLog
    from signalsight.control.guard import GuardConfig
    from signalsight.control.ntcip import NtcipSignalHead, supervise
    from signalsight.control.ntcip_objects import render_links
    from signalsight.control.ntcip_snmp import NtcipSettings, parse_target
    from signalsight.control.signal import SignalSequencer
    from signalsight.traffic.measurements import Measurements

    if junction is None or rules is None:
        junction, rules = demo_junction()
    nema = NemaMap.from_junction(junction)
    config = ControllerConfig.from_nema(
        nema, junction, min_green_s=rules.min_green_s, max_green_s=rules.max_green_s
    )
    decider = controller or FixedTimeController(list(greens_s), tick_s=step_s)
    clock = ManualClock()
    events = MemoryEventLog()
    ticks: list[TimelineRow] = []
    with NtcipAgent(config, clock=clock) as agent:
        settings = NtcipSettings(
            parse_target(agent.target), "private", backup_time_s=backup_time_s, lag_s=0.0
        )
        head = NtcipSignalHead(settings, junction, nema=nema, log=events, clock=clock)
        seq = SignalSequencer(head, rules, GuardConfig(junction), log=events)
        seq.start(0.0, head.open(0.0))
        k, t = 0, 0.0
        while t < talk_s - _EPS:
            clock.t = t
            if k > 0:
                seq.step(t, decider.decide(t, Measurements(t, t), seq.state))
            shown = supervise(head, seq, t) or ""
            ticks.append(TimelineRow(round(t, 1), head.commanded, shown, agent.controller.mode))
            k += 1
            t = k * step_s
        head.close(release=False)  # as if killed: no goodbye
        stopped_s = round(t, 1)
        violations = seq.guard.violations
        while t < talk_s + after_s - _EPS:
            clock.t = t
            with agent.lock:
                status = agent.controller.status(t)
                mode = agent.controller.mode
            ticks.append(TimelineRow(round(t, 1), "", render_links(status, nema, junction), mode))
            k += 1
            t = k * step_s
    c = agent.controller
    return LoopbackRun(
        tuple(ticks),
        tuple(c.timeline),
        stopped_s,
        c.last_set_s,
        c.reverted_s[0] if c.reverted_s else None,
        backup_time_s,
        rules.max_green_s,
        violations,
        tuple(events.events),
    )


def _version() -> str:
    import subprocess
    from importlib.metadata import PackageNotFoundError, version

    try:
        v = version("signalsight")
    except PackageNotFoundError:
        v = "unknown"
    try:
        from pathlib import Path

        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).parent,
            check=False,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return f"signalsight {v}" + (f" (commit {commit})" if commit else "")


def main(argv: list[str] | None = None) -> int:
    """``python -m signalsight.control.ntcip_loopback``: run signalsight's head against the
    loopback agent (manual clock), stop talking, print the timeline as Markdown."""
    import argparse

    argparse.ArgumentParser(
        prog="python -m signalsight.control.ntcip_loopback",
        description="Run signalsight's NTCIP head against the loopback agent (a manual clock), "
        "stop talking, and print the timeline as Markdown.",
    ).parse_args(argv)
    run = run_loopback()
    print(f"<!-- {_version()}: python -m signalsight.control.ntcip_loopback -->")
    print(run.table())
    print(
        f"\nstopped talking at {run.stopped_s:.1f} s; last SET at {run.last_set_s} s; own "
        f"timing from {run.reverted_s} s (backup time {run.backup_time_s} s); guard "
        f"violations {run.violations}"
    )
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
