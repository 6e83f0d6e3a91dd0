"""The live engine: one site ticked in real time (or faster), its state published, history stored.

:class:`LiveJunction` owns a site (:mod:`signalsight.serve.sites`) and runs it on one thread, one
tick per control step, paced so that control time runs ``speed`` times the wall clock (``speed
0``: as fast as it goes). After each tick it

* adds the tick's counts to the interval in progress and, when the interval is over, stores it
  (one transaction: a crash loses at most this interval);
* stores every new plan of the controller;
* publishes a new snapshot of the state (an immutable dict swapped in whole, so that the API reads
  it without waiting for a tick) and, on a signal change, a ``state`` update on the event stream;
* computes the SPaT (:mod:`signalsight.control.spat`: per signal group its J2735 state and the
  window of its next change, from the sequencer and the guard) and, when a group's state or
  window moves, a ``spat`` update on the stream;
* feeds the site's hi-res log (:class:`~signalsight.control.hires.HiResRecorder`: the displayed
  link string every tick, the detector zones' edges) and stores its events with each interval
  (the same transaction).

Times outside the control clock — the hi-res log's ``TimeStamp``, SPaT's TimeMarks — are UTC on
the control clock from the run's start (:attr:`LiveJunction.origin_utc`): the wall clock at
``--speed 1``.

Operator actions (:meth:`set_plan`, :meth:`set_controller`, :meth:`force_fallback`,
:meth:`acknowledge`) run between ticks under the engine's lock; a plan is checked by the guard
(:meth:`SignalGuard.check_plan`) and refused before it takes effect; whatever is applied reaches
the lights through the sequencer and the guard, like every controller decision.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from signalsight.control.controllers import FixedTimeController, WebsterController
from signalsight.control.hires import HiResRecorder, green_termination, sidecar_doc
from signalsight.control.nema import NemaMap
from signalsight.control.spat import GroupClock, guard_deadlines, spat
from signalsight.control.state import SignalState
from signalsight.serve.config import ServeConfig
from signalsight.serve.events import Broadcaster, LiveEventLog
from signalsight.serve.resume import find_resume, save_resume
from signalsight.serve.sites import CameraSite, SimulatedSite, build_site
from signalsight.serve.snapshot import build_snapshot, planned_greens_s, timeline_of
from signalsight.serve.store import HiResRow, Store
from signalsight.serve.ticks import TickTimes

__all__ = ["Broadcaster", "ControlLost", "LiveEventLog", "LiveJunction", "Refused"]

log = logging.getLogger(__name__)

KEEP_TRANSITIONS = 400  # signal states kept for the timeline (about 60 cycles of two stages)
KEEP_PLANS = 50
DEVICE_ID = 1  # the hi-res log's DeviceId (one junction per service)


class Refused(ValueError):
    """An operator action the guard or the registry refused (HTTP 422); nothing was applied."""


class ControlLost(RuntimeError):
    """The control process (:mod:`signalsight.serve.process`) is gone or did not answer (HTTP
    503); nothing was applied."""


class LiveJunction:
    """A site run live. See the module docstring.

    Args:
        config: the checked configuration.
        store: where intervals, plans and events go.
        workdir: scratch files (the SUMO network and routes of a simulated site).
        speed: control seconds per wall second; ``0`` runs as fast as the site goes.
        clock: the wall clock (monotonic seconds); tests pass a fake one.
        start_utc: the UTC time of the site's begin (default: now, to the second).
    """

    def __init__(
        self,
        config: ServeConfig,
        store: Store,
        *,
        workdir: Path,
        speed: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
        start_utc: dt.datetime | None = None,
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
        # a simulated site started again on its database goes on from its last saved interval
        self.resume = (
            find_resume(getattr(store, "path", ":memory:"), config, self.site.end_s)
            if isinstance(self.site, SimulatedSite)
            else None
        )
        self.run_id = store.start_run(
            {
                "config": config.source,
                "name": config.name,
                "controller": config.controller,
                "speed": speed,
                "mode": self.site.kind,
                "resumed_from_s": None if self.resume is None else self.resume.t_s,
            }
        )
        self.events.run_id = self.run_id
        self.lock = threading.RLock()
        self.step_s = config.step_s
        self.k = 0
        if self.resume is not None:
            self.k = round((self.resume.t_s - self.site.begin_s) / self.step_s)
        self.t_s = self.site.begin_s + self.k * self.step_s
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
        start = start_utc or dt.datetime.now(dt.UTC).replace(microsecond=0)
        if start.tzinfo is None:
            start = start.replace(tzinfo=dt.UTC)
        self.origin_utc = start - dt.timedelta(seconds=self.site.begin_s)
        self.spat: dict[str, Any] = {}
        self._spat_key: tuple[Any, ...] | None = None
        self._group_clock = GroupClock()
        self._last_step_s = self.t_s  # the time of the last step of the sequencer
        self.nema: NemaMap | None = None
        self.hires: HiResRecorder | None = None
        self._feed_hires = False
        self._detectors: Any = None  # the sensor whose detector zones' edges feed the log
        self._lane_speed_ms: dict[str, float] = {}
        self._hires_lock = threading.Lock()  # a read never sees events both stored and pending
        self.tick_times = TickTimes()  # each tick of the loop, its lock wait included
        self.control_times = TickTimes()  # the same without the cameras' share (site.camera_s)
        self._tick_summary: dict[str, Any] = self.tick_times.summary()
        self._control_summary: dict[str, Any] = self.control_times.summary()
        self._tick_summary_at = -math.inf
        # called with each new snapshot and SPaT (the control process sends them to the API)
        self.on_publish: Callable[[dict[str, Any], dict[str, Any]], None] | None = None

    # -- running -------------------------------------------------------------------------------
    def open(self) -> None:
        """Start the site (SUMO, the camera readers); the first tick does it where not done."""
        with self.lock:
            if self._opened:
                return
            if isinstance(self.site, SimulatedSite):
                resume = None if self.resume is None else (self.t_s, self.resume.state)
                self.site.open(resume=resume)
                self.site.wiring.approach_errors = None  # evaluation only: not kept live
            else:
                self.site.open()
            self._open_hires()
            self._group_clock.update(self.t_s, self.site.sequencer.guard.last_links)
            self._opened = True
            self.events.write(
                "service",
                self.t_s,
                action="start",
                mode=self.site.kind,
                controller=self.site.controller_name,
                speed=self.speed,
                resumed_from_s=None if self.resume is None else self.t_s,
                resumed_run=None if self.resume is None else self.resume.run_id,
            )
            self._publish_state(force=True)

    def advance(self, ticks: int = 1) -> None:
        """Run ``ticks`` control steps now (the engine thread's loop; tests call it directly)."""
        self.open()
        for _ in range(ticks):
            if self.finished:
                return
            self._timed_tick()

    def _timed_tick(self) -> None:
        """One tick under the lock, timed whole and without the cameras' share."""
        began, cameras = time.perf_counter(), self.site.camera_s()
        with self.lock:
            self._tick()
        took = time.perf_counter() - began
        self.tick_times.add(took)
        self.control_times.add(max(took - (self.site.camera_s() - cameras), 0.0))

    def _open_hires(self) -> None:
        """The site's hi-res log: the Wiring's where it keeps one, else ours, fed each tick."""
        site = self.site
        feed = getattr(getattr(site, "wiring", None), "hires", None)
        if feed is not None:
            self.nema, self.hires = feed.nema, feed.recorder
            return
        if isinstance(site, SimulatedSite):
            from signalsight.sim.hires import nema_map_for
            from signalsight.sim.vision_loop import detector_zones

            vision = site.wiring.vision
            self.nema = nema_map_for(site.wiring.sumo, site.prepared, vision=vision is not None)
            lanes = {d.lane for d in self.nema.detectors}
            self._lane_speed_ms = {
                lane: float(site.wiring.sumo.lane.getMaxSpeed(lane)) for lane in sorted(lanes)
            }
            if vision is not None:  # the cameras' zones of the detector channels
                vision.sensor.add_zones(detector_zones(vision.measured, self.nema.detectors))
                self._detectors = vision.sensor
        else:
            # a camera site's map puts the advance zones where its cameras see them
            self.nema = getattr(site, "nema", None) or NemaMap.from_junction(site.junction)
            self._detectors = getattr(site, "sensor", None)
        self.hires = HiResRecorder(self.nema, device_id=DEVICE_ID)
        self._feed_hires = True
        self.hires.signal(self.t_s, self.site.sequencer.guard.last_links)

    def _hires_tick(self, t_s: float, before: SignalState) -> None:
        """What the head shows from ``t_s`` (and why a green ended), and the detectors' edges."""
        rec = self.hires
        if rec is None or not self._feed_hires:
            return
        seq = self.site.sequencer
        guard = seq.guard
        inner = getattr(self.site.watched, "controller", None)
        planned = isinstance(inner, (FixedTimeController, WebsterController)) or guard.in_fallback
        termination = green_termination(before, seq.state, t_s, guard, planned=planned)
        rec.signal(t_s, guard.last_links, termination)
        take = getattr(self._detectors, "take_edges", None)
        if take is not None:
            known = {d.channel for d in rec.nema.detectors}
            for t, channel, on in take():
                if channel in known:
                    rec.detector(t, channel, on)

    def _finish_hires(self) -> None:
        """The red clearances due by now end in the log (no step will close them)."""
        if self.hires is not None and self._feed_hires:
            self.hires.finish(self.t_s)

    def _hires_rows(self, events: list[tuple[float, Any, int]]) -> list[HiResRow]:
        """Events as the store's rows: the UTC ``TimeStamp`` to the tenth, in time order."""
        order = sorted(range(len(events)), key=lambda k: (round(events[k][0], 1), k))
        device = self.hires.device_id if self.hires is not None else DEVICE_ID
        rows = []
        for k in order:
            t, code, param = events[k]
            stamp = self.origin_utc + dt.timedelta(seconds=round(t, 1))
            ts = stamp.strftime("%Y-%m-%d %H:%M:%S.%f")[:-5]
            rows.append(HiResRow(ts, device, int(code), int(param), round(t, 3)))
        return rows

    def hires_events(
        self, *, since: str | None = None, until: str | None = None, limit: int = 100_000
    ) -> list[HiResRow]:
        """The hi-res log's rows with ``since <= TimeStamp < until`` (``YYYY-MM-DD
        HH:MM:SS.f``, UTC), oldest first: the stored ones, then those of the interval under way."""
        with self._hires_lock:
            rows = self.store.hires_events(since=since, until=until, limit=limit)
            rec = self.hires
            pending = [] if rec is None else self._hires_rows(list(rec.events))
        pending = [
            r
            for r in pending
            if (since is None or r.timestamp >= since) and (until is None or r.timestamp < until)
        ]
        rows = sorted(rows + pending, key=lambda r: r.timestamp)  # stable: stored ones first
        return rows[:limit]

    def nema_info(self) -> dict[str, Any]:
        """The hi-res log's map, as :func:`~signalsight.control.hires.write_sidecar` writes it
        beside a log (so ``signalsight atspm`` reads it): the NEMA phases of each stage, the
        detector channels, ``atspm``'s detector configuration, the detector lanes' speed limits;
        and each signal group's phase."""
        nema = self.nema or NemaMap.from_junction(self.site.junction)
        j = self.site.junction
        device = self.hires.device_id if self.hires is not None else DEVICE_ID
        return {
            **sidecar_doc(
                nema,
                device_id=device,
                start=self.origin_utc.replace(tzinfo=None),
                lane_speed_ms=self._lane_speed_ms,
                source=f"signalsight serve: {self.config.name}",
            ),
            "signal_groups": [
                {
                    "signal_group": i + 1,
                    "link": i,
                    "lane": j.link_lanes[i],
                    "nema_phase": nema.link_phase[i] or None,
                }
                for i in range(j.n_links)
            ],
        }

    def _tick(self) -> None:
        site = self.site
        if self.t_s >= site.end_s - 1e-9:
            self._finish("the simulation reached its end")
            return
        before = site.sequencer.state
        t_step = self.t_s
        measured = site.tick(self.k, self.t_s)
        self._hires_tick(t_step, before)
        self._group_clock.update(t_step, site.sequencer.guard.last_links)
        self._last_step_s = t_step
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
        with self._hires_lock:
            rec = self.hires
            events = [] if rec is None else list(rec.events)
            record = self.store.add_interval(
                self.run_id,
                self._interval_start,
                self.t_s,
                self._interval,
                sorted(self._excluded),
                hires=self._hires_rows(events),
            )
            if rec is not None:  # stored: what the log keeps in memory is the interval under way
                del rec.events[: len(events)]
        self.broadcaster.publish("interval", record)
        if isinstance(self.site, SimulatedSite):  # what a restart goes on from
            db = getattr(self.store, "path", ":memory:")
            save_resume(db, self.config, self.site, self.t_s, self.run_id)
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
        shown = seq.guard.shown_log
        if len(shown) > 2 * KEEP_TRANSITIONS:
            del shown[:-KEEP_TRANSITIONS]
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
            self._finish_hires()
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
                self._timed_tick()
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
                self._finish_hires()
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
        if now - self._tick_summary_at >= 1.0:  # the percentiles once a second, not each tick
            self._tick_summary, self._tick_summary_at = self.tick_times.summary(), now
            self._control_summary = self.control_times.summary()
        snap = self._build_snapshot()
        self.snapshot = snap
        if changed or force or now - self._last_state_pub >= 1.0:
            self._last_signal = signal
            self._last_state_pub = now
            self.broadcaster.publish("state", snap)
        self._publish_spat(force=force)
        if self.on_publish is not None:
            self.on_publish(snap, self.spat)

    def spat_now(self) -> Any:
        """The SPaT at the control time now (:func:`signalsight.control.spat.spat`)."""
        site = self.site
        seq = site.sequencer
        guard = seq.guard
        state = seq.state
        nema = self.nema
        return spat(
            site.junction,
            state,
            self.t_s,
            seq.rules,
            # read off the guard at the step it was given the calls in
            guard_deadlines(guard, state, self._last_step_s),
            tick_s=self.step_s,
            planned_greens_s=planned_greens_s(site.watched, guard, site.fixed_greens_s),
            link_phases=None if nema is None else nema.link_phase,
            since_s=self._group_clock.since_s,
        )

    def _publish_spat(self, *, force: bool = False) -> None:
        """The SPaT (swapped in whole) and, when a group's state or window moved, a ``spat``
        update on the stream."""
        current = self.spat_now()
        message = current.to_dict(self.origin_utc)
        self.spat = message
        key = current.key()
        if force or key != self._spat_key:
            self._spat_key = key
            self.broadcaster.publish("spat", message)

    def _build_snapshot(self) -> dict[str, Any]:
        return build_snapshot(self)

    def timeline(self, cycles: int = 3) -> dict[str, Any]:
        """The signal's states over the last ``cycles`` cycles (:func:`timeline_of`)."""
        # no lock: a slice copy of a list is atomic, so a tick in progress is not waited for
        return timeline_of(self.site.sequencer.transitions[:], self.t_s, cycles)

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
