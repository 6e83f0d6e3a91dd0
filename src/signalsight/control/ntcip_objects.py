"""The NTCIP 1202 objects signalsight speaks, and what they mean for a junction's stages.

The phase status and phase control group tables (one bit per phase, eight phases a group),
``unitBackupTime``, the bitmasks, what a signal state commands (:func:`command_for`) and what a
status read-back shows (:func:`stage_shown`, :func:`render_links`). No SNMP here:
:mod:`signalsight.control.ntcip` sends these over the wire, :mod:`signalsight.control.ntcip_agent`
answers them.

Object identifiers: NTCIP 1202 (AASHTO / ITE / NEMA), the ``asc`` node
1.3.6.1.4.1.1206.4.2.1 — checked against a pysmi compilation of the standard's ``1202ASC.mib``
(github.com/Metrolla-Inc/ntcipy, ``py_mibs/ASC_MIB1.py`` at a6f9af7: phaseStatusGroupTable
asc.1.4, phaseControlGroupTable asc.1.5, unitBackupTime asc.3.3, read-write 0 … 65535 s). The
bit order is the MIB's description (quoted in github.com/gault00/ATSPMlite,
``ATSPMWatchDog/NTCIPPhaseControl.cs``): "Bit 0: Phase # = (phaseStatusGroupNumber * 8) - 7".
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum

from signalsight.control.junction import GREEN_CHARS, Junction
from signalsight.control.nema import NemaMap
from signalsight.control.state import Interval, SignalState

__all__ = [
    "ASC",
    "MAX_PHASES",
    "MAX_PHASE_GROUPS",
    "PHASES_PER_GROUP",
    "RELEASE",
    "UNIT_BACKUP_TIME",
    "ControlColumn",
    "Oid",
    "PhaseCommand",
    "PhaseStatus",
    "StatusColumn",
    "command_for",
    "control_oid",
    "mask_phases",
    "oid_name",
    "phase_mask",
    "render_links",
    "stage_shown",
    "status_oid",
]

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
