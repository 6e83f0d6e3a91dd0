"""Where an NTCIP controller is and how signalsight talks to it: the target, the community, the
head's settings, and an SNMP session on one event loop of its own (``pysnmp`` 7's asyncio API,
SNMPv2c: a community string) that :class:`~signalsight.control.ntcip.NtcipSignalHead` drives."""

from __future__ import annotations

import asyncio
import logging
import math
import stat
import threading
from collections.abc import Coroutine, Sequence
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from signalsight.control.ntcip_objects import (
    Oid,
    oid_name,
)

__all__ = [
    "NtcipError",
    "NtcipSettings",
    "NtcipTarget",
    "SnmpSession",
    "parse_target",
    "read_community",
]

log = logging.getLogger(__name__)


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


class SnmpSession:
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
