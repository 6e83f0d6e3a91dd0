"""Wiring one running junction: the controller (ours, or SUMO's logic), the cameras, and the
head, sequencer, guard, sensors and metrics around them (:class:`Wiring`)."""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

from signalsight.control.controllers import (
    Controller,
    FixedTimeController,
    MaxPressureController,
    WebsterController,
)
from signalsight.control.eventlog import NULL_LOG, EventLog, JsonlEventLog
from signalsight.control.guard import GuardConfig
from signalsight.control.health import CheckedMeasurements, HealthConfig, HealthMonitor
from signalsight.control.hires import Termination, green_termination
from signalsight.control.signal import Interval, SignalSequencer, SignalState
from signalsight.control.state import Decision
from signalsight.control.watchdog import WatchedController
from signalsight.sim.approach_eval import ApproachErrors
from signalsight.sim.controllers import ControllerContext, get_controller
from signalsight.sim.hires import HiResFeed
from signalsight.sim.junction import SumoSignalHead
from signalsight.sim.metrics import MetricsCollector
from signalsight.sim.programs import PROGRAM_ID, write_program
from signalsight.sim.rulesets import get_rule_set
from signalsight.sim.run_types import RunConfig, SensorKind
from signalsight.sim.sensors import GroundTruthSensor
from signalsight.sim.setup import Prepared
from signalsight.traffic.measurements import Sensor

if TYPE_CHECKING:
    from signalsight.sim.vision_loop import VisionLoop

__all__ = ["Wiring", "junction_summary", "make_controller", "make_vision", "open_log"]


def open_log(prepared: Prepared, config: RunConfig) -> EventLog:
    if config.event_log is None:
        return NULL_LOG
    events = JsonlEventLog(config.event_log)
    events.write(
        "run",
        0.0,
        scenario=prepared.name,
        config=asdict(config),
        junction=junction_summary(prepared),
        pid=os.getpid(),
    )
    return events


def make_controller(
    prepared: Prepared, config: RunConfig, events: EventLog, workdir: Path
) -> tuple[Controller | None, dict[str, Any], list[Path]]:
    """Our controller from the registry, or the program file of SUMO's logic; its parameters."""
    spec = get_controller(config.controller)
    junction = prepared.junction
    if (spec.needs_queues or spec.sumo_logic) and not junction.lanes:
        # a controller that reads detectors needs approach lanes to put them on
        raise ValueError(
            f"controller {spec.name!r} needs approach lanes; {junction.name!r} has none"
        )
    options = dict(config.controller_options)
    if spec.sumo_logic is not None:
        params = spec.params(options)
        path = workdir / f"program-{os.getpid()}.add.xml"
        write_program(junction, spec.sumo_logic, prepared.rules, params, path)
        return None, asdict(params), [path]
    ctx = ControllerContext(
        junction=junction,
        rules=prepared.rules,
        fixed_greens_s=prepared.fixed_greens_s,
        demand_greens_s=prepared.demand_greens_s,
        qmax_veh_h=config.qmax_veh_h,
        formula=config.formula,
        tick_s=config.step_s,
        log=events,
        options=options,
        decision_s=get_rule_set(config.rule_set).decision_s,
        rule_set=config.rule_set,
    )
    controller = spec.make(ctx)  # type: ignore[misc]
    return controller, _params_of(controller), []


def make_vision(
    prepared: Prepared, config: RunConfig, *, queues: bool | None = None
) -> VisionLoop | None:
    """The cameras and vision sensor of a vision run (``None`` with the truth sensor); with
    queue zones where the controller reads queues, or where ``queues`` says so."""
    if config.sensor != SensorKind.VISION:
        return None
    from signalsight.sim.vision_loop import build_vision

    if queues is None:
        queues = get_controller(config.controller).needs_queues
    return build_vision(
        prepared.net_file,
        config.vision,
        junction_id=prepared.camera_node,
        lanes=None if prepared.camera_node else prepared.lanes,
        lane_names=prepared.lane_names or None,
        seed=config.seed,
        video_dir=None if config.video_dir is None else Path(config.video_dir),
        video_prefix=_video_prefix(prepared),
        queue_m=_queue_m(prepared) if queues else None,
        exit_m=prepared.exit_shapes if queues else None,
        start_s=prepared.begin_s,
    )


def _transitions_from_links(
    trace: list[tuple[float, str]], prepared: Prepared
) -> list[tuple[float, int, str]]:
    """A SUMO logic's shown states as (t, stage, interval): a green is the stage it shows; an
    amber or all-red belongs to the stage before."""
    greens = {s.green: k for k, s in enumerate(prepared.junction.stages)}
    out: list[tuple[float, int, str]] = []
    stage = 0
    for t, links in trace:
        if links in greens:
            stage = greens[links]
            interval = Interval.GREEN.value
        elif "y" in links:
            interval = Interval.AMBER.value
        else:
            interval = Interval.ALL_RED.value
        if not out or out[-1][1:] != (stage, interval):
            out.append((t, stage, interval))
    return out


class Wiring:
    """One running junction: head, sequencer and guard, sensors, metrics, and either our
    (watched) controller or SUMO's logic with the guard watching it."""

    def __init__(
        self,
        sumo: ModuleType,
        prepared: Prepared,
        config: RunConfig,
        controller: Controller | None,
        vision: VisionLoop | None,
        events: EventLog,
        *,
        queues: bool | None = None,
        resume_s: float | None = None,
    ) -> None:
        """``resume_s``: SUMO was loaded from a saved state at this time; the guard takes the
        lights it shows and clears them (:meth:`SignalSequencer.resume`) instead of starting."""
        spec = get_controller(config.controller)
        queues = spec.needs_queues if queues is None else queues
        self.sumo, self.prepared, self.config, self.events = sumo, prepared, config, events
        self.sumo_s = 0.0  # wall seconds in SUMO's own steps (the run's time breakdown)
        self.head = SumoSignalHead(sumo, prepared.tls_id)
        self.sequencer = SignalSequencer(
            self.head,
            prepared.rules,
            GuardConfig(prepared.junction, fallback_greens_s=prepared.fixed_greens_s),
            log=events,
        )
        self.views = prepared.views if queues else ()
        # the truth sensor's cumulative totals are also the evaluation's passes per lane
        self.truth = GroundTruthSensor(sumo, prepared.lanes, self.views)
        control_sensor: Sensor = self.truth if vision is None else vision.sensor
        self.checked = HealthMonitor(
            control_sensor, prepared.lanes, HealthConfig(qmax_veh_h=config.qmax_veh_h), log=events
        )
        self.ring_metrics = (
            MetricsCollector(sumo, config.step_s) if prepared.kind == "ring" else None
        )
        self.vision = vision
        # evaluation only: what the cameras saw of each approach against SUMO, once a second
        self.approach_errors = ApproachErrors() if vision is not None and queues else None
        self._eval_every = max(round(1.0 / config.step_s), 1)
        rs = get_rule_set(config.rule_set)
        # a rule set's decision step: a green may end only every this many ticks (not for the
        # fixed-time baseline that runs the scenario's own program)
        step_s = rs.decision_s
        if rs.fixed_keeps_program and config.controller == "fixed":
            step_s = None
        self._decide_every = 1 if step_s is None else max(round(step_s / config.step_s), 1)
        self.loops: dict[str, str] = {}
        self.shown: list[tuple[float, str]] = []
        self.watched: WatchedController | None = None
        self._phases: list[tuple[str, float, tuple[int, ...]]] | None = None
        j = prepared.junction
        self._stage_lanes = [j.stage_lanes(k) for k in range(j.n_stages)]
        self.hires: HiResFeed | None = None
        if config.hires_log is not None:
            self.hires = HiResFeed(
                sumo,
                prepared,
                vision=vision,
                plan_based=isinstance(controller, (FixedTimeController, WebsterController)),
                sumo_logic=controller is None,
                step_s=config.step_s,
            )
        if controller is None:  # SUMO's logic runs the lights, the guard watches
            sumo.trafficlight.setProgram(prepared.tls_id, PROGRAM_ID)
            if vision is not None and spec.sumo_logic == "actuated":
                self.loops = _virtual_loops(sumo, vision, prepared.junction.lanes)
        else:
            self.watched = WatchedController(controller, self.sequencer.guard)
            if resume_s is None:
                self.sequencer.start(prepared.begin_s)
            else:
                shown = self.head.shown()
                self.head.last_state = shown
                self.sequencer.resume(
                    resume_s, shown, f"resumed from the state saved at {resume_s:g} s"
                )
            if self.hires is not None:
                self.hires.signal(prepared.begin_s, self.head.last_state)

    def tick(self, k: int, t: float) -> CheckedMeasurements | None:
        """Read, decide, apply at ``t``; then one SUMO step. Returns what the controller read
        (``None`` at the first tick, before anything was counted)."""
        step = self.config.step_s
        measured = None
        if k > 0:
            measured = self.checked.read(t)
            if measured.total:
                self.events.write("count", t, counts=dict(measured.counts))
            if self.watched is not None:
                seq = self.sequencer
                before = seq.state
                decision = self.watched.decide(t, measured, seq.state)
                if k % self._decide_every and isinstance(decision, Decision):
                    decision = Decision(False, decision.next_stage)  # between decision steps
                seq.step(t, decision, self._calls(measured))
                if self.hires is not None and seq.state != before:
                    self._hires_signal(self.hires, t, before)
            if self.approach_errors is not None and k % self._eval_every == 0:
                self.approach_errors.add(measured.approach, self.truth.approach(t))
            for loop_id, lane in self.loops.items():
                gap = measured.gap_s.get(lane, math.inf)
                self.sumo.inductionloop.overrideTimeSinceDetection(
                    loop_id, gap if math.isfinite(gap) else 1e6
                )
        if self.watched is None:
            self._preview_sumo(t, t + step)
        stepped = time.perf_counter()
        self.sumo.simulationStep()
        self.sumo_s += time.perf_counter() - stepped
        self.truth.observe()
        if self.ring_metrics is not None:
            self.ring_metrics.sample()
        if self.watched is None:
            self._watch_sumo(t + step)
        if self.vision is not None:
            self.vision.feed(t + step, self.sumo)
        if self.hires is not None:
            self.hires.after_step(t + step)
        return measured

    def _hires_signal(self, hires: HiResFeed, t: float, before: SignalState) -> None:
        """Our light changed at ``t``: to the hi-res log, with why a green ended."""
        seq = self.sequencer
        why = green_termination(before, seq.state, t, seq.guard, planned=hires.plan_based)
        hires.signal(t, self.head.last_state, why)

    def _calls(self, measured: CheckedMeasurements) -> frozenset[int] | None:
        """The stages with demand, for the guard's service bound: a vehicle in view on one of
        their approach lanes, or a lane not seen or whose data the health check dropped. ``None``
        (every stage) where the sensor reads no queues."""
        if not self.views:
            return None
        queues = measured.queue_veh
        return frozenset(
            k
            for k, lanes in enumerate(self._stage_lanes)
            if any(lane in measured.excluded or queues.get(lane, 1) > 0 for lane in lanes)
        )

    def _program_phases(self) -> list[tuple[str, float, tuple[int, ...]]]:
        """SUMO's program for the light: per phase its state, its shortest duration and the
        phases it may switch to."""
        if self._phases is None:
            logics = self.sumo.trafficlight.getAllProgramLogics(self.prepared.tls_id)
            logic = next(lg for lg in logics if lg.programID == PROGRAM_ID)
            phases = list(logic.phases)
            self._phases = [
                (
                    ph.state,
                    ph.minDur if ph.minDur >= 0 else ph.duration,
                    tuple(ph.next) if ph.next else ((k + 1) % len(phases),),
                )
                for k, ph in enumerate(phases)
            ]
        return self._phases

    def _preview_sumo(self, t: float, t_next: float) -> None:
        """Before SUMO's program may switch in the coming step, judge every state it could
        switch to; if one is unsafe the guard takes the lights now, so it never reaches them."""
        tls = self.prepared.tls_id
        phases = self._program_phases()
        phase = self.sumo.trafficlight.getPhase(tls)
        _, min_dur, nexts = phases[phase]
        try:
            spent = self.sumo.trafficlight.getSpentDuration(tls)
        except AttributeError:  # an old SUMO through TraCI (1.9.2): the guard cannot watch
            raise RuntimeError(
                f"the guard watches SUMO's own logic ({self.config.controller}) through "
                "trafficlight.getSpentDuration, which this SUMO's TraCI lacks: expected SUMO "
                ">= 1.10 (pip install eclipse-sumo libsumo)"
            ) from None
        if spent < min_dur - 1e-6:
            return  # it cannot leave this phase in the coming step (SUMO switches at its start)
        guard = self.sequencer.guard
        for q in nexts:
            problems = guard.preview(t_next, phases[q][0])
            if problems:
                self._take_over(
                    t, f"SUMO's program would show {phases[q][0]}: {problems[0].reason}"
                )
                return

    def _take_over(self, t: float, reason: str) -> None:
        """The guard takes the lights: clearance, then the fixed plan."""
        self.sequencer.take_over(t, reason)
        if self.hires is not None:
            self.hires.signal(t, self.head.last_state, Termination.FORCE_OFF)
        self.loops = {}
        self.watched = WatchedController(
            FixedTimeController(self.prepared.fixed_greens_s, tick_s=self.config.step_s),
            self.sequencer.guard,
        )

    def _watch_sumo(self, t: float) -> None:
        links = self.head.shown()
        if not self.shown or self.shown[-1][1] != links:
            self.shown.append((t, links))
            if self.hires is not None:
                self.hires.signal(t, links)
        problems = self.sequencer.guard.observe(t, links)
        if problems:  # a state the preview did not foresee: caught one step late
            self._take_over(t, problems[0].reason)

    def transitions(self) -> list[tuple[float, int, str]]:
        ours = [
            (tr.t_s, tr.state.stage, tr.state.interval.value) for tr in self.sequencer.transitions
        ]
        return _transitions_from_links(self.shown, self.prepared) + ours


def _params_of(controller: Controller) -> dict[str, Any]:
    """What a controller of ours was run with (stored with the results)."""
    if isinstance(controller, FixedTimeController):
        return {"greens_s": list(controller.greens_s)}
    if isinstance(controller, MaxPressureController):
        return {"hold_s": controller.config.hold_s}
    if isinstance(controller, WebsterController):
        c = controller.config
        out: dict[str, Any] = {
            "formula": c.formula,
            "qmax_veh_h": c.qmax_veh_h,
            "initial_greens_s": list(c.initial_greens_s),
        }
        if c.demand or c.measure_qmax or c.smoothing != 1.0:
            out.update(demand=c.demand, smoothing=c.smoothing, measure_qmax=c.measure_qmax)
        return out
    return {}


def _video_prefix(prepared: Prepared) -> str:
    if prepared.ring is not None:
        return f"{prepared.ring.left}-{prepared.ring.right}_"
    return f"{prepared.name}_"


def _queue_m(prepared: Prepared) -> dict[str, float]:
    return {v.lane_id: v.end_m - v.start_m for v in prepared.views if v.lane_id in prepared.lanes}


def _virtual_loops(sumo: ModuleType, vision: VisionLoop, lanes: tuple[str, ...]) -> dict[str, str]:
    """SUMO's actuated loops on our lanes, and a camera zone where each one lies: SUMO's logic
    then reads the camera (its loops' time since detection is overridden every tick)."""
    from signalsight.sim.vision_loop import loop_zones

    loops: dict[str, str] = {}
    distance: dict[str, float] = {}
    for loop_id in sumo.inductionloop.getIDList():
        lane = sumo.inductionloop.getLaneID(loop_id)
        if lane in lanes:
            loops[loop_id] = lane
            distance[lane] = sumo.lane.getLength(lane) - sumo.inductionloop.getPosition(loop_id)
    vision.sensor.add_zones(loop_zones(vision.measured, distance))
    return loops


def junction_summary(prepared: Prepared) -> dict[str, Any]:
    j = prepared.junction
    return {
        "tls_id": j.name,
        "stages": [
            {"green": s.green, "amber_s": s.amber_s, "all_red_s": s.all_red_s, "green_s": s.green_s}
            for s in j.stages
        ],
        "lost_time_s": j.lost_time_s,
        "lanes": list(prepared.lanes),
    }
