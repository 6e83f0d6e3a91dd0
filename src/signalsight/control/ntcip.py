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

Stages become phases through :class:`~signalsight.control.hires.NemaMap` (two rings, the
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

import asyncio
import logging
import math
import stat
import threading
import time
from collections.abc import Callable, Coroutine, Iterable, Sequence
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from signalsight.control.eventlog import NULL_LOG, EventLog
from signalsight.control.hires import NemaMap
from signalsight.control.junction import GREEN_CHARS, Junction
from signalsight.control.state import Interval, SignalState

if TYPE_CHECKING:
    from signalsight.control.signal import SignalSequencer

__all__ = [
    "ASC",
    "MAX_PHASES",
    "MAX_PHASE_GROUPS",
    "UNIT_BACKUP_TIME",
    "ControlColumn",
    "NtcipError",
    "NtcipSettings",
    "NtcipSignalHead",
    "NtcipTarget",
    "PhaseCommand",
    "PhaseStatus",
    "StatusColumn",
    "command_for",
    "control_oid",
    "mask_phases",
    "oid_name",
    "parse_target",
    "phase_mask",
    "read_community",
    "render_links",
    "stage_shown",
    "status_oid",
    "supervise",
]

log = logging.getLogger(__name__)

Oid = tuple[int, ...]

ASC: Oid = (1, 3, 6, 1, 4, 1, 1206, 4, 2, 1)  # NTCIP 1202 asc node (devices.asc)
MAX_PHASES: Oid = (*ASC, 1, 1, 0)  # maxPhases.0
MAX_PHASE_GROUPS: Oid = (*ASC, 1, 3, 0)  # maxPhaseGroups.0
PHASE_STATUS_GROUP_ENTRY: Oid = (*ASC, 1, 4, 1)  # phaseStatusGroupEntry
PHASE_CONTROL_GROUP_ENTRY: Oid = (*ASC, 1, 5, 1)  # phaseControlGroupEntry
UNIT_BACKUP_TIME: Oid = (*ASC, 3, 3, 0)  # unitBackupTime.0, seconds
PHASES_PER_GROUP = 8


class StatusColumn(IntEnum):
    """Columns of ``phaseStatusGroupEntry`` (read-only, one bit per phase)."""

    NUMBER = 1
    REDS = 2
    YELLOWS = 3
    GREENS = 4
    DONT_WALKS = 5
    PED_CLEARS = 6
    WALKS = 7
    VEH_CALLS = 8
    PED_CALLS = 9
    PHASE_ONS = 10
    PHASE_NEXTS = 11


class ControlColumn(IntEnum):
    """Columns of ``phaseControlGroupEntry`` (read-write, one bit per phase)."""

    NUMBER = 1
    PHASE_OMIT = 2
    PED_OMIT = 3
    HOLD = 4
    FORCE_OFF = 5
    VEH_CALL = 6
    PED_CALL = 7


_STATUS_NAMES = {
    StatusColumn.NUMBER: "phaseStatusGroupNumber",
    StatusColumn.REDS: "phaseStatusGroupReds",
    StatusColumn.YELLOWS: "phaseStatusGroupYellows",
    StatusColumn.GREENS: "phaseStatusGroupGreens",
    StatusColumn.DONT_WALKS: "phaseStatusGroupDontWalks",
    StatusColumn.PED_CLEARS: "phaseStatusGroupPedClears",
    StatusColumn.WALKS: "phaseStatusGroupWalks",
    StatusColumn.VEH_CALLS: "phaseStatusGroupVehCalls",
    StatusColumn.PED_CALLS: "phaseStatusGroupPedCalls",
    StatusColumn.PHASE_ONS: "phaseStatusGroupPhaseOns",
    StatusColumn.PHASE_NEXTS: "phaseStatusGroupPhaseNexts",
}
_CONTROL_NAMES = {
    ControlColumn.NUMBER: "phaseControlGroupNumber",
    ControlColumn.PHASE_OMIT: "phaseControlGroupPhaseOmit",
    ControlColumn.PED_OMIT: "phaseControlGroupPedOmit",
    ControlColumn.HOLD: "phaseControlGroupHold",
    ControlColumn.FORCE_OFF: "phaseControlGroupForceOff",
    ControlColumn.VEH_CALL: "phaseControlGroupVehCall",
    ControlColumn.PED_CALL: "phaseControlGroupPedCall",
}


def status_oid(column: StatusColumn, group: int = 1) -> Oid:
    """The instance of a phase status group column for phase group ``group`` (1: phases 1–8).

    >>> ".".join(map(str, status_oid(StatusColumn.GREENS)))
    '1.3.6.1.4.1.1206.4.2.1.1.4.1.4.1'
    """
    return (*PHASE_STATUS_GROUP_ENTRY, int(column), group)


def control_oid(column: ControlColumn, group: int = 1) -> Oid:
    """The instance of a phase control group column for phase group ``group``.

    >>> ".".join(map(str, control_oid(ControlColumn.HOLD)))
    '1.3.6.1.4.1.1206.4.2.1.1.5.1.4.1'
    """
    return (*PHASE_CONTROL_GROUP_ENTRY, int(column), group)


def oid_name(oid: Sequence[int]) -> str:
    """The MIB name of one of the objects used here, with its index; else the dotted OID.

    >>> oid_name(control_oid(ControlColumn.FORCE_OFF)), oid_name(UNIT_BACKUP_TIME)
    ('phaseControlGroupForceOff.1', 'unitBackupTime.0')
    """
    oid = tuple(int(x) for x in oid)
    head, tail = oid[:-2], oid[-2:]
    if head == PHASE_STATUS_GROUP_ENTRY and tail[0] in _STATUS_NAMES:
        return f"{_STATUS_NAMES[StatusColumn(tail[0])]}.{tail[1]}"
    if head == PHASE_CONTROL_GROUP_ENTRY and tail[0] in _CONTROL_NAMES:
        return f"{_CONTROL_NAMES[ControlColumn(tail[0])]}.{tail[1]}"
    named = {UNIT_BACKUP_TIME: "unitBackupTime.0", MAX_PHASES: "maxPhases.0"}
    named[MAX_PHASE_GROUPS] = "maxPhaseGroups.0"
    return named.get(oid, ".".join(map(str, oid)))


# -- bitmasks ----------------------------------------------------------------------------------
def phase_mask(phases: Iterable[int], group: int = 1) -> int:
    """One phase group's bitmask: bit ``p - 1 - 8 (group - 1)`` set for each phase ``p`` in it.

    >>> phase_mask([2, 6]), phase_mask([]), phase_mask([1, 8])
    (34, 0, 129)
    >>> phase_mask([9])
    Traceback (most recent call last):
    ...
    ValueError: phase group 1 holds phases 1 … 8, got [9]
    """
    low = PHASES_PER_GROUP * (group - 1) + 1
    ps = sorted({int(p) for p in phases})
    stray = [p for p in ps if not low <= p < low + PHASES_PER_GROUP]
    if stray:
        raise ValueError(
            f"phase group {group} holds phases {low} … {low + PHASES_PER_GROUP - 1}, got {stray}"
        )
    return sum(1 << (p - low) for p in ps)


def mask_phases(mask: int, group: int = 1) -> frozenset[int]:
    """The phases whose bits are set in one phase group's bitmask.

    >>> sorted(mask_phases(34)), sorted(mask_phases(0))
    ([2, 6], [])
    >>> mask_phases(256)
    Traceback (most recent call last):
    ...
    ValueError: a phase group's bitmask is 0 … 255, got 256
    """
    if isinstance(mask, bool) or not 0 <= int(mask) <= 255:
        raise ValueError(f"a phase group's bitmask is 0 … 255, got {mask!r}")
    low = PHASES_PER_GROUP * (group - 1) + 1
    return frozenset(low + b for b in range(PHASES_PER_GROUP) if int(mask) >> b & 1)


# -- what is commanded and what is shown --------------------------------------------------------
@dataclass(frozen=True)
class PhaseCommand:
    """The phase control group bits for one signal state (phases, not bits)."""

    hold: frozenset[int] = frozenset()
    force_off: frozenset[int] = frozenset()
    omit: frozenset[int] = frozenset()
    veh_call: frozenset[int] = frozenset()

    def masks(self) -> dict[ControlColumn, int]:
        return {
            ControlColumn.PHASE_OMIT: phase_mask(self.omit),
            ControlColumn.HOLD: phase_mask(self.hold),
            ControlColumn.FORCE_OFF: phase_mask(self.force_off),
            ControlColumn.VEH_CALL: phase_mask(self.veh_call),
        }

    def to_dict(self) -> dict[str, list[int]]:
        return {
            "hold": sorted(self.hold),
            "force_off": sorted(self.force_off),
            "omit": sorted(self.omit),
            "veh_call": sorted(self.veh_call),
        }


RELEASE = PhaseCommand()  # every bit clear: the controller runs its own timing


def command_for(state: SignalState, stage_phases: Sequence[Sequence[int]]) -> PhaseCommand:
    """The phase commands that make a controller show ``state``.

    In a green: hold the stage's phases, call the next stage's (in program order; the controller
    decides the next stage at the green's end, when the amber names it), omit the rest. In the
    amber and all-red after a stage: force its phases off, call the target stage's phases and
    omit every other phase, so that the controller serves the target after its own clearance.

    >>> from signalsight.control.state import Interval
    >>> stages = ((2, 6), (4, 8))
    >>> command_for(SignalState(0, Interval.GREEN, 0.0), stages).to_dict()
    {'hold': [2, 6], 'force_off': [], 'omit': [], 'veh_call': [4, 8]}
    >>> command_for(SignalState(0, Interval.AMBER, 9.0), stages).to_dict()
    {'hold': [], 'force_off': [2, 6], 'omit': [2, 6], 'veh_call': [4, 8]}
    """
    n = len(stage_phases)
    every = frozenset(p for ps in stage_phases for p in ps)
    current = frozenset(stage_phases[state.stage])
    target = frozenset(stage_phases[state.target(n)])
    if state.interval is Interval.GREEN:
        return PhaseCommand(hold=current, omit=every - current - target, veh_call=target - current)
    return PhaseCommand(force_off=current, omit=every - target, veh_call=target)


@dataclass(frozen=True)
class PhaseStatus:
    """What the phase status group shows: the phases in red, yellow and green."""

    reds: frozenset[int] = frozenset()
    yellows: frozenset[int] = frozenset()
    greens: frozenset[int] = frozenset()

    @classmethod
    def from_masks(cls, reds: int, yellows: int, greens: int) -> PhaseStatus:
        return cls(mask_phases(reds), mask_phases(yellows), mask_phases(greens))


def stage_shown(status: PhaseStatus, nema: NemaMap) -> int | None:
    """The stage whose phases are exactly the green ones (no phase yellow), else ``None``.

    >>> from signalsight.control.junction import ConflictMatrix
    >>> j = Junction.from_link_stages([0, 1], ConflictMatrix.from_pairs(2, [(0, 1)]), 4, 2)
    >>> nema = NemaMap.from_junction(j)
    >>> stage_shown(PhaseStatus(greens=frozenset({4})), nema), stage_shown(PhaseStatus(), nema)
    (1, None)
    """
    if status.yellows & set(nema.phases):
        return None
    for k, ps in enumerate(nema.stage_phases):
        if status.greens & set(nema.phases) == set(ps):
            return k
    return None


def render_links(status: PhaseStatus, nema: NemaMap, junction: Junction) -> str:
    """The per-link string a controller's phase status shows.

    A link shows green (its ``G`` / ``g`` of the stage) while every phase of a stage that shows
    it green is green, or while its own phase is green; yellow while its own phase is yellow;
    red otherwise. (A link green in two stages is a NEMA overlap, which is not read here: it
    shows its own phase's colour between the two stages.)

    >>> from signalsight.control.junction import ConflictMatrix
    >>> m = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
    >>> j = Junction.from_link_stages([0, 1, 0, 1], m, 4, 2, link_lanes=["n_0", "e_0", "s_0",
    ...     "w_0"])
    >>> nema = NemaMap.from_junction(j)
    >>> render_links(PhaseStatus(greens=frozenset({2, 6})), nema, j)
    'GrGr'
    >>> render_links(PhaseStatus(greens=frozenset({2}), yellows=frozenset({6})), nema, j)
    'Gryr'
    """
    shown = [
        junction.stages[k]
        for k, ps in enumerate(nema.stage_phases)
        if ps and set(ps) <= status.greens
    ]
    chars = []
    for i, p in enumerate(nema.link_phase):
        c = next((s.green[i] for s in shown if s.green[i] in GREEN_CHARS), "r")
        if c == "r" and p and p in status.greens:
            c = next(
                (
                    junction.stages[k].green[i]
                    for k, ps in enumerate(nema.stage_phases)
                    if p in ps and junction.stages[k].green[i] in GREEN_CHARS
                ),
                "G",
            )
        if c == "r" and p and p in status.yellows:
            c = "y"
        chars.append(c)
    return "".join(chars)


# -- where and how ------------------------------------------------------------------------------
@dataclass(frozen=True)
class NtcipTarget:
    """A controller's SNMP address (UDP, IPv4 or a host name)."""

    host: str
    port: int = 161

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_target(text: str) -> NtcipTarget:
    """``HOST:PORT`` as a target.

    >>> parse_target("10.0.0.5:161")
    NtcipTarget(host='10.0.0.5', port=161)
    >>> parse_target("cabinet-12")
    Traceback (most recent call last):
    ...
    ValueError: --target: expected HOST:PORT (e.g. 10.0.0.5:161), got 'cabinet-12'
    """
    raw = str(text).strip()
    host, sep, port = raw.rpartition(":")
    ok = bool(sep and host and port.isdigit() and 1 <= int(port) <= 65535)
    if not ok or ":" in host or any(c.isspace() for c in host):
        if ":" in host:
            raise ValueError(
                f"--target: expected an IPv4 address or host name and a port, got {raw!r}"
            )
        raise ValueError(f"--target: expected HOST:PORT (e.g. 10.0.0.5:161), got {raw!r}")
    return NtcipTarget(host, int(port))


def read_community(path: str | Path) -> str:
    """The SNMP community in ``path`` (one line). A file other users may read is allowed, with a
    warning: the community is the cabinet's password."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(
            f"--community-file: expected a file holding the SNMP community on one line, got "
            f"{str(p)!r} (not found)"
        )
    lines = [ln.strip() for ln in p.read_text(encoding="utf-8").splitlines() if ln.strip()]
    if len(lines) != 1:
        raise ValueError(
            f"{p}: expected the SNMP community on one line, got {len(lines)} non-empty lines"
        )
    mode = p.stat().st_mode
    if mode & (stat.S_IRGRP | stat.S_IROTH):
        log.warning(
            "%s can be read by other users (mode %o): chmod 600 it, it holds the cabinet's "
            "SNMP community",
            p,
            stat.S_IMODE(mode),
        )
    return lines[0]


@dataclass(frozen=True)
class NtcipSettings:
    """How the head talks to the controller.

    Attributes:
        target: the controller's address.
        community: the SNMPv2c community with write access (kept out of ``repr``).
        backup_time_s: ``unitBackupTime``: with no SET for this long the controller drops our
            commands and runs its own timing (1 … 65535 s).
        timeout_s: seconds to wait for each answer.
        retries: requests repeated after a timeout before a call fails.
        lag_s: how far the read-back may trail or lead the commanded state at a change (the
            controller times its clearances on its own clock) before it is a fault.
        retry_s: after a failure, seconds of control time before the head talks again.
    """

    target: NtcipTarget
    community: str = field(repr=False)
    backup_time_s: int = 5
    timeout_s: float = 0.5
    retries: int = 1
    lag_s: float = 0.5
    retry_s: float = 1.0

    def __post_init__(self) -> None:
        b = self.backup_time_s
        if isinstance(b, bool) or not isinstance(b, int) or not 1 <= b <= 65535:
            raise ValueError(f"backup_time_s: expected whole seconds 1 … 65535, got {b!r}")
        if not self.community:
            raise ValueError("expected an SNMP community, got an empty one")
        for name in ("timeout_s", "lag_s", "retry_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= (0 if name == "lag_s" else 1e-3)):
                raise ValueError(f"{name}: expected a finite number of seconds > 0, got {v!r}")
        if isinstance(self.retries, bool) or not 0 <= self.retries <= 10:
            raise ValueError(f"retries: expected 0 … 10, got {self.retries!r}")

    @property
    def refresh_s(self) -> float:
        """How often the command is repeated to keep the backup timer from running out."""
        return self.backup_time_s / 4


class NtcipError(RuntimeError):
    """A SET or GET the controller refused, did not answer, or answered with something else."""


# -- SNMP, on one event loop of the head's own ----------------------------------------------------
T = TypeVar("T")


def _hlapi() -> Any:
    try:
        import pysnmp.hlapi.v3arch.asyncio as hlapi
    except ImportError as exc:
        raise NtcipError(
            f"the NTCIP head needs pysnmp ({exc}): pip install 'signalsight[ntcip]'"
        ) from None
    return hlapi


class _Snmp:
    """GET and SET of integer objects at one target, with pysnmp's asyncio API run on an event
    loop in a thread of its own (the callers are synchronous and may be any thread)."""

    def __init__(self, settings: NtcipSettings) -> None:
        self._hl = _hlapi()
        self.settings = settings
        self._where = str(settings.target)
        self._wait_s = settings.timeout_s * (settings.retries + 1) + 5.0
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="ntcip", daemon=True)
        self._thread.start()
        try:
            self._engine, self._transport = self._run(self._setup())
        except BaseException:
            self._stop_loop()
            raise

    async def _setup(self) -> tuple[Any, Any]:
        hl, s = self._hl, self.settings
        engine = hl.SnmpEngine()
        try:
            target = await hl.UdpTransportTarget.create(
                (s.target.host, s.target.port), timeout=s.timeout_s, retries=s.retries
            )
        except Exception as exc:  # pysnmp's PySnmpError: the address does not resolve
            engine.close_dispatcher()
            raise NtcipError(f"ntcip: cannot reach {self._where}: {exc}") from None
        return engine, target

    def _run(self, coro: Coroutine[Any, Any, T]) -> T:
        future = asyncio.run_coroutine_threadsafe(coro, self._loop)
        try:
            return future.result(timeout=self._wait_s)
        except FutureTimeout:
            future.cancel()
            raise NtcipError(
                f"ntcip: {self._where} did not answer within {self._wait_s:.1f} s"
            ) from None

    def _auth(self) -> Any:
        return self._hl.CommunityData(self.settings.community, mpModel=1)  # SNMPv2c

    def get(self, oids: Sequence[Oid]) -> list[int]:
        hl = self._hl
        names = ", ".join(oid_name(o) for o in oids)

        async def call() -> Any:
            binds = [hl.ObjectType(hl.ObjectIdentity(".".join(map(str, o)))) for o in oids]
            return await hl.get_cmd(
                self._engine,
                self._auth(),
                self._transport,
                hl.ContextData(),
                *binds,
                lookupMib=False,
            )

        indication, status, index, binds = self._run(call())
        self._check("GET", names, oids, indication, status, index)
        values = []
        for oid, (_, value) in zip(oids, binds, strict=True):
            try:
                values.append(int(value))
            except (TypeError, ValueError):
                raise NtcipError(
                    f"ntcip: GET {oid_name(oid)} from {self._where}: expected an integer, got "
                    f"{value.prettyPrint()!r}"
                ) from None
        return values

    def set(self, pairs: Sequence[tuple[Oid, int]]) -> None:
        hl = self._hl
        from pysnmp.proto.rfc1902 import Integer32

        oids = [o for o, _ in pairs]
        names = ", ".join(f"{oid_name(o)}={v}" for o, v in pairs)

        async def call() -> Any:
            binds = [
                hl.ObjectType(hl.ObjectIdentity(".".join(map(str, o))), Integer32(int(v)))
                for o, v in pairs
            ]
            return await hl.set_cmd(
                self._engine,
                self._auth(),
                self._transport,
                hl.ContextData(),
                *binds,
                lookupMib=False,
            )

        indication, status, index, _ = self._run(call())
        self._check("SET", names, oids, indication, status, index)

    def _check(
        self, verb: str, names: str, oids: Sequence[Oid], indication: Any, status: Any, index: Any
    ) -> None:
        if indication:
            raise NtcipError(f"ntcip: {verb} {names} at {self._where}: {indication}")
        if int(status):
            k = int(index)
            at = f" at {oid_name(oids[k - 1])}" if 1 <= k <= len(oids) else ""
            raise NtcipError(
                f"ntcip: {verb} {names} at {self._where} refused: {status.prettyPrint()}{at}"
            )

    def close(self) -> None:
        async def shut() -> None:
            self._engine.close_dispatcher()
            await asyncio.sleep(0)

        try:
            self._run(shut())
        finally:
            self._stop_loop()

    def _stop_loop(self) -> None:
        async def cancel_rest() -> None:
            rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            for task in rest:
                task.cancel()
            await asyncio.gather(*rest, return_exceptions=True)

        if self._loop.is_running():
            asyncio.run_coroutine_threadsafe(cancel_rest(), self._loop).result(timeout=5.0)
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(timeout=5.0)
        if not self._loop.is_running():
            self._loop.close()


# -- the head -----------------------------------------------------------------------------------
_STATUS_OIDS = [
    status_oid(c) for c in (StatusColumn.REDS, StatusColumn.YELLOWS, StatusColumn.GREENS)
]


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
        self._snmp: _Snmp | None = None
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
            self._snmp = _Snmp(self.settings)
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
                    snmp.set([(control_oid(c), m) for c, m in RELEASE.masks().items()])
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
