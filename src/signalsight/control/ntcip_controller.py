"""A simulated NEMA dual-ring controller: what the loopback NTCIP agent runs behind its SNMP.

:class:`DualRingController` times NEMA phases in rings with barriers, in tenths of a second:
each phase's minimum and maximum green, yellow change and red clearance. A ring goes on to the
next phase in its order that has a call and is not omitted; crossing the barrier waits for
every ring. It honours the phase control group: *hold* keeps a green, *force-off* ends it (never
before its minimum green), *omit* keeps a phase from being served, *vehicle call* places a call.
Before any command (``local``) and after the backup timer runs out (``backup``: no SET for
``unitBackupTime`` seconds; the commands are cleared, as NTCIP 1202 asks) it runs its own timing:
each phase on recall (:attr:`PhaseTiming.recall`, the default) for its maximum green.
:attr:`DualRingController.override` is a switch in the cabinet: it runs its own timing and
ignores the commands it still accepts. Its clock is passed in (a :class:`ManualClock` in tests).

Not simulated: detectors (gap-out, passage time), pedestrians (walk, clearance), overlaps,
coordination, preemption, flash.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from signalsight.control.junction import Junction
from signalsight.control.nema import NemaMap
from signalsight.control.ntcip_objects import (
    PHASES_PER_GROUP,
    PhaseStatus,
    mask_phases,
)

if TYPE_CHECKING:
    pass

__all__ = [
    "CONTROLS",
    "GREEN",
    "READY",
    "RED",
    "TICK_S",
    "YELLOW",
    "ControllerConfig",
    "DualRingController",
    "ManualClock",
    "PhaseTiming",
    "Shown",
]

TICK_S = 0.1  # a controller's timing resolution (NTCIP 1202 times clearances in tenths)
_EPS = 1e-6


def _ticks(seconds: float) -> int:
    return round(seconds / TICK_S)


def _tick_of(t_s: float) -> int:
    return math.floor(t_s / TICK_S + _EPS)


class ManualClock:
    """A clock that moves only when told: ``clock.t = 12.4`` (seconds)."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = float(t)

    def __call__(self) -> float:
        return self.t


# -- the controller --------------------------------------------------------------------------------
@dataclass(frozen=True)
class PhaseTiming:
    """A phase's own timing, seconds (rounded to the controller's tenths); ``recall``: the
    phase is always called (max recall: without a hold it times its maximum green)."""

    min_green_s: float = 5.0
    max_green_s: float = 30.0
    yellow_s: float = 4.0
    red_clear_s: float = 2.0
    recall: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_green_s) and 0 < self.min_green_s <= self.max_green_s):
            raise ValueError(
                f"expected 0 < min green <= max green, got {self.min_green_s} s and "
                f"{self.max_green_s} s"
            )
        if not (math.isfinite(self.yellow_s) and self.yellow_s > 0):
            raise ValueError(f"expected a yellow change > 0 s, got {self.yellow_s}")
        if not (math.isfinite(self.red_clear_s) and self.red_clear_s >= 0):
            raise ValueError(f"expected a red clearance >= 0 s, got {self.red_clear_s}")


@dataclass(frozen=True)
class ControllerConfig:
    """A dual-ring controller's phases.

    Attributes:
        rings: per ring, its phases in service order.
        barriers: the barrier (concurrency) groups in order; each phase is in one.
        timing: phase → its timing.
    """

    rings: tuple[tuple[int, ...], ...]
    barriers: tuple[frozenset[int], ...]
    timing: Mapping[int, PhaseTiming]

    def __post_init__(self) -> None:
        phases = [p for ring in self.rings for p in ring]
        if not phases or len(set(phases)) != len(phases):
            raise ValueError(f"expected each phase in one ring, got rings {self.rings}")
        stray = sorted(p for p in phases if not 1 <= p <= PHASES_PER_GROUP)
        if stray:
            raise ValueError(f"the agent simulates phases 1 … 8 (one group), got {stray}")
        grouped = [p for b in self.barriers for p in b]
        if sorted(grouped) != sorted(phases):
            raise ValueError(
                f"expected each phase of the rings {self.rings} in one barrier group, got "
                f"{[sorted(b) for b in self.barriers]}"
            )
        if set(self.timing) != set(phases):
            raise ValueError(
                f"expected a timing for each phase {sorted(phases)}, got {sorted(self.timing)}"
            )

    @property
    def phases(self) -> tuple[int, ...]:
        return tuple(sorted(p for ring in self.rings for p in ring))

    @classmethod
    def from_nema(
        cls, nema: NemaMap, junction: Junction, *, min_green_s: float, max_green_s: float
    ) -> ControllerConfig:
        """The controller a junction's phase map describes: its rings and barriers, each phase
        clearing with its stage's amber and all-red.

        >>> from signalsight.control.junction import ConflictMatrix
        >>> m = ConflictMatrix.from_pairs(4, [(0, 1), (0, 3), (2, 1), (2, 3)])
        >>> j = Junction.from_link_stages([0, 1, 0, 1], m, 3, 1, link_lanes=["n_0", "e_0",
        ...     "s_0", "w_0"])
        >>> c = ControllerConfig.from_nema(NemaMap.from_junction(j), j, min_green_s=5,
        ...     max_green_s=12)
        >>> c.rings, c.timing[2].yellow_s
        (((2, 4), (6, 8)), 3.0)
        """
        rings = tuple(
            tuple(p for ps in nema.stage_phases for p in ps if nema.rings.get(p) == r)
            for r in sorted(set(nema.rings.values()))
        )
        timing = {}
        for k, ps in enumerate(nema.stage_phases):
            stage = junction.stages[k]
            for p in ps:
                timing[p] = PhaseTiming(
                    float(min_green_s),
                    float(max_green_s),
                    float(stage.amber_s),
                    float(stage.all_red_s),
                )
        return cls(tuple(r for r in rings if r), tuple(nema.barriers), timing)

    @classmethod
    def two_stage(cls, timing: PhaseTiming | None = None) -> ControllerConfig:
        """Through phases 2 / 6, then 4 / 8 across the barrier (two rings)."""
        t = timing or PhaseTiming()
        return cls(
            ((2, 4), (6, 8)), (frozenset({2, 6}), frozenset({4, 8})), dict.fromkeys((2, 4, 6, 8), t)
        )


GREEN, YELLOW, RED, READY = "green", "yellow", "red", "ready"
CONTROLS = ("omit", "ped_omit", "hold", "force_off", "veh_call", "ped_call")


@dataclass
class _Ring:
    phases: tuple[int, ...]
    phase: int | None  # the phase timing (or last timed in this barrier group)
    interval: str  # green, yellow, red (clearance), ready (red, waiting)
    since: int  # tick the interval began


@dataclass(frozen=True)
class Shown:
    """What the controller showed from ``t_s`` on, and in which mode."""

    t_s: float
    greens: tuple[int, ...]
    yellows: tuple[int, ...]
    mode: str


class DualRingController:
    """A simulated NEMA dual-ring controller (see the module docstring).

    Modes: ``central`` while a phase control SET left some bit set; ``local`` (its own timing)
    before that or after a SET that cleared every bit; ``backup`` (its own timing) after
    ``unitBackupTime`` passed without a SET, until the next SET that sets a bit; ``override``
    while :attr:`override` is set (a switch in the cabinet: it runs its own timing and ignores
    the commands it still accepts).

    >>> c = DualRingController(ControllerConfig.two_stage(PhaseTiming(5, 10, 3, 1)))
    >>> sorted(c.status(0.0).greens), c.mode
    ([2, 6], 'local')
    >>> sorted(c.status(10.0).yellows), sorted(c.status(14.0).greens)  # max recall: 10 s greens
    ([2, 6], [4, 8])
    >>> from signalsight.control.ntcip_objects import phase_mask
    >>> c.command(15.0, hold=phase_mask([4, 8]), veh_call=phase_mask([2, 6]))
    >>> sorted(c.status(60.0).greens), c.mode  # held
    ([4, 8], 'central')
    >>> c.command(60.0, hold=0, force_off=phase_mask([4, 8]), veh_call=phase_mask([2, 6]))
    >>> sorted(c.status(60.0).yellows), sorted(c.status(64.0).greens)
    ([4, 8], [2, 6])
    """

    def __init__(self, config: ControllerConfig, *, keep: int = 10_000) -> None:
        self.config = config
        self.tick = 0
        self._mode = "local"
        self.override = False
        self.controls: dict[str, int] = dict.fromkeys(CONTROLS, 0)
        self.backup_time_s = 0
        self.last_set_s: float | None = None
        self.reverted_s: list[float] = []  # when the backup timer ran out
        self.timeline: deque[Shown] = deque(maxlen=keep)
        self.n_shown = 0  # changes recorded, including those the timeline has dropped
        self._ring_of = {p: r for r, ring in enumerate(config.rings) for p in ring}
        self._group_of = {p: g for g, b in enumerate(config.barriers) for p in b}
        self._group = 0
        self._rings = []
        for ring in config.rings:
            first = next((p for p in ring if p in config.barriers[0]), None)
            self._rings.append(_Ring(ring, first, GREEN if first else READY, 0))
        self._last_set_tick: int | None = None
        self._record()

    @property
    def mode(self) -> str:
        return "override" if self.override else self._mode

    # -- what the SNMP side calls -----------------------------------------------------------
    def advance(self, t_s: float) -> None:
        """Run the controller up to ``t_s`` (a time before the present is ignored)."""
        target = _tick_of(t_s)
        while self.tick < target:
            self.tick += 1
            self._expire_backup()
            self._settle()

    def command(self, t_s: float, **masks: int) -> None:
        """SET phase control group bitmasks at ``t_s`` (``hold=``, ``force_off=``, ``omit=``,
        ``veh_call=``, ``ped_omit=``, ``ped_call=``); they take effect at once."""
        self.advance(t_s)
        for name, value in masks.items():
            if name not in self.controls:
                raise ValueError(f"expected one of {CONTROLS}, got {name!r}")
            mask_phases(value)  # range check
            self.controls[name] = int(value)
        self._touch()
        if any(self.controls.values()):
            self._mode = "central"
        else:
            self._mode = "local"  # released: its own timing from now
        self._settle()

    def set_backup_time(self, t_s: float, seconds: int) -> None:
        """SET ``unitBackupTime`` (0: the backup timer never runs out)."""
        self.advance(t_s)
        self.backup_time_s = int(seconds)
        self._touch()

    def status(self, t_s: float) -> PhaseStatus:
        """The phase status at ``t_s``."""
        self.advance(t_s)
        greens = frozenset(r.phase for r in self._rings if r.interval == GREEN and r.phase)
        yellows = frozenset(r.phase for r in self._rings if r.interval == YELLOW and r.phase)
        return PhaseStatus(frozenset(self.config.phases) - greens - yellows, yellows, greens)

    def calls(self) -> frozenset[int]:
        """The phases with a call (every phase while on its own timing: recall)."""
        return frozenset(p for p in self.config.phases if self._called(p))

    # -- timing ------------------------------------------------------------------------------
    def _touch(self) -> None:
        self._last_set_tick = self.tick
        self.last_set_s = round(self.tick * TICK_S, 1)

    def _expire_backup(self) -> None:
        if self._mode != "central" or self.backup_time_s <= 0 or self._last_set_tick is None:
            return
        if self.tick - self._last_set_tick >= _ticks(self.backup_time_s):
            self._mode = "backup"
            self.controls = dict.fromkeys(CONTROLS, 0)  # NTCIP 1202: zero in backup mode
            self.reverted_s.append(round(self.tick * TICK_S, 1))

    def _bit(self, name: str, p: int) -> bool:
        return not self.override and bool(self.controls[name] >> (p - 1) & 1)

    def _called(self, p: int) -> bool:
        return self.config.timing[p].recall or self._bit("veh_call", p)

    def _serviceable(self, p: int) -> bool:
        return self._called(p) and not self._bit("omit", p)

    def _conflicting_call(self, p: int) -> bool:
        ring, group = self._ring_of[p], self._group_of[p]
        return any(
            self._serviceable(q)
            for q in self.config.phases
            if q != p and (self._ring_of[q] == ring or self._group_of[q] != group)
        )

    def _next_in_group(self, ring: _Ring) -> int | None:
        group = self.config.barriers[self._group]
        start = ring.phases.index(ring.phase) + 1 if ring.phase in group else 0
        return next((p for p in ring.phases[start:] if p in group and self._serviceable(p)), None)

    def _step_ring(self, ring: _Ring) -> bool:
        el = self.tick - ring.since
        p = ring.phase
        if ring.interval == READY or p is None:
            nxt = self._next_in_group(ring)
            if nxt is None:
                return False
            ring.phase, ring.interval, ring.since = nxt, GREEN, self.tick
            return True
        t = self.config.timing[p]
        if ring.interval == GREEN:
            if el < _ticks(t.min_green_s) or not self._conflicting_call(p):
                return False  # a green rests without a call elsewhere
            if self._bit("hold", p):
                return False
            ends = self._bit("force_off", p) or el >= _ticks(t.max_green_s)
            if ends:
                ring.interval, ring.since = YELLOW, self.tick
            return ends
        if ring.interval == YELLOW:
            if el >= _ticks(t.yellow_s):
                ring.interval, ring.since = RED, self.tick
                return True
            return False
        if el >= _ticks(t.red_clear_s):
            ring.interval = READY
            return True
        return False

    def _cross_barrier(self) -> bool:
        if any(r.interval != READY for r in self._rings):
            return False
        n = len(self.config.barriers)
        for step in range(1, n + 1):
            g = (self._group + step) % n
            if any(self._serviceable(p) for p in self.config.barriers[g]):
                self._group = g
                for r in self._rings:
                    r.phase = None
                return True
        return False

    def _settle(self) -> None:
        """Take every change due at the present tick (a red clearance ending, the barrier
        crossed, the next greens starting)."""
        for _ in range(4 * len(self._rings) + 4):
            changed = False
            for ring in self._rings:
                changed = self._step_ring(ring) or changed
            if not changed and not self._cross_barrier():
                break
        self._record()

    def _record(self) -> None:
        greens = tuple(sorted(r.phase for r in self._rings if r.interval == GREEN and r.phase))
        yellows = tuple(sorted(r.phase for r in self._rings if r.interval == YELLOW and r.phase))
        last = self.timeline[-1] if self.timeline else None
        if last is None or (last.greens, last.yellows, last.mode) != (greens, yellows, self.mode):
            self.timeline.append(Shown(round(self.tick * TICK_S, 1), greens, yellows, self.mode))
            self.n_shown += 1
