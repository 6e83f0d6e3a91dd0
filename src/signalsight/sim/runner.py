"""The simulation run loop: SUMO moves the cars, a sensor counts, a controller times the signal.

:func:`run` takes any scenario (the paper's rings or a SUMO net), prepares it
(:mod:`signalsight.sim.setup`), picks the controller from the registry
(:mod:`signalsight.sim.controllers`) and the sensor, and runs one loop. One tick per simulation
step (0.2 s by default — the paper's camera rate of 5 frames/s):

1. ``sensor.read(t)`` — counts since the previous tick (and queues, virtual-loop gaps), through
   the lane health monitor;
2. ``controller.decide(t, measurements, state)`` — keep or end the current green (a controller
   that raises or answers nonsense hands the signal to the guard's fallback plan); for SUMO's own
   logics SUMO decides inside the step, fed by the cameras' virtual loops under the vision sensor;
3. ``sequencer.step(t, decision)`` — through the guard, the only place the signal head changes;
   for SUMO's logics the guard checks every state SUMO shows and takes over on a problem;
4. ``simulationStep()`` and metric sampling.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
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
from signalsight.control.health import HealthConfig, HealthMonitor
from signalsight.control.signal import Interval, SignalSequencer
from signalsight.control.timing import TimingRules
from signalsight.control.watchdog import WatchedController
from signalsight.sim.controllers import ControllerContext, get_controller
from signalsight.sim.junction import SumoSignalHead
from signalsight.sim.metrics import MetricsCollector, RunMetrics
from signalsight.sim.netscenario import NetScenario
from signalsight.sim.network import TwoRingNetwork, build_two_ring_network, sumo_binary
from signalsight.sim.programs import PROGRAM_ID, write_program
from signalsight.sim.scenario import DRIVERS, RingScenario
from signalsight.sim.sensors import GroundTruthSensor
from signalsight.sim.setup import Prepared, design_greens_s, prepare_net, prepare_ring
from signalsight.sim.sumo import import_libsumo
from signalsight.sim.trips import TripMetrics, trip_metrics
from signalsight.traffic.measurements import Sensor
from signalsight.traffic.webster import flow_ratio
from signalsight.vision.sensor import VisionConfig

if TYPE_CHECKING:
    from signalsight.sim.vision_loop import VisionLoop

__all__ = ["SENSORS", "RunConfig", "RunResult", "design_greens_s", "run", "run_ring"]

SENSORS = ("truth", "vision")


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on besides the scenario.

    Attributes:
        controller: a name of :data:`~signalsight.sim.controllers.CONTROLLERS` (``fixed``,
            ``smart``, ``actuated`` ...).
        duration_s: simulated time on the rings (the same for every controller of a group); a
            net's period is its scenario's ``begin_s`` .. ``end_s``.
        step_s: SUMO step and control tick (0.2 s = the paper's 5 frames/s).
        seed: SUMO's seed and the phase of the even vehicle placement.
        fixed_greens_s: the fixed-time greens (and the smart controller's initial ones); ``None``
            takes the scenario's (rings: Webster's original formula from design flows; nets:
            the traffic light's program).
        qmax_veh_h: maximum (saturation) flow of one lane in every flow ratio.
        qmax_source: where ``qmax_veh_h`` came from (``paper``, ``calibrated``, ``user``,
            ``default``).
        formula: the smart controller's cycle formula (``paper`` or ``webster``).
        sensor: what the controller reads: ``"truth"`` (SUMO) or ``"vision"`` (rendered cameras
            → detector → tracker → two-sector counter). Fixed-time control reads nothing; with
            ``vision`` the cameras still run and their counting accuracy is reported.
        vision: the cameras and pipeline of the vision sensor.
        video_dir: with the vision sensor, write one annotated video per camera here.
        rules: amber, all-red and green bounds (a net's amber and all-red minima come from
            ``min_amber_s`` / ``min_all_red_s`` instead).
        event_log: a JSON-lines file to append the run's events to (plans, counts, faults,
            guard refusals); ``None`` for none.
        drivers: the rings' drivers: ``paper`` (identical) or ``sumo`` (SUMO's random ones).
        controller_options: the controller's own options as pairs (``max_gap_s`` ...).
        min_amber_s: a net's shortest amber (a program's shorter one is lengthened).
        min_all_red_s: a net's shortest all-red.
    """

    controller: str = "fixed"
    duration_s: float = 900.0
    step_s: float = 0.2
    seed: int = 0
    fixed_greens_s: tuple[float, ...] | None = None
    qmax_veh_h: float = 1679.0
    qmax_source: str = "paper"
    formula: str = "paper"
    sensor: str = "truth"
    vision: VisionConfig = field(default_factory=VisionConfig)
    rules: TimingRules = field(default_factory=TimingRules)
    event_log: str | None = None
    video_dir: str | None = None
    drivers: str = "paper"
    controller_options: tuple[tuple[str, object], ...] = ()
    min_amber_s: float = 3.0
    min_all_red_s: float = 0.0

    def __post_init__(self) -> None:
        spec = get_controller(self.controller)
        if self.sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {self.sensor!r}")
        if self.sensor == "vision" and spec.camera_input is None:
            raise ValueError(
                f"controller {self.controller!r} runs SUMO's logic on SUMO's own detectors and "
                "cannot take camera input: use --sensor truth"
            )
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration must be > 0 s, got {self.duration_s}")
        if not 0 < self.step_s <= 1.0:
            raise ValueError(f"step must be in (0, 1] s, got {self.step_s}")
        if self.drivers not in DRIVERS:
            raise ValueError(f"--drivers must be one of {', '.join(DRIVERS)}, got {self.drivers!r}")
        if not (math.isfinite(self.min_amber_s) and self.min_amber_s > 0):
            raise ValueError(f"--min-amber must be > 0 s, got {self.min_amber_s}")
        if not (math.isfinite(self.min_all_red_s) and self.min_all_red_s >= 0):
            raise ValueError(f"--min-all-red must be >= 0 s, got {self.min_all_red_s}")
        flow_ratio(0.0, self.qmax_veh_h)
        if spec.sumo_logic is not None:
            spec.params(dict(self.controller_options))  # validates the options


@dataclass(frozen=True)
class RunResult:
    """One run: what was simulated, how the signal ran, and the metrics."""

    label: str
    config: RunConfig
    greens_s: tuple[float, ...]
    metrics: RunMetrics | TripMetrics
    cycles: list[dict[str, Any]]
    plans: list[dict[str, Any]]
    transitions: list[tuple[float, int, str]]
    wall_s: float
    guard_violations: int = 0
    guard_refusals: list[dict[str, Any]] = field(default_factory=list)
    vision: dict[str, Any] | None = None
    left: int | None = None
    right: int | None = None
    kind: str = "ring"
    junction: dict[str, Any] = field(default_factory=dict)
    controller_params: dict[str, Any] = field(default_factory=dict)
    period_s: tuple[float, float] = (0.0, 0.0)

    @property
    def counting_accuracy(self) -> float | None:
        """The vision sensor's counting accuracy over all lanes (``None`` without vision)."""
        return None if self.vision is None else self.vision["counting_accuracy"]

    @property
    def mean_cycle_s(self) -> float | None:
        cycles = [c["cycle_s"] for c in self.cycles]
        return sum(cycles) / len(cycles) if cycles else None

    def to_dict(self) -> dict[str, Any]:
        cfg = asdict(self.config)
        return {
            "left": self.left,
            "right": self.right,
            "group": self.label,
            "controller": self.config.controller,
            "sensor": self.config.sensor,
            "seed": self.config.seed,
            "duration_s": self.config.duration_s,
            "qmax_veh_h": self.config.qmax_veh_h,
            "initial_greens_s": list(self.greens_s),
            **self.metrics.to_dict(),
            "mean_cycle_s": self.mean_cycle_s,
            "n_cycles": len(self.cycles),
            "guard_violations": self.guard_violations,
            "counting_accuracy": self.counting_accuracy,
            "vision": self.vision,
            "wall_s": self.wall_s,
            "config": cfg,
        }


def _cycles(transitions: list[tuple[float, int, str]], end_s: float) -> list[dict[str, Any]]:
    """Greens per cycle (a cycle starts at each green of stage 0)."""
    greens: list[tuple[float, int, float]] = []
    for i, (t, stage, interval) in enumerate(transitions):
        if interval == Interval.GREEN.value:
            nxt = transitions[i + 1][0] if i + 1 < len(transitions) else end_s
            greens.append((t, stage, nxt - t))
    cycles: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None
    for t, stage, g in greens:
        if stage == 0:
            if current is not None:
                current["cycle_s"] = t - current["start_s"]
                cycles.append(current)
            current = {"start_s": t, "greens_s": [g]}
        elif current is not None:
            current["greens_s"].append(g)
    return cycles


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


def _vision_summary(vision: VisionLoop, true: dict[str, int], wall_s: float) -> dict[str, Any]:
    """Counts, counting accuracy (against the truth the controller did not use) and timings."""
    from signalsight.sim.vision_loop import counting_accuracy

    counted = vision.sensor.totals
    overall, per_lane = counting_accuracy(counted, true)
    timings = vision.timings()
    busy = timings["render_s"] + timings["detect_s"] + timings["track_count_s"]
    timings["sumo_control_s"] = round(max(wall_s - busy, 0.0), 3)
    return {
        "config": asdict(vision.config),
        "counted": counted,
        "true": dict(true),
        "counting_accuracy": overall,
        "counting_accuracy_per_lane": per_lane,
        "timings_s": timings,
    }


def _sumo_args(
    prepared: Prepared, config: RunConfig, workdir: Path, extra: list[Path]
) -> list[str]:
    args = [sumo_binary("sumo"), *prepared.sumo_args]
    files = [*prepared.additional, *extra]
    if files:
        args += ["--additional-files", ",".join(str(p) for p in files)]
    args += [
        "--step-length",
        str(config.step_s),
        "--seed",
        str(config.seed),
        "--no-step-log",
        "true",
        "--no-warnings",
        "true",
        "--duration-log.disable",
        "true",
    ]
    if prepared.kind == "net":
        args += [
            "--tripinfo-output",
            str(workdir / "tripinfo.xml"),
            "--tripinfo-output.write-unfinished",
            "true",
            "--tripinfo-output.write-undeparted",
            "true",
        ]
    return args


def run(
    scenario: RingScenario | NetScenario,
    config: RunConfig,
    *,
    network: TwoRingNetwork | None = None,
    workdir: Path | None = None,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """Simulate ``scenario`` (the rings, on ``network``, or a SUMO net) under ``config``.

    Args:
        on_step: called after every simulation step with the time and the SUMO handle (used by
            the renderer to take vehicle poses; never by controllers).
    """
    tmp = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="signalsight-run-"))
    tmp.mkdir(parents=True, exist_ok=True)
    if isinstance(scenario, RingScenario):
        prepared = prepare_ring(
            scenario,
            network or build_two_ring_network(tmp),
            workdir=tmp,
            duration_s=config.duration_s,
            seed=config.seed,
            qmax_veh_h=config.qmax_veh_h,
            rules=config.rules,
            fixed_greens_s=config.fixed_greens_s,
            drivers=config.drivers,
        )
    else:
        prepared = prepare_net(
            scenario,
            qmax_veh_h=config.qmax_veh_h,
            min_amber_s=config.min_amber_s,
            min_all_red_s=config.min_all_red_s,
            fixed_greens_s=config.fixed_greens_s,
            base_rules=config.rules,
        )
    return simulate(prepared, config, workdir=tmp, on_step=on_step)


def run_ring(
    scenario: RingScenario,
    network: TwoRingNetwork,
    config: RunConfig,
    *,
    workdir: Path | None = None,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """:func:`run` on the paper's two-ring ``network``."""
    return run(scenario, config, network=network, workdir=workdir, on_step=on_step)


def _open_log(prepared: Prepared, config: RunConfig) -> EventLog:
    if config.event_log is None:
        return NULL_LOG
    events = JsonlEventLog(config.event_log)
    events.write(
        "run",
        0.0,
        scenario=prepared.name,
        config=asdict(config),
        junction=_junction_summary(prepared),
        pid=os.getpid(),
    )
    return events


def _make_controller(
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
    )
    controller = spec.make(ctx)  # type: ignore[misc]
    return controller, _params_of(controller), []


def _make_vision(prepared: Prepared, config: RunConfig) -> VisionLoop | None:
    if config.sensor != "vision":
        return None
    from signalsight.sim.vision_loop import build_vision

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


class _Wiring:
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
    ) -> None:
        spec = get_controller(config.controller)
        self.sumo, self.prepared, self.config, self.events = sumo, prepared, config, events
        self.head = SumoSignalHead(sumo, prepared.tls_id)
        self.sequencer = SignalSequencer(
            self.head,
            prepared.rules,
            GuardConfig(prepared.junction, fallback_greens_s=prepared.fixed_greens_s),
            log=events,
        )
        self.views = prepared.views if spec.needs_queues else ()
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
        self.loops: dict[str, str] = {}
        self.shown: list[tuple[float, str]] = []
        self.watched: WatchedController | None = None
        if controller is None:  # SUMO's logic runs the lights, the guard watches
            sumo.trafficlight.setProgram(prepared.tls_id, PROGRAM_ID)
            if vision is not None and spec.sumo_logic == "actuated":
                self.loops = _virtual_loops(sumo, vision, prepared.junction.lanes)
        else:
            self.watched = WatchedController(controller, self.sequencer.guard)
            self.sequencer.start(prepared.begin_s)

    def tick(self, k: int, t: float) -> None:
        """Read, decide, apply at ``t``; then one SUMO step."""
        step = self.config.step_s
        if k > 0:
            measured = self.checked.read(t)
            if measured.total:
                self.events.write("count", t, counts=dict(measured.counts))
            if self.watched is not None:
                seq = self.sequencer
                seq.step(t, self.watched.decide(t, measured, seq.state))
            for loop_id, lane in self.loops.items():
                gap = measured.gap_s.get(lane, math.inf)
                self.sumo.inductionloop.overrideTimeSinceDetection(
                    loop_id, gap if math.isfinite(gap) else 1e6
                )
        self.sumo.simulationStep()
        self.truth.observe()
        if self.ring_metrics is not None:
            self.ring_metrics.sample()
        if self.watched is None:
            self._watch_sumo(t + step)
        if self.vision is not None:
            self.vision.feed(t + step, self.sumo)

    def _watch_sumo(self, t: float) -> None:
        links = self.head.shown()
        if not self.shown or self.shown[-1][1] != links:
            self.shown.append((t, links))
        problems = self.sequencer.guard.observe(t, links)
        if problems:
            # the guard takes the lights: clearance, then the fixed plan
            self.sequencer.take_over(t, problems[0].reason)
            self.loops = {}
            self.watched = WatchedController(
                FixedTimeController(self.prepared.fixed_greens_s, tick_s=self.config.step_s),
                self.sequencer.guard,
            )

    def transitions(self) -> list[tuple[float, int, str]]:
        ours = [
            (tr.t_s, tr.state.stage, tr.state.interval.value) for tr in self.sequencer.transitions
        ]
        return _transitions_from_links(self.shown, self.prepared) + ours


def simulate(
    prepared: Prepared,
    config: RunConfig,
    *,
    workdir: Path,
    on_step: Callable[[float, ModuleType], None] | None = None,
) -> RunResult:
    """The one run loop every scenario shares."""
    sumo = import_libsumo()
    events = _open_log(prepared, config)
    controller, controller_params, extra = _make_controller(prepared, config, events, workdir)
    vision = _make_vision(prepared, config)
    n_steps = round((prepared.end_s - prepared.begin_s) / config.step_s)
    end_s = prepared.begin_s + n_steps * config.step_s
    started = time.perf_counter()
    sumo.start(_sumo_args(prepared, config, workdir, extra))
    passes_at_warmup: dict[str, int] | None = None
    try:
        w = _Wiring(sumo, prepared, config, controller, vision, events)
        for k in range(n_steps):
            t = prepared.begin_s + k * config.step_s
            if passes_at_warmup is None and t >= prepared.measured_from_s - 1e-9:
                passes_at_warmup = w.truth.totals
            w.tick(k, t)
            if on_step is not None:
                on_step(t + config.step_s, sumo)
        totals = w.truth.totals
        if w.ring_metrics is not None:
            metrics: RunMetrics | TripMetrics = w.ring_metrics.finish(
                passes=sum(totals.values()), passes_per_lane=totals, duration_s=end_s
            )
    finally:
        sumo.close()
        if isinstance(events, JsonlEventLog):
            events.close()
        if vision is not None:
            vision.close()
    if prepared.kind == "net":
        before = passes_at_warmup or dict.fromkeys(totals, 0)
        metrics = trip_metrics(
            workdir / "tripinfo.xml",
            measured_from_s=prepared.measured_from_s,
            end_s=end_s,
            stop_line_passes=sum(totals.values()) - sum(before.values()),
        )
    wall = time.perf_counter() - started
    transitions = w.transitions()
    guard = w.sequencer.guard
    ring = prepared.ring
    return RunResult(
        label=prepared.name if ring is None else ring.label,
        config=config,
        greens_s=tuple(prepared.fixed_greens_s),
        metrics=metrics,
        cycles=_cycles(transitions, end_s),
        plans=[p.to_dict() for p in getattr(controller, "history", [])],
        transitions=transitions,
        wall_s=wall,
        guard_violations=guard.violations,
        vision=None if vision is None else _vision_summary(vision, totals, wall),
        guard_refusals=[r.to_dict() for r in guard.refusals + guard.faults],
        left=None if ring is None else ring.left,
        right=None if ring is None else ring.right,
        kind=prepared.kind,
        junction=_junction_summary(prepared),
        controller_params=controller_params,
        period_s=(prepared.begin_s, end_s),
    )


def _params_of(controller: Controller) -> dict[str, Any]:
    """What a controller of ours was run with (stored with the results)."""
    if isinstance(controller, FixedTimeController):
        return {"greens_s": list(controller.greens_s)}
    if isinstance(controller, MaxPressureController):
        return {"hold_s": controller.config.hold_s}
    if isinstance(controller, WebsterController):
        c = controller.config
        return {
            "formula": c.formula,
            "qmax_veh_h": c.qmax_veh_h,
            "initial_greens_s": list(c.initial_greens_s),
        }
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
    vision.sensor.add_zones(loop_zones(vision.rig, distance))
    return loops


def _junction_summary(prepared: Prepared) -> dict[str, Any]:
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
