"""An actuated controller in a cabinet as the signal head, through NTCIP 1202 over SNMP.

signalsight's sequencer and guard decide when a stage's green ends and which stage follows; a
cabinet's controller times its phases itself (minimum green, yellow change, red clearance) and
takes commands per phase through the *phase control group* objects of NTCIP 1202 (one bit per
phase, eight phases a group). :class:`NtcipSignalHead` turns each state the guard hands it into
those commands and reads the *phase status group* objects back:

=========================  ===============================  ====================================
signalsight state          phase control group bits         why
=========================  ===============================  ====================================
green of stage k           hold: k's phases                 the green lasts until we end it
                           vehicle call: the next stage's   the controller has a call to go to
                           omit: every other phase          nothing else is served
amber / all-red after k    force-off: k's phases            the green ends now (the controller
 (towards stage j)         vehicle call: j's phases         times its own yellow and red
                           omit: every phase not in j       clearance, then serves j)
=========================  ===============================  ====================================

Stages become phases through :class:`~signalsight.control.nema.NemaMap` (two rings, the
barrier between them). Every SET also resets the controller's backup timer (``unitBackupTime``,
set at :meth:`NtcipSignalHead.open`); the head repeats the current command at a quarter of that
time, so a signalsight that stops talking leaves the cabinet on its own timing within the backup
time. The read-back (reds, yellows, greens) is rendered to the per-link string and checked by the
guard each tick (:func:`supervise`); a SET or GET that fails is a guard fault, and the fallback.

Object identifiers: NTCIP 1202 (AASHTO / ITE / NEMA), the ``asc`` node
1.3.6.1.4.1.1206.4.2.1 — checked against a pysmi compilation of the standard's ``1202ASC.mib``
(github.com/Metrolla-Inc/ntcipy, ``py_mibs/ASC_MIB1.py`` at a6f9af7: phaseStatusGroupTable
asc.1.4, phaseControlGroupTable asc.1.5, unitBackupTime asc.3.3, read-write 0 … 65535 s). The
bit order and the backup behaviour are the MIB's descriptions (quoted in
github.com/gault00/ATSPMlite, ``ATSPMWatchDog/NTCIPPhaseControl.cs``): "Bit 0: Phase # =
(phaseStatusGroupNumber * 8) - 7"; the control objects are reset to zero in backup mode, and "a
write to this object shall reset the Backup timer".

SNMPv2c only (a community string); the library is ``pysnmp`` 7 (its asyncio API, run on one
event loop in a thread of the head's own).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.junction import Junction
from signalsight.control.nema import NemaMap
from signalsight.control.ntcip_objects import (
    PHASES_PER_GROUP,
    RELEASE,
    UNIT_BACKUP_TIME,
    PhaseCommand,
    PhaseStatus,
    StatusColumn,
    command_for,
    control_oid,
    render_links,
    stage_shown,
    status_oid,
)
from signalsight.control.ntcip_snmp import (
    NtcipError,
    NtcipSettings,
    SnmpSession,
)
from signalsight.control.state import Interval, SignalState

if TYPE_CHECKING:
    from signalsight.control.signal import SignalSequencer

__all__ = [
    "NtcipSignalHead",
    "release_controller",
    "supervise",
]

log = logging.getLogger(__name__)


# -- the head -----------------------------------------------------------------------------------
_STATUS_OIDS = [
    status_oid(c) for c in (StatusColumn.REDS, StatusColumn.YELLOWS, StatusColumn.GREENS)
]


RELEASE_SETS = [(control_oid(c), m) for c, m in RELEASE.masks().items()]


def release_controller(settings: NtcipSettings) -> None:
    """Clear every command of the controller at ``settings.target`` (its own timing at once),
    from a session of its own: what the API does when the control process that held the head is
    gone (:mod:`signalsight.serve.process`).

    Raises:
        NtcipError: the SET was refused or not answered.
    """
    snmp = SnmpSession(settings)
    try:
        snmp.set(RELEASE_SETS)
    finally:
        snmp.close()


class NtcipSignalHead:
    """Drives an NTCIP 1202 controller from the guard's states; reads its phase status back.

    ``open`` connects, sets ``unitBackupTime`` and returns the stage the controller shows green
    (the sequencer starts there). ``apply`` (the guard's only call) SETs the stage's phase
    commands; it never raises, because it runs inside the guard's step: a failure is kept and
    raised by the next :meth:`read`, which also repeats the command before the backup timer
    runs out and GETs the reds, yellows and greens as a per-link string.

    Args:
        settings: the controller's address, community, backup time and timeouts.
        junction: the junction whose stages the guard runs.
        nema: its stages as NEMA phases (default :meth:`NemaMap.from_junction`; phases 1 … 8).
        log: event log (kinds ``switch``: each command; ``ntcip``: open, failures, mismatches,
            close).
        clock: monotonic seconds, for the backup refresh (the controller's timer runs on real
            time, whatever the control clock does).
    """

    name = "ntcip"

    def __init__(
        self,
        settings: NtcipSettings,
        junction: Junction,
        *,
        nema: NemaMap | None = None,
        log: EventLog = NULL_LOG,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        nema = nema or NemaMap.from_junction(junction)
        if len(nema.stage_phases) != junction.n_stages:
            raise ValueError(
                f"expected phases for each of the junction's {junction.n_stages} stages, got "
                f"{len(nema.stage_phases)}"
            )
        stray = [p for p in nema.phases if not 1 <= p <= PHASES_PER_GROUP]
        if stray:
            raise ValueError(f"the NTCIP head drives phases 1 … 8 (one phase group), got {stray}")
        self.settings = settings
        self.junction = junction
        self.nema = nema
        self._log = log
        self._clock = clock
        self._snmp: SnmpSession | None = None
        self.state: SignalState | None = None
        self.command: PhaseCommand | None = None
        self.commanded = ""  # the links of the last apply
        self.previous = ""  # the links before them
        self.changed_s = -math.inf  # when the commanded links last changed (control time)
        self.shown_links = ""  # the last read-back
        self.status: PhaseStatus | None = None
        self.sets = 0
        self.reads = 0
        self._last_set_t = -math.inf
        self._last_set_wall = -math.inf
        self._failure: NtcipError | None = None
        self._failed_s = -math.inf
        self._mismatch = ""
        self._last_t = 0.0  # the latest control time seen (the close is logged there)

    @property
    def is_open(self) -> bool:
        return self._snmp is not None

    @property
    def failure(self) -> NtcipError | None:
        """The failure waiting to be raised by :meth:`read` (``None``: the last call worked)."""
        return self._failure

    def open(
        self,
        t_s: float = 0.0,
        *,
        wait_s: float = 30.0,
        poll_s: float = 0.2,
        sleep: Callable[[float], None] = time.sleep,
    ) -> int:
        """Connect, set the backup time, and wait up to ``wait_s`` (on the head's clock) for the
        controller to show one stage's green; hold it there and return the stage.

        Raises:
            NtcipError: a refused or unanswered SET / GET, or no stage's green within
                ``wait_s``.
        """
        if self._snmp is None:
            self._snmp = SnmpSession(self.settings)
        self._last_t = max(self._last_t, t_s)
        s = self.settings
        try:
            self._snmp.set([(UNIT_BACKUP_TIME, s.backup_time_s)])
            deadline = self._clock() + wait_s
            while True:
                status = self._read_status()
                stage = stage_shown(status, self.nema)
                if stage is not None:
                    break
                if self._clock() >= deadline:
                    raise NtcipError(
                        f"ntcip: {s.target} showed no stage's green within {wait_s:g} s (greens "
                        f"{sorted(status.greens)}, yellows {sorted(status.yellows)}; the stages' "
                        f"phases are {[list(p) for p in self.nema.stage_phases]})"
                    )
                sleep(poll_s)
            self.command = command_for(
                SignalState(stage, Interval.GREEN, t_s), self.nema.stage_phases
            )
            self._send(t_s)
        except NtcipError:
            self.close(release=False)
            raise
        self._log.write(
            "ntcip",
            t_s,
            action="open",
            target=str(s.target),
            backup_time_s=s.backup_time_s,
            stage=stage,
            phases=[list(p) for p in self.nema.stage_phases],
        )
        log.info(
            "ntcip: %s open, backup time %d s, stage %d green", s.target, s.backup_time_s, stage
        )
        return stage

    def apply(self, state: SignalState, links: str) -> None:
        cmd = command_for(state, self.nema.stage_phases)
        if links != self.commanded:
            self.previous, self.commanded, self.changed_s = self.commanded, links, state.since_s
        self.state = state
        self.command = cmd
        self._last_t = max(self._last_t, state.since_s)
        self._log.write(
            "switch",
            state.since_s,
            stage=state.stage,
            interval=state.interval.value,
            links=links,
            **cmd.to_dict(),
        )
        if self._snmp is None or self._failure is not None:
            return  # not open yet (open sends it), or backing off: read() raises the failure
        try:
            self._send(state.since_s)
        except NtcipError as exc:
            self._fail(state.since_s, exc, "set_failed")

    def read(self, t_s: float) -> str:
        """Repeat the command where the backup timer needs it and read the lights back.

        Raises:
            NtcipError: a failure kept from :meth:`apply`, or a SET / GET that fails now. After
                a failure the head waits ``retry_s`` of control time before talking again.
        """
        if self._snmp is None:
            raise NtcipError("ntcip: the head is not open: call open() first")
        self._last_t = max(self._last_t, t_s)
        if self._failure is not None:
            if t_s < self._failed_s + self.settings.retry_s:
                raise self._failure
            self._failure = None
            self._last_set_t = -math.inf  # resend at once
        due = self.settings.refresh_s
        if t_s - self._last_set_t >= due or self._clock() - self._last_set_wall >= due:
            try:
                self._send(t_s)
            except NtcipError as exc:
                raise self._fail(t_s, exc, "set_failed") from None
        try:
            status = self._read_status()
        except NtcipError as exc:
            raise self._fail(t_s, exc, "read_failed") from None
        self.status = status
        self.shown_links = render_links(status, self.nema, self.junction)
        return self.shown_links

    def shown(self) -> str:
        """The last string read back from the controller."""
        return self.shown_links

    def judge(self, t_s: float, shown: str) -> str:
        """How a read-back string stands to the commanded state at ``t_s``: ``"in-step"``;
        ``"trailing"`` (still the previous string, within ``lag_s`` of the change); ``"leading"``
        (already the next state's string, within ``lag_s`` of a clearance's end); else
        ``"mismatch"``. Back in step, a logged mismatch is forgotten (the next is logged)."""
        if shown == self.commanded:
            self._mismatch = ""
            return "in-step"
        lag = self.settings.lag_s
        if shown == self.previous and t_s - self.changed_s <= lag + 1e-9:
            return "trailing"
        state = self.state
        if state is not None and state.interval is not Interval.GREEN:
            stage = self.junction.stages[state.stage]
            amber = state.interval is Interval.AMBER
            ends = state.since_s + (stage.amber_s if amber else stage.all_red_s)
            if amber and stage.all_red_s > 0:
                nxt = SignalState(state.stage, Interval.ALL_RED, ends, state.next_stage)
            else:
                nxt = SignalState(state.target(self.junction.n_stages), Interval.GREEN, ends)
            if t_s >= ends - lag - 1e-9 and shown == self.junction.links(nxt):
                return "leading"
        return "mismatch"

    def note_mismatch(self, t_s: float, shown: str) -> None:
        """Log a read-back that is not the commanded state (once per string)."""
        if shown != self._mismatch:
            self._mismatch = shown
            self._log.write(
                "ntcip",
                t_s,
                action="mismatch",
                shown=shown,
                commanded=self.commanded,
                since_s=self.changed_s,
            )

    def close(self, *, release: bool = True) -> None:
        """Stop talking. ``release``: first clear every command, so the controller runs its
        own timing at once (without it, it does so when the backup time runs out)."""
        snmp, self._snmp = self._snmp, None
        if snmp is None:
            return
        t_s = self._last_t
        try:
            if release:
                try:
                    snmp.set(RELEASE_SETS)
                    self._log.write(
                        "ntcip", t_s, action="release", target=str(self.settings.target)
                    )
                except NtcipError as exc:
                    log.warning("%s", exc)
                    self._log.write("ntcip", t_s, action="release_failed", error=str(exc))
        finally:
            snmp.close()
            self._log.write("ntcip", t_s, action="close", sets=self.sets, reads=self.reads)

    # -- internals ---------------------------------------------------------------------------
    def _send(self, t_s: float) -> None:
        assert self._snmp is not None
        if self.command is None:
            return
        self._snmp.set([(control_oid(c), m) for c, m in self.command.masks().items()])
        self.sets += 1
        self._last_set_t = t_s
        self._last_set_wall = self._clock()

    def _read_status(self) -> PhaseStatus:
        assert self._snmp is not None
        reds, yellows, greens = self._snmp.get(_STATUS_OIDS)
        self.reads += 1
        try:
            return PhaseStatus.from_masks(reds, yellows, greens)
        except ValueError as exc:
            raise NtcipError(f"ntcip: phase status from {self.settings.target}: {exc}") from None

    def _fail(self, t_s: float, exc: NtcipError, action: str) -> NtcipError:
        if self._failure is None or str(self._failure) != str(exc):
            self._log.write("ntcip", t_s, action=action, error=str(exc))
            log.warning("%s", exc)
        self._failure = exc
        self._failed_s = t_s
        return exc


def supervise(head: NtcipSignalHead, sequencer: SignalSequencer, t_s: float) -> str | None:
    """One tick of the read-back: read the controller's lights and let the guard check them.

    * A failed read (or a failed SET kept from the guard's step) is a guard fault: the fallback.
    * A string in step with the command, or trailing / leading it within ``lag_s`` at a change
      (strings the guard checked or is about to), needs nothing more.
    * Any other string goes to :meth:`SignalGuard.observe` (its problems are refusals, and the
      fallback). One that lasts past ``lag_s`` is a fault; in a green, the guard then takes the
      lights over from what the controller shows (:meth:`SignalSequencer.take_over`: its greens
      clear through yellow and red, then the fallback plan), which brings the two back in step.

    Returns the string read (``None`` when the read failed).
    """
    guard = sequencer.guard
    try:
        shown = head.read(t_s)
    except NtcipError as exc:
        guard.fault(t_s, str(exc))
        return None
    verdict = head.judge(t_s, shown)
    if verdict == "in-step":
        guard.observe(t_s, shown)  # nothing to check unless the guard last saw another string
    elif verdict == "mismatch":
        head.note_mismatch(t_s, shown)
        guard.observe(t_s, shown)
        if t_s - head.changed_s > head.settings.lag_s + 1e-9:
            reason = f"ntcip: {head.settings.target} shows other lights than the guard commanded"
            guard.fault(t_s, reason)
            if sequencer.state.interval is Interval.GREEN:
                sequencer.take_over(t_s, reason)
    return shown
