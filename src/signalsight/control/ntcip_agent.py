"""A loopback NTCIP 1202 controller: an SNMP agent over a simulated dual-ring controller.

It is what the NTCIP head's tests talk to (and what you can point ``serve --head ntcip`` at
without a cabinet): ``python -m signalsight.control.ntcip_agent --port 16100``.

:class:`DualRingController` times NEMA phases in rings with barriers, in tenths of a second:
each phase's minimum and maximum green, yellow change and red clearance. A ring goes on to the
next phase in its order that has a call and is not omitted; crossing the barrier waits for
every ring. It honours the phase control group: *hold* keeps a green, *force-off* ends it (never
before its minimum green), *omit* keeps a phase from being served, *vehicle call* places a call.
Before any command (``local``) and after the backup timer runs out (``backup``: no SET for
``unitBackupTime`` seconds; the commands are cleared, as NTCIP 1202 asks) it runs its own timing:
each phase on recall (:attr:`PhaseTiming.recall`, the default) for its maximum green.
:attr:`DualRingController.override` is a switch in the cabinet: it runs its own timing and
ignores the commands it still accepts.

:class:`NtcipAgent` answers SNMPv1 / v2c GET, GET-NEXT and SET on UDP for the objects in
:mod:`signalsight.control.ntcip`: the phase status group (reds, yellows, greens, vehicle calls),
the phase control group, ``unitBackupTime``, ``maxPhases``, ``maxPhaseGroups``. A read-only
community may GET; a SET needs the write community (else ``noAccess``);
:attr:`NtcipAgent.refuse_sets` makes it refuse every SET with an error status, or not answer
(``"drop"``). Its clock is passed in (a :class:`ManualClock` in tests), and it advances its
controller to the clock's time at each request, so a test with a manual clock is exact.

Not simulated: detectors (gap-out, passage time), pedestrians (walk, clearance), overlaps,
coordination, preemption, flash, the database transactions of NTCIP 1202 and SNMPv3.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from signalsight.control.hires import NemaMap
from signalsight.control.junction import Junction
from signalsight.control.ntcip import (
    MAX_PHASE_GROUPS,
    MAX_PHASES,
    PHASES_PER_GROUP,
    UNIT_BACKUP_TIME,
    ControlColumn,
    PhaseStatus,
    StatusColumn,
    control_oid,
    mask_phases,
    phase_mask,
    status_oid,
)

if TYPE_CHECKING:
    from signalsight.control.controllers import Controller
    from signalsight.control.timing import TimingRules

__all__ = [
    "ERROR_STATUS",
    "TICK_S",
    "ControllerConfig",
    "DualRingController",
    "LoopbackRun",
    "ManualClock",
    "NtcipAgent",
    "PhaseTiming",
    "Shown",
    "TimelineRow",
    "demo_junction",
    "main",
    "run_loopback",
]

TICK_S = 0.1  # a controller's timing resolution (NTCIP 1202 times clearances in tenths)
_EPS = 1e-6

# error-status of a response PDU (RFC 3416, section 3)
ERROR_STATUS = {
    "tooBig": 1,
    "noSuchName": 2,
    "badValue": 3,
    "readOnly": 4,
    "genErr": 5,
    "noAccess": 6,
    "wrongType": 7,
    "wrongLength": 8,
    "wrongEncoding": 9,
    "wrongValue": 10,
    "noCreation": 11,
    "inconsistentValue": 12,
    "resourceUnavailable": 13,
    "commitFailed": 14,
    "undoFailed": 15,
    "authorizationError": 16,
    "notWritable": 17,
    "inconsistentName": 18,
}
# SNMPv1 has five error codes (RFC 1157, section 4.1.1); the v2c codes map down to them
_V1_STATUS = {6: 2, 11: 2, 17: 2, 18: 2, 7: 3, 8: 3, 9: 3, 10: 3, 12: 3, 4: 2, 16: 2}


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


# -- the SNMP agent --------------------------------------------------------------------------------
_CONTROL_FIELDS = {
    ControlColumn.PHASE_OMIT: "omit",
    ControlColumn.PED_OMIT: "ped_omit",
    ControlColumn.HOLD: "hold",
    ControlColumn.FORCE_OFF: "force_off",
    ControlColumn.VEH_CALL: "veh_call",
    ControlColumn.PED_CALL: "ped_call",
}


def _proto() -> Any:
    try:
        from pyasn1.codec.ber import decoder, encoder
        from pysnmp.proto import api
    except ImportError as exc:
        raise RuntimeError(
            f"the NTCIP agent needs pysnmp ({exc}): pip install 'signalsight[ntcip]'"
        ) from None
    return api, decoder, encoder


class NtcipAgent:
    """The SNMP side: UDP on ``host:port`` (``0``: a free port), a thread of its own.

    Args:
        config: the controller's phases (default :meth:`ControllerConfig.two_stage`).
        read_community: may GET.
        write_community: may GET and SET.
        clock: seconds; the controller's time is ``clock() - clock()`` at construction.

    Attributes:
        refuse_sets: ``None`` (SETs work), an error-status name of :data:`ERROR_STATUS` to
            answer every SET with, or ``"drop"`` to answer none.
        requests: counts of ``get``, ``getnext``, ``set``, ``refused``, ``unknown_community``,
            ``undecodable`` requests.
    """

    def __init__(
        self,
        config: ControllerConfig | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        read_community: str = "public",
        write_community: str = "private",
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.controller = DualRingController(config or ControllerConfig.two_stage())
        self.host = host
        self._port = port
        self.read_community = read_community
        self.write_community = write_community
        self._clock = clock
        self._t0 = clock()
        self.refuse_sets: str | None = None
        self.requests: Counter[str] = Counter()
        self.lock = threading.RLock()
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._readable = self._objects()

    def now_s(self) -> float:
        """The controller's time now."""
        return self._clock() - self._t0

    @property
    def port(self) -> int:
        if self._sock is None:
            raise RuntimeError("the agent is not started: call start() first")
        return int(self._sock.getsockname()[1])

    @property
    def target(self) -> str:
        """``HOST:PORT`` for ``serve --target``."""
        return f"{self.host}:{self.port}"

    def start(self) -> NtcipAgent:
        if self._sock is not None:
            return self
        _proto()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.host, self._port))
        sock.settimeout(0.05)
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="ntcip-agent", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> NtcipAgent:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _serve(self) -> None:
        assert self._sock is not None
        sock = self._sock
        while not self._stop.is_set():
            try:
                data, addr = sock.recvfrom(65535)
            except TimeoutError:
                with self.lock:  # keep the timeline current while nobody asks
                    self.controller.advance(self.now_s())
                continue
            except OSError:
                return
            reply = self.handle(data)
            if reply is not None:
                try:
                    sock.sendto(reply, addr)
                except OSError:
                    return

    # -- one request -------------------------------------------------------------------------
    def _objects(self) -> dict[tuple[int, ...], Callable[[], int]]:
        c = self.controller
        objects: dict[tuple[int, ...], Callable[[], int]] = {
            MAX_PHASES: lambda: PHASES_PER_GROUP,
            MAX_PHASE_GROUPS: lambda: 1,
            UNIT_BACKUP_TIME: lambda: c.backup_time_s,
            status_oid(StatusColumn.NUMBER): lambda: 1,
            control_oid(ControlColumn.NUMBER): lambda: 1,
            status_oid(StatusColumn.REDS): lambda: phase_mask(c.status(self.now_s()).reds),
            status_oid(StatusColumn.YELLOWS): lambda: phase_mask(c.status(self.now_s()).yellows),
            status_oid(StatusColumn.GREENS): lambda: phase_mask(c.status(self.now_s()).greens),
            status_oid(StatusColumn.VEH_CALLS): lambda: phase_mask(c.calls()),
        }
        for column, name in _CONTROL_FIELDS.items():
            objects[control_oid(column)] = lambda name=name: c.controls[name]  # type: ignore[misc]
        return objects

    def handle(self, data: bytes) -> bytes | None:
        """The answer to one SNMP message (``None``: no answer)."""
        api, decoder, encoder = _proto()
        try:
            version = int(api.decodeMessageVersion(data))
            p = api.PROTOCOL_MODULES[version]
            msg, _ = decoder.decode(data, asn1Spec=p.Message())
            community = str(p.apiMessage.get_community(msg))
            pdu = p.apiMessage.get_pdu(msg)
        except Exception:  # pyasn1 and pysnmp raise their own; a bad datagram gets no answer
            self.requests["undecodable"] += 1
            return None
        if community not in (self.read_community, self.write_community):
            self.requests["unknown_community"] += 1
            return None  # an authentication failure gets no answer (RFC 1157, section 4.1)
        v1 = version == api.SNMP_VERSION_1
        binds = list(p.apiPDU.get_varbinds(pdu))
        rsp = p.apiMessage.get_response(msg)
        rpdu = p.apiMessage.get_pdu(rsp)
        with self.lock:
            if pdu.isSameTypeWith(p.GetRequestPDU()):
                self.requests["get"] += 1
                out, status, index = self._get(p, v1, binds)
            elif pdu.isSameTypeWith(p.GetNextRequestPDU()):
                self.requests["getnext"] += 1
                out, status, index = self._get_next(p, v1, binds)
            elif pdu.isSameTypeWith(p.SetRequestPDU()):
                if self.refuse_sets == "drop":
                    self.requests["refused"] += 1
                    return None
                out, status, index = binds, *self._set(p, community, binds)
            else:
                out, status, index = binds, ERROR_STATUS["genErr"], 0
        if status and v1:
            status = _V1_STATUS.get(status, status if status <= 5 else 5)
        p.apiPDU.set_varbinds(rpdu, out)
        if status:
            p.apiPDU.set_error_status(rpdu, status)
            p.apiPDU.set_error_index(rpdu, index)
        return bytes(encoder.encode(rsp))

    def _get(self, p: Any, v1: bool, binds: Sequence[Any]) -> tuple[list[Any], int, int]:
        out = []
        for k, (oid, _) in enumerate(binds, 1):
            read = self._readable.get(tuple(oid))
            if read is None:
                if v1:
                    return list(binds), ERROR_STATUS["noSuchName"], k
                out.append((oid, p.NoSuchObject("")))
            else:
                out.append((oid, p.Integer(read())))
        return out, 0, 0

    def _get_next(self, p: Any, v1: bool, binds: Sequence[Any]) -> tuple[list[Any], int, int]:
        order = sorted(self._readable)
        out = []
        for k, (oid, _) in enumerate(binds, 1):
            asked = tuple(oid)
            nxt = next((o for o in order if o > asked), None)
            if nxt is None:
                if v1:
                    return list(binds), ERROR_STATUS["noSuchName"], k
                out.append((oid, p.EndOfMibView("")))
            else:
                out.append((p.ObjectIdentifier(nxt), p.Integer(self._readable[nxt]())))
        return out, 0, 0

    def _set(self, p: Any, community: str, binds: Sequence[Any]) -> tuple[int, int]:
        self.requests["set"] += 1
        if self.refuse_sets is not None:
            self.requests["refused"] += 1
            return ERROR_STATUS.get(self.refuse_sets, ERROR_STATUS["genErr"]), 1
        if community != self.write_community:
            self.requests["refused"] += 1
            return ERROR_STATUS["noAccess"], 1
        masks: dict[str, int] = {}
        backup: int | None = None
        for k, (oid, value) in enumerate(binds, 1):
            o = tuple(oid)
            field_name = next((n for c, n in _CONTROL_FIELDS.items() if control_oid(c) == o), None)
            if field_name is None and o != UNIT_BACKUP_TIME:
                return (ERROR_STATUS["notWritable"] if o in self._readable else 11), k
            if value.tagSet != p.Integer.tagSet:
                return ERROR_STATUS["wrongType"], k
            top = 65535 if o == UNIT_BACKUP_TIME else 255
            if not 0 <= int(value) <= top:
                return ERROR_STATUS["wrongValue"], k
            if field_name is None:
                backup = int(value)
            else:
                masks[field_name] = int(value)
        now = self.now_s()
        if backup is not None:
            self.controller.set_backup_time(now, backup)
        if masks:
            self.controller.command(now, **masks)
        return 0, 0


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
    from signalsight.control.ntcip import (
        NtcipSettings,
        NtcipSignalHead,
        parse_target,
        render_links,
        supervise,
    )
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


def _phases_arg(text: str) -> ControllerConfig:
    """``2,6/4,8``: barrier groups separated by ``/``, ring 1's phase first in each."""
    groups = [[int(x) for x in g.split(",") if x.strip()] for g in text.split("/")]
    if len(groups) < 2 or any(not 1 <= len(g) <= 2 for g in groups):
        raise argparse.ArgumentTypeError(
            f"expected barrier groups like 2,6/4,8 (ring 1, ring 2 / ...), got {text!r}"
        )
    rings = tuple(tuple(g[r] for g in groups if len(g) > r) for r in range(2))
    t = PhaseTiming()
    return ControllerConfig(
        tuple(r for r in rings if r),
        tuple(frozenset(g) for g in groups),
        {p: t for g in groups for p in g},
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m signalsight.control.ntcip_agent``: run the agent, or ``--demo``."""
    ap = argparse.ArgumentParser(
        prog="python -m signalsight.control.ntcip_agent",
        description="A loopback NTCIP 1202 controller (SNMPv1/v2c on UDP) for signalsight's "
        "NTCIP head: two rings, phases with min / max green, yellow and red clearance; hold, "
        "force-off, omit, vehicle call; unitBackupTime.",
    )
    ap.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    ap.add_argument("--port", type=int, default=16100, help="UDP port (default 16100; 0: any)")
    ap.add_argument("--read-community", default="public", help="may GET (default public)")
    ap.add_argument("--write-community", default="private", help="may SET (default private)")
    ap.add_argument(
        "--phases",
        type=_phases_arg,
        default=None,
        help="barrier groups, ring 1's phase first: 2,6/4,8 (default) or 1,5/2,6/4,8 ...",
    )
    ap.add_argument("--min-green", type=float, default=5.0, help="seconds (default 5)")
    ap.add_argument("--max-green", type=float, default=30.0, help="own timing's green, s (30)")
    ap.add_argument("--yellow", type=float, default=4.0, help="yellow change, s (default 4)")
    ap.add_argument("--red-clear", type=float, default=2.0, help="red clearance, s (default 2)")
    ap.add_argument(
        "--refuse-sets",
        default=None,
        metavar="STATUS",
        help=f"answer every SET with this error status ({', '.join(ERROR_STATUS)}) or 'drop' "
        "(no answer)",
    )
    ap.add_argument("--quiet", action="store_true", help="do not print what the agent shows")
    ap.add_argument(
        "--demo",
        action="store_true",
        help="run signalsight's head against the agent (manual clock), stop talking, print the "
        "timeline as Markdown",
    )
    args = ap.parse_args(argv)
    if args.refuse_sets is not None and args.refuse_sets not in (*ERROR_STATUS, "drop"):
        ap.error(f"--refuse-sets: expected one of {', '.join(ERROR_STATUS)} or drop")
    if args.demo:
        run = run_loopback()
        print(f"<!-- {_version()}: python -m signalsight.control.ntcip_agent --demo -->")
        print(run.table())
        print(
            f"\nstopped talking at {run.stopped_s:.1f} s; last SET at {run.last_set_s} s; own "
            f"timing from {run.reverted_s} s (backup time {run.backup_time_s} s); guard "
            f"violations {run.violations}"
        )
        return 0
    try:
        timing = PhaseTiming(args.min_green, args.max_green, args.yellow, args.red_clear)
    except ValueError as exc:
        ap.error(str(exc))
    base = args.phases or ControllerConfig.two_stage()
    config = ControllerConfig(base.rings, base.barriers, dict.fromkeys(base.phases, timing))
    agent = NtcipAgent(
        config,
        host=args.host,
        port=args.port,
        read_community=args.read_community,
        write_community=args.write_community,
    )
    agent.refuse_sets = args.refuse_sets
    try:
        agent.start()
    except OSError as exc:
        print(f"ntcip agent: cannot bind {args.host}:{args.port}: {exc}", file=sys.stderr)
        return 2
    print(
        f"ntcip agent: listening on {agent.target} (phases {list(config.rings)}, barriers "
        f"{[sorted(b) for b in config.barriers]}); Ctrl-C stops",
        file=sys.stderr,
        flush=True,
    )
    seen = 0
    try:
        while True:
            time.sleep(0.1)
            with agent.lock:
                agent.controller.advance(agent.now_s())
                c = agent.controller
                fresh = min(c.n_shown - seen, len(c.timeline))
                rows = list(c.timeline)[len(c.timeline) - fresh :] if fresh > 0 else []
                seen = c.n_shown
            if not args.quiet:
                for row in rows:
                    print(
                        f"{row.t_s:8.1f} s  green {list(row.greens)}  yellow "
                        f"{list(row.yellows)}  {row.mode}",
                        flush=True,
                    )
    except KeyboardInterrupt:
        return 0
    finally:
        agent.stop()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
