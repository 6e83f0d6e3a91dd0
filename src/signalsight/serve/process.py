"""The control loop in a process of its own, so that no request to the API can slow a tick.

``signalsight serve`` runs the API (uvicorn, in the process it was started in) and the junction
(:class:`~signalsight.serve.engine.LiveJunction`: the site, the sequencer, the guard, the head) in
a child process started with ``spawn``. They share no interpreter and no GIL:

* the control process sends the API each new snapshot and SPaT, every stream update under its
  own number, and the signal's new transitions (one pipe, written by a thread of its own, so a
  slow reader never holds a tick); the API answers ``state``, ``spat``, ``timeline`` and the
  stream from these copies;
* history (counts, events, plans, hi-res events) is read from the SQLite store by the API's own
  connection (WAL: a reader never waits for the writer);
* operator writes, a camera's latest frame and the hi-res rows of the interval under way are
  asked of the control process over a second pipe, one request at a time, and answered by its
  main thread; the ticks run on the engine's thread there.

Failures, each reported and none silent:

* **The API dies** (killed, crashed): the control process notices the closed pipe, writes a
  ``service`` event (``action = "api_lost"``) and goes on running the signal to its end (a
  simulated site) or until it is sent SIGTERM. A new ``serve`` on the same database is refused in
  one line naming its process id while it runs (a lock file beside the database).
* **The control process dies**: the API keeps answering what it has, with ``control.process =
  "lost"`` and an ``error`` in ``state``, a ``service`` event (``action = "control_lost"``) in the
  store and on the stream, and 503 for writes and camera frames. The signal head goes to its
  fallback: an NTCIP controller is released at once (every command cleared: it runs its own
  timing; without the release it would do so when its backup timer ran out); a simulated junction
  ran inside the control process and stops with it; the dry-run head drives no lights.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import fcntl
import logging
import multiprocessing as mp
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from signalsight.serve.config import ServeConfig
from signalsight.serve.engine import ControlLost, Refused
from signalsight.serve.events import Broadcaster
from signalsight.serve.snapshot import timeline_of
from signalsight.serve.store import SqliteStore

__all__ = ["ControlLost", "ControlProcess", "lock_path"]

log = logging.getLogger(__name__)

START_TIMEOUT_S = 300.0  # SUMO and the detector load in the child before it answers
REQUEST_TIMEOUT_S = 30.0
KEEP_TRANSITIONS = 800


def lock_path(db: str | Path) -> Path:
    """The lock file the control process of database ``db`` holds while it runs."""
    return Path(f"{db}.control.lock")


def _take_lock(db: str) -> Any:
    """Hold ``db``'s control lock (returns the open file), or raise ``ValueError`` naming the
    process that holds it."""
    path = lock_path(db)
    f = path.open("a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        pid = f.read().strip() or "?"
        f.close()
        raise ValueError(
            f"--db {db}: a control process (pid {pid}) still runs this junction (its API was "
            f"stopped or lost): stop it with 'kill -TERM {pid}', or use another --db"
        ) from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


# -- the control process ---------------------------------------------------------------------
class _Publisher:
    """What the engine's thread hands the API, sent by a thread of its own: stream updates in
    order, the newest snapshot only (a slow reader gets fewer, never stale ones)."""

    def __init__(self, conn: Any) -> None:
        self.conn = conn
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._bus: deque[tuple[int, str, str]] = deque()
        self._transitions: list[tuple[float, int, str]] = []
        self._snap: tuple[dict[str, Any], dict[str, Any], float] | None = None
        self.closed = False
        threading.Thread(target=self._run, name="publisher", daemon=True).start()

    def update(self, seq: int, kind: str, text: str) -> None:
        with self._lock:
            self._bus.append((seq, kind, text))
        self._wake.set()

    def snapshot(
        self, snap: dict[str, Any], spat: dict[str, Any], t_s: float, new: list[Any]
    ) -> None:
        with self._lock:
            self._snap = (snap, spat, t_s)
            self._transitions.extend(new)
        self._wake.set()

    def _run(self) -> None:
        while not self.closed:
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                bus, self._bus = list(self._bus), deque()
                snap, self._snap = self._snap, None
                trans, self._transitions = self._transitions, []
            try:
                self.conn.send(("pub", bus, snap, trans))
            except (OSError, EOFError, ValueError):
                self.closed = True  # the API is gone; the main thread reports it


class _Terminate(Exception):
    """SIGTERM in the control process."""


def _control_main(
    config: ServeConfig,
    db: str,
    workdir: str,
    speed: float,
    start_utc: dt.datetime,
    open_first: bool,
    cmd: Any,
    pub: Any,
) -> None:  # pragma: no cover - runs in the child; tests/serve/test_control_process.py drives it
    from signalsight.serve.engine import LiveJunction

    logging.basicConfig(level=logging.WARNING, format="signalsight control: %(message)s")

    def terminate(*_: Any) -> None:
        raise _Terminate

    signal.signal(signal.SIGTERM, terminate)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the API, which stops us
    try:
        lock = _take_lock(db)
    except ValueError as exc:
        cmd.send(("failed", str(exc)))
        return
    publisher = _Publisher(pub)
    sent_t = [-float("inf")]
    engine: Any = None

    def on_publish(snap: dict[str, Any], spat: dict[str, Any]) -> None:
        new = []
        for x in reversed(engine.site.sequencer.transitions):
            if x.t_s <= sent_t[0]:
                break
            new.append((x.t_s, x.state.stage, x.state.interval.value))
        new.reverse()
        if new:
            sent_t[0] = new[-1][0]
        publisher.snapshot(snap, spat, engine.t_s, new)

    try:
        store = SqliteStore(db)
        engine = LiveJunction(
            config, store, workdir=Path(workdir), speed=speed, start_utc=start_utc
        )
        engine.broadcaster.keep = 64  # the API keeps the stream's buffer; this one only sends
        for item in engine.broadcaster.since(0):  # what was said while it was built
            publisher.update(*item)
        engine.broadcaster.listener = publisher.update
        engine.on_publish = on_publish
        if open_first:
            engine.open()  # a cabinet that does not answer is one line, before serving
    except (ValueError, OSError, RuntimeError) as exc:
        cmd.send(("failed", str(exc)))
        return
    cmd.send(
        (
            "ready",
            {
                "run_id": engine.run_id,
                "kind": engine.site.kind,
                "pid": os.getpid(),
                "last_seq": engine.broadcaster.last,
                "nema": engine.nema_info() if open_first else None,
            },
        )
    )
    engine.start()
    try:
        _serve_requests(engine, cmd)
        # the API is gone: the signal goes on (to a simulated site's end, or until SIGTERM)
        engine.events.write("service", engine.t_s, action="api_lost", pid=os.getpid())
        log.warning(
            "the API is gone; the junction runs on (pid %d: kill -TERM it to stop)", os.getpid()
        )
        while engine._thread is not None and engine._thread.is_alive():
            engine._thread.join(timeout=1.0)
    except _Terminate:
        pass
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        publisher.closed = True
        engine.stop()
        store.close()
        with contextlib.suppress(OSError):
            cmd.send(("stopped", None))
        lock.close()


def _serve_requests(engine: Any, cmd: Any) -> None:  # pragma: no cover - the child's
    """Answer the API's requests until its pipe closes (returns) or it says stop (raises
    :class:`_Terminate`, as SIGTERM does)."""
    overlays: dict[str, int] = {}
    while True:
        try:
            op, args = cmd.recv()
        except (EOFError, OSError):
            return
        if op == "stop":
            raise _Terminate
        try:
            if op == "frame":
                latest = engine.site.cameras.get(args)
                if latest is None:
                    result: Any = None
                else:  # the calibration overlay once per camera: it does not change
                    overlay = latest.overlay
                    same = overlay is not None and overlays.get(args) == id(overlay)
                    overlays[args] = id(overlay)
                    result = (replace(latest, overlay=None), "same" if same else overlay)
            elif op == "hires":
                result = engine.hires_events(**args)
            elif op == "nema":
                result = engine.nema_info()
            elif op in ("set_plan", "set_controller", "force_fallback", "acknowledge"):
                result = getattr(engine, op)(*args)
            else:
                raise ValueError(f"unknown request {op!r}")
            reply: tuple[str, Any] = ("ok", result)
        except Refused as exc:
            reply = ("refused", str(exc))
        except LookupError as exc:
            reply = ("lookup", exc.args[0] if exc.args else str(exc))
        except Exception as exc:  # one request fails, the loop goes on
            log.exception("request %s failed", op)
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            cmd.send(reply)
        except (OSError, EOFError):
            return


# -- the API's side --------------------------------------------------------------------------
class _Cameras:
    """``site.cameras`` for the API: a camera's latest frame, asked of the control process at
    most every ``fresh_s`` wall seconds per camera."""

    def __init__(self, proc: ControlProcess, fresh_s: float = 0.1) -> None:
        self._proc = proc
        self._fresh_s = fresh_s
        self._cache: dict[str, tuple[float, Any]] = {}
        self._overlays: dict[str, Any] = {}
        self._lock = threading.Lock()

    def get(self, name: str) -> Any:
        with self._lock:
            now = time.monotonic()
            hit = self._cache.get(name)
            if hit is not None and now - hit[0] < self._fresh_s:
                return hit[1]
            answer = self._proc.request("frame", name)
            if answer is None:
                return None
            latest, overlay = answer
            if overlay != "same":
                self._overlays[name] = overlay
            latest = replace(latest, overlay=self._overlays.get(name))
            self._cache[name] = (now, latest)
            return latest


class _SiteView:
    """``site`` for the API: its kind, its cameras (named by the latest snapshot: a simulated
    site knows them once it runs)."""

    def __init__(self, proc: ControlProcess, kind: str) -> None:
        self._proc = proc
        self.kind = kind
        self.cameras = _Cameras(proc)

    @property
    def camera_names(self) -> tuple[str, ...]:
        return tuple(self._proc.snapshot.get("cameras", ()))


class ControlProcess:
    """The junction run in a control process; what the API reads of it (the interface of
    :class:`~signalsight.serve.engine.LiveJunction` that :func:`~signalsight.serve.api.create_app`
    uses). :meth:`start` launches it and returns once it runs (or raises ``ValueError`` with
    its one-line reason); :meth:`stop` stops it cleanly.

    Args:
        config: the checked configuration.
        db: the SQLite database (the control process writes it, the API reads it).
        workdir: scratch files of the site.
        speed: control seconds per wall second (0: as fast as the site goes).
        open_first: open the site (SUMO, the cameras, the cabinet) before :meth:`start` returns.
    """

    def __init__(
        self,
        config: ServeConfig,
        db: str | Path,
        *,
        workdir: Path,
        speed: float = 1.0,
        open_first: bool = False,
        start_utc: dt.datetime | None = None,
    ) -> None:
        self.config = config
        self.db = str(db)
        self.workdir = workdir
        self.speed = speed
        self.open_first = open_first
        self.start_utc = start_utc or dt.datetime.now(dt.UTC).replace(microsecond=0)
        self.broadcaster = Broadcaster()
        self.snapshot: dict[str, Any] = {}
        self.spat: dict[str, Any] = {}
        self.run_id = 0
        self.pid: int | None = None
        self.lost: str | None = None
        self.store = SqliteStore(self.db)  # the API's own connection (a bad file: one line)
        self.site = _SiteView(self, "starting")
        self._t_s = 0.0
        self._transitions: deque[tuple[float, int, str]] = deque(maxlen=KEEP_TRANSITIONS)
        self._nema: dict[str, Any] | None = None
        self._proc: Any = None
        self._cmd: Any = None
        self._pub: Any = None
        self._request_lock = threading.Lock()
        self._stopping = False
        self._on_lost: list[Callable[[str], None]] = []

    # -- life --------------------------------------------------------------------------------
    def start(self) -> None:
        try:
            self._start()
        except BaseException:
            self.store.close()
            raise

    def _start(self) -> None:
        ctx = mp.get_context("spawn")
        cmd_here, cmd_there = ctx.Pipe()
        pub_here, pub_there = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(
            target=_control_main,
            name="signalsight-control",
            args=(
                self.config,
                self.db,
                str(self.workdir),
                self.speed,
                self.start_utc,
                self.open_first,
                cmd_there,
                pub_there,
            ),
            daemon=False,  # it outlives a crashed API: the signal goes on
        )
        self._proc.start()
        cmd_there.close()
        pub_there.close()
        self._cmd, self._pub = cmd_here, pub_here
        if not cmd_here.poll(START_TIMEOUT_S):
            self._proc.terminate()
            raise ValueError(f"the control process did not start within {START_TIMEOUT_S:g} s")
        try:
            kind, info = cmd_here.recv()
        except EOFError:
            self._proc.join(5)
            raise ValueError(
                f"the control process ended at start (exit code {self._proc.exitcode})"
            ) from None
        if kind == "failed":
            self._proc.join(10)
            raise ValueError(info)
        self.run_id = int(info["run_id"])
        self.pid = int(info["pid"])
        self._nema = info["nema"]
        self.site.kind = str(info["kind"])
        threading.Thread(target=self._receive, name="control-receiver", daemon=True).start()

    def stop(self, timeout_s: float = 30.0) -> None:
        """Stop the control process: it closes the interval in progress and the site."""
        self._stopping = True
        if self._proc is None:
            return
        if self._proc.is_alive():
            with contextlib.suppress(OSError, EOFError), self._request_lock:
                self._cmd.send(("stop", None))
            self._proc.join(timeout_s)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(5)
        self.store.close()

    def _receive(self) -> None:
        while True:
            try:
                message = self._pub.recv()
            except (EOFError, OSError):
                break
            _, bus, snap, transitions = message
            for seq, kind, data in bus:
                self.broadcaster.put(seq, kind, data)
            self._transitions.extend(transitions)
            if snap is not None:
                state, spat, t_s = snap
                self.snapshot = {**state, "control": {**state.get("control", {}), **self._info()}}
                self.spat = spat
                self._t_s = t_s
        self._proc.join(10)
        if not self._stopping:
            self._lose(f"the control process ended (exit code {self._proc.exitcode})")

    def _info(self) -> dict[str, Any]:
        return {"process": "lost" if self.lost else "running", "pid": self.pid}

    def _lose(self, why: str) -> None:
        """Report the control process gone, and send the head to its fallback."""
        if self.lost is not None:
            return
        self.lost = why
        fallback = self._fallback()
        snap = dict(self.snapshot)
        snap["error"] = why
        snap["control"] = {**snap.get("control", {}), **self._info(), "fallback": fallback}
        self.snapshot = snap
        record = self.store.add_event(
            self.run_id,
            "service",
            self._t_s,
            {"action": "control_lost", "error": why, "fallback": fallback},
        )
        self.broadcaster.publish("event", record)
        self.broadcaster.publish("state", snap)
        log.error("%s; %s", why, fallback)

    def _fallback(self) -> str:
        if self.config.head == "ntcip" and self.config.ntcip is not None:
            from signalsight.control.ntcip import release_controller

            try:
                release_controller(self.config.ntcip)
            except Exception as exc:  # the backup timer still returns it to its own timing
                return (
                    f"the NTCIP controller could not be released ({exc}); it runs its own "
                    f"timing when its backup time ({self.config.ntcip.backup_time_s} s) runs out"
                )
            return "the NTCIP controller was released: it runs its own timing"
        if self.config.head == "sumo":
            return "the simulated junction ran in the control process and stopped with it"
        return "the dry-run head drives no lights"

    # -- what the API reads --------------------------------------------------------------------
    def request(self, op: str, args: Any = None) -> Any:
        """Ask the control process (one request at a time); raises :class:`Refused`,
        ``LookupError``, or :class:`ControlLost` when it is gone or does not answer."""
        if self.lost is not None:
            raise ControlLost(self.lost)
        with self._request_lock:
            try:
                self._cmd.send((op, args))
                if not self._cmd.poll(REQUEST_TIMEOUT_S):
                    raise ControlLost(
                        f"the control process did not answer within {REQUEST_TIMEOUT_S:g} s"
                    )
                kind, value = self._cmd.recv()
            except (OSError, EOFError):
                raise ControlLost(self.lost or "the control process is gone") from None
        if kind == "ok":
            return value
        if kind == "refused":
            raise Refused(value)
        if kind == "lookup":
            raise LookupError(value)
        raise ControlLost(f"the control process failed the request: {value}")

    def timeline(self, cycles: int = 3) -> dict[str, Any]:
        return timeline_of(list(self._transitions), self._t_s, cycles)

    def nema_info(self) -> dict[str, Any]:
        if self._nema is None:
            self._nema = self.request("nema")
        return self._nema

    def hires_events(self, **kw: Any) -> Any:
        return self.request("hires", kw)

    def set_plan(self, greens_s: list[float], who: str) -> dict[str, Any]:
        return dict(self.request("set_plan", (list(greens_s), who)))

    def set_controller(self, name: str, options: dict[str, Any], who: str) -> dict[str, Any]:
        return dict(self.request("set_controller", (name, dict(options), who)))

    def force_fallback(self, reason: str, who: str) -> dict[str, Any]:
        return dict(self.request("force_fallback", (reason, who)))

    def acknowledge(self, event_seq: int, note: str, who: str) -> dict[str, Any]:
        return dict(self.request("acknowledge", (event_seq, note, who)))
