"""The live engine: one site ticked in real time (or faster), its state published, history stored.

:class:`LiveJunction` owns a site (:mod:`signalsight.serve.sites`) and runs it on one thread, one
tick per control step, paced so that control time runs ``speed`` times the wall clock (``speed
0``: as fast as it goes). After each tick it

* adds the tick's counts to the interval in progress and, when the interval is over, stores it
  (one transaction: a crash loses at most this interval);
* stores every new plan of the controller;
* publishes a new snapshot of the state (an immutable dict swapped in whole, so that the API reads
  it without waiting for a tick) and, on a signal change, a ``state`` update on the event stream.

Operator actions (:meth:`set_plan`, :meth:`set_controller`, :meth:`force_fallback`,
:meth:`acknowledge`) run between ticks under the engine's lock; a plan is checked by the guard
(:meth:`SignalGuard.check_plan`) and refused before it takes effect; whatever is applied reaches
the lights through the sequencer and the guard, like every controller decision.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from signalsight.control.controllers import FixedTimeController
from signalsight.control.state import Interval
from signalsight.serve.config import ServeConfig
from signalsight.serve.events import Broadcaster, LiveEventLog
from signalsight.serve.sites import CameraSite, SimulatedSite, build_site
from signalsight.serve.snapshot import build_snapshot
from signalsight.serve.store import Store

__all__ = ["Broadcaster", "LiveEventLog", "LiveJunction", "Refused"]

log = logging.getLogger(__name__)

KEEP_TRANSITIONS = 400  # signal states kept for the timeline (about 60 cycles of two stages)
KEEP_PLANS = 50


class Refused(ValueError):
    """An operator action the guard or the registry refused (HTTP 422); nothing was applied."""


class LiveJunction:
    """A site run live. See the module docstring.

    Args:
        config: the checked configuration.
        store: where intervals, plans and events go.
        workdir: scratch files (the SUMO network and routes of a simulated site).
        speed: control seconds per wall second; ``0`` runs as fast as the site goes.
        clock: the wall clock (monotonic seconds); tests pass a fake one.
    """

    def __init__(
        self,
        config: ServeConfig,
        store: Store,
        *,
        workdir: Path,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not (math.isfinite(speed) and speed >= 0):
            raise ValueError(f"--speed must be >= 0 (0: as fast as possible), got {speed}")
        self.config = config
        self.store = store
        self.speed = speed
        self.clock = clock
        self.broadcaster = Broadcaster()
        self.events = LiveEventLog(store, self.broadcaster)
        self.site: SimulatedSite | CameraSite = build_site(
            config, self.events, workdir, speed=speed
        )
        self.run_id = store.start_run(
            {
                "config": config.source,
                "name": config.name,
                "controller": config.controller,
                "speed": speed,
                "mode": self.site.kind,
            }
        )
        self.events.run_id = self.run_id
        self.lock = threading.RLock()
        self.step_s = config.step_s
        self.k = 0
        self.t_s = self.site.begin_s
        self._opened = False
        self._interval_start = self.t_s
        self._interval: dict[str, int] = dict.fromkeys(self.site.lanes, 0)
        self._excluded: set[str] = set()
        self._totals: dict[str, int] = dict.fromkeys(self.site.lanes, 0)
        self._queues: dict[str, int] = {}
        self._plans_seen = 0
        self._last_signal: tuple[int, str] | None = None
        self._last_state_pub = -math.inf
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.finished = False
        self.error: str | None = None
        self.behind_s = 0.0
        self.operator_plan: list[float] | None = None
        self.snapshot: dict[str, Any] = {}

    # -- running -------------------------------------------------------------------------------
    def open(self) -> None:
        """Start the site (SUMO, the camera readers); the first tick does it where not done."""
        with self.lock:
            if self._opened:
                return
            self.site.open()
            if isinstance(self.site, SimulatedSite):
                self.site.wiring.approach_errors = None  # evaluation only: not kept live
            self._opened = True
            self.events.write(
                "service",
                self.t_s,
                action="start",
                mode=self.site.kind,
                controller=self.site.controller_name,
                speed=self.speed,
            )
            self._publish_state(force=True)

    def advance(self, ticks: int = 1) -> None:
        """Run ``ticks`` control steps now (the engine thread's loop; tests call it directly)."""
        self.open()
        for _ in range(ticks):
            if self.finished:
                return
            with self.lock:
                self._tick()

    def _tick(self) -> None:
        site = self.site
        if self.t_s >= site.end_s - 1e-9:
            self._finish("the simulation reached its end")
            return
        measured = site.tick(self.k, self.t_s)
        self.k += 1
        self.t_s = site.begin_s + self.k * self.step_s
        if measured is not None:
            for lane, n in measured.counts.items():
                self._interval[lane] = self._interval.get(lane, 0) + int(n)
                self._totals[lane] = self._totals.get(lane, 0) + int(n)
            self._excluded.update(getattr(measured, "excluded", ()))
            if measured.queue_veh:
                self._queues = dict(measured.queue_veh)
        if self.t_s - self._interval_start >= self.config.interval_s - 1e-9:
            self._close_interval()
        self._store_plans()
        self._trim()
        self._publish_state()

    def _close_interval(self) -> None:
        record = self.store.add_interval(
            self.run_id, self._interval_start, self.t_s, self._interval, sorted(self._excluded)
        )
        self.broadcaster.publish("interval", record)
        self._interval_start = self.t_s
        self._interval = dict.fromkeys(self.site.lanes, 0)
        self._excluded = set()

    def _store_plans(self) -> None:
        history = getattr(self.site.watched, "history", None)
        if not history or len(history) <= self._plans_seen:
            self._plans_seen = len(history or [])
            return
        for record in history[self._plans_seen :]:
            if record.plan is not None:
                self.store.add_plan(
                    self.run_id,
                    record.t_s,
                    list(record.plan.greens_s),
                    f"controller:{self.site.controller_name}",
                    {"mode": record.mode, "flows_veh_h": list(record.flows_veh_h)},
                )
        self._plans_seen = len(history)

    def _trim(self) -> None:
        """Keep what grows with time bounded (the store has it all)."""
        seq = self.site.sequencer
        if len(seq.transitions) > 2 * KEEP_TRANSITIONS:
            del seq.transitions[:-KEEP_TRANSITIONS]
        inner = getattr(self.site.watched, "controller", None)
        history = getattr(inner, "history", None)
        if isinstance(history, list) and len(history) > 2 * KEEP_PLANS:
            del history[:-KEEP_PLANS]
            self._plans_seen = len(history)
        changes = getattr(inner, "mode_changes", None)
        if isinstance(changes, list) and len(changes) > 2 * KEEP_PLANS:
            del changes[:-KEEP_PLANS]
        headways = getattr(inner, "headways_s", None)
        if isinstance(headways, list) and len(headways) > 400:
            del headways[:-200]

    def _finish(self, reason: str) -> None:
        if not self.finished:
            self.finished = True
            if self.t_s > self._interval_start:
                self._close_interval()
            self.events.write("service", self.t_s, action="finished", reason=reason)
            self._publish_state(force=True)

    def start(self) -> None:
        """Run on a thread of its own until :meth:`stop`."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._loop, name="engine", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        try:
            self.open()
            wall0, t0 = self.clock(), self.t_s
            while not self._stop.is_set() and not self.finished:
                if self.speed > 0:
                    target = t0 + (self.clock() - wall0) * self.speed
                    self.behind_s = max(target - self.t_s, 0.0)
                    if self.t_s > target:
                        self._stop.wait(min((self.t_s - target) / self.speed, 0.05))
                        continue
                    if self.behind_s > 30.0:  # far behind: catch up from now, do not burst
                        wall0, t0 = self.clock(), self.t_s
                with self.lock:
                    self._tick()
        except Exception as exc:  # the service keeps serving what it has
            self.error = f"{type(exc).__name__}: {exc}"
            log.exception("engine stopped")
            self.events.write("service", self.t_s, action="error", error=self.error)
            self._publish_state(force=True)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        with self.lock:
            if self._opened and not self.finished and self.t_s > self._interval_start:
                self._close_interval()  # a clean stop keeps the interval in progress too
            if self._opened:
                self.events.write("service", self.t_s, action="stop")
            self.site.close()

    # -- what the API reads --------------------------------------------------------------------
    def _publish_state(self, *, force: bool = False) -> None:
        if not self._opened:
            return
        state = self.site.sequencer.state
        signal = (state.stage, state.interval.value)
        changed = signal != self._last_signal
        now = self.clock()
        snap = self._build_snapshot()
        self.snapshot = snap
        if changed or force or now - self._last_state_pub >= 1.0:
            self._last_signal = signal
            self._last_state_pub = now
            self.broadcaster.publish("state", snap)

    def _build_snapshot(self) -> dict[str, Any]:
        return build_snapshot(self)

    def timeline(self, cycles: int = 3) -> dict[str, Any]:
        """The signal's states over the last ``cycles`` cycles (a cycle starts at stage 0's
        green), oldest first."""
        # no lock: a slice copy of a list is atomic, so a tick in progress is not waited for
        tr = self.site.sequencer.transitions[:]
        t_now = self.t_s
        starts = [
            i for i, x in enumerate(tr) if x.state.stage == 0 and x.state.interval is Interval.GREEN
        ]
        first = starts[-cycles] if len(starts) >= cycles else 0
        return {
            "t_s": round(t_now, 3),
            "transitions": [
                {"t_s": round(x.t_s, 3), "stage": x.state.stage, "interval": x.state.interval.value}
                for x in tr[first:]
            ],
        }

    # -- operator actions ----------------------------------------------------------------------
    def set_plan(self, greens_s: list[float], who: str) -> dict[str, Any]:
        """Hold a fixed plan (one green per stage) until changed; the guard checks it first."""
        with self.lock:
            self.open()
            reason = self.site.sequencer.guard.check_plan(list(greens_s))
            if reason is not None:
                self.events.write(
                    "operator",
                    self.t_s,
                    action="plan",
                    who=who,
                    greens_s=list(greens_s),
                    accepted=False,
                    reason=reason,
                )
                raise Refused(f"unsafe plan: {reason}")
            plan = [float(g) for g in greens_s]
            self.site.use(FixedTimeController(plan, tick_s=self.step_s), "fixed")
            self.operator_plan = plan
            self.store.add_plan(self.run_id, self.t_s, plan, f"operator:{who}", {})
            self.events.write(
                "operator", self.t_s, action="plan", who=who, greens_s=plan, accepted=True
            )
            self._publish_state(force=True)
            return {"accepted": True, "greens_s": plan, "t_s": self.t_s}

    def set_controller(self, name: str, options: dict[str, Any], who: str) -> dict[str, Any]:
        with self.lock:
            self.open()
            try:
                controller = self.site.make_controller(name, dict(options))
            except (ValueError, TypeError) as exc:
                self.events.write(
                    "operator",
                    self.t_s,
                    action="controller",
                    who=who,
                    name=name,
                    accepted=False,
                    reason=str(exc),
                )
                raise Refused(str(exc)) from None
            self.site.use(controller, name)
            self.operator_plan = None
            self._plans_seen = 0
            self.events.write(
                "operator",
                self.t_s,
                action="controller",
                who=who,
                name=name,
                options=options,
                accepted=True,
            )
            self._publish_state(force=True)
            return {"accepted": True, "controller": name, "t_s": self.t_s}

    def force_fallback(self, reason: str, who: str) -> dict[str, Any]:
        """The guard's fallback: the clearance in progress, then the fixed plan for a cycle."""
        with self.lock:
            self.open()
            self.site.sequencer.guard.fault(self.t_s, f"operator {who}: {reason}")
            self.events.write("operator", self.t_s, action="fallback", who=who, reason=reason)
            self._publish_state(force=True)
            return {"accepted": True, "fallback": True, "t_s": self.t_s}

    def acknowledge(self, event_seq: int, note: str, who: str) -> dict[str, Any]:
        with self.lock:
            found = self.store.events(after=event_seq - 1, limit=1)
            if not found or found[0]["seq"] != event_seq:
                raise LookupError(f"no event {event_seq}")
            self.events.write(
                "operator",
                self.t_s,
                action="ack",
                who=who,
                event_seq=event_seq,
                event_kind=found[0]["kind"],
                note=note,
            )
            return {"accepted": True, "event_seq": event_seq}
