"""A loopback NTCIP 1202 controller: an SNMP agent over a simulated dual-ring controller.

It is what the NTCIP head's tests talk to (and what you can point ``serve --head ntcip`` at
without a cabinet): ``python -m signalsight.control.ntcip_agent --port 16100``.

:class:`~signalsight.control.ntcip_controller.DualRingController` is the controller behind it
(two rings, barriers, minimum green, yellow, red clearance; hold, force-off, omit, call; its own
timing before any command and after the backup time).

:class:`NtcipAgent` answers SNMPv1 / v2c GET, GET-NEXT and SET on UDP for the objects of
:mod:`signalsight.control.ntcip_objects`: the phase status group (reds, yellows, greens, calls),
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
import socket
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from signalsight.control.ntcip_controller import (
    ControllerConfig,
    DualRingController,
    PhaseTiming,
)
from signalsight.control.ntcip_objects import (
    MAX_PHASE_GROUPS,
    MAX_PHASES,
    PHASES_PER_GROUP,
    UNIT_BACKUP_TIME,
    ControlColumn,
    StatusColumn,
    control_oid,
    phase_mask,
    status_oid,
)

if TYPE_CHECKING:
    pass

__all__ = [
    "ERROR_STATUS",
    "NtcipAgent",
    "main",
]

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
    args = ap.parse_args(argv)
    if args.refuse_sets is not None and args.refuse_sets not in (*ERROR_STATUS, "drop"):
        ap.error(f"--refuse-sets: expected one of {', '.join(ERROR_STATUS)} or drop")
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
